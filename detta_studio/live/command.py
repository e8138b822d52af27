"""``detta run SOURCE --realtime``: the options of a real-time run and the run itself (called by
:mod:`detta_studio.commands.run`)."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path


def add_realtime_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds ``--realtime``, ``--budget-ms``, ``--queue-frames``, ``--stall-timeout`` and the Foxglove server options."""
    from detta_studio.live.realtime import DEFAULT_QUEUE_FRAMES
    from detta_studio.live.sources import DEFAULT_STALL_TIMEOUT_S

    group = parser.add_argument_group("real time (--realtime)")
    group.add_argument("--realtime", action="store_true",
                       help="take frames at the source's clock (a recording at its recorded rate, a live source as frames "
                            "come), drop what the pipeline cannot keep up with, and let the deadline scheduler choose the "
                            "analyses so each frame's results leave within --budget-ms")
    group.add_argument("--budget-ms", type=float, help="time from a frame's arrival until its results have left (default: one frame period)")
    group.add_argument("--queue-frames", type=int, default=DEFAULT_QUEUE_FRAMES,
                       help=f"frames waiting at most; older ones are dropped (default {DEFAULT_QUEUE_FRAMES})")
    group.add_argument("--stall-timeout", type=float, default=DEFAULT_STALL_TIMEOUT_S, metavar="S",
                       help=f"a live source silent this long has stalled: stop (default {DEFAULT_STALL_TIMEOUT_S:g} s)")
    group.add_argument("--foxglove-port", type=int, metavar="PORT",
                       help="serve the run live to the Foxglove app at ws://HOST:PORT (0 = any free port)")
    group.add_argument("--foxglove-host", default="127.0.0.1", help="address the Foxglove server binds (default 127.0.0.1)")


def refuse_realtime_options_without_realtime(args: argparse.Namespace) -> None:
    """DettaError naming a real-time option given without ``--realtime``."""
    from detta_studio.errors import DettaError
    from detta_studio.live.realtime import DEFAULT_QUEUE_FRAMES
    from detta_studio.live.sources import DEFAULT_STALL_TIMEOUT_S

    given = [flag for flag, value, default in (("--budget-ms", args.budget_ms, None), ("--foxglove-port", args.foxglove_port, None),
                                                 ("--queue-frames", args.queue_frames, DEFAULT_QUEUE_FRAMES),
                                                 ("--stall-timeout", args.stall_timeout, DEFAULT_STALL_TIMEOUT_S)) if value != default]
    if given:
        raise DettaError(f"{', '.join(given)}: only with --realtime")


def run_realtime_command(args: argparse.Namespace, config) -> int:
    """Runs ``args.recording`` (any source :func:`~detta_studio.live.sources.open_source` knows) in real time with the
    pipeline ``config``; writes the results MCAP, ``--json`` stats, Rerun and Foxglove outputs."""
    from detta_studio.errors import DettaError
    from detta_studio.files import write_json
    from detta_studio.live.foxglove_sink import FoxgloveServerSink
    from detta_studio.live.realtime import RealtimeConfig, format_realtime, results_sink, run_realtime
    from detta_studio.live.sources import open_source
    from detta_studio.pipeline import GROUND_TRUTH_TRACKER, format_stats
    from detta_studio.viz.options import RerunOutput

    try:
        realtime = RealtimeConfig(args.budget_ms, args.queue_frames, args.stall_timeout)
    except ValueError as error:
        raise DettaError(str(error)) from None
    needs_depth = "depth" in [name.strip() for name in config.detector.split(",")] and config.tracker != GROUND_TRUTH_TRACKER
    start, stop = tuple(args.frames) if args.frames else (0, None)
    source, recording = open_source(args.recording, args.stall_timeout, needs_depth, start, stop)
    if recording is None and (args.frames or "replay" in config.detector or config.tracker == GROUND_TRUTH_TRACKER):
        raise DettaError(f"{args.recording}: a live source has no recorded detections, ground truth or frame range "
                         "(--detector replay, --tracker gt and --frames need a finished recording)")
    rerun = RerunOutput.from_args(args, Path(args.recording).stem)
    foxglove = None if args.foxglove_port is None else FoxgloveServerSink(args.foxglove_host, args.foxglove_port)
    with contextlib.ExitStack() as outputs:  # closed in reverse: the results MCAP first, a served Rerun viewer last
        if recording is not None:
            outputs.enter_context(recording)
        sinks = []
        if rerun is not None:
            sinks.append(outputs.enter_context(rerun))
        if foxglove is not None:
            sinks.append(outputs.enter_context(foxglove))
            print(f"Foxglove: open ws://{args.foxglove_host}:{foxglove.port} in the Foxglove app", flush=True)
        results = outputs.enter_context(results_sink(args.out, recording, config, source_name=args.recording))
        stats, live = run_realtime(source, config, realtime, [results, *sinks], recording)
        report = stats.to_json(config, args.recording)
        report["realtime"] = live.to_json()
        results.write_stats(report)  # `detta report` and the studio show the run's timing from it
    print(format_stats(report))
    print(format_realtime(report["realtime"]))
    print(f"wrote {args.out}")
    if args.json:
        write_json(args.json, report)
        print(f"wrote {args.json}")
    if live.refused is not None:
        raise DettaError(live.refused)
    return 0
