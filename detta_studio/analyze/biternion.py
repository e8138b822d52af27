"""BiternionNet (Beyer, Hermans, Leibe, GCPR 2015): head orientation as a biternion, the unit vector
``(cos θ, sin θ)`` of the angle, so the net regresses a continuous angle without a wrap-around discontinuity.

Two architectures, both taking float32 RGB crops (N, 3, H, W) scaled to [0, 1] and returning (N, 3) =
``(cos θ, sin θ, κ)`` with θ the head yaw in the project's convention (types.py) and κ >= 0 a von Mises
concentration used as confidence:

* ``gcpr15``: the paper's net for 46×46 head crops: conv 3×3 24-24 / pool / 48-48 / pool / 64-64 (each conv with
  batch norm and ReLU), dropout 0.2, FC 512, dropout 0.5, FC 2, normalised to unit length. It has no κ (it is 1).
* ``fcn``: the fully convolutional variant of the DetTA ROS repository (its ``v2_head_80_50`` model) for 50×80
  (height × width) head-and-shoulder crops: padded 3×3 convs 16-32 / pool / 32-64 / pool / 64-96 / pool, two
  valid 3×3 convs 96-128, max-pool (1, 5), a 1×1 conv to 3 channels: a biternion and a raw κ per position, squashed
  by ``κ = 8 · sigmoid(ln 7 / 4 · (k − 4))`` into (0, 8), both averaged over positions.

Losses on biternions (``Δ`` = angle between prediction and truth): cosine ``1 − cos Δ``; von Mises
``1 − exp(κ (cos Δ − 1))`` with a fixed κ; and, for the ``fcn`` net's κ output, the von Mises negative
log-likelihood ``−κ cos Δ + log I0(κ)`` with Δ held fixed, so κ learns how concentrated the errors are.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

MAX_KAPPA = 8.0


def _conv_bn_relu(channels_in: int, channels_out: int, padding: int = 0) -> list[nn.Module]:
    return [nn.Conv2d(channels_in, channels_out, 3, padding=padding, bias=False), nn.BatchNorm2d(channels_out), nn.ReLU()]


class Gcpr15Net(nn.Module):
    """The GCPR'15 BiternionNet for 46×46 crops; output (N, 3) = (cos, sin, κ = 1)."""

    input_hw = (46, 46)

    def __init__(self) -> None:
        super().__init__()
        self.features = nn.Sequential(
            *_conv_bn_relu(3, 24), *_conv_bn_relu(24, 24), nn.MaxPool2d(2, ceil_mode=True),  # 46 → 44 → 42 → 21
            *_conv_bn_relu(24, 48), *_conv_bn_relu(48, 48), nn.MaxPool2d(2, ceil_mode=True),  # → 19 → 17 → 9
            *_conv_bn_relu(48, 64), *_conv_bn_relu(64, 64),  # → 7 → 5
            nn.Dropout(0.2),
        )
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(64 * 5 * 5, 512), nn.ReLU(), nn.Dropout(0.5), nn.Linear(512, 2))
        nn.init.normal_(self.head[-1].weight, std=0.01)

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        biternion = F.normalize(self.head(self.features(crops)), dim=1, eps=1e-8)
        return torch.cat([biternion, torch.ones_like(biternion[:, :1])], dim=1)


class FcnNet(nn.Module):
    """The DetTA ROS fully convolutional BiternionNet (v2) for 50×80 crops; output (N, 3) = (cos, sin, κ)."""

    input_hw = (50, 80)

    def __init__(self) -> None:
        super().__init__()
        self.features = nn.Sequential(
            *_conv_bn_relu(3, 16, 1), *_conv_bn_relu(16, 32, 1), nn.MaxPool2d(2), nn.Dropout2d(0.2),  # 50x80 → 25x40
            *_conv_bn_relu(32, 32, 1), *_conv_bn_relu(32, 64, 1), nn.MaxPool2d(2), nn.Dropout2d(0.2),  # → 12x20
            *_conv_bn_relu(64, 64, 1), *_conv_bn_relu(64, 96, 1), nn.MaxPool2d(2), nn.Dropout2d(0.2),  # → 6x10
            *_conv_bn_relu(96, 96), *_conv_bn_relu(96, 128),  # → 4x8 → 2x6
            nn.MaxPool2d((1, 5)),  # → 2x1
            nn.Dropout(0.2),
            nn.Conv2d(128, 3, 1),
        )

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        raw = self.features(crops)  # (N, 3, h, w)
        biternion = F.normalize(F.normalize(raw[:, :2], dim=1, eps=1e-8).mean(dim=(2, 3)), dim=1, eps=1e-8)
        slope = math.log(MAX_KAPPA - 1) / (MAX_KAPPA / 2)
        kappa = (MAX_KAPPA * torch.sigmoid(slope * (raw[:, 2] - MAX_KAPPA / 2))).mean(dim=(1, 2))
        return torch.cat([biternion, kappa[:, None]], dim=1)


ARCHITECTURES: dict[str, type[nn.Module]] = {"gcpr15": Gcpr15Net, "fcn": FcnNet}
"""Architecture name → net class (each has ``input_hw``, the crop size (height, width) it takes)."""


def angle_to_biternion(angle_rad: np.ndarray | torch.Tensor) -> torch.Tensor:
    """(N,) radians → (N, 2) float32 ``(cos, sin)``."""
    angle = torch.as_tensor(angle_rad, dtype=torch.float32)
    return torch.stack([torch.cos(angle), torch.sin(angle)], dim=1)


def biternion_to_angle(biternion: np.ndarray) -> np.ndarray:
    """(N, 2) ``(cos, sin)`` (any length) → (N,) radians in (-pi, pi]."""
    biternion = np.asarray(biternion, dtype=np.float64)
    return np.arctan2(biternion[:, 1], biternion[:, 0])


def cosine_loss(predicted: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """Mean ``1 − cos Δ`` over (N, 2) unit biternions."""
    return (1.0 - (predicted * truth).sum(dim=1)).mean()


def von_mises_loss(predicted: torch.Tensor, truth: torch.Tensor, kappa: float = 1.0) -> torch.Tensor:
    """Mean ``1 − exp(κ (cos Δ − 1))`` over (N, 2) unit biternions, fixed κ (the paper's von Mises loss)."""
    return (1.0 - torch.exp(kappa * ((predicted * truth).sum(dim=1) - 1.0))).mean()


def kappa_nll(kappa: torch.Tensor, predicted: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """Mean von Mises negative log-likelihood ``−κ cos Δ + log I0(κ)`` of (N,) κ, with the angle error held fixed
    (gradients reach κ only). ``log I0(κ) = log(i0e(κ)) + κ`` for numerical stability."""
    cos_delta = (predicted * truth).sum(dim=1).detach()
    return (-kappa * cos_delta + torch.log(torch.special.i0e(kappa)) + kappa).mean()


ANGLE_LOSSES = {"vonmises": von_mises_loss, "cosine": cosine_loss}
"""Loss name → function(predicted (N, 2), truth (N, 2)) for the biternion."""
