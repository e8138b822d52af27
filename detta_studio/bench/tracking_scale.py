"""Cost per frame of the trackers at 10, 50, 200 and 1000 simultaneous people (synthetic motion), and where it goes.

The synthetic crowd keeps its density constant as it grows: N people of 40×100 px walk at 20–60 px/s with
changing headings over a square image whose area grows with N (about 8 people per 640×480 screen). Each frame's
detections are the true boxes with 2 px noise, 10 % missed, plus 5 % false boxes; scores in [0.5, 1]. Every
tracker sees the same frames (10 frames/s); the cost is the CPU time of its ``update`` calls over the run, after a
warm-up of ``--warmup`` frames. The breakdown of the ``online`` tracker's time comes from a separate run with a timer around each
of its steps.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

SIZES = (10, 50, 200, 1000)
FPS = 10.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--people", default=",".join(map(str, SIZES)), help="comma-separated crowd sizes (default 10,50,200,1000)")
    parser.add_argument("--frames", type=int, default=60, help="frames per run (default 60)")
    parser.add_argument("--warmup", type=int, default=10, help="frames before timing starts (default 10)")
    parser.add_argument("--trackers", default="online,mdl,trackers.sort", help="comma-separated trackers (default online,mdl,trackers.sort)")
    parser.add_argument("--seed", type=int, default=0)


def synthetic_crowd(people: int, frames: int, seed: int = 0) -> list:
    """Detections per frame of a crowd of ``people`` walkers (see the module docstring)."""
    from detta_studio.types import Detections

    rng = np.random.default_rng(seed)
    side = np.sqrt(people / 8.0 * 640 * 480)
    position = rng.uniform(0, side, (people, 2))
    heading = rng.uniform(0, 2 * np.pi, people)
    speed = rng.uniform(20, 60, people)
    size = np.array([40.0, 100.0])
    result = []
    for _ in range(frames):
        heading += rng.normal(0, 0.1, people)
        position += (speed / FPS)[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
        position %= side
        seen = rng.random(people) >= 0.1
        boxes = np.column_stack([position[seen], np.broadcast_to(size, (int(seen.sum()), 2))]) + rng.normal(0, 2, (int(seen.sum()), 4)) * [1, 1, 0.2, 0.2]
        clutter = int(round(0.05 * people))
        false_boxes = np.column_stack([rng.uniform(0, side, (clutter, 2)), np.broadcast_to(size, (clutter, 2))])
        all_boxes = np.concatenate([boxes, false_boxes])
        scores = np.concatenate([rng.uniform(0.8, 1.0, len(boxes)), rng.uniform(0.5, 0.9, clutter)])
        result.append(Detections(all_boxes, scores, "synthetic"))
    return result


def _runner(name: str):
    from detta_studio.bench.tracking import runners

    return runners([name])[name]


def run(args: argparse.Namespace) -> dict:
    import warnings

    from detta_studio.bench.tracking_variants import BenchSequence
    from detta_studio.errors import DettaError

    try:
        sizes = [int(v) for v in args.people.split(",") if v.strip()]
    except ValueError:
        raise DettaError(f"--people {args.people!r}: expected comma-separated integers") from None
    if not sizes or min(sizes) <= 0 or args.frames <= args.warmup:
        raise DettaError("--people must be positive and --frames larger than --warmup")
    names = [n.strip() for n in args.trackers.split(",") if n.strip()]
    rows: dict[str, dict[str, float]] = {}
    breakdown: dict[str, dict[str, float]] = {}
    for people in sizes:
        detections = synthetic_crowd(people, args.frames, args.seed)
        timestamps_ns = np.round(np.arange(args.frames) * 1e9 / FPS).astype(np.int64)
        crowd = BenchSequence(f"crowd-{people}", FPS, timestamps_ns, detections, ground_truth={})
        row: dict[str, float] = {}
        for name in names:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _runner(name)(crowd.first_frames(args.warmup))
                _, total = _runner(name)(crowd)
            row[name] = 1e3 * total / args.frames  # ms per frame (the warm-up run compiled and cached everything)
        rows[str(people)] = row
        if "online" in names:
            breakdown[str(people)] = _online_breakdown(detections, args.warmup)
    return {
        "ms_per_frame": rows,
        "online_breakdown_percent": breakdown,
        "frames": args.frames,
        "machine": f"{platform.machine()}, Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}",
    }


STEPS = ("_associate", "_correct", "_start", "_output")
"""The online tracker's steps (methods of OnlineTracker), in the order ``update`` runs them."""


def _online_breakdown(detections: list, warmup: int) -> dict[str, float]:
    """Share (%) of the online tracker's CPU time per step: each step method of one tracker instance is wrapped
    with a timer (the instrumentation costs about a microsecond per call; "other" is ``update``'s own work —
    the prediction (one compiled kernel over the track table), timestamps, score ranks, dropping invalid boxes, the
    ground-plane projection)."""
    from detta_studio.track import make_tracker

    tracker = make_tracker("online")
    spent = {step: 0.0 for step in STEPS}

    def timed(step: str, method):
        def wrapper(*args):
            start = time.process_time()
            result = method(*args)
            spent[step] += time.process_time() - start
            return result
        return wrapper

    for step in STEPS:
        setattr(tracker, step, timed(step, getattr(tracker, step)))
    total = 0.0
    for t, d in enumerate(detections):
        if t == warmup:
            spent = dict.fromkeys(STEPS, 0.0)
            total = 0.0
        start = time.process_time()
        tracker.update(d, int(round(t * 1e9 / FPS)))
        total += time.process_time() - start
    shares = {LABELS[step]: 100 * spent[step] / total for step in STEPS}
    shares["other"] = 100 - sum(shares.values())
    return shares


LABELS = {"_associate": "pairs+Hungarian", "_correct": "correct+life", "_start": "new tracks",
          "_output": "output record"}


def format_table(result: dict) -> str:
    rows = result["ms_per_frame"]
    names = list(next(iter(rows.values())))
    lines = [f"{'people':>8}" + "".join(f"{n:>20}" for n in names) + "   (ms per frame, CPU time of update)"]
    for people, row in rows.items():
        lines.append(f"{people:>8}" + "".join(f"{row[n]:>20.3f}" for n in names))
    if result["online_breakdown_percent"]:
        steps = list(next(iter(result["online_breakdown_percent"].values())))
        lines.append("")
        lines.append("where the online tracker's time goes (% of update):")
        lines.append(f"{'people':>8}" + "".join(f"{s[:14]:>16}" for s in steps))
        for people, shares in result["online_breakdown_percent"].items():
            lines.append(f"{people:>8}" + "".join(f"{shares[s]:>16.1f}" for s in steps))
    return "\n".join(lines)
