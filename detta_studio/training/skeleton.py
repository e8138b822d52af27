"""Training the GoogLeNet-17 heatmap net (:mod:`analyze.googlenet`) from COCO-style keypoint files.

Each annotated person (not ``iscrowd``, at least one of the 8 joints labelled) gives a square crop around their
box, padded like the module cuts it, jittered in scale (±15 %) and position (±8 % of the side) and flipped
left-right at random (the left/right joints swap). Targets are Gaussian heatmaps (σ = 1.5 heatmap pixels) at the
labelled joints; unlabelled joints do not enter the loss (binary cross-entropy, mean over labelled joints).
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import asdict, dataclass

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from detta_studio.analyze.crops import clip_boxes, extract_crops, padded_square
from detta_studio.analyze.googlenet import HEATMAP_STRIDE, WEIGHTS_FORMAT, GoogLeNet17, heatmap_peaks
from detta_studio.analyze.head import crops_to_input
from detta_studio.errors import DettaError
from detta_studio.metrics import SkeletonAccumulator
from detta_studio.progress import progress as progress_bar
from detta_studio.recording.coco_keypoints import read_keypoint_file
from detta_studio.types import JOINT_NAMES

FLIPPED_JOINTS = [JOINT_NAMES.index(n.replace("left", "@").replace("right", "left").replace("@", "right")) for n in JOINT_NAMES]
"""For each joint, the joint it becomes in a mirrored image."""
HEATMAP_SIGMA = 1.5


@dataclass(frozen=True)
class SkeletonTrainConfig:
    """A training run. ``files``: COCO keypoint JSONs; ``images``: the folder their ``file_name`` entries are relative
    to (None = found next to each file). ``val_files``: scored with PCKh after training (never trained on)."""

    files: tuple[str, ...]
    images: str | None = None
    val_files: tuple[str, ...] = ()
    input_px: int = 256
    padding: float = 0.2
    epochs: int = 20
    batch_size: int = 8
    learning_rate: float = 1e-3
    seed: int = 0
    threads: int = 2


@dataclass
class PersonSamples:
    """People to train on: ``images`` (one RGB array per image), ``image_rows`` (P,), ``boxes`` (P, 4) px,
    ``joints`` (P, 8, 2) px, ``labelled`` (P, 8) bool, ``head_size`` (P,) px."""

    images: list[np.ndarray]
    image_rows: np.ndarray
    boxes: np.ndarray
    joints: np.ndarray
    labelled: np.ndarray
    head_size: np.ndarray


def load_people(files: tuple[str, ...], images: str | None) -> PersonSamples:
    """Reads the keypoint files and their images (raises DettaError for a missing image)."""
    pictures, rows, boxes, joints, labelled, head = [], [], [], [], [], []
    for file in files:
        for entry in read_keypoint_file(file, images):
            truth = entry.truth
            keep = ~truth.ignore & truth.skeleton.visible.any(axis=1) & (truth.tracks.boxes[:, 2:] > 0).all(axis=1)
            if not keep.any():
                continue
            bgr = cv2.imread(str(entry.path), cv2.IMREAD_COLOR)
            if bgr is None:
                raise DettaError(f"{file}: image {entry.path} is missing or unreadable")
            pictures.append(np.ascontiguousarray(bgr[:, :, ::-1]))
            rows.append(np.full(int(keep.sum()), len(pictures) - 1))
            boxes.append(truth.tracks.boxes[keep])
            joints.append(truth.skeleton.joints_px[keep])
            labelled.append(truth.skeleton.visible[keep])
            head.append(truth.head_size_px[keep])
    if not pictures:
        raise DettaError(f"{', '.join(files)}: no annotated person with any of the 8 joints")
    return PersonSamples(pictures, np.concatenate(rows), np.concatenate(boxes), np.concatenate(joints),
                         np.concatenate(labelled), np.concatenate(head))


def _targets(joints_crop: np.ndarray, labelled: np.ndarray, size: int) -> np.ndarray:
    """(B, 8, 2) crop px → (B, 8, size/4, size/4) Gaussian heatmaps (zero for unlabelled joints)."""
    side = size // HEATMAP_STRIDE
    centres = joints_crop / HEATMAP_STRIDE - 0.5  # heatmap pixel coordinates
    grid = np.arange(side)
    gx = np.exp(-((grid[None, None, :] - centres[..., 0:1]) ** 2) / (2 * HEATMAP_SIGMA**2))
    gy = np.exp(-((grid[None, None, :] - centres[..., 1:2]) ** 2) / (2 * HEATMAP_SIGMA**2))
    return (gy[..., :, None] * gx[..., None, :] * labelled[..., None, None]).astype(np.float32)


def _crops(people: PersonSamples, rows: np.ndarray, config: SkeletonTrainConfig, rng: np.random.Generator | None):
    """Crops (B, S, S, 3), joints in crop px (B, 8, 2) and labelled (B, 8) for ``rows``; jittered and flipped when
    ``rng`` is given."""
    size = config.input_px
    crops = np.zeros((len(rows), size, size, 3), np.uint8)
    joints = np.zeros((len(rows), len(JOINT_NAMES), 2))
    labelled = people.labelled[rows].copy()
    for image_row in np.unique(people.image_rows[rows]):  # one crop batch per image
        members = np.flatnonzero(people.image_rows[rows] == image_row)
        image = people.images[image_row]
        boxes = clip_boxes(people.boxes[rows[members]], image.shape[1], image.shape[0])
        regions = padded_square(boxes, config.padding)
        if rng is not None:
            scale = rng.uniform(0.85, 1.15, len(members))
            shift = rng.uniform(-0.08, 0.08, (len(members), 2)) * regions[:, 2:3]
            centre = regions[:, :2] + regions[:, 2:] / 2 + shift
            side = regions[:, 2] * scale
            regions = np.column_stack([centre - side[:, None] / 2, side, side])
        batch = extract_crops(image, regions, (size, size), min_side_px=0, clip=False)
        crops[members[batch.rows]] = batch.crops
        joints[members[batch.rows]] = (people.joints[rows[members[batch.rows]]] - batch.origin_px[:, None]) / batch.scale[:, None]
    if rng is not None:
        flip = rng.random(len(rows)) < 0.5
        crops[flip] = crops[flip, :, ::-1]
        joints[flip, :, 0] = size - joints[flip, :, 0]
        joints[flip] = joints[flip][:, FLIPPED_JOINTS]
        labelled[flip] = labelled[flip][:, FLIPPED_JOINTS]
    return crops, joints, labelled


def score_pckh(net: GoogLeNet17, people: PersonSamples, config: SkeletonTrainConfig) -> dict:
    """PCKh@0.5 (per group, mean) and offset of the net on ``people`` (crops exactly as the module cuts them)."""
    net.eval()
    accumulator = SkeletonAccumulator()
    for start in range(0, len(people.boxes), 16):
        rows = np.arange(start, min(start + 16, len(people.boxes)))
        crops, _, _ = _crops(people, rows, config, None)
        with torch.inference_mode():
            peaks, _ = heatmap_peaks(net(torch.from_numpy(crops_to_input(crops))).numpy())
        for image_row in np.unique(people.image_rows[rows]):
            members = rows[people.image_rows[rows] == image_row]
            image = people.images[image_row]
            regions = padded_square(clip_boxes(people.boxes[members], image.shape[1], image.shape[0]), config.padding)
            predicted = regions[:, None, :2] + peaks[members - start] * (regions[:, None, 2:] / config.input_px)
            accumulator.add(predicted, np.ones(predicted.shape[:2], bool), people.joints[members], people.labelled[members],
                            people.head_size[members])
    return accumulator.result()


def train_skeleton(config: SkeletonTrainConfig, progress: bool = True) -> tuple[dict, dict]:
    """Trains GoogLeNet-17 on the keypoint files. Returns (checkpoint for ``torch.save``, report with the loss per
    epoch, PCKh on the training people and, when given, on ``val_files``)."""
    if config.input_px % 16:
        raise DettaError(f"--input-px {config.input_px} is not a multiple of 16")
    started = time.perf_counter()
    torch.manual_seed(config.seed)
    torch.set_num_threads(max(1, config.threads))
    rng = np.random.default_rng(config.seed)
    people = load_people(config.files, config.images)
    net = GoogLeNet17()
    optimiser = torch.optim.Adam(net.parameters(), lr=config.learning_rate)
    steps = int(np.ceil(len(people.boxes) / config.batch_size))
    history = []
    with progress_bar(desc="train skeleton", total=steps * config.epochs, unit="batch", enabled=progress) as bar:
        for epoch in range(config.epochs):
            net.train()
            order = rng.permutation(len(people.boxes))
            losses = []
            for start in range(0, len(order), config.batch_size):
                rows = order[start : start + config.batch_size]
                crops, joints, labelled = _crops(people, rows, config, rng)
                target = torch.from_numpy(_targets(joints, labelled, config.input_px))
                heatmaps = net(torch.from_numpy(crops_to_input(crops)))
                weight = torch.from_numpy(labelled.astype(np.float32))[..., None, None].expand_as(heatmaps)
                loss = F.binary_cross_entropy(heatmaps, target, weight=weight, reduction="sum") / weight.sum().clamp(min=1)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                losses.append(float(loss.detach()))
                bar.update()
            history.append(float(np.mean(losses)))
            bar.set_postfix(epoch=epoch + 1, loss=f"{history[-1]:.4f}")
    report = {
        "config": asdict(config),
        "people": int(len(people.boxes)),
        "loss_per_epoch": history,
        "train_pckh": score_pckh(net, people, config),
        "seconds": time.perf_counter() - started,
        "machine": f"{platform.machine()}, torch {torch.__version__}, {config.threads} threads",
    }
    if config.val_files:
        report["val_pckh"] = score_pckh(net, load_people(config.val_files, config.images), config)
    report = json.loads(json.dumps(report, default=float))  # plain Python types: the checkpoint loads weights-only
    checkpoint = {"format": WEIGHTS_FORMAT, "input_px": config.input_px, "padding": config.padding,
                  "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()}, "training": report}
    return checkpoint, report
