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
        raise DettaError(f"--source {args.source}: not available yet (penn only)")
    markdown = freeflight.freeflight_markdown(report)
    print(markdown)
    for path, text in ((args.json, json.dumps(report, indent=2) + "\n"), (args.md, markdown)):
        if path:
            with atomic_output(path) as temporary:
                temporary.write_text(text)
            print(f"wrote {path}")
    return 0
