"""Filter parameter sweeps from cached observations, drawn as heatmaps (blue = better than raw, red = worse).

Sweeps: gh (g, h: the paper's Fig. 3a / 4a), kalman (q, r), one-euro (min_cutoff, beta). Choose parameters on
Penn Action's train split (the default here) and report on its test split (detta eval freeflight's default).

Examples:
  detta sweep gh --attribute wrist --out /tmp/gh-wrist.png
  detta sweep gh --attribute head --source synthetic --out /tmp/gh-head.png --json /tmp/gh-head.json
  detta sweep kalman --attribute elbow --out /tmp/kalman-elbow.png
  detta sweep gh --attribute wrist --out /tmp/gh-wrist.png --engine ray --workers 2      (the grid's rows as Ray tasks)
"""

from __future__ import annotations

import argparse


SWEEP_PARAMETERS: dict[str, tuple[str, str]] = {"gh": ("g", "h"), "kalman": ("q", "r"), "one-euro": ("min_cutoff", "beta")}
"""Sweep name → its two parameters: :data:`detta_studio.evaluate.sweep.SWEEPS`' names, listed here so that
``detta sweep --help`` builds its parsers without importing the sweeps (a test keeps both the same)."""


def add_arguments(parser: argparse.ArgumentParser, selected: str | None = None) -> None:
    """The sweeps' parsers; when ``selected`` names one, only its flags are built (and their imports made)."""
    from functools import partial

    from detta_studio.commands._options import add_nested_commands

    add_nested_commands(parser, "sweep", "SWEEP", {
        kind: (f"{kind} filter: {first} × {second} heatmap", partial(_add_sweep_arguments, kind))
        for kind, (first, second) in SWEEP_PARAMETERS.items()
    }, selected, description=__doc__)


def _add_sweep_arguments(kind: str, sub: argparse.ArgumentParser) -> None:
    from detta_studio.commands._options import add_source_arguments
    from detta_studio.config_cli import add_config_arguments
    from detta_studio.evaluate.freeflight import JointNoise
    from detta_studio.evaluate.sweep import ATTRIBUTES

    first, second = SWEEP_PARAMETERS[kind]
    sub.add_argument("--attribute", default="wrist", choices=list(ATTRIBUTES), help="what to filter (default wrist)")
    sub.add_argument("--source", default="penn", help="penn (default), synthetic, or a recording with ground truth")
    sub.add_argument("--split", default="train", choices=["train", "test", "all"],
                     help="Penn Action split (default train: choose parameters on train, report on test)")
    sub.add_argument("--clips", type=int, help="Penn Action: at most this many clips")
    sub.add_argument("--stride", type=int, default=1, help="free-flight stride during the sweep (default 1)")
    sub.add_argument(f"--{first.replace('_', '-')}", dest="first", type=float, nargs="+", help=f"{first} values (default: a grid)")
    sub.add_argument(f"--{second.replace('_', '-')}", dest="second", type=float, nargs="+", help=f"{second} values (default: a grid)")
    sub.add_argument("--metric", help="pckh or offset_px (joints), pco or mae_deg (head); default pckh / pco")
    sub.add_argument("--out", required=True, help="PNG to write")
    sub.add_argument("--json", metavar="FILE", help="also write the grid as JSON")
    sub.add_argument("--engine", default="local", choices=["local", "ray"],
                     help="local (default): every pair at once in this process; ray: one grid row per Ray task")
    sub.add_argument("--address", help="--engine ray: join this cluster (auto, HOST:PORT, ray://HOST:PORT; default: a new local one)")
    sub.add_argument("--workers", type=int, help="--engine ray: CPUs of the local cluster (default: this machine's)")
    add_config_arguments(sub.add_argument_group("observation noise for --source penn (in head sizes)"), JointNoise, prefix="noise_")
    add_source_arguments(sub)
    sub.set_defaults(sweep_kind=kind)


def _default_mark(kind: str, attribute: str) -> tuple[float, float]:
    """The parameters :class:`FilterConfig` uses by default for this attribute (the paper's for g-h)."""
    from detta_studio.filters import FilterConfig

    d = FilterConfig()
    head = attribute == "head"
    if kind == "gh":
        gh = d.gh
        return (gh.head_g, gh.head_h) if head else (gh.wrist_g, gh.wrist_h) if attribute == "wrist" else (gh.body_g, gh.body_h)
    if kind == "kalman":
        return (d.kalman.head_q, d.kalman.head_r) if head else (d.kalman.joint_q, d.kalman.joint_r)
    return (d.one_euro.head_min_cutoff, d.one_euro.head_beta) if head else (d.one_euro.joint_min_cutoff, d.one_euro.joint_beta)


def run(args: argparse.Namespace) -> int:
    from detta_studio.config_cli import config_from_arguments
    from detta_studio.errors import DettaError
    from detta_studio.evaluate import freeflight, sweep
    from detta_studio.files import check_outputs, write_json

    check_outputs({"--out": args.out, "--json": args.json}, [args.source])
    if args.stride < 1:
        raise DettaError("--stride must be >= 1")
    if args.source == "penn":
        from detta_studio.paths import SHARED_DATA

        noise = config_from_arguments(freeflight.JointNoise, args, prefix="noise_")
        observations = freeflight.penn_action_observations(SHARED_DATA / "penn_action", args.split, noise, args.clips)
    else:
        from detta_studio.commands._options import source_pipeline_config
        from detta_studio.evaluate.observations import source_observations

        observations, _ = source_observations(args.source, source_pipeline_config(args), not args.no_progress)
    if args.engine == "ray":
        from detta_studio.batch.sweep import ray_filter_sweep

        result = ray_filter_sweep(observations, args.attribute, args.sweep_kind, args.first, args.second, args.stride,
                                  args.address, args.workers, progress=not args.no_progress)
    else:
        if args.address or args.workers:
            raise DettaError("--address and --workers go with --engine ray")
        result = sweep.filter_sweep(observations, args.attribute, args.sweep_kind, args.first, args.second, args.stride)
    result["source"] = observations.description
    mark = _default_mark(args.sweep_kind, args.attribute)
    sweep.plot_heatmap(result, args.out, args.metric, mark)
    print(sweep.format_sweep(result, args.metric, mark))
    print(f"wrote {args.out}")
    if args.json:
        write_json(args.json, result)
        print(f"wrote {args.json}")
    return 0
