"""The paper's skeleton net (Rafi, Leibe, Gall, Kostrikov, BMVC 2016, as used by DetTA): GoogLeNet's first 17
layers, fully convolutional, with a transposed convolution and a sigmoid giving one heatmap per joint.

Layers (Szegedy et al. 2015; counting layers with weights, an inception module being 2 deep): conv1 7×7/2 (64),
max-pool 3×3/2, conv2 1×1 (64) + 3×3 (192), max-pool, inception 3a, 3b, max-pool, inception 4a–4e: 3 + 7 × 2 = 17,
output stride 16 with 832 channels. Batch norm follows every convolution (the original used local response
normalisation; batch norm makes training from scratch on few annotations workable). The decoder is one
``ConvTranspose2d(832, 8, 8, stride=4, padding=2)``, so heatmaps have stride 4 (64×64 for a 256×256 crop),
then a sigmoid. Trained with binary cross-entropy against Gaussian targets (``detta train skeleton``).

No weights ship with the package: train them on annotations with ``detta train skeleton``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from detta_studio.analyze import AnalysisCost, Timer
from detta_studio.analyze.checkpoint import load_checkpoint
from detta_studio.analyze.crops import CropBatch, clip_boxes, extract_crops, padded_square
from detta_studio.analyze.head import crops_to_input
from detta_studio.errors import DettaError
from detta_studio.types import JOINT_NAMES, Frame, Skeleton, Tracks

WEIGHTS_FORMAT = "detta-googlenet-skeleton-1"
HEATMAP_STRIDE = 4


def _conv(channels_in: int, channels_out: int, kernel: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(channels_in, channels_out, kernel, stride, kernel // 2, bias=False),
                         nn.BatchNorm2d(channels_out), nn.ReLU(inplace=True))


class Inception(nn.Module):
    """GoogLeNet's inception module: 1×1 | 1×1→3×3 | 1×1→5×5 | 3×3 max-pool→1×1, concatenated."""

    def __init__(self, channels_in: int, c1: int, c3_reduce: int, c3: int, c5_reduce: int, c5: int, pool: int) -> None:
        super().__init__()
        self.branch1 = _conv(channels_in, c1, 1)
        self.branch3 = nn.Sequential(_conv(channels_in, c3_reduce, 1), _conv(c3_reduce, c3, 3))
        self.branch5 = nn.Sequential(_conv(channels_in, c5_reduce, 1), _conv(c5_reduce, c5, 5))
        self.branch_pool = nn.Sequential(nn.MaxPool2d(3, 1, 1), _conv(channels_in, pool, 1))
        self.channels_out = c1 + c3 + c5 + pool

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.branch1(x), self.branch3(x), self.branch5(x), self.branch_pool(x)], dim=1)


class GoogLeNet17(nn.Module):
    """(N, 3, S, S) float32 RGB in [0, 1] → (N, 8, S/4, S/4) joint heatmaps in (0, 1). S divisible by 16."""

    def __init__(self, joints: int = len(JOINT_NAMES)) -> None:
        super().__init__()
        self.features = nn.Sequential(
            _conv(3, 64, 7, 2), nn.MaxPool2d(3, 2, 1),
            _conv(64, 64, 1), _conv(64, 192, 3), nn.MaxPool2d(3, 2, 1),
            Inception(192, 64, 96, 128, 16, 32, 32),  # 3a → 256
            Inception(256, 128, 128, 192, 32, 96, 64),  # 3b → 480
            nn.MaxPool2d(3, 2, 1),
            Inception(480, 192, 96, 208, 16, 48, 64),  # 4a → 512
            Inception(512, 160, 112, 224, 24, 64, 64),  # 4b → 512
            Inception(512, 128, 128, 256, 24, 64, 64),  # 4c → 512
            Inception(512, 112, 144, 288, 32, 64, 64),  # 4d → 528
            Inception(528, 256, 160, 320, 32, 128, 128),  # 4e → 832
        )
        self.decoder = nn.ConvTranspose2d(832, joints, 8, stride=HEATMAP_STRIDE, padding=2)

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.decoder(self.features(crops)))


def heatmap_peaks(heatmaps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, J, h, w) heatmaps → (peaks (K, J, 2) in crop pixels, peak values (K, J)).

    The peak is the arg-max moved a quarter pixel towards the higher neighbour (the usual sub-pixel step); heatmap
    pixel i covers crop pixels [4i, 4i + 4), so its centre is at crop coordinate 4 (i + 0.5)."""
    count, joints, height, width = heatmaps.shape
    flat = heatmaps.reshape(count, joints, -1)
    best = flat.argmax(axis=2)
    y, x = np.divmod(best, width)
    values = np.take_along_axis(flat, best[..., None], axis=2)[..., 0]
    k, j = np.meshgrid(np.arange(count), np.arange(joints), indexing="ij")
    dx = heatmaps[k, j, y, np.minimum(x + 1, width - 1)] - heatmaps[k, j, y, np.maximum(x - 1, 0)]
    dy = heatmaps[k, j, np.minimum(y + 1, height - 1), x] - heatmaps[k, j, np.maximum(y - 1, 0), x]
    peaks = np.stack([x + 0.25 * np.sign(dx), y + 0.25 * np.sign(dy)], axis=-1)
    return (peaks + 0.5) * HEATMAP_STRIDE, values


@dataclass(frozen=True)
class GoogLeNetConfig:
    """Options of the ``googlenet`` skeleton module. ``weights``: a file from ``detta train skeleton`` (required
    unless ``untrained``, which uses random weights, for timing only). ``min_confidence``: joints with a lower
    heatmap peak are not ``visible``. ``threads``: torch intra-op threads when set (process-wide)."""

    weights: str | None = None
    untrained: bool = False
    input_px: int = 256
    padding: float = 0.2
    min_confidence: float = 0.3
    min_crop_px: float = 16.0
    threads: int | None = None





class GoogLeNetSkeleton:
    """8 upper-body joints per track from the GoogLeNet-17 heatmap net; see :mod:`detta_studio.analyze`."""

    attribute = "skeleton"
    name = "skeleton.googlenet"

    def __init__(self, config: GoogLeNetConfig = GoogLeNetConfig()) -> None:
        self.net = GoogLeNet17()
        input_px, padding = config.input_px, config.padding
        self.training: dict = {}
        if config.weights:
            checkpoint = load_checkpoint(config.weights, WEIGHTS_FORMAT, "detta train skeleton")
            self.net.load_state_dict(checkpoint["state_dict"])
            input_px, padding = int(checkpoint["input_px"]), float(checkpoint["padding"])
            self.training = checkpoint.get("training", {})
        elif not config.untrained:
            raise DettaError("googlenet: needs weights from `detta train skeleton` (option weights), none ship")
        if input_px % 16:
            raise DettaError(f"googlenet: input_px {input_px} is not a multiple of 16")
        if config.threads:
            torch.set_num_threads(config.threads)
        self.net.eval()
        self.config = config
        self.input_px, self.padding = input_px, padding
        self.cost = AnalysisCost()
        self.last_skipped: dict[int, str] = {}

    def predict_crops(self, crops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, S, S, 3) uint8 crops → (joints (K, 8, 2) crop px, confidence (K, 8)), one forward pass."""
        if len(crops) == 0:
            return np.zeros((0, len(JOINT_NAMES), 2)), np.zeros((0, len(JOINT_NAMES)))
        with torch.inference_mode():
            heatmaps = self.net(torch.from_numpy(crops_to_input(crops))).numpy()
        return heatmap_peaks(heatmaps)

    def crops(self, frame: Frame, tracks: Tracks) -> CropBatch:
        """The crops this module cuts for ``tracks`` (one batched call)."""
        inside = clip_boxes(tracks.boxes, frame.width, frame.height)
        return extract_crops(frame.rgb, padded_square(inside, self.padding), (self.input_px, self.input_px),
                             self.config.min_crop_px, clip=False, boxes=tracks.boxes)

    def analyze(self, frame: Frame, tracks: Tracks) -> Skeleton:
        """Joints of the given tracks in image pixels; tracks without a usable crop are in last_skipped."""
        with Timer() as timer:
            batch = self.crops(frame, tracks)
            joints_crop, confidence = self.predict_crops(batch.crops)
            self.last_skipped = {int(tracks.ids[row]): reason for row, reason in batch.skipped.items()}
            result = Skeleton(tracks.ids[batch.rows], batch.to_image(joints_crop), confidence,
                              confidence >= self.config.min_confidence) if len(batch) else Skeleton.empty()
        self.cost.add(timer.seconds, len(batch))
        return result
