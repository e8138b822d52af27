"""A live recorder stand-in (run as its own process by the tests): copies a finished recording's camera messages
(colour, depth, calibration) and its ``detta.recording`` metadata into a new MCAP at the recorded rate, one chunk
per message and flushed at once, so a follower sees the file grow frame by frame.

  python growing_mcap_writer.py SOURCE.mcap OUT.mcap --frames N [--stall-after K]

``--stall-after K``: after K colour frames, stop writing without finishing the file and sleep (a stalled writer).
"""

from __future__ import annotations

import argparse
import time

from mcap.writer import CompressionType, Writer

from detta_studio.recording import channels
from detta_studio.recording.reader import Recording


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("source")
    parser.add_argument("out")
    parser.add_argument("--frames", type=int, required=True)
    parser.add_argument("--stall-after", type=int)
    args = parser.parse_args()
    with Recording(args.source) as recording, open(args.out, "wb") as stream:
        writer = Writer(stream, chunk_size=1, compression=CompressionType.NONE)
        writer.start(profile="", library="growing-writer")
        writer.add_metadata(channels.METADATA_RECORDING, recording.metadata.get(channels.METADATA_RECORDING, {}))
        stream.flush()
        schema_ids, channel_ids = {}, {}
        topics = [t for t in (recording.calibration_topic, recording.image_topic, recording.depth_topic) if t]
        end_ns = int(recording.timestamps_ns[args.frames - 1]) + 10_000_000
        start_wall, start_ns = time.monotonic(), int(recording.timestamps_ns[0])
        colour_frames = 0
        for schema, channel, message in recording.raw_messages(topics, ending_before=end_ns):
            if schema.id not in schema_ids:
                schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channel_ids:
                channel_ids[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                                  schema_ids[schema.id], dict(channel.metadata))
            delay = start_wall + (message.log_time - start_ns) / 1e9 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            writer.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time)
            stream.flush()
            if channel.topic == recording.image_topic:
                colour_frames += 1
                if args.stall_after is not None and colour_frames >= args.stall_after:
                    time.sleep(3600)
        writer.finish()


if __name__ == "__main__":
    main()
