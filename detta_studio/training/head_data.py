"""Head-yaw labels from recordings, for training and evaluating head-orientation modules.

A recording gives labels in one of these ways (the first that applies; :attr:`HeadLabels.method` says which):

1. ``gt head``: the ``/detta/gt/head`` channel (the synthetic scene's exact yaw, or annotations from the annotator);
2. ``walking, Tsai ground plane``: ground-truth tracks with ground positions (``ground_xy``, metres in the world
   frame of the calibration) and a Tsai calibration in the metadata (e.g. PETS09-S2L1 imported with
   ``detta import``): walking direction on the ground relative to the camera's position;
3. ``walking, ground plane``: ``ground_xy`` in the project's ground frame (the recording has a ground plane);
4. ``walking, image plane``: only boxes; motion from the box's bottom centre and height (rough).

Rows marked ``ignore`` and people whose head region is more than ``max_head_occlusion`` covered by a nearer
person's box (for the walking labels; the gt head channel is trusted, people under ``min_visibility`` dropped) give
no label. A person is ``"<recording name>/<track id>"``, e.g. ``PETS09-S2L1/7``, ``synthetic-seed3/2``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from detta_studio.analyze.crops import head_square
from detta_studio.analyze.weak_labels import WalkingConfig, image_plane_motion, walking_headings, yaw_from_heading
from detta_studio.recording.importers import TSAI_CALIBRATION_KEY
from detta_studio.recording.reader import Recording
from detta_studio.recording.tsai import parse_tsai_calibration
from detta_studio.types import GroundTruth


@dataclass(frozen=True)
class LabelConfig:
    """Which ground truth becomes a label. ``walking``: see :class:`WalkingConfig`."""

    walking: WalkingConfig = field(default_factory=WalkingConfig)
    max_head_occlusion: float = 0.3
    min_visibility: float = 0.5


@dataclass(frozen=True)
class FrameLabels:
    """The labelled people of one frame: ``track_ids`` (N,), ``boxes`` (N, 4) px, ``yaw_rad`` (N,)."""

    track_ids: np.ndarray
    boxes: np.ndarray
    yaw_rad: np.ndarray


@dataclass(frozen=True)
class HeadLabels:
    """Head-yaw labels of one recording, by 0-based frame index (frames without labels are absent)."""

    name: str
    method: str
    by_frame: dict[int, FrameLabels]

    @property
    def persons(self) -> list[str]:
        """Every labelled person, sorted by track id."""
        ids = sorted({int(i) for labels in self.by_frame.values() for i in labels.track_ids})
        return [person_key(self.name, i) for i in ids]

    @property
    def count(self) -> int:
        return sum(len(labels.track_ids) for labels in self.by_frame.values())


def person_key(recording_name: str, track_id: int) -> str:
    return f"{recording_name}/{int(track_id)}"


def recording_name(recording: Recording) -> str:
    """A stable name for the data of a recording: the MOTChallenge sequence, ``synthetic-seed<N>``, or the file's
    stem."""
    meta = recording.metadata.get("detta.recording", {})
    if meta.get("sequence"):
        return meta["sequence"]
    if meta.get("source") == "synthetic" and "seed" in meta:
        return f"synthetic-seed{meta['seed']}"
    return recording.path.stem


def _occluded_share(regions: np.ndarray, region_rows: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Share (N,) of each region covered by the box of a person nearer to the camera (lower box bottom), taking the
    largest single overlap. ``region_rows``: the row in ``boxes`` each region belongs to."""
    x1 = np.maximum(regions[:, None, 0], boxes[None, :, 0])
    y1 = np.maximum(regions[:, None, 1], boxes[None, :, 1])
    x2 = np.minimum(regions[:, None, 0] + regions[:, None, 2], boxes[None, :, 0] + boxes[None, :, 2])
    y2 = np.minimum(regions[:, None, 1] + regions[:, None, 3], boxes[None, :, 1] + boxes[None, :, 3])
    overlap = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None) / (regions[:, 2] * regions[:, 3])[:, None]
    bottoms = boxes[:, 1] + boxes[:, 3]
    nearer = bottoms[None, :] > bottoms[region_rows][:, None]
    nearer[np.arange(len(regions)), region_rows] = False
    return np.where(nearer, overlap, 0.0).max(axis=1, initial=0.0)


def head_labels(recording: Recording, config: LabelConfig = LabelConfig()) -> HeadLabels:
    """Head-yaw labels of a recording (see the module docstring for the ways and filters)."""
    truth = recording.ground_truth()
    name = recording_name(recording)
    if any(t.head is not None for t in truth.values()):
        return HeadLabels(name, "gt head", _gt_head_labels(truth, config))
    meta = recording.metadata.get("detta.recording", {})
    fps = recording.info.fps or float(meta.get("fps", 0) or 0)
    has_ground = any(t.tracks.ground_xy is not None for t in truth.values())
    if has_ground and TSAI_CALIBRATION_KEY in meta:
        camera = parse_tsai_calibration(meta[TSAI_CALIBRATION_KEY], f"{recording.path}: metadata {TSAI_CALIBRATION_KEY}")
        centre_m = camera.centre_mm[:2] / 1000.0
        method = "walking, Tsai ground plane"

        def geometry(boxes: np.ndarray, ground_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return ground_xy, ground_xy - centre_m, camera.right_axis_world[:2]
    elif has_ground and recording.ground_plane is not None:
        method = "walking, ground plane"

        def geometry(boxes: np.ndarray, ground_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return ground_xy, ground_xy, np.array([1.0, 0.0])
    else:
        focal = recording.intrinsics.fx if recording.intrinsics is not None else None
        method = f"walking, image plane (focal {'%.0f px' % focal if focal else 'assumed = image width'})"

        def geometry(boxes: np.ndarray, ground_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            positions, sight = image_plane_motion(boxes, recording.info.width, focal_px=focal)
            return positions, sight, np.array([1.0, 0.0])
    return HeadLabels(name, method, _walking_labels(truth, fps, geometry, config))


def _gt_head_labels(truth: dict[int, GroundTruth], config: LabelConfig) -> dict[int, FrameLabels]:
    by_frame = {}
    for index, frame_truth in sorted(truth.items()):
        head = frame_truth.head
        if head is None or len(head) == 0:
            continue
        row_of = {int(i): r for r, i in enumerate(frame_truth.tracks.ids)}
        rows = np.array([row_of.get(int(i), -1) for i in head.track_ids])
        keep = (rows >= 0) & np.isfinite(head.yaw_rad)
        rows_kept = rows[keep]
        usable = ~frame_truth.ignore[rows_kept] & (frame_truth.visibility[rows_kept] >= config.min_visibility)
        if usable.any():
            rows_kept = rows_kept[usable]
            by_frame[index] = FrameLabels(frame_truth.tracks.ids[rows_kept], frame_truth.tracks.boxes[rows_kept],
                                          head.yaw_rad[keep][usable])
    return by_frame


def _walking_labels(truth: dict[int, GroundTruth], fps: float, geometry, config: LabelConfig) -> dict[int, FrameLabels]:
    """Walking-direction labels: per track, headings over time; per frame, the occlusion filter."""
    frames, ids, boxes, ground = [], [], [], []
    for index, frame_truth in truth.items():
        counted = ~frame_truth.ignore
        n = int(counted.sum())
        frames.append(np.full(n, index))
        ids.append(frame_truth.tracks.ids[counted])
        boxes.append(frame_truth.tracks.boxes[counted])
        xy = frame_truth.tracks.ground_xy
        ground.append(xy[counted] if xy is not None else np.full((n, 2), np.nan))
    if not frames or fps <= 0:
        return {}
    frames, ids = np.concatenate(frames), np.concatenate(ids)
    boxes, ground = np.concatenate(boxes), np.concatenate(ground)
    yaw = np.full(len(ids), np.nan)
    for track_id in np.unique(ids):
        rows = np.flatnonzero(ids == track_id)
        rows = rows[np.argsort(frames[rows])]
        positions, sight, right = geometry(boxes[rows], ground[rows])
        headings = walking_headings(frames[rows], positions, fps, config.walking)
        good = np.isfinite(headings[:, 0])
        if good.any():
            yaw[rows[good]] = yaw_from_heading(headings[good], sight[good], right)
    by_frame = {}
    for index in np.unique(frames[np.isfinite(yaw)]):
        in_frame = np.flatnonzero(frames == index)
        labelled = in_frame[np.isfinite(yaw[in_frame])]
        region_rows = np.searchsorted(in_frame, labelled)
        occluded = _occluded_share(head_square(boxes[labelled]), region_rows, boxes[in_frame])
        keep = labelled[occluded <= config.max_head_occlusion]
        if len(keep):
            by_frame[int(index)] = FrameLabels(ids[keep], boxes[keep], yaw[keep])
    return by_frame
