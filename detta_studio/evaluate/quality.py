"""A metrics sink: the quality of a pipeline run's head and skeleton estimates against ground truth, live.

:class:`AttributeQualitySink` consumes the pipeline's :class:`~detta_studio.types.FrameResult` s like any other sink.
Each frame it matches the tracks to the ground-truth people by IoU (:func:`match_by_iou`) and scores, for the
matched tracks, the filtered estimates (every frame, predictions included) and the raw observations (only the
frames a module ran on that track) with :class:`SkeletonAccumulator` / :class:`OrientationAccumulator`.
"""

from __future__ import annotations

import numpy as np

from detta_studio.metrics import OrientationAccumulator, SkeletonAccumulator, match_by_iou
from detta_studio.types import FrameResult, GroundTruth, HeadOrientation, Skeleton, index_of


class AttributeQualitySink:
    """Accumulates PCKh / offsets and PCO / angular error of filtered and raw attributes. ``min_iou``: track ↔
    ground-truth matching threshold."""

    def __init__(self, min_iou: float = 0.5) -> None:
        self.min_iou = min_iou
        self.skeleton = {"filtered": SkeletonAccumulator(), "raw": SkeletonAccumulator()}
        self.head = {"filtered": OrientationAccumulator(), "raw": OrientationAccumulator()}
        self.frames = 0
        self.matched = 0

    def write(self, result: FrameResult) -> None:
        truth = result.ground_truth
        if truth is None:
            return
        self.frames += 1
        scored = np.flatnonzero(~truth.ignore)
        track_rows, truth_rows = match_by_iou(result.tracks.boxes, truth.tracks.boxes[scored], self.min_iou)
        self.matched += len(track_rows)
        track_ids = result.tracks.ids[track_rows]
        truth_ids = truth.tracks.ids[scored][truth_rows]
        for name, record in (("filtered", result.skeleton), ("raw", result.skeleton_raw)):
            if record is not None and truth.skeleton is not None:
                self._add_skeleton(self.skeleton[name], record, track_ids, truth_ids, truth, only_observed=name == "raw")
        for name, record in (("filtered", result.head), ("raw", result.head_raw)):
            if record is not None and truth.head is not None:
                self._add_head(self.head[name], record, track_ids, truth_ids, truth.head, only_observed=name == "raw")

    @staticmethod
    def _add_skeleton(accumulator: SkeletonAccumulator, record: Skeleton, track_ids: np.ndarray, truth_ids: np.ndarray,
                      truth: GroundTruth, only_observed: bool) -> None:
        truth_rows = index_of(truth.skeleton.track_ids, truth_ids)
        rows = index_of(record.track_ids, track_ids)
        keep = truth_rows >= 0
        if only_observed:
            keep &= rows >= 0
        if not keep.any():
            return
        rows, truth_rows = rows[keep], truth_rows[keep]
        n_joints = truth.skeleton.joints_px.shape[1]
        predicted = np.full((len(rows), n_joints, 2), np.nan)
        valid = np.zeros((len(rows), n_joints), bool)
        have = rows >= 0
        predicted[have] = record.joints_px[rows[have]]
        valid[have] = record.visible[rows[have]]
        head_size = truth.head_size_px[truth_rows] if truth.head_size_px is not None else np.full(len(truth_rows), np.nan)
        accumulator.add(predicted, valid, truth.skeleton.joints_px[truth_rows], truth.skeleton.visible[truth_rows], head_size)

    @staticmethod
    def _add_head(accumulator: OrientationAccumulator, record: HeadOrientation, track_ids: np.ndarray, truth_ids: np.ndarray,
                  truth: HeadOrientation, only_observed: bool) -> None:
        truth_rows = index_of(truth.track_ids, truth_ids)
        rows = index_of(record.track_ids, track_ids)
        keep = truth_rows >= 0
        if only_observed:
            keep &= rows >= 0
        rows, truth_rows = rows[keep], truth_rows[keep]
        predicted = np.where(rows >= 0, record.yaw_rad[np.maximum(rows, 0)] if len(record) else np.nan, np.nan)
        accumulator.add(predicted, truth.yaw_rad[truth_rows])

    def result(self) -> dict:
        """``{"skeleton": {"filtered": ..., "raw": ...}, "head": {...}, "frames", "matched_track_frames"}`` (the
        accumulators' results; a part is None when nothing was scored)."""
        def part(accumulators: dict) -> dict | None:
            results = {name: a.result() for name, a in accumulators.items()}
            return results if any(r["n"] for r in results.values()) else None

        return {"skeleton": part(self.skeleton), "head": part(self.head), "frames": self.frames,
                "matched_track_frames": self.matched}


def format_number(value: float | None, digits: int = 1) -> str:
    """A table cell: ``value`` with ``digits`` decimals, "–" for None (not measured)."""
    return "–" if value is None else f"{value:.{digits}f}"


def format_quality(quality: dict) -> str:
    """The sink's result as a short table: raw vs filtered, PCKh per group and offset, PCO and error."""
    lines = []
    if quality["skeleton"]:
        groups = list(quality["skeleton"]["raw"]["pckh"])
        lines.append(f"{'skeleton':<10} " + " ".join(f"{g:>10}" for g in groups) + f" {'offset px':>10}")
        for name in ("raw", "filtered"):
            cells = quality["skeleton"][name]
            values = " ".join(f"{format_number(cells['pckh'][g]):>10}" for g in groups)
            lines.append(f"{name:<10} {values} {format_number(cells['offset_px'], 2):>10}")
    if quality["head"]:
        lines.append(f"{'head':<10} {'PCO %':>10} {'error °':>10}")
        for name in ("raw", "filtered"):
            cells = quality["head"][name]
            lines.append(f"{name:<10} {format_number(cells['pco']):>10} {format_number(cells['mae_deg'], 2):>10}")
    return "\n".join(lines)


def evaluate_run(recording_path, results_path, config, progress: bool = True) -> tuple[dict, dict]:
    """Runs the pipeline ``config`` over a recording with ground truth, writing the results MCAP and scoring as it
    goes. Returns (the run's stats JSON, :meth:`AttributeQualitySink.result`)."""
    from detta_studio.pipeline import run_pipeline
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import McapResultsSink

    quality = AttributeQualitySink()
    with Recording(recording_path) as recording, McapResultsSink(results_path, recording, config.to_json()) as results:
        report = run_pipeline(recording, config, [results, quality], progress=progress).to_json(config, str(recording_path))
        results.write_stats(report)
    return report, quality.result()
