"""Render the synthetic RGB-D scene of walking, gesturing people (exact ground truth) into an MCAP recording.

Examples:
  detta synth --out recordings/synthetic-seed1.mcap --seed 1
  detta synth --out /tmp/short.mcap --duration 5 --people 3
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="MCAP file to write")
    parser.add_argument("--seed", type=int, default=0, help="random seed: the same seed gives the same recording")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds (default 20)")
    parser.add_argument("--people", type=int, default=6, help="number of people (default 6)")
    parser.add_argument("--fps", type=float, default=15.0, help="frames per second (default 15)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from detta_studio.errors import DettaError
    from detta_studio.files import check_outputs
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

    check_outputs({"--out": args.out})
    if args.duration <= 0 or args.fps <= 0 or args.people < 0:
        raise DettaError("--duration and --fps must be positive, --people >= 0")
    config = SceneConfig(seed=args.seed, duration_s=args.duration, people=args.people, fps=args.fps)
    write_synthetic_recording(args.out, config, progress=not args.no_progress)
    print(f"wrote {args.out}")
    return 0
