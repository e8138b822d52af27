"""Evaluate against ground truth and print the tables; --json / --md write them.

Evaluations:
  freeflight   the paper's free-flight tables (III: PCKh per joint group, IV: PCO) for strides 1, 2, 3, 5,
               keep vs predict, with the analysis stage's Hz, and filtered-vs-raw tables (Fig. 3b / 4b)

Examples:
  detta eval freeflight --source penn --json /tmp/ff-penn.json --md /tmp/ff-penn.md
  detta eval freeflight --source synthetic --json /tmp/ff-synthetic.json
  detta eval freeflight --source recordings/annotated.mcap
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    evaluations = parser.add_subparsers(dest="evaluation", metavar="EVALUATION", required=True)
    freeflight = evaluations.add_parser("freeflight", help="free-flight and filtering tables",
                                        description=_FREEFLIGHT_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    _freeflight_arguments(freeflight)
    freeflight.set_defaults(evaluate=run_freeflight)


def run(args: argparse.Namespace) -> int:
    return args.evaluate(args)


_FREEFLIGHT_HELP = """Free-flight tables: strides 1, 2, 3, 5; keep (hold the last observation) vs predict (the filter).

Sources:
  penn       Penn Action's real joint trajectories (../shared/data/penn_action, its test split by default) with a
             stated observation-noise model standing in for the skeleton module (--noise-* flags): Gaussian
             (white + temporally correlated) plus outliers and dropouts, in head sizes. No head orientation.
  synthetic  the synthetic scene (exact ground truth), observations from the real analysis modules
  REC.mcap   any recording with ground truth (e.g. an annotator export)
Quality is replayed from the modules' stride-1 observations (modules are stateless per call); the Hz column is
measured by running the analysis stage at each stride.
"""


def _freeflight_arguments(parser: argparse.ArgumentParser) -> None:
    from detta_studio.config_cli import add_config_arguments
    from detta_studio.evaluate.freeflight import JointNoise
    from detta_studio.filters import FilterConfig

    parser.add_argument("--source", default="penn", help="penn, synthetic, or a recording with ground truth (default penn)")
    parser.add_argument("--split", default="test", choices=["train", "test", "all"], help="Penn Action split (default test)")
    parser.add_argument("--clips", type=int, help="Penn Action: at most this many clips")
    parser.add_argument("--strides", type=int, nargs="+", default=[1, 2, 3, 5], help="strides (default 1 2 3 5)")
    parser.add_argument("--stagger", action=argparse.BooleanOptionalAction, default=True, help="staggered phases")
    parser.add_argument("--json", metavar="FILE", help="write the report as JSON")
    parser.add_argument("--md", metavar="FILE", help="write the tables as Markdown")
    filters = parser.add_argument_group("the filter of the 'predict' column")
    add_config_arguments(filters, FilterConfig)
    noise = parser.add_argument_group("observation noise for --source penn (in head sizes)")
    add_config_arguments(noise, JointNoise, prefix="noise_")
    add_source_arguments(parser)


def add_source_arguments(parser: argparse.ArgumentParser) -> None:
    """The stages that make the observations of a recording source (also used by ``detta sweep gh``)."""
    stages = parser.add_argument_group("stages for synthetic / recording sources (observations are cached)")
    stages.add_argument("--tracker", default="gt", help="tracker, or gt for the ground-truth tracks (default gt: analysis "
                        "quality without tracking errors)")
    stages.add_argument("--detector", default="hog", help="detector when --tracker is not gt (default hog)")
    stages.add_argument("--head", default="biternion", help="head module, or none (default biternion)")
    stages.add_argument("--skeleton", default="mediapipe", help="skeleton module, or none (default mediapipe)")
    stages.add_argument("--head-options", default="{}", metavar="JSON", help="options of the head module")
    stages.add_argument("--skeleton-options", default="{}", metavar="JSON", help="options of the skeleton module")
    stages.add_argument("--speed-frames", type=int, default=150, help="frames the Hz of each stride is measured on (default 150)")
    stages.add_argument("--no-progress", action="store_true", help="no progress bars")


def source_pipeline_config(args: argparse.Namespace, filter_config=None):
    """The :class:`PipelineConfig` of a recording source's stages, from :func:`add_source_arguments`' flags."""
    from detta_studio.errors import DettaError
    from detta_studio.filters import FilterConfig
    from detta_studio.pipeline import PipelineConfig

    options = {}
    for name in ("head_options", "skeleton_options"):
        try:
            options[name] = json.loads(getattr(args, name))
        except json.JSONDecodeError as error:
            raise DettaError(f"--{name.replace('_', '-')}: not JSON ({error})") from None
    return PipelineConfig(detector=args.detector, tracker=args.tracker, head=args.head, skeleton=args.skeleton,
                          filter=filter_config or FilterConfig(), **options)


def _recording_report(args: argparse.Namespace, predict) -> dict:
    """The free-flight report of a synthetic / recording source: quality replayed from the modules' cached
    stride-1 observations, Hz measured by running the analysis stage at each stride."""
    from detta_studio.evaluate import freeflight
    from detta_studio.evaluate.observations import source_observations
    from detta_studio.evaluate.speed import freeflight_speed
    from detta_studio.pipeline import build_stages
    from detta_studio.recording.reader import Recording

    config = source_pipeline_config(args, predict)
    observations, recording_path = source_observations(args.source, config, not args.no_progress)
    speed = None
    if recording_path is not None:
        with Recording(recording_path) as recording:
            stages = build_stages(config, recording)
            speed = freeflight_speed(recording, config, tuple(args.strides), (0, args.speed_frames), stages)
    hz = {stride: {"hz": cells["hz"], "analysis_ms_per_frame": cells["ms_per_frame"],
                   "per_frame_cost_cv": cells["per_frame_cost_cv"]} for stride, cells in (speed or {"strides": {}})["strides"].items()}
    report = freeflight.freeflight_report(observations, predict, tuple(args.strides), args.stagger, hz)
    report["speed"] = speed
    report["pipeline"] = config.to_json()
    return report


def run_freeflight(args: argparse.Namespace) -> int:
    from detta_studio.config_cli import config_from_arguments
    from detta_studio.errors import DettaError
    from detta_studio.evaluate import freeflight
    from detta_studio.files import atomic_output
    from detta_studio.filters import FilterConfig
    from detta_studio.paths import SHARED_DATA

    if not args.strides or min(args.strides) < 1:
        raise DettaError("--strides: positive integers")
    predict = config_from_arguments(FilterConfig, args)
    if predict.kind == "keep":
        raise DettaError("--filter keep: the 'predict' column needs a filter with a motion model")
    if args.source == "penn":
        noise = config_from_arguments(freeflight.JointNoise, args, prefix="noise_")
        observations = freeflight.penn_action_observations(SHARED_DATA / "penn_action", args.split, noise, args.clips)
        report = freeflight.freeflight_report(observations, predict, tuple(args.strides), args.stagger)
    else:
        report = _recording_report(args, predict)
    markdown = freeflight.freeflight_markdown(report)
    print(markdown)
    for path, text in ((args.json, json.dumps(report, indent=2) + "\n"), (args.md, markdown)):
        if path:
            with atomic_output(path) as temporary:
                temporary.write_text(text)
            print(f"wrote {path}")
    return 0
