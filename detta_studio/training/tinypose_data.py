"""Training samples of the ``tinypose`` net: crops cut as the skeleton modules cut them, with targets from the
scene's ground truth and from the teacher (the ``blazepose`` module in float32).

For each frame of each recording (frames below ``before_frame`` only) and each person in it:

* recordings with ground-truth skeletons (the synthetic scenes): the people the skeleton evaluation scores there
  (skeleton rows with a box, not ignored); targets are the ground truth: joints where visible (weight 1, no position
  target for occluded ones), confidence = visible, pose present when at least :data:`MIN_TRUTH_JOINTS_FOR_POSE`
  joints are visible;
* recordings without (PETS09-S2L1 with its gt boxes): people not ignored and at least :data:`MIN_VISIBLE_SHARE`
  visible; targets are the teacher's (the ``blazepose`` module run on exactly its own crops, ``analyze`` on the
  ground-truth boxes, with its second pass): joints weighted by its confidence, its confidences as soft targets,
  "pose found" as presence.

Each sample is stored as a :data:`STORE_PX` crop of a square :data:`STORE_MARGIN` times the module's crop region
(same centre), black outside the box grown by the module's mask margin, so that training can shift and scale the
module's 128 px view inside it; at identity the central 128 px are the module's crop pixel for pixel scale.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from detta_studio.analyze.crops import black_outside, clip_boxes, extract_crops, padded_square
from detta_studio.analyze.tinypose import INPUT_PX, TinyPoseConfig
from detta_studio.errors import DettaError
from detta_studio.progress import progress as progress_bar
from detta_studio.recording.reader import Recording
from detta_studio.types import JOINT_NAMES, Tracks, TrackState

STORE_MARGIN = 1.25
STORE_PX = int(round(INPUT_PX * STORE_MARGIN))  # 160
MIN_VISIBLE_SHARE = 0.5
MIN_TRUTH_JOINTS_FOR_POSE = 3


@dataclass
class TinyPoseSamples:
    """N training samples. ``crops`` (N, 160, 160, 3) uint8; ``joints`` (N, 8, 2) px in the stored crop;
    ``joint_weight`` (N, 8) ≥ 0 (0: no target); ``confidence`` (N, 8) targets in [0, 1] with ``confidence_weight``
    (N, 8); ``presence`` (N,) in {0, 1}; ``recording`` (N,) index into ``recordings``; ``frame``, ``track_id`` (N,)."""

    crops: np.ndarray
    joints: np.ndarray
    joint_weight: np.ndarray
    confidence: np.ndarray
    confidence_weight: np.ndarray
    presence: np.ndarray
    recording: np.ndarray
    frame: np.ndarray
    track_id: np.ndarray
    recordings: list[str]

    def __len__(self) -> int:
        return len(self.presence)

    def save(self, path: str | Path) -> None:
        """Writes the samples to an ``.npz`` file (atomically)."""
        from detta_studio.files import atomic_output

        with atomic_output(path) as temporary:
            with open(temporary, "wb") as stream:
                np.savez(stream, **{f.name: np.asarray(getattr(self, f.name)) for f in fields(self)})

    @classmethod
    def load(cls, path: str | Path) -> TinyPoseSamples:
        with np.load(path, allow_pickle=False) as data:
            values = {f.name: data[f.name] for f in fields(cls)}
        values["recordings"] = [str(r) for r in values["recordings"]]
        return cls(**values)


def _stored_crops(frame_rgb: np.ndarray, boxes: np.ndarray, config: TinyPoseConfig):
    """The stored crops of ``boxes`` (see the module docstring) as a CropBatch, masked."""
    height, width = frame_rgb.shape[:2]
    inside = clip_boxes(boxes, width, height)
    region = padded_square(inside, config.padding)
    side = region[:, 2] * STORE_MARGIN
    centre = region[:, :2] + region[:, 2:] / 2
    outer = np.column_stack([centre - side[:, None] / 2, side, side])
    batch = extract_crops(frame_rgb, outer, (STORE_PX, STORE_PX), config.min_crop_px, clip=False, boxes=boxes)
    return batch, black_outside(batch, inside, config.mask_margin) if config.mask_margin is not None else batch.crops


def _people(truth, has_skeleton: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(ids, boxes, skeleton rows or None) of the people to sample in one frame's ground truth."""
    if has_skeleton:
        if truth.skeleton is None or not len(truth.skeleton):
            return np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0, np.int64)
        box_of = {int(i): (b, ignored) for i, b, ignored in zip(truth.tracks.ids, truth.tracks.boxes, truth.ignore)}
        rows = np.array([r for r, i in enumerate(truth.skeleton.track_ids)
                         if int(i) in box_of and not box_of[int(i)][1]], np.int64)
        ids = truth.skeleton.track_ids[rows]
        return ids, np.array([box_of[int(i)][0] for i in ids]).reshape(-1, 4), rows
    keep = ~truth.ignore & (truth.visibility >= MIN_VISIBLE_SHARE)
    return truth.tracks.ids[keep], truth.tracks.boxes[keep], None


def teacher_samples(recordings: list[str | Path], before_frame: int | None, config: TinyPoseConfig = TinyPoseConfig(),
                    progress: bool = True) -> TinyPoseSamples:
    """Samples from every frame below ``before_frame`` (None: all) of ``recordings``; see the module docstring."""
    teacher = None
    parts: dict[str, list] = {name: [] for name in ("crops", "joints", "joint_weight", "confidence",
                                                    "confidence_weight", "presence", "recording", "frame", "track_id")}
    n_joints = len(JOINT_NAMES)
    for index, path in enumerate(recordings):
        with Recording(path) as recording:
            truth_by_frame = recording.ground_truth()
            if not truth_by_frame:
                raise DettaError(f"{path}: no ground-truth boxes (/detta/gt/tracks) to sample people from")
            has_skeleton = any(t.skeleton is not None for t in truth_by_frame.values())
            if not has_skeleton and teacher is None:
                from detta_studio.analyze.blazepose import BlazePoseConfig, BlazePoseSkeleton

                # float32, as the shipped weights' teacher ran (the module's default is bfloat16 where the CPU has it)
                teacher = BlazePoseSkeleton(BlazePoseConfig(precision="f32"))
            stop = min(len(recording), before_frame) if before_frame is not None else None
            for frame in progress_bar(recording.frames(0, stop, depth=False), desc=f"teacher {Path(path).name}",
                                      total=stop or len(recording), enabled=progress):
                truth = truth_by_frame.get(frame.index)
                if truth is None:
                    continue
                ids, boxes, skeleton_rows = _people(truth, has_skeleton)
                if not len(ids):
                    continue
                tracks = Tracks(ids, boxes, np.zeros(len(ids), np.int64), np.full(len(ids), TrackState.CONFIRMED, np.int8))
                batch, crops = _stored_crops(frame.rgb, boxes, config)
                if not len(batch):
                    continue
                if has_skeleton:
                    truth_rows = skeleton_rows[batch.rows]
                    visible = truth.skeleton.visible[truth_rows]
                    joints_px = truth.skeleton.joints_px[truth_rows]
                    confidence, present = visible.astype(float), visible.sum(axis=1) >= MIN_TRUTH_JOINTS_FOR_POSE
                    joint_weight = visible.astype(float)
                else:
                    taught = teacher.analyze(frame, tracks)
                    row_of = {int(i): k for k, i in enumerate(taught.track_ids)}
                    teacher_rows = [row_of.get(int(ids[row]), -1) for row in batch.rows]
                    present = np.array([r >= 0 for r in teacher_rows], bool)
                    joints_px = np.where(present[:, None, None], taught.joints_px[teacher_rows] if len(taught) else 0.0, 0.0)
                    confidence = np.where(present[:, None], taught.confidence[teacher_rows] if len(taught) else 0.0, 0.0)
                    joint_weight = np.where(present[:, None], np.clip(confidence, 0.1, 1.0), 0.0)
                joints = (joints_px - batch.origin_px[:, None]) / batch.scale[:, None]
                confidence_weight = np.where(present[:, None] | has_skeleton, 1.0, 0.0) * np.ones(n_joints)
                for k, row in enumerate(batch.rows):
                    for name, value in (("crops", crops[k]), ("joints", joints[k]), ("joint_weight", joint_weight[k]),
                                        ("confidence", confidence[k]), ("confidence_weight", confidence_weight[k]),
                                        ("presence", float(present[k])), ("recording", index), ("frame", frame.index),
                                        ("track_id", int(ids[row]))):
                        parts[name].append(value)
    if not parts["crops"]:
        raise DettaError(f"{', '.join(map(str, recordings))}: no person to train on")
    dtypes = {"crops": np.uint8, "recording": np.int64, "frame": np.int64, "track_id": np.int64}
    arrays = {name: np.asarray(values, dtypes.get(name, np.float32)) for name, values in parts.items()}
    return TinyPoseSamples(**arrays, recordings=[str(Path(p).resolve()) for p in recordings])
