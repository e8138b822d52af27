"""Show what a recording holds: channels with schema and message count, frames, duration, resolution.

Also reports frames logged at the same time as the previous frame (ties) or before it (backwards): frame i is the
i-th image of the camera channel either way, but durations and rates computed from the timestamps are then off.

Examples:
  detta info recordings/synthetic-seed0.mcap
  detta info /tmp/tud.mcap --json
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="MCAP file")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--image-topic", help="camera topic (default: discovered from the schemas)")
    parser.add_argument("--depth-topic", help="depth topic (default: discovered); '' for none")


def run(args: argparse.Namespace) -> int:
    from detta_studio.recording.reader import Recording

    with Recording(args.recording, image_topic=args.image_topic, depth_topic=args.depth_topic) as recording:
        info = recording.info.to_json()
        info["timestamps"] = recording.timestamp_anomalies()
        timestamp_warning = recording.timestamp_warning()
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"{info['path']}: {info['frames']} frames, {info['width']}x{info['height']}, "
          f"{info['duration_s']:.2f} s, {info['fps']:.2f} fps")
    print(f"camera {info['image_topic']}, depth {info['depth_topic'] or '-'}, calibration {info['calibration_topic'] or '-'}")
    width = max([len(c["topic"]) for c in info["channels"]] + [5])
    print(f"{'topic':<{width}}  {'schema':<28} {'encoding':<9} {'messages':>8}")
    for channel in info["channels"]:
        print(f"{channel['topic']:<{width}}  {channel['schema']:<28} {channel['encoding']:<9} {channel['messages']:>8}")
    if timestamp_warning:
        print(f"timestamps: {timestamp_warning}")
    for name, values in info["metadata"].items():
        shown = ", ".join(f"{k}={v}" for k, v in values.items() if len(v) < 80)
        long_values = [k for k, v in values.items() if len(v) >= 80]
        if long_values:
            shown = ", ".join(filter(None, [shown, f"{', '.join(long_values)} (long; see --json)"]))
        if shown:
            print(f"metadata {name}: {shown}")
    return 0
