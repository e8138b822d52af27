"""What one pipeline run shows: the figures behind ``detta report`` and the studio's run view, as plain JSON.

:func:`run_summary` reads a results MCAP (``detta run``) and returns its configuration, the stats it recorded
(per-stage timing), tracking scores against the recording's ground truth (TrackEval), the raw-vs-filtered quality
tables (:class:`~detta_studio.evaluate.quality.AttributeQualitySink` replayed over the stored results), per-track
curves (head yaw raw / filtered / ground truth in degrees, mean joint offset in px) and error histograms.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from detta_studio.metrics import angular_error_rad, match_by_iou
from detta_studio.evaluate.quality import AttributeQualitySink
from detta_studio.pipeline import GROUND_TRUTH_TRACKER
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import StoredResults, read_results, stored_stats
from detta_studio.types import FrameResult, index_of

TRACKING_FIELDS = ("HOTA", "MOTA", "IDF1", "DetA", "AssA", "recall", "precision", "FP", "FN", "IDS", "GT")
"""Tracking scores the summary keeps (TrackEval's, in %, counts as integers)."""
HEAD_ERROR_BINS_DEG = np.arange(0.0, 181.0, 10.0)
JOINT_ERROR_BINS = 20


def _degrees(value: float) -> float | None:
    return None if not np.isfinite(value) else round(float(np.rad2deg(value)), 3)


def _number(value: float) -> float | None:
    return None if not np.isfinite(value) else round(float(value), 3)


def _yaw_of(record, track_id: int) -> float:
    """The yaw (rad) a head record gives ``track_id``, NaN when it has none."""
    if record is None or len(record.track_ids) == 0:
        return np.nan
    row = index_of(record.track_ids, [track_id])[0]
    return float(record.yaw_rad[row]) if row >= 0 else np.nan


def _joint_offset_px(record, track_id: int, truth_joints: np.ndarray, truth_visible: np.ndarray) -> float:
    """Mean distance (px) of a skeleton record's joints of ``track_id`` to the ground truth's visible ones."""
    if record is None or len(record.track_ids) == 0:
        return np.nan
    row = index_of(record.track_ids, [track_id])[0]
    if row < 0:
        return np.nan
    usable = truth_visible & record.visible[row] & np.isfinite(record.joints_px[row]).all(axis=1)
    if not usable.any():
        return np.nan
    return float(np.linalg.norm(record.joints_px[row][usable] - truth_joints[usable], axis=1).mean())


def track_curves(stored: StoredResults, times_s: dict[int, float]) -> dict[str, dict]:
    """Per track id (as a string key): ``frames``, ``seconds`` (since the first frame), ``yaw_deg`` {raw, filtered,
    truth} and ``joint_offset_px`` {raw, filtered}, one entry per frame the track lives (None where absent).
    Ground truth comes from the person matched to the track by box IoU >= 0.5 in that frame."""
    curves: dict[str, dict] = {}
    for index in sorted(stored.tracks):
        tracks = stored.tracks[index]
        truth = stored.ground_truth.get(index)
        matched: dict[int, int] = {}
        if truth is not None and len(tracks):
            scored = np.flatnonzero(~truth.ignore)
            track_rows, truth_rows = match_by_iou(tracks.boxes, truth.tracks.boxes[scored], 0.5)
            matched = {int(tracks.ids[t]): int(truth.tracks.ids[scored][g]) for t, g in zip(track_rows, truth_rows)}
        for track_id in tracks.ids.tolist():
            curve = curves.setdefault(str(track_id), {"frames": [], "seconds": [],
                                                      "yaw_deg": {"raw": [], "filtered": [], "truth": []},
                                                      "joint_offset_px": {"raw": [], "filtered": []}})
            curve["frames"].append(index)
            curve["seconds"].append(round(times_s.get(index, 0.0), 4))
            truth_id = matched.get(track_id)
            truth_yaw = _yaw_of(truth.head, truth_id) if truth_id is not None and truth.head is not None else np.nan
            curve["yaw_deg"]["raw"].append(_degrees(_yaw_of(stored.head_raw.get(index), track_id)))
            curve["yaw_deg"]["filtered"].append(_degrees(_yaw_of(stored.head.get(index), track_id)))
            curve["yaw_deg"]["truth"].append(_degrees(truth_yaw))
            offsets = {"raw": np.nan, "filtered": np.nan}
            if truth_id is not None and truth.skeleton is not None:
                row = index_of(truth.skeleton.track_ids, [truth_id])[0]
                if row >= 0:
                    for name, record in (("raw", stored.skeleton_raw.get(index)), ("filtered", stored.skeleton.get(index))):
                        offsets[name] = _joint_offset_px(record, track_id, truth.skeleton.joints_px[row], truth.skeleton.visible[row])
            for name, value in offsets.items():
                curve["joint_offset_px"][name].append(_number(value))
    return curves


def _histogram(values: dict[str, list[float]], edges: np.ndarray, unit: str) -> dict:
    return {"edges": [round(float(e), 3) for e in edges], "unit": unit,
            "counts": {name: np.histogram(np.asarray(v, float), edges)[0].tolist() for name, v in values.items()}}


def error_histograms(curves: dict[str, dict]) -> dict:
    """Histograms of the head-yaw error (degrees, 10° bins) and the mean joint offset (px) over every track-frame
    with ground truth, raw and filtered."""
    head = {"raw": [], "filtered": []}
    joints = {"raw": [], "filtered": []}
    for curve in curves.values():
        truth = np.array([np.nan if v is None else v for v in curve["yaw_deg"]["truth"]])
        for name in head:
            estimate = np.array([np.nan if v is None else v for v in curve["yaw_deg"][name]])
            keep = np.isfinite(truth) & np.isfinite(estimate)
            head[name] += np.rad2deg(angular_error_rad(np.deg2rad(estimate[keep]), np.deg2rad(truth[keep]))).tolist()
            joints[name] += [v for v in curve["joint_offset_px"][name] if v is not None]
    histograms = {}
    if any(head.values()):
        histograms["head_error_deg"] = _histogram(head, HEAD_ERROR_BINS_DEG, "°")
    if any(joints.values()):
        top = max(1.0, float(np.percentile(joints["raw"] + joints["filtered"], 98)))
        histograms["joint_offset_px"] = _histogram(joints, np.linspace(0.0, top, JOINT_ERROR_BINS + 1), "px")
    return histograms


def quality_of(stored: StoredResults) -> dict:
    """The raw-vs-filtered quality tables (:meth:`AttributeQualitySink.result`) of the stored results."""
    sink = AttributeQualitySink()
    for index in sorted(stored.tracks):
        sink.write(FrameResult(None, stored.detections.get(index), stored.tracks[index], stored.head_raw.get(index),
                               stored.head.get(index), stored.skeleton_raw.get(index), stored.skeleton.get(index),
                               stored.ground_truth.get(index)))
    return sink.result()


def tracking_scores(stored: StoredResults, frames: int) -> dict | None:
    """TrackEval's scores of the run's tracks against the ground-truth tracks (None without ground truth, or when
    the run took the ground-truth tracks themselves)."""
    from detta_studio.evaluate import mot

    if not stored.ground_truth or stored.config.get("tracker") == GROUND_TRUTH_TRACKER:
        return None
    combined = mot.evaluate({"run": (stored.ground_truth, stored.tracks, frames)})["combined"]
    return {name: combined[name] for name in TRACKING_FIELDS}


def run_summary(results_path: str | os.PathLike, stats: dict | None = None) -> dict:
    """Everything a run report shows, as JSON types (see the module docstring). ``stats``: the run's stats JSON
    when the results file does not carry it (``detta.stats`` metadata wins)."""
    with Recording(results_path) as results:
        stored = read_results(results)
        stats = stored_stats(results) or stats
        info = results.info
        times = results.timestamps_ns
    times_s = {i: (int(t) - int(times[0])) / 1e9 for i, t in enumerate(times)} if len(times) else {}
    curves = track_curves(stored, times_s)
    return {
        "results": Path(results_path).name,
        "source": stored.source,
        "frames": info.frame_count,
        "duration_s": info.duration_s,
        "width": info.width,
        "height": info.height,
        "config": stored.config,
        "stats": stats,
        "tracking": tracking_scores(stored, info.frame_count),
        "quality": quality_of(stored) if stored.ground_truth else None,
        "tracks": curves,
        "histograms": error_histograms(curves),
    }
