"""The 8-joint skeleton from mediapipe 0.10.21's bundled BlazePose (``model_complexity=1``, the only offline one).

Each track's crop is a square around its box (clipped to the image), padded by ``padding`` and resized to
``crop_px`` (small people are upscaled), with black where the square leaves the image and, by default, outside
the person's box grown by ``mask_margin`` (otherwise BlazePose often locks onto a neighbour the padded square also
holds: on TUD-Campus, masking raised the share of poses whose neck lies in the tracked box from about half to all,
and PCKh on the PoseTrack sample from 37 % to 53 %). BlazePose takes one person
per image, so the crops are cut in one batched call but run through the pose graph one by one (static-image mode:
crops of different people follow each other, so its between-frame tracking must not be used).

BlazePose's 33 landmarks map to the project's joints (types.JOINT_NAMES) as:

* **head** = the midpoint of the two ear landmarks (7, 8): the centre of the head at ear height, which is where the
  middle of a head box lies in frontal, profile and back views alike; its confidence is the highest visibility of
  nose and ears (the head is seen if any of them is);
* **neck** = the midpoint of the shoulders (11, 12), confidence the lower of the two;
* shoulders, elbows, wrists = landmarks 11/12, 13/14, 15/16 (the person's own left/right, as ours).

A joint is ``visible`` when its confidence (BlazePose's visibility) is at least ``min_visibility``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from detta_studio.analyze import AnalysisCost, Timer
from detta_studio.analyze.crops import CropBatch, black_outside, clip_boxes, extract_crops, padded_square
from detta_studio.quiet import native_stderr_silenced
from detta_studio.types import JOINT_NAMES, Frame, Skeleton, Tracks

LEFT_EAR, RIGHT_EAR, NOSE = 7, 8, 0
DIRECT_LANDMARKS = {"left_shoulder": 11, "right_shoulder": 12, "left_elbow": 13, "right_elbow": 14,
                    "left_wrist": 15, "right_wrist": 16}


@dataclass(frozen=True)
class MediapipeConfig:
    """Options of the ``mediapipe`` skeleton module (see the module docstring). ``min_crop_px``: tracks whose box
    inside the image is smaller on a side are skipped. ``min_detection_confidence``: BlazePose's person detector
    threshold. ``mask_margin``: black outside the box grown by this share of its size (None: no mask)."""

    padding: float = 0.3
    crop_px: int = 256
    min_detection_confidence: float = 0.3
    min_visibility: float = 0.5
    min_crop_px: float = 16.0
    mask_margin: float | None = 0.1


def landmarks_to_joints(landmarks_xy: np.ndarray, visibility: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """BlazePose landmarks (K, 33, 2) with visibility (K, 33) → our joints (K, 8, 2) and confidence (K, 8)."""
    joints = np.zeros((len(landmarks_xy), len(JOINT_NAMES), 2))
    confidence = np.zeros((len(landmarks_xy), len(JOINT_NAMES)))
    joints[:, 0] = (landmarks_xy[:, LEFT_EAR] + landmarks_xy[:, RIGHT_EAR]) / 2
    confidence[:, 0] = visibility[:, [NOSE, LEFT_EAR, RIGHT_EAR]].max(axis=1)
    shoulders = [DIRECT_LANDMARKS["left_shoulder"], DIRECT_LANDMARKS["right_shoulder"]]
    joints[:, 1] = landmarks_xy[:, shoulders].mean(axis=1)
    confidence[:, 1] = visibility[:, shoulders].min(axis=1)
    for name, landmark in DIRECT_LANDMARKS.items():
        joints[:, JOINT_NAMES.index(name)] = landmarks_xy[:, landmark]
        confidence[:, JOINT_NAMES.index(name)] = visibility[:, landmark]
    return joints, np.clip(confidence, 0.0, 1.0)


def person_crops(frame: Frame, tracks: Tracks, padding: float, crop_px: int, min_crop_px: float) -> CropBatch:
    """The BlazePose crops of ``tracks``: a square around each box clipped to the image, padded by ``padding``,
    resized to ``crop_px`` × ``crop_px`` (black where the square leaves the image); one batched call."""
    inside = clip_boxes(tracks.boxes, frame.width, frame.height)
    return extract_crops(frame.rgb, padded_square(inside, padding), (crop_px, crop_px), min_crop_px, clip=False,
                         boxes=tracks.boxes)


def masked_crops(frame: Frame, tracks: Tracks, batch: CropBatch, mask_margin: float | None) -> np.ndarray:
    """``batch.crops`` (K, S, S, 3) uint8 with black outside each person's box grown by ``mask_margin`` (None: as cut)."""
    if mask_margin is None or not len(batch):
        return batch.crops
    return black_outside(batch, clip_boxes(tracks.boxes, frame.width, frame.height), mask_margin)


def landmarks_to_skeleton(tracks: Tracks, batch: CropBatch, found: np.ndarray, landmarks: np.ndarray,
                          visibility: np.ndarray, min_visibility: float) -> tuple[Skeleton, dict[int, str]]:
    """BlazePose results on the crops of ``batch`` → (our Skeleton in image px, skipped track id → reason).

    ``found`` (K,) bool: a pose was found in crop k; ``landmarks`` (K, 33, 2) crop px; ``visibility`` (K, 33) in [0, 1].
    Joints are ``visible`` where their confidence is at least ``min_visibility``."""
    joints_crop, confidence = landmarks_to_joints(landmarks, visibility)
    return joints_to_skeleton(tracks, batch, found, joints_crop, confidence, min_visibility)


def joints_to_skeleton(tracks: Tracks, batch: CropBatch, found: np.ndarray, joints_crop: np.ndarray,
                       confidence: np.ndarray, min_visibility: float) -> tuple[Skeleton, dict[int, str]]:
    """Our 8 joints on the crops of ``batch`` → (Skeleton in image px, skipped track id → reason): the skeleton
    modules' common output contract. ``found`` (K,) bool: a pose was found in crop k (else the track is skipped,
    "no pose found in the crop"); ``joints_crop`` (K, 8, 2) crop px; ``confidence`` (K, 8) in [0, 1]. Joints are
    ``visible`` where their confidence is at least ``min_visibility``."""
    skipped = {int(tracks.ids[row]): reason for row, reason in batch.skipped.items()}
    skipped.update({int(tracks.ids[row]): "no pose found in the crop" for row in batch.rows[~found]})
    if not found.any():
        return Skeleton.empty(), skipped
    joints = batch.to_image(joints_crop[found], found)
    return Skeleton(tracks.ids[batch.rows[found]], joints, confidence[found], confidence[found] >= min_visibility), skipped


class MediapipeSkeleton:
    """8 upper-body joints per track from BlazePose; see :mod:`detta_studio.analyze`."""

    attribute = "skeleton"
    name = "skeleton.mediapipe"

    def __init__(self, config: MediapipeConfig = MediapipeConfig()) -> None:
        os.environ.setdefault("GLOG_minloglevel", "2")  # mediapipe's C++ start-up chatter
        from mediapipe.python.solutions import pose as mp_pose

        self.config = config
        self.cost = AnalysisCost()
        self.last_skipped: dict[int, str] = {}
        self._landmarks_started = False
        with native_stderr_silenced():  # the graph's start-up prints TFLite / absl lines from its own threads
            self._pose = mp_pose.Pose(static_image_mode=True, model_complexity=1,
                                      min_detection_confidence=config.min_detection_confidence)
            # One run on a blank image waits until every calculator has opened (and printed), still silenced;
            # it costs the first call's start-up, which the first real call would pay otherwise.
            self._pose.process(np.zeros((config.crop_px, config.crop_px, 3), np.uint8))

    def predict_crops(self, crops: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K, S, S, 3) uint8 crops → (found (K,) bool, landmarks (K, 33, 2) crop px, visibility (K, 33))."""
        found = np.zeros(len(crops), bool)
        landmarks = np.zeros((len(crops), 33, 2))
        visibility = np.zeros((len(crops), 33))
        for k, crop in enumerate(crops):  # BlazePose takes one person per image
            if self._landmarks_started:
                result = self._pose.process(crop)
            else:  # the first pose found opens the landmark calculators, which print a warning line then
                with native_stderr_silenced():
                    result = self._pose.process(crop)
                self._landmarks_started = result.pose_landmarks is not None
            if result.pose_landmarks is None:
                continue
            found[k] = True
            points = result.pose_landmarks.landmark
            landmarks[k] = [(p.x * crop.shape[1], p.y * crop.shape[0]) for p in points]
            visibility[k] = [p.visibility for p in points]
        return found, landmarks, visibility

    def crops(self, frame: Frame, tracks: Tracks) -> CropBatch:
        """The crops this module cuts for ``tracks`` (one batched call)."""
        return person_crops(frame, tracks, self.config.padding, self.config.crop_px, self.config.min_crop_px)

    def analyze(self, frame: Frame, tracks: Tracks) -> Skeleton:
        """Joints of the given tracks in image pixels; tracks without a crop or a found pose are in last_skipped."""
        with Timer() as timer:
            batch = self.crops(frame, tracks)
            found, landmarks, visibility = self.predict_crops(masked_crops(frame, tracks, batch, self.config.mask_margin))
            result, self.last_skipped = landmarks_to_skeleton(tracks, batch, found, landmarks, visibility,
                                                              self.config.min_visibility)
        self.cost.add(timer.seconds, len(batch))
        return result

    def close(self) -> None:
        self._pose.close()
