"""Our trackers against the ``trackers`` package's SORT, ByteTrack and OC-SORT, side by side on the same detections.

For every MOTChallenge sequence with ground truth, each tracker runs on the sequence's public detections
(``det/det.txt``) in the same process, one after the other, and is scored with :mod:`detta_studio.evaluate.mot`
(TrackEval's HOTA, CLEAR and identity metrics). Frames per second count only the trackers' ``update`` calls (the
detections are converted to each tracker's input type beforehand); each tracker's time is the best of
``--repeats`` runs. The peers run with their default parameters, given only the sequence's frame rate.
Our trackers run with their defaults (one parameter set for all sequences).
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import numpy as np

OUR_TRACKERS = ("mdl", "online")
PEER_TRACKERS = ("trackers.sort", "trackers.bytetrack", "trackers.ocsort")
COMBINED_FIELDS = ("MOTA", "IDF1", "HOTA", "IDS", "FP", "FN", "MOTP", "fps")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, help="folder of MOTChallenge sequence folders (e.g. ../shared/data/mot15)")
    parser.add_argument("--gt-root", help="take gt/gt.txt from this tree of the same layout instead of --data")
    parser.add_argument("--seqs", help="comma-separated sequence names (default: every sequence with ground truth)")
    parser.add_argument("--trackers", default=",".join(OUR_TRACKERS + PEER_TRACKERS), help="comma-separated trackers to run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per tracker and sequence; the fastest counts (default 3)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _ours(name: str) -> Callable:
    """A runner for one of our trackers: (detections by frame, fps, frames) → (tracks by frame, seconds)."""
    from detta_studio.track import make_tracker

    def run(detections: dict, fps: float, frames: int) -> tuple[dict, float]:
        from detta_studio.types import Detections

        tracker = make_tracker(name)
        empty = Detections.empty()
        inputs = [detections.get(t, empty) for t in range(frames)]
        stamps = [int(round(t * 1e9 / fps)) for t in range(frames)]
        outputs = {}
        start = time.process_time()
        for t in range(frames):
            outputs[t] = tracker.update(inputs[t], stamps[t])
        return outputs, time.process_time() - start

    return run


def _peer(name: str) -> Callable:
    """A runner for a ``trackers`` package tracker with default parameters (frame rate given)."""

    def run(detections: dict, fps: float, frames: int) -> tuple[dict, float]:
        import supervision as sv
        import trackers

        from detta_studio.geometry import xywh_to_xyxy, xyxy_to_xywh
        from detta_studio.types import Tracks, TrackState

        classes = {"trackers.sort": trackers.SORTTracker, "trackers.bytetrack": trackers.ByteTrackTracker, "trackers.ocsort": trackers.OCSORTTracker}
        tracker = classes[name](frame_rate=fps)
        inputs = []
        for t in range(frames):
            d = detections.get(t)
            if d is None or len(d) == 0:
                inputs.append(sv.Detections.empty())
            else:
                inputs.append(sv.Detections(xyxy=xywh_to_xyxy(d.boxes).astype(np.float32), confidence=d.scores.astype(np.float32),
                                            class_id=np.zeros(len(d), int)))
        results = []
        start = time.process_time()
        for t in range(frames):
            results.append(tracker.update(inputs[t]))
        seconds = time.process_time() - start
        outputs = {}
        for t, result in enumerate(results):
            ids = np.asarray(result.tracker_id if result.tracker_id is not None else np.zeros(0), dtype=np.int64)
            keep = ids >= 0
            n = int(keep.sum())
            boxes = xyxy_to_xywh(np.asarray(result.xyxy, dtype=np.float64)[keep]) if n else np.zeros((0, 4))
            outputs[t] = Tracks(ids[keep], boxes, np.zeros(n, np.int64), np.full(n, TrackState.CONFIRMED, np.int8))
        return outputs, seconds

    return run


def runners(names: list[str]) -> dict[str, Callable]:
    from detta_studio.errors import DettaError

    unknown = [n for n in names if n not in OUR_TRACKERS + PEER_TRACKERS]
    if unknown:
        raise DettaError(f"--trackers: unknown {', '.join(unknown)} (choose from {', '.join(OUR_TRACKERS + PEER_TRACKERS)})")
    return {n: (_ours(n) if n in OUR_TRACKERS else _peer(n)) for n in names}


def run(args: argparse.Namespace) -> dict:
    import warnings

    from detta_studio.errors import DettaError
    from detta_studio.evaluate import mot
    from detta_studio.progress import progress
    from detta_studio.recording import motchallenge

    names = [n.strip() for n in args.trackers.split(",") if n.strip()]
    run_tracker = runners(names)
    folders = motchallenge.find_sequences(args.data, [s.strip() for s in args.seqs.split(",")] if args.seqs else None)
    sequences = [motchallenge.read_sequence(f, args.gt_root) for f in folders]
    sequences = [s for s in sequences if s.ground_truth is not None]
    if not sequences:
        raise DettaError(f"{args.data}: no sequence with gt/gt.txt" + (f" (gt root {args.gt_root})" if args.gt_root else ""))
    per_sequence: dict[str, dict[str, dict]] = {}
    raw: dict[str, dict[str, dict]] = {n: {} for n in names}
    frames_total = {n: 0 for n in names}
    seconds_total = {n: 0.0 for n in names}
    jobs = [(s, n) for s in sequences for n in names]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the peers warn about their own deprecations
        for sequence, name in progress(jobs, desc="tracking", unit="run", enabled=not args.no_progress):
            frames = sequence.info.length
            best = np.inf
            for _ in range(max(1, args.repeats)):
                tracks, seconds = run_tracker[name](sequence.detections, sequence.info.fps, frames)
                best = min(best, seconds)
            scored = mot.evaluate_sequence(sequence.ground_truth, tracks, frames)
            raw[name][sequence.info.name] = scored
            row = {k: scored[k] for k in ("MOTA", "IDF1", "HOTA", "IDS", "FP", "FN", "MOTP", "MT", "ML", "GT")}
            row["fps"] = frames / best
            per_sequence.setdefault(sequence.info.name, {})[name] = row
            frames_total[name] += frames
            seconds_total[name] += best
    combined = {}
    for name in names:
        scores = mot.combine(raw[name])
        combined[name] = {k: scores[k] for k in COMBINED_FIELDS if k != "fps"} | {"fps": frames_total[name] / seconds_total[name]}
    ours = [n for n in names if n in OUR_TRACKERS]
    peers = [n for n in names if n in PEER_TRACKERS]
    verdict = {}
    if ours and peers:
        best = max(ours, key=lambda n: combined[n]["MOTA"] + combined[n]["IDF1"] + combined[n]["HOTA"])
        verdict = {
            "best_ours": best,
            "ahead_on_MOTA_IDF1_HOTA": all(combined[best][k] > combined[p][k] for p in peers for k in ("MOTA", "IDF1", "HOTA")),
        }
        if "trackers.sort" in combined:
            verdict["fps_ratio_vs_trackers.sort"] = combined[best]["fps"] / combined["trackers.sort"]["fps"]
    from dataclasses import asdict

    from detta_studio.track import TrackingConfig

    return {
        "sequences": per_sequence,
        "combined": combined,
        "verdict": verdict,
        "data": str(args.data),
        "gt_root": args.gt_root,
        "config": asdict(TrackingConfig()),
        "machine": f"{platform.machine()}, {platform.python_version()}, {time.strftime('%Y-%m-%d')}",
    }


def format_table(result: dict) -> str:
    fields = ("MOTA", "IDF1", "HOTA", "IDS", "FP", "FN", "MOTP", "fps")
    lines = []
    header = f"{'tracker':<20}" + "".join(f"{f:>9}" for f in fields)
    blocks = [*result["sequences"].items(), ("COMBINED", result["combined"])]
    for name, rows in blocks:
        lines.append(f"== {name}")
        lines.append(header)
        for tracker, row in rows.items():
            cells = "".join(f"{row[f]:>9.1f}" if isinstance(row[f], float) else f"{row[f]:>9d}" for f in fields)
            lines.append(f"{tracker:<20}{cells}")
    verdict = result.get("verdict") or {}
    if verdict:
        ratio = verdict.get("fps_ratio_vs_trackers.sort")
        lines.append(f"best of ours: {verdict['best_ours']}; ahead of every peer on MOTA, IDF1 and HOTA: "
                     f"{'yes' if verdict['ahead_on_MOTA_IDF1_HOTA'] else 'no'}"
                     + (f"; frames/s {ratio:.1f}x trackers.sort (target >= 3x)" if ratio is not None else ""))
    lines.append("MOTA, IDF1, HOTA, MOTP (mean IoU of matches) in %; fps = tracking-only frames per second")
    return "\n".join(lines)
