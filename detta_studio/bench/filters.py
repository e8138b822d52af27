"""Temporal filtering cost per track-attribute update, and the free-flight speed-up of the analysis stage.

1. ``us_per_update``: one frame of filtering for N tracks × 9 attributes (head yaw + 8 joints), everything the
   pipeline does per frame included: the scheduler's choice, following the tracker's ids (``--churn`` of the
   tracks end each frame and as many new ids are appended, as a tracker lists them), predict, update with every track observed, and the
   output records. Microseconds per frame / (N · 9). Target <= 0.1 µs at 1000 tracks.
2. ``freeflight_speedup``: the analysis stage (scheduler + analysis modules + filters) on a recording with ground
   truth tracks, at stride s against stride 1 in the same run: throughput ratio (target >= 0.9 · s), and the
   coefficient of variation of the per-frame analysis cost with staggered phases (flat cost: low cv); beside it,
   free of timing noise, the cv of the number of tracks analysed per frame, staggered and not, over the whole
   recording.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from detta_studio.analyze import DEFAULT_SKELETON_MODULE

ATTRIBUTES = 9  # head yaw + 8 joints


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tracks", type=int, nargs="+", default=[10, 100, 1000], help="track counts (default 10 100 1000)")
    parser.add_argument("--frames", type=int, default=300, help="frames per filtering measurement (default 300)")
    parser.add_argument("--churn", type=float, default=0.01, help="share of tracks replaced by new ids each frame (default 0.01)")
    parser.add_argument("--filter", default="gh", help="filter kind (default gh)")
    parser.add_argument("--repeats", type=int, default=3, help="rounds; the best counts (default 3)")
    parser.add_argument("--recording", help="recording with ground-truth tracks for the free-flight part (default: the synthetic sample)")
    parser.add_argument("--speed-frames", type=int, default=120, help="frames per stride in the free-flight part (default 120)")
    parser.add_argument("--head", default="biternion", help="head module of the free-flight part (default biternion; none = off)")
    parser.add_argument("--skeleton", default=DEFAULT_SKELETON_MODULE,
                        help=f"skeleton module of the free-flight part (default {DEFAULT_SKELETON_MODULE}; none = off)")
    parser.add_argument("--stagger", action=argparse.BooleanOptionalAction, default=True,
                        help="free-flight part: staggered phases (default) or every track on the same frames")
    parser.add_argument("--no-freeflight", action="store_true", help="only the filtering part")


def _filtering_round(tracks: int, frames: int, churn: float, kind: str, seed: int = 0) -> tuple[float, float]:
    """(CPU seconds, wall seconds) per frame of scheduling + head and skeleton filtering for ``tracks`` live
    tracks. CPU time is this thread's: on a shared machine it leaves out the time other processes hold the core."""
    from detta_studio.filters import AnalysisStep, FilterConfig
    from detta_studio.filters.slots import TrackSlots
    from detta_studio.types import JOINT_NAMES, HeadOrientation, Skeleton

    rng = np.random.default_rng(seed)
    config = FilterConfig(kind=kind)
    slots = TrackSlots()  # one slot table for all per-track state, as the pipeline has
    head, skeleton = AnalysisStep.build("head", config, slots=slots), AnalysisStep.build("skeleton", config, slots=slots)
    n_joints = len(JOINT_NAMES)
    ids = np.arange(tracks, dtype=np.int64)
    next_id = tracks
    yaw = rng.uniform(-np.pi, np.pi, (8, tracks))
    joints = rng.uniform(0, 640, (8, tracks, n_joints, 2))
    ones, visible = np.ones((tracks, n_joints)), np.ones((tracks, n_joints), bool)
    replaced_per_frame = churn * tracks
    owed = 0.0
    start, start_cpu = time.perf_counter(), time.thread_time()
    for frame in range(frames):
        owed += replaced_per_frame
        if owed >= 1:
            count = int(owed)
            owed -= count
            ended = rng.choice(tracks, count, replace=False)  # a tracker drops them and appends the new ones
            ids = np.concatenate([np.delete(ids, ended), np.arange(next_id, next_id + count)])
            next_id += count
        t = frame * 66_666_667
        k = frame % 8
        head.step(ids, None, t, lambda due: HeadOrientation(ids[due], yaw[k][due], ones[due, 0]))
        skeleton.step(ids, None, t, lambda due: Skeleton(ids[due], joints[k][due], ones[due], visible[due]))
    return (time.thread_time() - start_cpu) / frames, (time.perf_counter() - start) / frames


def run(args: argparse.Namespace) -> dict:
    from detta_studio.errors import DettaError
    from detta_studio.filters import FILTERS

    if args.filter not in FILTERS:
        raise DettaError(f"--filter {args.filter}: choose one of {', '.join(FILTERS)}")
    if args.frames < 10 or not all(n > 0 for n in args.tracks) or not 0 <= args.churn < 1:
        raise DettaError("--frames must be >= 10, --tracks positive, --churn in [0, 1)")
    rounds = {n: [_filtering_round(n, args.frames, args.churn, args.filter, r) for r in range(max(1, args.repeats))]
              for n in args.tracks}
    freeflight = None if args.no_freeflight else _freeflight(args)
    cpu = {n: min(c for c, _ in r) for n, r in rounds.items()}
    wall = {n: min(w for _, w in r) for n, r in rounds.items()}
    return {
        "us_per_update": {str(n): s * 1e6 / (n * ATTRIBUTES) for n, s in cpu.items()},
        "us_per_update_wall": {str(n): s * 1e6 / (n * ATTRIBUTES) for n, s in wall.items()},
        "us_per_frame": {str(n): s * 1e6 for n, s in cpu.items()},
        "filter": args.filter,
        "churn": args.churn,
        "frames": args.frames,
        "machine": f"{platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}",
    } | ({} if freeflight is None else {
        "freeflight_speedup": freeflight["speedup"],
        "per_frame_cost_cv": {s: m["per_frame_cost_cv"] for s, m in freeflight["strides"].items() if s != "1"},
        "per_frame_analyses_cv": freeflight["schedule_balance"],
        "freeflight": freeflight,
    })


def _freeflight(args: argparse.Namespace) -> dict:
    """Analysis-stage speed at strides 1, 2, 3, 5 (ground-truth tracks, the real modules), interleaved rounds."""
    from detta_studio.evaluate.observations import source_recording
    from detta_studio.evaluate.speed import freeflight_speed, schedule_balance
    from detta_studio.pipeline import PipelineConfig, ScheduleConfig, build_stages, ground_truth_tracks
    from detta_studio.recording.reader import Recording

    path = source_recording(args.recording or "synthetic", progress=False)
    config = PipelineConfig(tracker="gt", head=args.head, skeleton=args.skeleton, schedule=ScheduleConfig(stagger=args.stagger))
    with Recording(path) as recording:
        stages = build_stages(config, recording)
        result = freeflight_speed(recording, config, (1, 2, 3, 5), (0, args.speed_frames), stages, rounds=max(1, args.repeats))
        truth = recording.ground_truth()
        result["schedule_balance"] = schedule_balance([ground_truth_tracks(truth.get(i)).ids for i in range(len(recording))])
    result["recording"] = str(path)
    result["modules"] = {"head": args.head, "skeleton": args.skeleton}
    result["stagger"] = args.stagger
    return result


def format_table(result: dict) -> str:
    lines = [f"filtering ({result['filter']}, {result['churn']:.0%} of the tracks replaced per frame, {ATTRIBUTES} attributes; "
             "CPU time of the filtering thread, wall time beside)",
             f"{'tracks':>7} {'µs/frame':>10} {'µs/track-attribute':>20} {'(wall)':>8}"]
    for n, per_update in result["us_per_update"].items():
        lines.append(f"{n:>7} {result['us_per_frame'][n]:>10.1f} {per_update:>20.3f} {result['us_per_update_wall'][n]:>8.3f}")
    lines.append("target <= 0.1 µs per track-attribute at 1000 tracks")
    if "freeflight" in result:
        free = result["freeflight"]
        lines += ["", f"analysis stage (head {free['modules']['head']}, skeleton {free['modules']['skeleton']}, ground-truth "
                  f"tracks, {'staggered' if free['stagger'] else 'not staggered'}) on {free['recording']}", f"{'stride':>6} {'Hz':>8} {'ms/frame':>9} {'analyses/frame':>15} "
                  f"{'speed-up':>9} {'target':>7} {'cost cv':>8} {'count cv s/u':>13}"]
        balance = free.get("schedule_balance", {})
        for stride, cells in free["strides"].items():
            speedup = free["speedup"].get(stride)
            cv = cells["per_frame_cost_cv"]
            target = "" if stride == "1" else f"{0.9 * int(stride):.1f}"
            counts = [balance.get(kind, {}).get(stride) for kind in ("staggered", "unstaggered")]
            counts_text = " / ".join("–" if c is None else f"{c:.2f}" for c in counts)
            lines.append(f"{stride:>6} {cells['hz'] or 0:>8.1f} {cells['ms_per_frame']:>9.2f} {cells['analyses_per_frame']:>15.2f} "
                         f"{'–' if speedup is None else f'{speedup:.2f}':>9} {target:>7} {'–' if cv is None else f'{cv:.2f}':>8} "
                         f"{counts_text:>13}")
    return "\n".join(lines)
