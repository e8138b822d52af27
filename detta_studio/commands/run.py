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
"""

from __future__ import annotations

import argparse
import contextlib
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from detta_studio.viz.options import add_rerun_options

    parser.add_argument("recording", help="MCAP recording")
    parser.add_argument("--out", required=True, help="results MCAP to write")
    parser.add_argument("--json", metavar="FILE", help="write the run's timing and analysis figures (and config) as JSON")
    parser.add_argument("--frames", type=int, nargs=2, metavar=("START", "STOP"), help="only frames START..STOP-1")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_pipeline_arguments(parser)
    add_rerun_options(parser)


def add_pipeline_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags that describe a :class:`PipelineConfig` (read back by :func:`pipeline_config_from_arguments`);
    ``detta batch`` takes the same ones."""
    from detta_studio.config_cli import add_config_arguments
    from detta_studio.filters import FilterConfig
    from detta_studio.pipeline import PipelineConfig, ScheduleConfig

    parser.add_argument("--head-options", default="{}", metavar="JSON", help="options of the head module, e.g. '{\"backend\": \"onnx\"}'")
    parser.add_argument("--skeleton-options", default="{}", metavar="JSON", help="options of the skeleton module")
    add_config_arguments(parser.add_argument_group("stages"), PipelineConfig,
                         skip=("head_options", "skeleton_options", "filter", "schedule", "detection", "tracking"))
    schedule = parser.add_argument_group("free-flight schedule")
    schedule.add_argument("--stride", type=int, help="the same stride for every module (shorthand for --head-stride N --skeleton-stride N)")
    add_config_arguments(schedule, ScheduleConfig)
    add_config_arguments(parser.add_argument_group("temporal filter"), FilterConfig)


def module_options(args: argparse.Namespace) -> dict:
    """``{"head_options": {...}, "skeleton_options": {...}}`` from the ``--head-options`` / ``--skeleton-options``
    JSON flags; DettaError naming the flag when one is not a JSON object."""
    from detta_studio.errors import DettaError

    options = {}
    for name in ("head_options", "skeleton_options"):
        flag = "--" + name.replace("_", "-")
        try:
            options[name] = json.loads(getattr(args, name))
        except json.JSONDecodeError as error:
            raise DettaError(f"{flag}: not JSON ({error})") from None
        if not isinstance(options[name], dict):
            raise DettaError(f"{flag}: expected a JSON object")
    return options


def pipeline_config_from_arguments(args: argparse.Namespace):
    """The :class:`PipelineConfig` the flags describe (``--stride`` sets both module strides)."""
    from detta_studio.config_cli import config_from_arguments
    from detta_studio.errors import DettaError
    from detta_studio.filters import FilterConfig
    from detta_studio.pipeline import PipelineConfig, ScheduleConfig

    strides = {}
    if args.stride is not None:
        strides = {"head_stride": args.stride, "skeleton_stride": args.stride}
    options = module_options(args)
    try:
        schedule = config_from_arguments(ScheduleConfig, args, **strides)
        filter_config = config_from_arguments(FilterConfig, args)
    except ValueError as error:
        raise DettaError(str(error)) from None
    return config_from_arguments(PipelineConfig, args, filter=filter_config, schedule=schedule, **options)


def run(args: argparse.Namespace) -> int:
    from detta_studio.files import write_json
    from detta_studio.pipeline import format_stats, run_pipeline
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import McapResultsSink
    from detta_studio.viz.options import RerunOutput

    config = pipeline_config_from_arguments(args)
    frames = tuple(args.frames) if args.frames else (0, None)
    rerun = RerunOutput.from_args(args, Path(args.recording).stem)
    with Recording(args.recording) as recording, rerun or contextlib.nullcontext():
        with McapResultsSink(args.out, recording, config.to_json()) as sink:
            sinks = [sink] if rerun is None else [sink, rerun]
            stats = run_pipeline(recording, config, sinks, progress=not args.no_progress, frames=frames)
        report = stats.to_json(config, args.recording)
        print(format_stats(report))
        print(f"wrote {args.out}")
        if args.json:
            write_json(args.json, report)
            print(f"wrote {args.json}")
    return 0
