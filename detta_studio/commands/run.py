"""Run the DetTA pipeline on a recording: detect, track, analyse (free-flight), filter; write a results MCAP.

Prints the time per stage (ms/frame, Hz) and end to end; --json writes those figures with the configuration.
The results MCAP holds the input's frames and ground truth, detections, tracks, raw and filtered head yaw and
skeletons (with the predicted-only flag) and image annotations for Foxglove / Rerun.

Examples:
  detta run recordings/synthetic-seed0.mcap --out /tmp/results.mcap --stride 2 --json /tmp/stats.json
  detta run /tmp/tud.mcap --out /tmp/tud-results.mcap --detector replay --tracker online --skeleton none
  detta run recordings/synthetic-seed0.mcap --out /tmp/gt.mcap --tracker gt --filter kalman --head-stride 3 --skeleton-stride 2
  detta run recordings/synthetic-seed0.mcap --out /tmp/results.mcap --rrd /tmp/run.rrd      (also a Rerun recording)
  detta run recordings/synthetic-seed0.mcap --out /tmp/results.mcap --serve                 (and serve it in the browser)
  detta run recordings/synthetic-seed0.mcap --out /tmp/live.mcap --realtime --budget-ms 66 --foxglove-port 8765
  detta run clip.mp4 --out /tmp/clip.mcap --realtime            (also a camera: 0, /dev/video0; rtsp:// or http:// streams;
                                                                 an MCAP file still being written is followed)
  detta run /tmp/tud.mcap --out /tmp/tud-results.mcap --detector replay --workers 2         (pipelined, same results)
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from detta_studio.live.command import add_realtime_arguments
    from detta_studio.pipeline_options import add_pipeline_arguments
    from detta_studio.viz.options import add_rerun_options

    parser.add_argument("recording", help="MCAP recording (with --realtime also a video file, camera, stream URL or MCAP being written)")
    parser.add_argument("--out", required=True, help="results MCAP to write")
    parser.add_argument("--json", metavar="FILE", help="write the run's timing and analysis figures (and config) as JSON")
    parser.add_argument("--frames", type=int, nargs=2, metavar=("START", "STOP"), help="only frames START..STOP-1")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    execution = parser.add_argument_group("execution (the results are the same either way)").add_mutually_exclusive_group()
    execution.add_argument("--serial", action="store_true",
                           help="run every stage of a frame in turn, in one thread (the default: see BENCHMARKS.md, "
                                "'Pipelined run: module instances side by side')")
    execution.add_argument("--workers", type=int, metavar="N",
                           help="pipelined: overlap reading/detection/tracking, analysis and the sinks across frames; "
                                "the modules run on N threads, each module as N instances, the module calls of up to "
                                "3 consecutive frames side by side (with --adaptive frame by frame, a frame's tracks "
                                "shared among the instances; 1: one instance each, in turn); not with --realtime")
    add_pipeline_arguments(parser)
    add_rerun_options(parser)
    add_realtime_arguments(parser)


def check_frame_range(frames: tuple[int, int | None], count: int) -> None:
    """Refuses a ``--frames START STOP`` range that selects no frame of a ``count``-frame recording."""
    from detta_studio.errors import DettaError

    start, stop = frames
    if stop is None:
        return
    if not 0 <= start < stop:
        raise DettaError(f"--frames {start} {stop}: expected 0 <= START < STOP")
    if start >= count:
        raise DettaError(f"--frames {start} {stop}: the recording has {count} frames (0..{count - 1})")


def run(args: argparse.Namespace) -> int:
    from detta_studio.errors import DettaError
    from detta_studio.files import check_outputs, write_json
    from detta_studio.live.command import refuse_realtime_options_without_realtime, run_realtime_command
    from detta_studio.pipeline import format_stats, run_pipeline
    from detta_studio.pipeline_options import pipeline_config_from_arguments, with_default_detector
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import McapResultsSink
    from detta_studio.viz.options import RerunOutput

    check_outputs({"--out": args.out, "--json": args.json, "--rrd": args.rrd}, [args.recording])
    if args.workers is not None and args.workers < 1:
        raise DettaError(f"--workers {args.workers}: expected >= 1 (or --serial)")
    config = pipeline_config_from_arguments(args)
    if args.realtime:
        if args.workers is not None:
            raise DettaError(f"--workers {args.workers}: a real-time run is serial (the deadline scheduler plans one "
                             "frame at a time); leave out --workers")
        if args.detector is None and Path(args.recording).suffix == ".mcap" and Path(args.recording).is_file():
            try:
                with Recording(args.recording) as recording:
                    config = with_default_detector(args, config, recording)
            except DettaError:
                pass  # a recording still being written: the source follows it with the configured default
        return run_realtime_command(args, config)
    refuse_realtime_options_without_realtime(args)
    frames = tuple(args.frames) if args.frames else (0, None)
    rerun = RerunOutput.from_args(args, Path(args.recording).stem)
    with Recording(args.recording) as recording:
        check_frame_range(frames, len(recording))
        if recording.timestamp_warning():
            print(f"detta run: warning: {recording.timestamp_warning()}", file=sys.stderr)
        config = with_default_detector(args, config, recording)
        with rerun or contextlib.nullcontext():
            with McapResultsSink(args.out, recording, config.to_json()) as sink:
                sinks = [sink] if rerun is None else [sink, rerun]
                stats = run_pipeline(recording, config, sinks, progress=not args.no_progress, frames=frames,
                                     workers=args.workers)
                report = stats.to_json(config, args.recording)
                sink.write_stats(report)
            print(format_stats(report))
            print(f"wrote {args.out}")
            if args.json:
                write_json(args.json, report)
                print(f"wrote {args.json}")
    return 0
