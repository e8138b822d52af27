"""Training the ``tinypose`` net (:mod:`training.tinypose_net`) by distillation from ``blazepose`` and the synthetic
scenes' ground truth (samples: :mod:`training.tinypose_data`).

Each step draws a batch of stored crops and makes the module's 128 px view of each with a random similarity
transform (scale ×0.8–1.2, shift ±8 % of the side, rotation ±8°; identity = the module's own crop), a left-right
flip half of the time (left and right joints swap), and colour jitter (brightness ×0.7–1.3, per-channel gain
×0.9–1.1, gamma 0.8–1.25; black stays black, like the mask). Joints that leave the view lose their position target.

Loss per sample, summed: smooth-L1 of the soft-argmax positions (heatmap cells, weighted by the joint weights) +
0.5 × the cross-entropy of each heatmap's softmax against a Gaussian (σ = 1 cell) at the target + 0.5 × binary
cross-entropy of the joint confidences against their targets + 0.5 × binary cross-entropy of pose presence.
AdamW with a one-cycle learning rate. A share of the people (``val_fraction``, whole tracks, seeded) is held out and
scored after training: mean position error against the targets (crop px at 128) and presence accuracy.
"""

from __future__ import annotations

import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from detta_studio.errors import DettaError
from detta_studio.progress import progress as progress_bar
from detta_studio.training.skeleton import FLIPPED_JOINTS
from detta_studio.training.tinypose_data import STORE_PX, TinyPoseSamples, teacher_samples
from detta_studio.training.tinypose_net import HEATMAP_PX, INPUT_PX, TinyPoseNet

TRAINING_SYNTHETIC_SEEDS = (1, 2, 3, 4, 5, 6)
"""Synthetic scenes of the default recipe (seed 0, the evaluation scene, is never among them)."""
PETS_BEFORE_FRAME = 500
"""PETS09-S2L1 frames from this one on are kept for testing (hand-annotated real-frame skeletons)."""
HEATMAP_SIGMA_CELLS = 1.0


@dataclass(frozen=True)
class TinyPoseTrainConfig:
    """A training run. ``recordings``: MCAP files with ground-truth boxes (and skeletons where they have them);
    frames from ``before_frame`` on are not used (None: all). ``label_cache``: folder for each recording's teacher
    samples (``<stem>-before<N>.npz``), reused when present. ``max_minutes``: stop after the step in which this much
    time has passed since the start (None: all epochs; the report's ``epochs_run`` counts a cut epoch); the one-cycle schedule is laid over ``epochs``."""

    recordings: tuple[str, ...]
    before_frame: int | None = PETS_BEFORE_FRAME
    label_cache: str | None = None
    epochs: int = 30
    batch_size: int = 64
    learning_rate: float = 3e-3
    weight_decay: float = 1e-4
    val_fraction: float = 0.1
    seed: int = 0
    threads: int = 2
    max_minutes: float | None = None


def default_tinypose_recordings(video: str | None = None, progress: bool = True) -> list[Path]:
    """The recordings of the shipped weights' recipe, imported / rendered into ``recordings/`` when missing:
    PETS09-S2L1 (:func:`training.head.pets_recording`) and the synthetic scenes of :data:`TRAINING_SYNTHETIC_SEEDS`."""
    from detta_studio.synthetic.sample import sample_recording
    from detta_studio.training.head import pets_recording

    return [pets_recording(video, progress)] + [sample_recording(seed=s, progress=progress) for s in TRAINING_SYNTHETIC_SEEDS]


def load_samples(config: TinyPoseTrainConfig, progress: bool = True) -> TinyPoseSamples:
    """The teacher samples of every recording of ``config``, from ``label_cache`` where there, else made (and cached)."""
    parts = []
    for path in config.recordings:
        cached = (Path(config.label_cache) / f"{Path(path).stem}-before{config.before_frame}.npz"
                  if config.label_cache else None)
        if cached is not None and cached.is_file():
            samples = TinyPoseSamples.load(cached)
            if samples.recordings != [str(Path(path).resolve())]:
                raise DettaError(f"{cached}: cached samples of {samples.recordings}, not of {path}; remove it")
        else:
            samples = teacher_samples([path], config.before_frame, progress=progress)
            if cached is not None:
                cached.parent.mkdir(parents=True, exist_ok=True)
                samples.save(cached)
        samples.recording[:] = len(parts)
        parts.append(samples)
    names = [f.name for f in TinyPoseSamples.__dataclass_fields__.values() if f.name != "recordings"]
    return TinyPoseSamples(**{n: np.concatenate([getattr(p, n) for p in parts]) for n in names},
                           recordings=[p.recordings[0] for p in parts])


def person_split(samples: TinyPoseSamples, val_fraction: float, seed: int) -> np.ndarray:
    """(N,) bool, True for samples of held-out people: ``val_fraction`` of each recording's tracks, seeded."""
    rng = np.random.default_rng(seed)
    held_out = np.zeros(len(samples), bool)
    for recording in np.unique(samples.recording):
        mine = samples.recording == recording
        ids = np.unique(samples.track_id[mine])
        chosen = rng.choice(ids, int(round(val_fraction * len(ids))), replace=False) if val_fraction > 0 else []
        held_out |= mine & np.isin(samples.track_id, chosen)
    return held_out


def augmented_batch(samples: TinyPoseSamples, rows: np.ndarray, rng: np.random.Generator | None):
    """Views (B, 128, 128, 3) float32 in [0, 1] and their targets (joints (B, 8, 2) px, joint weight (B, 8),
    confidence, confidence weight (B, 8), presence (B,)); augmented as the module docstring says when ``rng`` is
    given, else the module's own crop (the stored crop's central 128 px)."""
    count = len(rows)
    views = np.zeros((count, INPUT_PX, INPUT_PX, 3), np.float32)
    joints = samples.joints[rows].astype(np.float64)
    weight = samples.joint_weight[rows].astype(np.float32).copy()
    confidence = samples.confidence[rows].astype(np.float32).copy()
    confidence_weight = samples.confidence_weight[rows].astype(np.float32).copy()
    centre = STORE_PX / 2
    for k, row in enumerate(rows):
        if rng is None:
            scale, angle, shift = 1.0, 0.0, np.zeros(2)
        else:
            scale, angle = rng.uniform(0.8, 1.2), np.deg2rad(rng.uniform(-8, 8))
            shift = rng.uniform(-0.08, 0.08, 2) * INPUT_PX * scale
        # stored px → view px: rotate by ``angle`` and shrink by ``scale`` about the stored centre + shift.
        cos, sin = np.cos(angle) / scale, np.sin(angle) / scale
        linear = np.array([[cos, -sin], [sin, cos]])
        offset = INPUT_PX / 2 - linear @ (np.array([centre, centre]) + shift)
        matrix = np.column_stack([linear, offset])
        view = cv2.warpAffine(samples.crops[row], matrix, (INPUT_PX, INPUT_PX), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        joints[k] = joints[k] @ linear.T + offset
        view = view.astype(np.float32) / 255.0
        if rng is not None:
            gain = rng.uniform(0.7, 1.3) * rng.uniform(0.9, 1.1, 3)
            view = np.clip(view * gain, 0.0, 1.0) ** rng.uniform(0.8, 1.25)
        views[k] = view
    if rng is not None:
        flip = rng.random(count) < 0.5
        views[flip] = views[flip, :, ::-1]
        joints[flip, :, 0] = INPUT_PX - joints[flip, :, 0]
        for array in (joints, weight, confidence, confidence_weight):
            array[flip] = array[flip][:, FLIPPED_JOINTS]
    outside = ((joints < 0) | (joints > INPUT_PX)).any(axis=2)
    weight[outside] = 0.0
    return (views, joints.astype(np.float32), weight, confidence, confidence_weight,
            samples.presence[rows].astype(np.float32))


def _gaussian_targets(joints: torch.Tensor) -> torch.Tensor:
    """(B, 8, 2) view px → (B, 8, 32 × 32) Gaussian distributions (σ = 1 cell) over the heatmap cells."""
    cells = torch.arange(HEATMAP_PX, dtype=torch.float32) + 0.5
    centres = joints / (INPUT_PX / HEATMAP_PX)
    gx = torch.exp(-((cells - centres[..., 0:1]) ** 2) / (2 * HEATMAP_SIGMA_CELLS**2))  # (B, 8, 32)
    gy = torch.exp(-((cells - centres[..., 1:2]) ** 2) / (2 * HEATMAP_SIGMA_CELLS**2))
    grid = (gy[..., :, None] * gx[..., None, :]).flatten(2)
    return grid / grid.sum(dim=2, keepdim=True).clamp(min=1e-12)


def batch_loss(net: TinyPoseNet, batch) -> torch.Tensor:
    """The training loss (module docstring) of one batch from :func:`augmented_batch`."""
    views, joints, weight, confidence, confidence_weight, presence = (torch.from_numpy(np.ascontiguousarray(a)) for a in batch)
    predicted, confidence_logits, presence_logit, heatmap_logits = net(views)
    cell = INPUT_PX / HEATMAP_PX
    position = F.smooth_l1_loss(predicted / cell, joints / cell, reduction="none").sum(dim=2)  # (B, 8)
    log_probability = torch.log_softmax(heatmap_logits.flatten(2), dim=2)
    heatmap = -(_gaussian_targets(joints) * log_probability).sum(dim=2)  # (B, 8)
    joint_terms = ((position + 0.5 * heatmap) * weight).sum() / weight.sum().clamp(min=1.0)
    confidence_term = (F.binary_cross_entropy_with_logits(confidence_logits, confidence, reduction="none")
                       * confidence_weight).sum() / confidence_weight.sum().clamp(min=1.0)
    presence_term = F.binary_cross_entropy_with_logits(presence_logit, presence)
    return joint_terms + 0.5 * confidence_term + 0.5 * presence_term


def score_held_out(net: TinyPoseNet, samples: TinyPoseSamples, rows: np.ndarray) -> dict:
    """Mean position error (view px, joints with weight ≥ 0.5, present people) and presence accuracy on ``rows``."""
    net.eval()
    errors, hits = [], []
    for start in range(0, len(rows), 128):
        views, joints, weight, _, _, presence = augmented_batch(samples, rows[start : start + 128], None)
        with torch.inference_mode():
            predicted, _, presence_logit, _ = net(torch.from_numpy(views))
        keep = (weight >= 0.5) & (presence[:, None] > 0.5)
        errors.append(np.linalg.norm(predicted.numpy() - joints, axis=2)[keep])
        hits.append((presence_logit.numpy() > 0) == (presence > 0.5))
    error, hit = np.concatenate(errors) if errors else np.zeros(0), np.concatenate(hits) if hits else np.zeros(0)
    return {"samples": int(len(rows)), "joint_error_px": float(error.mean()) if len(error) else None,
            "presence_accuracy": float(hit.mean()) if len(hit) else None}


def train_tinypose(config: TinyPoseTrainConfig, progress: bool = True) -> tuple[TinyPoseNet, dict]:
    """Trains the net. Returns (the net in eval mode, report: data, split, loss per epoch, held-out scores)."""
    if config.epochs < 1 or config.batch_size < 2 or not 0 <= config.val_fraction < 1:
        raise DettaError("tinypose training: epochs >= 1, batch size >= 2 and val fraction in [0, 1) are needed")
    started = time.perf_counter()
    torch.manual_seed(config.seed)
    torch.set_num_threads(max(1, config.threads))
    rng = np.random.default_rng(config.seed)
    samples = load_samples(config, progress)
    held_out = person_split(samples, config.val_fraction, config.seed)
    train_rows, val_rows = np.flatnonzero(~held_out), np.flatnonzero(held_out)
    if len(train_rows) < config.batch_size:
        raise DettaError(f"tinypose training: {len(train_rows)} training samples, fewer than one batch")
    net = TinyPoseNet().to(memory_format=torch.channels_last)  # the crops come channels-last; faster on the CPU
    optimiser = torch.optim.AdamW(net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    steps_per_epoch = len(train_rows) // config.batch_size
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, config.learning_rate, total_steps=steps_per_epoch * config.epochs)
    history = []

    def out_of_time() -> bool:
        return config.max_minutes is not None and time.perf_counter() - started > 60 * config.max_minutes

    with progress_bar(desc="train tinypose", total=steps_per_epoch * config.epochs, unit="batch", enabled=progress) as bar:
        for epoch in range(config.epochs):
            net.train()
            order = rng.permutation(train_rows)
            losses = []
            for step in range(steps_per_epoch):
                loss = batch_loss(net, augmented_batch(samples, order[step * config.batch_size : (step + 1) * config.batch_size], rng))
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                schedule.step()
                losses.append(float(loss.detach()))
                bar.update()
                if out_of_time():
                    break
            history.append(float(np.mean(losses)))
            bar.set_postfix(epoch=epoch + 1, loss=f"{history[-1]:.3f}")
            if out_of_time():
                break
    net.eval()
    report = {
        "config": {**asdict(config), "files": list(samples.recordings)},
        "data": [{"recording": Path(name).name, "samples": int((samples.recording == i).sum()),
                  "people": int(len(np.unique(samples.track_id[samples.recording == i]))),
                  "present": int(samples.presence[samples.recording == i].sum())}
                 for i, name in enumerate(samples.recordings)],
        "split": {"train_samples": int(len(train_rows)), "val_samples": int(len(val_rows)),
                  "val_people": sorted(f"{Path(samples.recordings[r]).stem}/{t}"
                                       for r, t in {(int(samples.recording[i]), int(samples.track_id[i])) for i in val_rows})},
        "loss_per_epoch": history,
        "epochs_run": len(history),
        "train": score_held_out(net, samples, train_rows[:: max(1, len(train_rows) // 2000)]),
        "val": score_held_out(net, samples, val_rows),
        "seconds": time.perf_counter() - started,
        "machine": f"{platform.machine()}, torch {torch.__version__}, {config.threads} threads",
    }
    return net, report
