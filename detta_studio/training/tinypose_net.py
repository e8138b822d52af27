"""The ``tinypose`` net in PyTorch: a small MobileNetV2-style encoder-decoder for 8 joints on a 128 × 128 crop.

Input (N, 128, 128, 3) float32 RGB in [0, 1] (channels last, as the crops are cut). Encoder: a stem of two stride-2 convolutions (the second depthwise) and
inverted-residual blocks (depthwise 3 × 3, ReLU, batch norm) down to 8 × 8 × 64; decoder: two nearest-neighbour
upsamplings with 1 × 1 lateral connections from the encoder (16 × 16, 32 × 32) and depthwise-separable convolutions,
then one 32 × 32 heatmap per joint. Joint positions are the soft-argmax of each heatmap (the softmax-weighted mean of
the cell centres, in input pixels), so the net is trained on positions directly and exports as one graph.
A linear layer on the pooled 8 × 8 and 32 × 32 features gives 8 joint-confidence logits and one pose-presence logit.

Outputs of :meth:`TinyPoseNet.forward`: ``joints`` (N, 8, 2) input px, ``confidence_logits`` (N, 8),
``presence_logit`` (N,), ``heatmap_logits`` (N, 8, 32, 32). The ONNX export (:func:`export_onnx`) keeps the first
three.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

INPUT_PX = 128
HEATMAP_PX = 32
JOINTS = 8
ONNX_OUTPUTS = ("joints", "confidence_logits", "presence_logit")


def _conv_bn(cin: int, cout: int, kernel: int, stride: int = 1, groups: int = 1, act: bool = True) -> nn.Sequential:
    layers = [nn.Conv2d(cin, cout, kernel, stride, kernel // 2, groups=groups, bias=False), nn.BatchNorm2d(cout)]
    return nn.Sequential(*layers, nn.ReLU(inplace=True)) if act else nn.Sequential(*layers)


class InvertedResidual(nn.Module):
    """MobileNetV2's block: 1 × 1 expansion (×``expand``), depthwise 3 × 3 (``stride``), linear 1 × 1 projection;
    a residual connection when shape is kept."""

    def __init__(self, cin: int, cout: int, stride: int, expand: int) -> None:
        super().__init__()
        hidden = cin * expand
        layers = [_conv_bn(cin, hidden, 1)] if expand != 1 else []
        layers += [_conv_bn(hidden, hidden, 3, stride, groups=hidden), _conv_bn(hidden, cout, 1, act=False)]
        self.block = nn.Sequential(*layers)
        self.residual = stride == 1 and cin == cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.block(x) if self.residual else self.block(x)


def _separable(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(_conv_bn(cin, cin, 3, groups=cin), _conv_bn(cin, cout, 1))


class TinyPoseNet(nn.Module):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__()
        self.stem = nn.Sequential(_conv_bn(3, 12, 3, 2), _conv_bn(12, 12, 3, 2, groups=12), _conv_bn(12, 24, 1),
                                  InvertedResidual(24, 24, 1, 2))  # 32 × 32
        self.down16 = nn.Sequential(InvertedResidual(24, 32, 2, 3), InvertedResidual(32, 32, 1, 3))
        self.down8 = nn.Sequential(InvertedResidual(32, 64, 2, 3), InvertedResidual(64, 64, 1, 3))
        self.lateral8 = _conv_bn(64, 32, 1)
        self.lateral16 = _conv_bn(32, 32, 1)
        self.lateral32 = _conv_bn(24, 32, 1)
        self.refine16 = _separable(32, 32)
        self.refine32 = _separable(32, 32)
        self.heatmaps = nn.Conv2d(32, JOINTS, 1)
        self.scores = nn.Linear(64 + 32, JOINTS + 1)
        cells = (torch.arange(HEATMAP_PX, dtype=torch.float32) + 0.5) * (INPUT_PX / HEATMAP_PX)
        self.register_buffer("cell_centres", cells, persistent=False)

    def forward(self, crops: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        x = (crops.permute(0, 3, 1, 2) - 0.5) * 4.0  # NHWC [0, 1] → NCHW, about zero mean, unit spread
        f32 = self.stem(x)
        f16 = self.down16(f32)
        f8 = self.down8(f16)
        up16 = self.refine16(F.interpolate(self.lateral8(f8), scale_factor=2.0, mode="nearest") + self.lateral16(f16))
        up32 = self.refine32(F.interpolate(up16, scale_factor=2.0, mode="nearest") + self.lateral32(f32))
        heatmap_logits = self.heatmaps(up32)  # (N, 8, 32, 32)
        weights = torch.softmax(heatmap_logits.flatten(2), dim=2).reshape(heatmap_logits.shape)
        x_px = (weights.sum(dim=2) * self.cell_centres).sum(dim=2)  # (N, 8)
        y_px = (weights.sum(dim=3) * self.cell_centres).sum(dim=2)
        scores = self.scores(torch.cat([f8.mean(dim=(2, 3)), up32.mean(dim=(2, 3))], dim=1))
        return torch.stack([x_px, y_px], dim=2), scores[:, :JOINTS], scores[:, JOINTS], heatmap_logits


class _Exported(nn.Module):
    def __init__(self, net: TinyPoseNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, crops: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.net(crops)[:3]


def export_onnx(net: TinyPoseNet, out: str | Path | io.BytesIO) -> None:
    """One ONNX graph: input ``crops`` (N, 128, 128, 3) float32 in [0, 1], outputs :data:`ONNX_OUTPUTS`; N dynamic."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(_Exported(net).eval(), (torch.zeros(1, INPUT_PX, INPUT_PX, 3),), out, dynamo=False,
                          input_names=["crops"], output_names=list(ONNX_OUTPUTS),
                          dynamic_axes={name: {0: "n"} for name in ("crops", *ONNX_OUTPUTS)}, external_data=False)
