"""Parameter sweeps from cached observations; `gh` draws the paper's g-h heatmaps (blue = better than raw).

Examples:
  detta sweep gh --attribute wrist --out /tmp/gh-wrist.png
  detta sweep gh --attribute head --source synthetic --out /tmp/gh-head.png --json /tmp/gh-head.json
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from detta_studio.commands.eval import add_source_arguments
    from detta_studio.config_cli import add_config_arguments
    from detta_studio.evaluate.freeflight import JointNoise
    from detta_studio.evaluate.sweep import ATTRIBUTES, G_VALUES, H_VALUES

    sweeps = parser.add_subparsers(dest="sweep", metavar="SWEEP", required=True)
    gh = sweeps.add_parser("gh", help="g-h filter gains heatmap", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    gh.add_argument("--attribute", default="wrist", choices=list(ATTRIBUTES), help="what to filter (default wrist)")
    gh.add_argument("--source", default="penn", help="penn (default), synthetic, or a recording with ground truth")
    gh.add_argument("--split", default="train", choices=["train", "test", "all"],
                    help="Penn Action split (default train: choose gains on train, report on test)")
    gh.add_argument("--clips", type=int, help="Penn Action: at most this many clips")
    gh.add_argument("--stride", type=int, default=1, help="free-flight stride during the sweep (default 1)")
    gh.add_argument("--g", type=float, nargs="+", default=list(G_VALUES), help="g values")
    gh.add_argument("--h", type=float, nargs="+", default=list(H_VALUES), help="h values")
    gh.add_argument("--metric", help="pckh or offset_px (joints), pco or mae_deg (head); default pckh / pco")
    gh.add_argument("--out", required=True, help="PNG to write")
    gh.add_argument("--json", metavar="FILE", help="also write the grid as JSON")
    add_config_arguments(gh.add_argument_group("observation noise for --source penn (in head sizes)"), JointNoise, prefix="noise_")
    add_source_arguments(gh)
    gh.set_defaults(sweep_run=_gh)


def run(args: argparse.Namespace) -> int:
    return args.sweep_run(args)


def _gh(args: argparse.Namespace) -> int:
    from detta_studio.config_cli import config_from_arguments
    from detta_studio.errors import DettaError
    from detta_studio.evaluate import freeflight, sweep
    from detta_studio.files import atomic_output
    from detta_studio.filters import FilterConfig

    if args.stride < 1:
        raise DettaError("--stride must be >= 1")
    if args.source == "penn":
        from detta_studio.paths import SHARED_DATA

        noise = config_from_arguments(freeflight.JointNoise, args, prefix="noise_")
        observations = freeflight.penn_action_observations(SHARED_DATA / "penn_action", args.split, noise, args.clips)
    else:
        from detta_studio.commands.eval import source_pipeline_config
        from detta_studio.evaluate.observations import source_observations

        observations, _ = source_observations(args.source, source_pipeline_config(args), not args.no_progress)
    result = sweep.gh_sweep(observations, args.attribute, args.g, args.h, args.stride)
    result["source"] = observations.description
    defaults = FilterConfig()
    paper = {"head": (defaults.head_g, defaults.head_h), "wrist": (defaults.wrist_g, defaults.wrist_h)}
    mark = paper.get(args.attribute, (defaults.body_g, defaults.body_h))
    sweep.plot_heatmap(result, args.out, args.metric, mark)
    print(sweep.format_sweep(result, args.metric, mark))
    print(f"wrote {args.out}")
    if args.json:
        with atomic_output(args.json) as temporary:
            temporary.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
