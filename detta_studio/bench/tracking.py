"""Our trackers against the ``trackers`` package's SORT, ByteTrack, OC-SORT and BoT-SORT, side by side on the same
detections.

For every MOTChallenge sequence with ground truth, each tracker runs on the sequence's public detections
(``det/det.txt``) in the same process, one after the other, and is scored with :mod:`detta_studio.evaluate.mot`
(TrackEval's HOTA, CLEAR and identity metrics). Frames per second count only the trackers' ``update`` calls (the
detections are converted to each tracker's input type beforehand, frames decoded in blocks: :func:`decoded_ahead`),
as CPU time of the calling thread with OpenCV
held to that thread (``cv2.setNumThreads(1)``): the process's CPU clock also counted part of the video decoding
done between updates for the trackers given frames. Each tracker's time is the best of ``--repeats`` runs. The peers run with their default parameters, given only the input's frame rate.
Our trackers run with their defaults (one parameter set for all sequences). Sequences with frames (TUD-Campus's
``img1/``, PETS09-S2L1's video where ``--pets-video`` or the default cache has it) give the trackers that use
pixels (``online``, ``mdl``, BoT-SORT) their frames, decoded as a pipeline run over the imported sequence decodes
them, so the scores are those ``detta run`` / ``detta batch`` get with ``--detector replay``.

``--robustness`` runs all of them on variants of the sequences instead (:mod:`detta_studio.bench.tracking_variants`:
frame rate subsampled, scores remapped, detections thinned or jittered, our own HOG detections), one table per
variant.
"""

from __future__ import annotations

import argparse
import itertools
import platform
import time
from collections.abc import Callable, Iterator

import numpy as np

from detta_studio.bench.tracking_variants import VARIANTS, BenchSequence

OUR_TRACKERS = ("mdl", "online")
PEER_TRACKERS = ("trackers.sort", "trackers.bytetrack", "trackers.ocsort", "trackers.botsort")
COMBINED_FIELDS = ("MOTA", "IDF1", "HOTA", "IDS", "FP", "FN", "MOTP", "fps")
ROBUSTNESS_FIELDS = ("MOTA", "IDF1", "HOTA", "IDS", "fps")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", help="folder of MOTChallenge sequence folders (default: the shared data's mot15)")
    parser.add_argument("--gt-root", help="take gt/gt.txt from this tree of the same layout instead of --data")
    parser.add_argument("--seqs", help="comma-separated sequence names (default: every sequence with ground truth)")
    parser.add_argument("--trackers", default=",".join(OUR_TRACKERS + PEER_TRACKERS), help="comma-separated trackers to run")
    parser.add_argument("--repeats", type=int, help="timed runs per tracker and sequence; the fastest counts "
                                                    "(default 3, with --robustness 1)")
    parser.add_argument("--robustness", action="store_true",
                        help=f"run on variants of the sequences instead ({', '.join(VARIANTS)})")
    parser.add_argument("--variants", help="with --robustness: comma-separated variant names (default: all)")
    parser.add_argument("--pets-video", help="PETS09-S2L1's video, its frames (default: what "
                                             "../shared/data/get_pets_video.sh fetched, ~/.cache/detta/pets09/vtest.avi)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


DECODE_AHEAD = 32
"""Frames decoded at once before the updates that use them (:func:`decoded_ahead`)."""


def decoded_ahead(images: Iterator[np.ndarray]) -> Iterator[np.ndarray]:
    """``images`` in the same order, decoded :data:`DECODE_AHEAD` at a time: decoding a frame between two timed
    updates evicts the tracker's working set from the CPU caches (on PETS09-S2L1's HOG detections, `online` ran at
    about 60 % of the frames/s it has on frames decoded beforehand), which the trackers given no frames never
    pay; in blocks, one update in 32 pays it."""
    while block := list(itertools.islice(images, DECODE_AHEAD)):
        yield from block


def _ours(name: str) -> Callable:
    """A runner for one of our trackers: BenchSequence → (tracks by frame, the thread's CPU seconds in ``update``)."""
    from detta_studio.track import make_tracker

    def run(sequence: BenchSequence) -> tuple[dict, float]:
        from detta_studio.types import Frame

        tracker = make_tracker(name)
        outputs = {}
        seconds = 0.0
        images = decoded_ahead(sequence.images()) if sequence.images is not None else None
        for t, (detections, stamp) in enumerate(zip(sequence.detections, sequence.timestamps_ns)):
            frame = Frame(int(stamp), t, next(images)) if images is not None else None
            start = time.thread_time()
            outputs[t] = tracker.update(detections, int(stamp), frame)
            seconds += time.thread_time() - start
        return outputs, seconds

    return run


def _peer(name: str) -> Callable:
    """A runner for a ``trackers`` package tracker with default parameters (the input's frame rate given; BoT-SORT
    also gets the frames, for its camera-motion compensation, where the sequence has them)."""

    def run(sequence: BenchSequence) -> tuple[dict, float]:
        import supervision as sv
        import trackers

        from detta_studio.geometry import xywh_to_xyxy, xyxy_to_xywh
        from detta_studio.types import Tracks, TrackState

        classes = {"trackers.sort": trackers.SORTTracker, "trackers.bytetrack": trackers.ByteTrackTracker,
                   "trackers.ocsort": trackers.OCSORTTracker, "trackers.botsort": trackers.BoTSORTTracker}
        tracker = classes[name](frame_rate=sequence.fps)
        inputs = []
        for d in sequence.detections:
            if len(d) == 0:
                inputs.append(sv.Detections.empty())
            else:
                inputs.append(sv.Detections(xyxy=xywh_to_xyxy(d.boxes).astype(np.float32), confidence=d.scores.astype(np.float32),
                                            class_id=np.zeros(len(d), int)))
        images = decoded_ahead(sequence.images()) if sequence.images is not None and name == "trackers.botsort" else None
        results = []
        seconds = 0.0
        for t in range(len(inputs)):
            frame = np.ascontiguousarray(next(images)[:, :, ::-1]) if images is not None else None  # BGR, as OpenCV reads
            start = time.thread_time()
            results.append(tracker.update(inputs[t]) if frame is None else tracker.update(inputs[t], frame))
            seconds += time.thread_time() - start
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


def score_trackers(sequences: list[BenchSequence], names: list[str], repeats: int, progress_enabled: bool,
                   desc: str = "tracking") -> tuple[dict, dict]:
    """Runs every tracker on every sequence: (per sequence → tracker → row, tracker → combined row)."""
    import warnings

    from detta_studio.evaluate import mot
    from detta_studio.progress import progress

    import cv2

    cv2.setNumThreads(1)  # every tracker's OpenCV work in the timed thread (see the module docstring)
    run_tracker = runners(names)
    per_sequence: dict[str, dict[str, dict]] = {}
    raw: dict[str, dict[str, dict]] = {n: {} for n in names}
    frames_total = {n: 0 for n in names}
    seconds_total = {n: 0.0 for n in names}
    jobs = [(s, n) for s in sequences for n in names]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the peers warn about their own deprecations
        for name in names:  # untimed: loads compiled kernels (those of every path the inputs take), fills caches
            for sequence in sequences:
                run_tracker[name](sequence.first_frames(10))
        for sequence, name in progress(jobs, desc=desc, unit="run", enabled=progress_enabled):
            frames = len(sequence.detections)
            best = np.inf
            for _ in range(max(1, repeats)):
                tracks, seconds = run_tracker[name](sequence)
                best = min(best, seconds)
            scored = mot.evaluate_sequence(sequence.ground_truth, tracks, frames)
            raw[name][sequence.name] = scored
            row = {k: scored[k] for k in ("MOTA", "IDF1", "HOTA", "IDS", "FP", "FN", "MOTP", "MT", "ML", "GT")}
            row["fps"] = frames / max(best, 1e-9)
            per_sequence.setdefault(sequence.name, {})[name] = row
            frames_total[name] += frames
            seconds_total[name] += best
    combined = {}
    for name in names:
        scores = mot.combine(raw[name])
        combined[name] = {k: scores[k] for k in COMBINED_FIELDS if k != "fps"} | {"fps": frames_total[name] / max(seconds_total[name], 1e-9)}
    return per_sequence, combined


def verdict(combined: dict) -> dict:
    """Our best tracker (by MOTA + IDF1 + HOTA), whether it leads every peer on all three, its speed vs SORT."""
    ours = [n for n in combined if n in OUR_TRACKERS]
    peers = [n for n in combined if n in PEER_TRACKERS]
    if not ours or not peers:
        return {}
    best = max(ours, key=lambda n: combined[n]["MOTA"] + combined[n]["IDF1"] + combined[n]["HOTA"])
    result = {
        "best_ours": best,
        "ahead_on_MOTA_IDF1_HOTA": all(combined[best][k] > combined[p][k] for p in peers for k in ("MOTA", "IDF1", "HOTA")),
    }
    if "trackers.sort" in combined:
        result["fps_ratio_vs_trackers.sort"] = combined[best]["fps"] / combined["trackers.sort"]["fps"]
    return result


def run(args: argparse.Namespace) -> dict:
    from dataclasses import asdict

    from detta_studio.bench.tracking_variants import load_sequences, make_variants
    from detta_studio.track import TrackingConfig

    names = [n.strip() for n in args.trackers.split(",") if n.strip()]
    runners(names)  # unknown names fail before any work
    from detta_studio.paths import SHARED_DATA

    data = args.data or SHARED_DATA / "mot15"
    sequences = load_sequences(data, args.seqs, args.gt_root, args.pets_video)
    about = {"data": str(data), "gt_root": args.gt_root, "config": asdict(TrackingConfig()),
             "machine": f"{platform.machine()}, {platform.python_version()}, {time.strftime('%Y-%m-%d')}"}
    if not args.robustness:
        per_sequence, combined = score_trackers([s.bench_sequence() for s in sequences], names, args.repeats or 3,
                                                not args.no_progress)
        return {"sequences": per_sequence, "combined": combined, "verdict": verdict(combined), **about}
    chosen = [v.strip() for v in args.variants.split(",")] if args.variants else None
    variants = {}
    for variant, inputs in make_variants(sequences, chosen, not args.no_progress):
        per_sequence, combined = score_trackers(inputs, names, args.repeats or 1, not args.no_progress, desc=variant)
        variants[variant] = {
            "combined": {n: {k: row[k] for k in ROBUSTNESS_FIELDS} for n, row in combined.items()},
            "sequences": {s: {n: {k: row[k] for k in ROBUSTNESS_FIELDS} for n, row in rows.items()} for s, rows in per_sequence.items()},
            "verdict": verdict(combined),
        }
    return {"variants": variants, **about}


def _rows(rows: dict, fields: tuple[str, ...]) -> list[str]:
    lines = [f"{'tracker':<20}" + "".join(f"{f:>9}" for f in fields)]
    for tracker, row in rows.items():
        cells = "".join(f"{row[f]:>9.1f}" if isinstance(row[f], float) else f"{row[f]:>9d}" for f in fields)
        lines.append(f"{tracker:<20}{cells}")
    return lines


def _verdict_line(verdict_: dict) -> str:
    ratio = verdict_.get("fps_ratio_vs_trackers.sort")
    return (f"best of ours: {verdict_['best_ours']}; ahead of every peer on MOTA, IDF1 and HOTA: "
            f"{'yes' if verdict_['ahead_on_MOTA_IDF1_HOTA'] else 'no'}"
            + (f"; frames/s {ratio:.1f}x trackers.sort (target >= 3x)" if ratio is not None else ""))


def format_table(result: dict) -> str:
    lines = []
    if "variants" in result:
        for variant, block in result["variants"].items():
            lines.append(f"== {variant} (combined over {', '.join(block['sequences'])})")
            lines += _rows(block["combined"], ROBUSTNESS_FIELDS)
            if block["verdict"]:
                lines.append(_verdict_line(block["verdict"]))
    else:
        for name, rows in [*result["sequences"].items(), ("COMBINED", result["combined"])]:
            lines.append(f"== {name}")
            lines += _rows(rows, COMBINED_FIELDS)
        if result.get("verdict"):
            lines.append(_verdict_line(result["verdict"]))
    lines.append("MOTA, IDF1, HOTA, MOTP (mean IoU of matches) in %; fps = tracking-only frames per second")
    return "\n".join(lines)
