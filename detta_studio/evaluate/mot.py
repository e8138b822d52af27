"""Multi-object tracking scores: HOTA, CLEAR MOT and identity (IDF1) metrics, per sequence and combined.

The metric arithmetic is TrackEval's own (``trackeval.metrics.HOTA``, ``CLEAR``, ``Identity``, the reference
implementation of HOTA); this module prepares their input from the project's records exactly as TrackEval's
MOTChallenge loader does for MOT15 (``BENCHMARK='MOT15'``): ground-truth boxes marked ``ignore`` (MOTChallenge
``conf == 0``) are dropped, tracker boxes are all kept, similarity is box IoU, ids are relabelled densely. With
``drop_tracks_on_ignored=True`` tracker boxes matched (IoU >= 0.5, Hungarian) to an ignored ground-truth box are
also dropped, as MOT16+ evaluation does for distractors.

Conventions of the returned figures: MOTA, MOTP, IDF1, IDP, IDR, HOTA, DetA, AssA, LocA, recall and precision
are percentages; MOTP is the mean IoU of matched pairs (MOTChallenge / TrackEval convention: overlap, higher is
better; py-motmetrics reports ``1 - MOTP/100`` instead). Counts (TP, FP, FN, IDS, FM, MT, PT, ML, GT) are ints.
The CLEAR and identity match threshold is IoU >= 0.5.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.optimize import linear_sum_assignment

from detta_studio.errors import DettaError
from detta_studio.geometry import iou_matrix
from detta_studio.types import GroundTruth, Tracks

def _metrics():
    """The three TrackEval metric objects (silent configuration)."""
    from trackeval.metrics import CLEAR, HOTA, Identity

    return HOTA({"PRINT_CONFIG": False}), CLEAR({"THRESHOLD": 0.5, "PRINT_CONFIG": False}), Identity({"THRESHOLD": 0.5, "PRINT_CONFIG": False})


def _relabel(ids_per_frame: list[np.ndarray]) -> tuple[list[np.ndarray], int]:
    """Maps ids to 0..K-1 (sorted), per frame; returns the mapped lists and K."""
    unique = np.unique(np.concatenate(ids_per_frame)) if ids_per_frame else np.zeros(0, np.int64)
    return [np.searchsorted(unique, ids).astype(int) for ids in ids_per_frame], len(unique)


def prepare_sequence(
    ground_truth: Mapping[int, GroundTruth],
    tracks: Mapping[int, Tracks],
    num_frames: int | None = None,
    drop_tracks_on_ignored: bool = False,
) -> dict:
    """Builds TrackEval's per-sequence data dict from ground truth and tracker output, both keyed by 0-based frame.

    ``num_frames``: length of the sequence (default: one past the last frame of either input). Frames missing from
    a mapping have no boxes. Raises DettaError for a frame index outside ``[0, num_frames)`` or an id repeated
    within one frame.
    """
    last = max([*ground_truth.keys(), *tracks.keys(), -1])
    num_frames = last + 1 if num_frames is None else int(num_frames)
    if last >= num_frames or min([*ground_truth.keys(), *tracks.keys(), 0]) < 0:
        raise DettaError(f"frame index outside 0..{num_frames - 1} in ground truth or tracks")
    gt_ids, gt_boxes, tr_ids, tr_boxes, similarity = [], [], [], [], []
    for t in range(num_frames):
        truth = ground_truth.get(t)
        track = tracks.get(t)
        g_ids = truth.tracks.ids if truth is not None else np.zeros(0, np.int64)
        g_boxes = truth.tracks.boxes if truth is not None else np.zeros((0, 4))
        ignore = truth.ignore if truth is not None else np.zeros(0, bool)
        t_ids = track.ids if track is not None else np.zeros(0, np.int64)
        t_boxes = track.boxes if track is not None else np.zeros((0, 4))
        if len(np.unique(t_ids)) != len(t_ids):
            raise DettaError(f"tracks: an id appears twice in frame {t}")
        if len(np.unique(g_ids)) != len(g_ids):
            raise DettaError(f"ground truth: an id appears twice in frame {t}")
        scores = iou_matrix(g_boxes, t_boxes)
        if drop_tracks_on_ignored and ignore.any() and len(t_ids):
            matching = np.where(scores >= 0.5 - np.finfo(float).eps, scores, 0.0)
            rows, cols = linear_sum_assignment(-matching)
            matched = matching[rows, cols] > np.finfo(float).eps
            dropped = cols[matched & ignore[rows]]
            keep_tracks = np.setdiff1d(np.arange(len(t_ids)), dropped)
            t_ids, t_boxes, scores = t_ids[keep_tracks], t_boxes[keep_tracks], scores[:, keep_tracks]
        keep = ~ignore
        gt_ids.append(np.asarray(g_ids)[keep])
        gt_boxes.append(np.asarray(g_boxes)[keep])
        tr_ids.append(np.asarray(t_ids))
        tr_boxes.append(np.asarray(t_boxes))
        similarity.append(scores[keep])
    gt_dense, num_gt_ids = _relabel(gt_ids)
    tr_dense, num_tr_ids = _relabel(tr_ids)
    return {
        "gt_ids": gt_dense,
        "tracker_ids": tr_dense,
        "gt_dets": gt_boxes,
        "tracker_dets": tr_boxes,
        "similarity_scores": similarity,
        "num_gt_ids": num_gt_ids,
        "num_tracker_ids": num_tr_ids,
        "num_gt_dets": int(sum(len(i) for i in gt_dense)),
        "num_tracker_dets": int(sum(len(i) for i in tr_dense)),
        "num_timesteps": num_frames,
    }


def _raw_scores(data: dict) -> dict:
    hota, clear, identity = _metrics()
    return {"HOTA": hota.eval_sequence(data), "CLEAR": clear.eval_sequence(data), "Identity": identity.eval_sequence(data)}


def _summary(raw: dict) -> dict:
    """TrackEval's result dicts → the flat dict every score is: HOTA, DetA, AssA, LocA, MOTA, MOTP, IDF1, IDP, IDR,
    recall, precision (percentages), then TP, FP, FN, IDS, FM, MT, PT, ML, GT, frames (counts), in that order."""
    hota, clear, identity = raw["HOTA"], raw["CLEAR"], raw["Identity"]
    summary = {
        "HOTA": 100 * float(np.mean(hota["HOTA"])),
        "DetA": 100 * float(np.mean(hota["DetA"])),
        "AssA": 100 * float(np.mean(hota["AssA"])),
        "LocA": 100 * float(np.mean(hota["LocA"])),
        "MOTA": 100 * float(clear["MOTA"]),
        "MOTP": 100 * float(clear["MOTP"]),
        "IDF1": 100 * float(identity["IDF1"]),
        "IDP": 100 * float(identity["IDP"]),
        "IDR": 100 * float(identity["IDR"]),
        "recall": 100 * float(clear["CLR_Re"]),
        "precision": 100 * float(clear["CLR_Pr"]),
        "TP": int(clear["CLR_TP"]),
        "FP": int(clear["CLR_FP"]),
        "FN": int(clear["CLR_FN"]),
        "IDS": int(clear["IDSW"]),
        "FM": int(clear["Frag"]),
        "MT": int(clear["MT"]),
        "PT": int(clear["PT"]),
        "ML": int(clear["ML"]),
        "GT": int(clear["MT"] + clear["PT"] + clear["ML"]),
        "frames": int(clear["CLR_Frames"]),
    }
    return summary


def evaluate_sequence(
    ground_truth: Mapping[int, GroundTruth],
    tracks: Mapping[int, Tracks],
    num_frames: int | None = None,
    drop_tracks_on_ignored: bool = False,
) -> dict:
    """Scores one sequence: the flat dict of :func:`_summary`, plus ``"raw"``: TrackEval's own per-metric
    result dicts (needed by :func:`combine`)."""
    raw = _raw_scores(prepare_sequence(ground_truth, tracks, num_frames, drop_tracks_on_ignored))
    return {**_summary(raw), "raw": raw}


def combine(results: Mapping[str, dict]) -> dict:
    """Combines per-sequence results of :func:`evaluate_sequence` as TrackEval does (CLEAR and identity counts
    summed, HOTA weighted by its per-alpha counts); returns the same flat dict (with ``"raw"``)."""
    if not results:
        raise DettaError("no sequences to combine")
    metrics = dict(zip(("HOTA", "CLEAR", "Identity"), _metrics()))
    raw = {name: metric.combine_sequences({seq: r["raw"][name] for seq, r in results.items()}) for name, metric in metrics.items()}
    return {**_summary(raw), "raw": raw}


def evaluate(
    sequences: Mapping[str, tuple[Mapping[int, GroundTruth], Mapping[int, Tracks], int | None]],
    drop_tracks_on_ignored: bool = False,
) -> dict:
    """Scores several sequences ``{name: (ground_truth, tracks, num_frames)}``.

    Returns ``{"sequences": {name: summary}, "combined": summary}`` with plain (JSON-ready) dicts, no ``raw``.
    """
    per_sequence = {
        name: evaluate_sequence(truth, tracks, num_frames, drop_tracks_on_ignored)
        for name, (truth, tracks, num_frames) in sequences.items()
    }
    combined = combine(per_sequence)
    return {
        "sequences": {name: strip_raw(result) for name, result in per_sequence.items()},
        "combined": strip_raw(combined),
    }


def strip_raw(result: dict) -> dict:
    """The flat summary without TrackEval's arrays."""
    return {key: value for key, value in result.items() if key != "raw"}


def format_table(scores: dict, fields: tuple[str, ...] = ("MOTA", "MOTP", "IDF1", "HOTA", "DetA", "AssA", "recall",
                                                           "precision", "FP", "FN", "IDS", "FM", "MT", "PT", "ML", "GT")) -> str:
    """A text table of :func:`evaluate`'s result: one row per sequence, then the combined row."""
    rows = [*scores["sequences"].items(), ("COMBINED", scores["combined"])]
    width = max(12, *(len(name) for name, _ in rows))
    labels = {"recall": "Rcll", "precision": "Prcn"}
    header = f"{'sequence':<{width}}" + "".join(f"{labels.get(f, f):>8}" for f in fields)
    lines = [header]
    for name, result in rows:
        cells = "".join(f"{result[f]:>8.1f}" if isinstance(result[f], float) else f"{result[f]:>8d}" for f in fields)
        lines.append(f"{name:<{width}}{cells}")
    lines.append("MOTA, MOTP (mean IoU of matches), IDF1, HOTA, DetA, AssA, Rcll (recall), Prcn (precision) in %; match at IoU >= 0.5")
    return "\n".join(lines)


def raw_to_json(raw: dict) -> dict:
    """TrackEval's per-metric result dicts (the ``"raw"`` of :func:`evaluate_sequence`) as plain JSON types, to keep
    a sequence's result on disk and :func:`combine` it later with others (:func:`raw_from_json` reads it back)."""
    def plain(value):
        return value.tolist() if isinstance(value, (np.ndarray, np.generic)) else value

    return {metric: {name: plain(value) for name, value in fields.items()} for metric, fields in raw.items()}


def raw_from_json(data: dict) -> dict:
    """The inverse of :func:`raw_to_json`: lists (HOTA's per-alpha fields) back to float arrays."""
    return {metric: {name: np.asarray(value, np.float64) if isinstance(value, list) else value for name, value in fields.items()}
            for metric, fields in data.items()}
