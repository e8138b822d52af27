"""Scoring analysis modules on ground truth, module in isolation: the module gets the ground-truth boxes as its
tracks (so detection and tracking errors do not enter), and its output is compared per track id.

* Heads (:func:`evaluate_head`): labels from :func:`training.head_data.head_labels` (gt head channel or walking
  direction); persons the model was trained on are left out, and named in the result.
* Skeletons (:func:`evaluate_skeleton`): a recording with ``/detta/gt/skeleton``, a recording with annotations made
  for it (an annotation database of ``detta annotate`` or a file of ``detta export``, e.g. the shipped subsets in
  :data:`ANNOTATED_DIR`), or a COCO-style keypoint file with its images (:mod:`recording.coco_keypoints`).

A track the module skipped (crop unusable, no pose found) counts as a miss: error 180° for heads, no joint
predicted for skeletons.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from detta_studio.analyze import AnalysisModule
from detta_studio.training.head_data import head_labels, person_key
from detta_studio.errors import DettaError
from detta_studio.files import check_input_file
from detta_studio.metrics import OrientationAccumulator, SkeletonAccumulator, angular_error_rad
from detta_studio.progress import progress as progress_bar
from detta_studio.recording.coco_keypoints import read_keypoint_file
from detta_studio.recording.reader import Recording
from detta_studio.types import JOINT_NAMES, Frame, GroundTruth, Tracks, TrackState


def _tracks(ids: np.ndarray, boxes: np.ndarray) -> Tracks:
    n = len(ids)
    return Tracks(ids, boxes, np.zeros(n, np.int64), np.full(n, TrackState.CONFIRMED, np.int8))


def evaluate_head(module: AnalysisModule, path: str | os.PathLike, trained_persons: set[str] = frozenset(),
                  progress: bool = True) -> dict:
    """PCO@45°, mean absolute angular error (the paper's "offset") and count of a head module on a recording.

    ``trained_persons``: person keys (``"<recording>/<id>"``) the model saw in training; they are not scored.
    Raises DettaError when the recording has no labels or every labelled person was trained on."""
    with Recording(path) as recording:
        labels = head_labels(recording)
        if labels.count == 0:
            raise DettaError(f"{path}: no head labels (no /detta/gt/head channel and no walking people in the gt)")
        excluded = sorted(set(labels.persons) & set(trained_persons))
        scored = sorted(set(labels.persons) - set(excluded))
        if not scored:
            raise DettaError(f"{path}: the model was trained on every labelled person of {labels.name}; "
                             "evaluate on another recording")
        accumulator = OrientationAccumulator()
        errors_by_person: dict[str, list[float]] = {}
        skipped = 0
        for frame in progress_bar(recording.frames(), desc=f"eval head {labels.name}", total=len(recording), enabled=progress):
            frame_labels = labels.by_frame.get(frame.index)
            if frame_labels is None:
                continue
            keep = np.array([person_key(labels.name, i) not in excluded for i in frame_labels.track_ids], bool)
            if not keep.any():
                continue
            ids, truth = frame_labels.track_ids[keep], frame_labels.yaw_rad[keep]
            head = module.analyze(frame, _tracks(ids, frame_labels.boxes[keep]))
            predicted_by_id = dict(zip(head.track_ids.tolist(), head.yaw_rad.tolist()))
            predicted = np.array([predicted_by_id.get(int(i), np.nan) for i in ids])
            skipped += int(np.isnan(predicted).sum())
            accumulator.add(predicted, truth)
            error = np.rad2deg(angular_error_rad(np.where(np.isnan(predicted), truth + np.pi, predicted), truth))
            for track_id, value in zip(ids, error):
                errors_by_person.setdefault(person_key(labels.name, track_id), []).append(float(value))
        errors = np.concatenate([np.array(v) for v in errors_by_person.values()])
        return {
            **accumulator.result(),
            "median_deg": float(np.median(errors)),
            "skipped": skipped,
            "recording": labels.name,
            "path": str(path),
            "label_method": labels.method,
            "persons_scored": scored,
            "persons_excluded_trained_on": excluded,
            "mae_deg_by_person": {k: float(np.mean(v)) for k, v in sorted(errors_by_person.items())},
        }


ANNOTATED_DIR = Path(__file__).with_name("annotated")
"""Skeleton ground truth shipped with the project: ``detta export --format json --skeletons-only`` files of real
recordings annotated in ``detta annotate`` (their README says how they were made)."""


def _annotated_frames(source: Path, annotations: str | os.PathLike, progress: bool):
    """Yields (Frame, GroundTruth with a skeleton) for the frames of recording ``source`` where ``annotations`` (a
    database or file made for it) label joints; boxes and ignore flags are the annotation rows'."""
    from annotator.formats import read_annotations
    from annotator.model import ground_truth

    with Recording(source) as recording:
        rows_by_frame: dict[int, list] = {}
        for row in read_annotations(recording, annotations):
            rows_by_frame.setdefault(row.frame, []).append(row)
        frames = sorted(f for f, rows in rows_by_frame.items() if any(r.joints is not None for r in rows))
        if not frames:
            raise DettaError(f"{annotations}: no row has joints (no skeleton ground truth for {source})")
        for index in progress_bar(frames, desc="eval skeleton", unit="frame", enabled=progress):
            yield recording.frame(index), ground_truth(rows_by_frame[index])


def _skeleton_frames(source: Path, images: str | None, progress: bool):
    """Yields (Frame, GroundTruth with a skeleton) from a recording or a keypoint file."""
    if source.suffix.lower() == ".json":
        for index, entry in enumerate(progress_bar(read_keypoint_file(source, images), desc="eval skeleton", unit="image", enabled=progress)):
            bgr = cv2.imread(str(entry.path), cv2.IMREAD_COLOR)
            if bgr is None:
                raise DettaError(f"{source}: image {entry.path} is missing or unreadable (pass --images DIR)")
            yield Frame(0, index, np.ascontiguousarray(bgr[:, :, ::-1])), entry.truth
        return
    with Recording(source) as recording:
        truth = recording.ground_truth()
        if not any(t.skeleton is not None for t in truth.values()):
            raise DettaError(f"{source}: no /detta/gt/skeleton channel")
        for frame in progress_bar(recording.frames(), desc="eval skeleton", total=len(recording), enabled=progress):
            frame_truth = truth.get(frame.index)
            if frame_truth is not None and frame_truth.skeleton is not None and len(frame_truth.skeleton):
                yield frame, frame_truth


def _skeleton_rows(truth: GroundTruth) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skeleton rows to score (not ignored, with a box) → (skeleton rows, their ids, their boxes)."""
    box_of = {int(i): (b, ignored) for i, b, ignored in zip(truth.tracks.ids, truth.tracks.boxes, truth.ignore)}
    rows = [r for r, i in enumerate(truth.skeleton.track_ids) if int(i) in box_of and not box_of[int(i)][1]]
    rows = np.array(rows, np.int64)
    ids = truth.skeleton.track_ids[rows]
    boxes = np.array([box_of[int(i)][0] for i in ids]).reshape(-1, 4)
    return rows, ids, boxes


def evaluate_skeleton(module: AnalysisModule, source: str | os.PathLike, images: str | None = None,
                      progress: bool = True, annotations: str | os.PathLike | None = None) -> dict:
    """PCKh@0.5 per joint group and mean, and mean pixel offset, of a skeleton module on ``source``: a recording
    with gt skeletons, a recording with ``annotations`` (annotation database or file made for it), or a COCO-style
    keypoint JSON with images."""
    source = check_input_file(source, "recording or keypoint file")
    if annotations is not None and source.suffix.lower() == ".json":
        raise DettaError(f"{source}: --annotations needs the recording they were made for, not a keypoint file")
    accumulator = SkeletonAccumulator()
    people = skipped = frames = 0
    labelled = _annotated_frames(source, annotations, progress) if annotations is not None else _skeleton_frames(source, images, progress)
    for frame, truth in labelled:
        rows, ids, boxes = _skeleton_rows(truth)
        if len(rows) == 0:
            continue
        frames += 1
        skeleton = module.analyze(frame, _tracks(ids, boxes))
        row_of = {int(i): k for k, i in enumerate(skeleton.track_ids)}
        predicted = np.full((len(ids), len(JOINT_NAMES), 2), np.nan)
        found = np.zeros(len(ids), bool)
        for k, track_id in enumerate(ids):
            if int(track_id) in row_of:
                predicted[k] = skeleton.joints_px[row_of[int(track_id)]]
                found[k] = True
        people += len(ids)
        skipped += int((~found).sum())
        accumulator.add(predicted, np.repeat(found[:, None], len(JOINT_NAMES), axis=1), truth.skeleton.joints_px[rows],
                        truth.skeleton.visible[rows], truth.head_size_px[rows] if truth.head_size_px is not None
                        else np.full(len(rows), np.nan))
    if frames == 0:
        raise DettaError(f"{source}: no annotated skeletons to score")
    return {**accumulator.result(), "people": people, "skipped": skipped, "frames": frames, "source": str(source),
            **({"annotations": str(annotations)} if annotations is not None else {})}
