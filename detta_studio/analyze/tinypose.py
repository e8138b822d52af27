"""The 8-joint skeleton from ``tinypose``, a small net distilled here from the ``blazepose`` module, on ONNX Runtime.

The crops are the skeleton modules' own (a square 1.3× the box, black outside the box grown by 10 %;
:func:`mediapipe_pose.person_crops`), cut at 128 × 128 instead of 256 × 256, RGB in [0, 1]. All crops of a call go
through the net in one forward pass (or passes of ``max_batch``). The net (:mod:`training.tinypose_net`, about
15 M multiply-adds per crop against BlazePose's 700 MFLOP) gives our 8 joints directly (soft-argmax of 32 × 32
heatmaps), a confidence per joint and a pose-presence score; the output contract is ``blazepose``'s: a track whose
pose score is below ``min_presence`` is skipped ("no pose found in the crop"), a joint is ``visible`` where its
confidence is at least ``min_visibility``.

The shipped weights (``analyze/weights/tinypose.onnx``) were trained with ``detta train tinypose``; their data,
training and accuracy are in ``analyze/weights/TINYPOSE_MODEL_CARD.md``, the full report in ``tinypose.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.special import expit

from detta_studio.analyze import AnalysisCost, Timer
from detta_studio.analyze.crops import CropBatch
from detta_studio.analyze.mediapipe_pose import joints_to_skeleton, masked_crops, person_crops
from detta_studio.errors import DettaError
from detta_studio.types import JOINT_NAMES, Frame, Skeleton, Tracks

INPUT_PX = 128
SHIPPED_WEIGHTS = Path(__file__).resolve().parent / "weights" / "tinypose.onnx"
OUTPUTS = ("joints", "confidence_logits", "presence_logit")


@dataclass(frozen=True)
class TinyPoseConfig:
    """Options of the ``tinypose`` skeleton module (see the module docstring). ``weights``: an ``.onnx`` file from
    ``detta train tinypose`` (None: the shipped one; its training report is read from the ``.json`` beside it).
    ``threads``: ONNX Runtime intra-op threads (None: its default). ``max_batch``: crops per forward pass (None:
    all crops of a call in one). ``padding``, ``mask_margin``, ``min_crop_px``, ``min_visibility``: as the
    ``mediapipe`` module's. ``min_presence``: lowest pose score (0–1) for a pose to count as found."""

    weights: str | None = None
    threads: int | None = 1
    max_batch: int | None = None
    padding: float = 0.3
    mask_margin: float | None = 0.1
    min_presence: float = 0.5
    min_visibility: float = 0.5
    min_crop_px: float = 16.0


class TinyPoseSkeleton:
    """8 upper-body joints per track from the distilled net; see :mod:`detta_studio.analyze`."""

    attribute = "skeleton"
    name = "skeleton.tinypose"

    def __init__(self, config: TinyPoseConfig = TinyPoseConfig()) -> None:
        import onnxruntime

        self.config = config
        self.cost = AnalysisCost()
        self.last_skipped: dict[int, str] = {}
        self.weights_path = Path(config.weights) if config.weights else SHIPPED_WEIGHTS
        if not self.weights_path.is_file():
            raise DettaError(f"tinypose: {self.weights_path}: no such weights file")
        report = self.weights_path.with_suffix(".json")
        self.training: dict = json.loads(report.read_text()) if report.is_file() else {}
        """The training report (``config.files``: the recordings trained on; the evaluation refuses them)."""
        options = onnxruntime.SessionOptions()
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")  # no busy-waiting on shared cores
        if config.threads:
            options.intra_op_num_threads = config.threads
        try:
            self._session = onnxruntime.InferenceSession(str(self.weights_path), options, providers=["CPUExecutionProvider"])
        except Exception as error:  # noqa: BLE001 - onnxruntime raises its own exception types
            raise DettaError(f"tinypose: {self.weights_path}: not a loadable ONNX model ({error})") from None
        if [o.name for o in self._session.get_outputs()] != list(OUTPUTS):
            raise DettaError(f"tinypose: {self.weights_path}: outputs are not {', '.join(OUTPUTS)}")

    def predict_crops(self, crops: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K, 128, 128, 3) uint8 crops → (found (K,) bool, joints (K, 8, 2) crop px, confidence (K, 8) in [0, 1])."""
        if crops.shape[1:] != (INPUT_PX, INPUT_PX, 3):
            raise DettaError(f"tinypose: crops must be {INPUT_PX}x{INPUT_PX}x3, got {crops.shape[1:]}")
        if not len(crops):
            return np.zeros(0, bool), np.zeros((0, len(JOINT_NAMES), 2)), np.zeros((0, len(JOINT_NAMES)))
        inputs = crops.astype(np.float32) / 255.0
        step = self.config.max_batch or len(inputs)
        passes = [self._session.run(list(OUTPUTS), {"crops": inputs[start : start + step]})
                  for start in range(0, len(inputs), step)]
        joints, confidence_logits, presence_logit = (np.concatenate(parts) for parts in zip(*passes))
        found = expit(presence_logit.astype(np.float64)) >= self.config.min_presence
        return found, joints.astype(np.float64), expit(confidence_logits.astype(np.float64))

    def crops(self, frame: Frame, tracks: Tracks) -> CropBatch:
        """The crops this module cuts for ``tracks`` (one batched call; the ``mediapipe`` module's regions at 128 px)."""
        return person_crops(frame, tracks, self.config.padding, INPUT_PX, self.config.min_crop_px)

    def analyze(self, frame: Frame, tracks: Tracks) -> Skeleton:
        """Joints of the given tracks in image pixels; tracks without a crop or a present pose are in last_skipped."""
        with Timer() as timer:
            batch = self.crops(frame, tracks)
            found, joints, confidence = self.predict_crops(masked_crops(frame, tracks, batch, self.config.mask_margin))
            result, self.last_skipped = joints_to_skeleton(tracks, batch, found, joints, confidence,
                                                           self.config.min_visibility)
        self.cost.add(timer.seconds, len(batch))
        return result
