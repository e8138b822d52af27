"""Live re-filtering for the viser app: run the temporal filters and the free-flight scheduler again over the raw
observations cached from a results file, with new gains and strides, and score raw and filtered against ground
truth.

The step is the pipeline's (:class:`~detta_studio.filters.AnalysisStep`): per frame each attribute's scheduler
picks the tracks analysed, only their cached observations reach the filter (the other tracks are predicted), and
the filter banks follow the tracks. A results file holds observations only where the module ran, so replaying a stride needs a file written
at a smaller one (stride 1 allows every stride).

Scores (:mod:`detta_studio.metrics`): every counted ground-truth person matched to a track by box IoU
in a frame is scored in that frame; a track without an estimate there counts as a miss (PCO, PCKh).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field, fields

import numpy as np

from detta_studio.metrics import OrientationAccumulator, SkeletonAccumulator, match_by_iou
from detta_studio.filters import ATTRIBUTES, AnalysisStep, FilterConfig, ScheduleConfig
from detta_studio.filters.slots import TrackSlots
from detta_studio.recording.results import StoredResults
from detta_studio.types import JOINT_NAMES, GroundTruth, HeadOrientation, Skeleton, Tracks, TrackState, index_of

MIN_IOU = 0.5


@dataclass(frozen=True)
class Tuning:
    """What the viser panel sets: the filter (family and g-h gains ``filter.gh``) and the schedule (the frames between two analyses of a track per attribute, staggered
    phases, adaptive intervals), as the pipeline's."""

    filter: FilterConfig = field(default_factory=FilterConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)

    @classmethod
    def of_run(cls, config: dict) -> Tuning:
        """The tuning a results file was made with: its configuration's ``filter`` and ``schedule`` where present
        and valid, else the defaults."""
        given = config.get("filter") if isinstance(config.get("filter"), dict) else {}
        schedule = config.get("schedule") if isinstance(config.get("schedule"), dict) else {}
        try:
            names = {f.name for f in fields(ScheduleConfig)}
            return cls(FilterConfig.from_json(given), ScheduleConfig(**{k: v for k, v in schedule.items() if k in names}))
        except (TypeError, ValueError):
            return cls()


@dataclass(frozen=True)
class TruthMatch:
    """Ground truth assigned to tracks in one frame: ``track_ids`` (M,) and, for each, the ground-truth
    ``yaw_rad`` (M,) (NaN without), ``joints_px`` (M, 8, 2), ``visible`` (M, 8) (False without) and
    ``head_size_px`` (M,) (NaN without)."""

    track_ids: np.ndarray
    yaw_rad: np.ndarray
    joints_px: np.ndarray
    visible: np.ndarray
    head_size_px: np.ndarray

    @classmethod
    def of(cls, tracks: Tracks, truth: GroundTruth | None) -> TruthMatch:
        n = len(JOINT_NAMES)
        if truth is None or len(tracks) == 0:
            return cls(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, n, 2)), np.zeros((0, n), bool), np.zeros(0))
        counted = ~truth.ignore
        track_rows, truth_rows = match_by_iou(tracks.boxes, truth.tracks.boxes[counted], MIN_IOU)
        truth_ids = truth.tracks.ids[counted][truth_rows]
        m = len(truth_ids)
        yaw, joints = np.full(m, np.nan), np.full((m, n, 2), np.nan)
        visible, head_size = np.zeros((m, n), bool), np.full(m, np.nan)
        if truth.head is not None and len(truth.head):
            rows = index_of(truth.head.track_ids, truth_ids)
            yaw[rows >= 0] = truth.head.yaw_rad[rows[rows >= 0]]
        if truth.skeleton is not None and len(truth.skeleton):
            rows = index_of(truth.skeleton.track_ids, truth_ids)
            found = rows >= 0
            joints[found] = truth.skeleton.joints_px[rows[found]]
            visible[found] = truth.skeleton.visible[rows[found]]
            if truth.head_size_px is not None:
                head_size[found] = truth.head_size_px[rows[found]]
        return cls(tracks.ids[track_rows], yaw, joints, visible, head_size)


@dataclass(frozen=True)
class CachedSequence:
    """Everything re-filtering needs, per frame (lists of length T): ``timestamps_ns`` (T,), the tracks, the
    cached raw observations (None where the module was off), and the ground truth matched to the tracks."""

    timestamps_ns: np.ndarray
    tracks: list[Tracks]
    head_raw: list[HeadOrientation | None]
    skeleton_raw: list[Skeleton | None]
    truth: list[TruthMatch]

    @classmethod
    def from_results(cls, stored: StoredResults, timestamps_ns: np.ndarray) -> CachedSequence:
        """From a results file; ``timestamps_ns`` (T,) of the source recording's frames."""
        frames = range(len(timestamps_ns))
        tracks = [stored.tracks.get(i, Tracks.empty()) for i in frames]
        return cls(
            np.asarray(timestamps_ns, np.int64),
            tracks,
            [stored.head_raw.get(i) for i in frames],
            [stored.skeleton_raw.get(i) for i in frames],
            [TruthMatch.of(tracks[i], stored.ground_truth.get(i)) for i in frames],
        )

    def __len__(self) -> int:
        return len(self.timestamps_ns)

    @property
    def has_head(self) -> bool:
        return any(h is not None for h in self.head_raw)

    @property
    def has_skeleton(self) -> bool:
        return any(s is not None for s in self.skeleton_raw)

    @functools.cached_property
    def raw_scores(self) -> dict:
        """:func:`score` of the raw observations (every cached one, as they are: what the filters start from)."""
        return score(self, self.head_raw, self.skeleton_raw)


@dataclass(frozen=True)
class Refiltered:
    """The filtered estimates of every frame (None where the attribute has no observations), the scores
    (:func:`score`) of the raw observations and of the filtered estimates, and how long it took (s)."""

    head: list[HeadOrientation | None]
    skeleton: list[Skeleton | None]
    scores: dict
    seconds: float


def _observations_of(raw: HeadOrientation | Skeleton | None, ids: np.ndarray) -> HeadOrientation | Skeleton | None:
    """The cached observations of the tracks ``ids`` (the record itself when it has no others; None without)."""
    if raw is None:
        return None
    keep = np.isin(raw.track_ids, ids)
    return raw if keep.all() else raw.take(keep)


def refilter(sequence: CachedSequence, tuning: Tuning) -> Refiltered:
    """Runs each attribute's :class:`~detta_studio.filters.AnalysisStep` over the whole sequence with ``tuning``
    (only confirmed tracks are analysed, as in the pipeline); scores raw and filtered."""
    start = time.perf_counter()
    cached = {"head": sequence.head_raw, "skeleton": sequence.skeleton_raw}
    present = {"head": sequence.has_head, "skeleton": sequence.has_skeleton}
    slots = TrackSlots()
    steps = {attribute: AnalysisStep.build(attribute, tuning.filter, tuning.schedule, slots) for attribute in ATTRIBUTES}
    estimates: dict[str, list] = {attribute: [] for attribute in ATTRIBUTES}
    for frame, (t, tracks) in enumerate(zip(sequence.timestamps_ns, sequence.tracks)):
        ids = tracks.ids
        eligible = tracks.state == TrackState.CONFIRMED
        for attribute, step in steps.items():
            if not present[attribute]:
                estimates[attribute].append(None)
                continue
            raw = cached[attribute][frame]
            estimates[attribute].append(step.step(ids, tracks.boxes, int(t), lambda due: _observations_of(raw, ids[due]), eligible).filtered)
    heads, skeletons = estimates["head"], estimates["skeleton"]
    scores = {"raw": sequence.raw_scores, "filtered": score(sequence, heads, skeletons)}
    return Refiltered(heads, skeletons, scores, time.perf_counter() - start)


def score(sequence: CachedSequence, heads: list[HeadOrientation | None], skeletons: list[Skeleton | None]) -> dict:
    """``{"head": {"pco", "mae_deg", "n"} or None, "skeleton": {"pckh": {...}, "offset_px", "n", ...} or None}``
    of per-frame estimates against the matched ground truth."""
    orientation, joints = OrientationAccumulator(), SkeletonAccumulator()
    scored_head = scored_skeleton = False
    n_joints = len(JOINT_NAMES)
    for truth, head, skeleton in zip(sequence.truth, heads, skeletons):
        if head is not None:
            scored_head = True
            has_truth = np.isfinite(truth.yaw_rad)
            rows = index_of(head.track_ids, truth.track_ids[has_truth])
            predicted = np.full(len(rows), np.nan)
            predicted[rows >= 0] = head.yaw_rad[rows[rows >= 0]]
            orientation.add(predicted, truth.yaw_rad[has_truth])
        if skeleton is not None:
            scored_skeleton = True
            rows = index_of(skeleton.track_ids, truth.track_ids)
            found = rows >= 0
            predicted = np.full((len(rows), n_joints, 2), np.nan)
            valid = np.zeros((len(rows), n_joints), bool)
            predicted[found] = skeleton.joints_px[rows[found]]
            valid[found] = skeleton.visible[rows[found]]
            joints.add(predicted, valid, truth.joints_px, truth.visible, truth.head_size_px)
    return {"head": orientation.result() if scored_head else None, "skeleton": joints.result() if scored_skeleton else None}


def track_curves(sequence: CachedSequence, refiltered: Refiltered, track_id: int) -> dict[str, np.ndarray]:
    """(T,) series of one track for plotting, NaN where absent: ``yaw_raw_deg``, ``yaw_filtered_deg``,
    ``yaw_truth_deg``, and the mean joint error against ground truth ``joint_error_raw_px``,
    ``joint_error_filtered_px``."""
    frames = len(sequence)
    curves = {name: np.full(frames, np.nan) for name in
              ("yaw_raw_deg", "yaw_filtered_deg", "yaw_truth_deg", "joint_error_raw_px", "joint_error_filtered_px")}
    wanted = np.array([track_id], np.int64)
    for i in range(frames):
        truth = sequence.truth[i]
        truth_row = index_of(truth.track_ids, wanted)[0]
        if truth_row >= 0:
            curves["yaw_truth_deg"][i] = np.rad2deg(truth.yaw_rad[truth_row])
        for kind, head, skeleton in (("raw", sequence.head_raw[i], sequence.skeleton_raw[i]),
                                     ("filtered", refiltered.head[i], refiltered.skeleton[i])):
            if head is not None:
                row = index_of(head.track_ids, wanted)[0]
                if row >= 0:
                    curves[f"yaw_{kind}_deg"][i] = np.rad2deg(head.yaw_rad[row])
            if skeleton is not None and truth_row >= 0:
                row = index_of(skeleton.track_ids, wanted)[0]
                both = truth.visible[truth_row] & (skeleton.visible[row] if row >= 0 else False)
                if row >= 0 and both.any():
                    error = np.linalg.norm(skeleton.joints_px[row] - truth.joints_px[truth_row], axis=1)
                    curves[f"joint_error_{kind}_px"][i] = float(error[both].mean())
    return curves
