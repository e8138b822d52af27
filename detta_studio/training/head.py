"""Training a BiternionNet on head-yaw labels from recordings, with a person-disjoint train/validation split.

Crops are cut once per labelled person and frame, a little larger than the net's input (``TRAIN_MARGIN``), so
training can shift them at random; validation uses the centre crop, which is exactly what the module cuts at run
time. Augmentation: random shift, horizontal flip (which negates the yaw, by the yaw convention), brightness and
contrast. Everything random comes from ``seed``.
"""

from __future__ import annotations

import json
import math
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from detta_studio.analyze.biternion import ANGLE_LOSSES, ARCHITECTURES, angle_to_biternion, kappa_nll
from detta_studio.analyze.crops import extract_crops
from detta_studio.analyze.head import CROP_REGIONS, WEIGHTS_FORMAT, build_net, crops_to_input
from detta_studio.training.head_data import HeadLabels, LabelConfig, head_labels, person_key
from detta_studio.errors import DettaError
from detta_studio.metrics import OrientationAccumulator
from detta_studio.progress import progress as progress_bar
from detta_studio.recording.reader import Recording

TRAIN_MARGIN = 0.125
"""Training crops are this much larger (per side, relative) than the net's input, for random shifts."""
KAPPA_LOSS_WEIGHT = 0.1


@dataclass(frozen=True)
class HeadTrainConfig:
    """Everything that determines a training run (the CLI maps 1:1 onto it).

    ``recordings``: MCAP files with head labels (see :mod:`training.head_data`). ``architecture``: ``gcpr15`` | ``fcn``.
    ``loss``: ``vonmises`` (fixed ``kappa``) or ``cosine``; the ``fcn`` net's κ output also gets the von Mises
    likelihood. ``val_fraction``: share of each recording's persons held out for validation.
    ``frame_step``: use every n-th frame of each recording (neighbouring frames hold nearly the same crops; more
    recordings at a larger step give more people for the same training time). ``threads``: torch intra-op threads.
    """

    recordings: tuple[str, ...]
    architecture: str = "fcn"
    loss: str = "vonmises"
    kappa: float = 1.0
    epochs: int = 30
    batch_size: int = 64
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    val_fraction: float = 0.2
    frame_step: int = 2
    seed: int = 0
    threads: int = 2
    labels: LabelConfig = field(default_factory=LabelConfig)


@dataclass
class HeadSamples:
    """Training crops: ``crops`` (N, H', W', 3) uint8 (with margin), ``yaw_rad`` (N,), ``persons`` (N,) str."""

    crops: np.ndarray
    yaw_rad: np.ndarray
    persons: np.ndarray


def margin_size(input_hw: tuple[int, int]) -> tuple[int, int]:
    """The size (H', W') of a training crop for a net input of ``input_hw``."""
    return tuple(int(round(side * (1 + TRAIN_MARGIN))) for side in input_hw)  # type: ignore[return-value]


def enlarge(regions: np.ndarray, factor_hw: tuple[float, float]) -> np.ndarray:
    """(N, 4) regions scaled about their centres by (height factor, width factor)."""
    regions = np.asarray(regions, dtype=np.float64)
    centre = regions[:, :2] + regions[:, 2:] / 2
    size = regions[:, 2:] * np.array([factor_hw[1], factor_hw[0]])
    return np.column_stack([centre - size / 2, size])


def collect_samples(recording: Recording, labels: HeadLabels, architecture: str, frame_step: int = 1,
                    progress: bool = True) -> HeadSamples:
    """Cuts the training crops of the labels in every ``frame_step``-th frame of a recording (one crop batch per
    frame)."""
    input_hw = ARCHITECTURES[architecture].input_hw
    size = margin_size(input_hw)
    factor = (size[0] / input_hw[0], size[1] / input_hw[1])
    crops, yaws, persons = [], [], []
    for frame in progress_bar(recording.frames(), desc=f"crops {labels.name}", total=len(recording), enabled=progress):
        frame_labels = labels.by_frame.get(frame.index)
        if frame_labels is None or frame.index % frame_step:
            continue
        batch = extract_crops(frame.rgb, enlarge(CROP_REGIONS[architecture](frame_labels.boxes), factor), size, min_side_px=4)
        crops.append(batch.crops)
        yaws.append(frame_labels.yaw_rad[batch.rows])
        persons += [person_key(labels.name, i) for i in frame_labels.track_ids[batch.rows]]
    if not crops:
        return HeadSamples(np.zeros((0, *size, 3), np.uint8), np.zeros(0), np.array([], dtype=object))
    return HeadSamples(np.concatenate(crops), np.concatenate(yaws), np.array(persons, dtype=object))


def split_persons(persons_by_recording: dict[str, list[str]], val_fraction: float, seed: int) -> tuple[list[str], list[str]]:
    """Person-disjoint split: in each recording, ``round(val_fraction · n)`` persons (at least 1 when it has 2 or
    more) drawn with ``seed`` go to validation. Returns (train persons, validation persons), sorted."""
    rng = np.random.default_rng(seed)
    train, val = [], []
    for name in sorted(persons_by_recording):
        persons = sorted(persons_by_recording[name])
        count = len(persons)
        n_val = 0 if count < 2 or val_fraction <= 0 else min(count - 1, max(1, int(round(val_fraction * count))))
        order = rng.permutation(count)
        val += [persons[i] for i in order[:n_val]]
        train += [persons[i] for i in order[n_val:]]
    return sorted(train), sorted(val)


def _augment(crops: np.ndarray, yaw: np.ndarray, input_hw: tuple[int, int], rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random shift within the margin, horizontal flip (yaw → −yaw), brightness and contrast. Returns
    ((B, 3, H, W) float32 input, (B,) yaw)."""
    count, full_h, full_w = crops.shape[:3]
    height, width = input_hw
    dy = rng.integers(0, full_h - height + 1, count)
    dx = rng.integers(0, full_w - width + 1, count)
    rows = dy[:, None] + np.arange(height)[None, :]
    cols = dx[:, None] + np.arange(width)[None, :]
    flip = rng.random(count) < 0.5
    cols = np.where(flip[:, None], cols[:, ::-1], cols)
    shifted = crops[np.arange(count)[:, None, None], rows[:, :, None], cols[:, None, :]]
    batch = crops_to_input(shifted)
    contrast = rng.uniform(0.7, 1.3, count).astype(np.float32)[:, None, None, None]
    brightness = rng.uniform(-0.1, 0.1, count).astype(np.float32)[:, None, None, None]
    mean = batch.mean(axis=(1, 2, 3), keepdims=True)
    batch = np.clip((batch - mean) * contrast + mean + brightness, 0.0, 1.0)
    return batch, np.where(flip, -yaw, yaw)


def _centre(crops: np.ndarray, input_hw: tuple[int, int]) -> np.ndarray:
    top = (crops.shape[1] - input_hw[0]) // 2
    left = (crops.shape[2] - input_hw[1]) // 2
    return crops[:, top : top + input_hw[0], left : left + input_hw[1]]


def predict(net: torch.nn.Module, crops: np.ndarray, input_hw: tuple[int, int], batch_size: int = 256) -> np.ndarray:
    """Yaw (N,) rad of margin crops, centre-cropped, net in eval mode."""
    net.eval()
    outputs = []
    with torch.inference_mode():
        for start in range(0, len(crops), batch_size):
            batch = crops_to_input(_centre(crops[start : start + batch_size], input_hw))
            outputs.append(net(torch.from_numpy(batch)).numpy())
    output = np.concatenate(outputs) if outputs else np.zeros((0, 3))
    return np.arctan2(output[:, 1], output[:, 0])


def _metrics(predicted: np.ndarray, truth: np.ndarray) -> dict:
    accumulator = OrientationAccumulator()
    accumulator.add(predicted, truth)
    return accumulator.result()


def train_head(config: HeadTrainConfig, progress: bool = True) -> tuple[dict, dict]:
    """Trains a BiternionNet. Returns (checkpoint for ``torch.save``, report).

    The report: ``data`` (per recording: name, label method, labels, persons), ``split`` (train / val persons),
    ``train`` and ``val`` metrics (``pco``, ``mae_deg``, ``n``; val also per recording), ``config``, ``seconds``.
    """
    if config.architecture not in ARCHITECTURES:
        raise DettaError(f"--arch: unknown architecture {config.architecture!r} (known: {', '.join(ARCHITECTURES)})")
    if config.loss not in ANGLE_LOSSES:
        raise DettaError(f"--loss: unknown loss {config.loss!r} (known: {', '.join(ANGLE_LOSSES)})")
    if not config.recordings:
        raise DettaError("no training recordings given")
    started = time.perf_counter()
    torch.manual_seed(config.seed)
    torch.set_num_threads(max(1, config.threads))
    rng = np.random.default_rng(config.seed)
    input_hw = ARCHITECTURES[config.architecture].input_hw

    parts, data, persons_by_recording = [], [], {}
    for path in config.recordings:
        with Recording(path) as recording:
            labels = head_labels(recording, config.labels)
            if labels.count == 0:
                raise DettaError(f"{path}: no head labels (no /detta/gt/head channel and no walking people in the gt)")
            if labels.name in persons_by_recording:
                raise DettaError(f"{path}: recording {labels.name!r} is given twice")
            parts.append(collect_samples(recording, labels, config.architecture, config.frame_step, progress))
        persons_by_recording[labels.name] = labels.persons
        data.append({"recording": labels.name, "path": str(path), "method": labels.method, "labels": int(len(parts[-1].yaw_rad)),
                     "persons": len(labels.persons)})
    samples = HeadSamples(np.concatenate([p.crops for p in parts]), np.concatenate([p.yaw_rad for p in parts]),
                          np.concatenate([p.persons for p in parts]))
    train_persons, val_persons = split_persons(persons_by_recording, config.val_fraction, config.seed)
    is_train = np.isin(samples.persons, train_persons)
    train_rows, val_rows = np.flatnonzero(is_train), np.flatnonzero(~is_train)
    if len(train_rows) == 0:
        raise DettaError("no training samples after the person split")

    net = ARCHITECTURES[config.architecture]()
    optimiser = torch.optim.AdamW(net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    steps_per_epoch = math.ceil(len(train_rows) / config.batch_size)
    total_steps = steps_per_epoch * config.epochs
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, config.learning_rate, total_steps=total_steps, pct_start=0.15)
    angle_loss = ANGLE_LOSSES[config.loss]
    loss_options = {"kappa": config.kappa} if config.loss == "vonmises" else {}
    history = []
    with progress_bar(desc=f"train head ({config.architecture})", total=total_steps, unit="batch", enabled=progress) as bar:
        for epoch in range(config.epochs):
            net.train()
            order = rng.permutation(train_rows)
            losses = []
            for start in range(0, len(order), config.batch_size):
                rows = np.sort(order[start : start + config.batch_size])
                batch, yaw = _augment(samples.crops[rows], samples.yaw_rad[rows], input_hw, rng)
                output = net(torch.from_numpy(batch))
                truth = angle_to_biternion(yaw)
                loss = angle_loss(output[:, :2], truth, **loss_options)
                if config.architecture == "fcn":
                    loss = loss + KAPPA_LOSS_WEIGHT * kappa_nll(output[:, 2], output[:, :2], truth)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                schedule.step()
                losses.append(float(loss.detach()))
                bar.update()
            history.append(float(np.mean(losses)))
            bar.set_postfix(epoch=epoch + 1, loss=f"{history[-1]:.3f}")

    predicted = predict(net, samples.crops, input_hw)
    val_by_recording = {}
    for name in persons_by_recording:
        rows = val_rows[np.char.startswith(samples.persons[val_rows].astype(str), f"{name}/")]
        val_by_recording[name] = _metrics(predicted[rows], samples.yaw_rad[rows])
    report = {
        "architecture": config.architecture,
        "config": _config_json(config),
        "data": data,
        "split": {"train_persons": train_persons, "val_persons": val_persons,
                  "train_samples": int(len(train_rows)), "val_samples": int(len(val_rows))},
        "train": _metrics(predicted[train_rows], samples.yaw_rad[train_rows]),
        "val": {**_metrics(predicted[val_rows], samples.yaw_rad[val_rows]), "by_recording": val_by_recording},
        "loss_per_epoch": history,
        "seconds": time.perf_counter() - started,
        "machine": f"{platform.machine()}, torch {torch.__version__}, {config.threads} threads",
    }
    report = json.loads(json.dumps(report, default=float))  # plain Python types: the checkpoint loads weights-only
    checkpoint = {"format": WEIGHTS_FORMAT, "architecture": config.architecture,
                  "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()}, "training": report}
    build_net(checkpoint)  # the checkpoint loads back
    return checkpoint, report


def _config_json(config: HeadTrainConfig) -> dict:
    values = asdict(config)
    values["recordings"] = [Path(p).name for p in config.recordings]
    return values


PETS_SEQUENCE = "PETS09-S2L1"
PETS_VIDEO = Path.home() / ".cache" / "detta" / "pets09" / "vtest.avi"
TRAINING_SYNTHETIC_SEEDS = (1, 2, 3, 4)
"""The shipped weights' recipe: PETS09-S2L1 (walking-direction labels) and the synthetic scenes of these seeds.
Held out for evaluation: every other seed (e.g. seed 0, the demo's) and every other sequence."""


def default_head_recordings(video: str | None = None, progress: bool = True) -> list[Path]:
    """The recordings of the shipped weights' recipe, imported / rendered into ``recordings/`` when missing.

    PETS09-S2L1 comes from ``../shared/data/mot15`` with its video (``video``, default the path
    ``../shared/data/get_pets_video.sh`` fetches to); the synthetic scenes of :data:`TRAINING_SYNTHETIC_SEEDS`."""
    from detta_studio.synthetic.sample import sample_recording

    return [pets_recording(video, progress)] + [sample_recording(seed=seed, progress=progress) for seed in TRAINING_SYNTHETIC_SEEDS]


def pets_recording(video: str | None = None, progress: bool = True) -> Path:
    """``recordings/pets09-s2l1.mcap``, imported from ``../shared/data/mot15`` with its video (``video``, default the
    path ``../shared/data/get_pets_video.sh`` fetches to) when missing."""
    from detta_studio.paths import RECORDINGS_DIR, SHARED_DATA
    from detta_studio.recording.importers import import_motchallenge

    pets = RECORDINGS_DIR / "pets09-s2l1.mcap"
    if not pets.is_file():
        source = SHARED_DATA / "mot15" / PETS_SEQUENCE
        video_path = Path(video) if video else PETS_VIDEO
        if not source.is_dir():
            raise DettaError(f"{source}: the PETS09-S2L1 sequence is absent (needed by the default recipe; pass --data)")
        if not video_path.is_file():
            raise DettaError(f"{video_path}: PETS09-S2L1's video is absent; run `bash ../shared/data/get_pets_video.sh` "
                             "or pass --video")
        import_motchallenge(source, pets, video=video_path, progress=progress)
    return pets


def format_report(report: dict) -> str:
    """The training report as a short table."""
    lines = [f"{d['recording']} ({d['method']}): {d['labels']} labels, {d['persons']} persons" for d in report["data"]]
    split = report["split"]
    lines.append(f"split: {len(split['train_persons'])} train persons ({split['train_samples']} crops), "
                 f"{len(split['val_persons'])} val persons ({split['val_samples']} crops): {', '.join(split['val_persons'])}")
    width = max([len(name) for name in report["val"]["by_recording"]] + [5]) + 6
    lines.append(f"{'':<{width}} {'MAE (deg)':>10} {'PCO@45 (%)':>11} {'n':>7}")

    def row(name: str, metrics: dict) -> str:
        if not metrics["n"]:
            return f"{name:<{width}} {'-':>10} {'-':>11} {0:>7}"
        return f"{name:<{width}} {metrics['mae_deg']:>10.1f} {metrics['pco']:>11.1f} {metrics['n']:>7}"

    lines.append(row("train", report["train"]))
    lines.append(row("val", report["val"]))
    for name, metrics in report["val"]["by_recording"].items():
        lines.append(row(f"  val {name}", metrics))
    lines.append(f"{report['architecture']}, {len(report['loss_per_epoch'])} epochs, {report['seconds']:.0f} s ({report['machine']})")
    return "\n".join(lines)
