"""Fixtures of the viewer tests: a small recording with ground truth (head yaw, joints) and a results file made
from it: ground-truth tracks as tracks, ground truth plus noise as the raw observations."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from detta_studio.geometry import wrap_angle
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import McapResultsSink
from detta_studio.recording.writer import McapWriter
from detta_studio.types import (
    JOINT_NAMES,
    Detections,
    FrameResult,
    GroundTruth,
    HeadOrientation,
    Intrinsics,
    Skeleton,
    Tracks,
    TrackState,
)
from tests.conftest import gradient_image

FRAMES = 24
WIDTH, HEIGHT = 160, 120


def _truth(index: int) -> GroundTruth:
    """Two people walking right; person 2 leaves after frame 15. Yaw turns slowly."""
    ids = [1, 2] if index <= 15 else [1]
    boxes = np.array([[10.0 + 2 * index, 20.0, 30.0, 80.0], [90.0 - index, 25.0, 28.0, 75.0]])[: len(ids)]
    tracks = Tracks(ids, boxes, np.zeros(len(ids), np.int64), np.full(len(ids), TrackState.CONFIRMED, np.int8))
    yaw = wrap_angle(np.array([0.1 * index, np.pi - 0.05 * index])[: len(ids)])
    x, y, w, h = boxes.T
    offsets = np.array([[0.5, 0.1], [0.5, 0.2], [0.3, 0.25], [0.7, 0.25], [0.25, 0.4], [0.75, 0.4], [0.2, 0.55], [0.8, 0.55]])
    joints = np.stack([x, y], 1)[:, None, :] + offsets[None] * np.stack([w, h], 1)[:, None, :]
    visible = np.ones((len(ids), len(JOINT_NAMES)), bool)
    visible[:, 7] = index % 5 != 0  # the right wrist is sometimes occluded
    skeleton = Skeleton(ids, joints, np.ones((len(ids), 8)), visible)
    return GroundTruth(tracks, np.ones(len(ids)), np.zeros(len(ids), bool), HeadOrientation(ids, yaw, np.ones(len(ids))),
                       skeleton, 0.15 * h)


def _textured_image(index: int) -> np.ndarray:
    """A gradient with seeded noise: thousands of distinct colours, as a camera image has (the browser tests tell
    a shown image from the viewer's flat UI by that)."""
    noise = np.random.default_rng(index).integers(0, 48, (HEIGHT, WIDTH, 3))
    return np.clip(gradient_image(index * 10, HEIGHT, WIDTH).astype(int) // 2 + noise, 0, 255).astype(np.uint8)


def write_recording(path: Path, frames: int = FRAMES, depth: bool = True) -> Path:
    """A small RGB-D recording with calibration, ground plane and full ground truth, 10 fps."""
    intrinsics = Intrinsics(120.0, 120.0, WIDTH / 2, HEIGHT / 2, WIDTH, HEIGHT)
    with McapWriter(path) as writer:
        writer.write_metadata(channels.METADATA_RECORDING, {"source": "test", "fps": 10, "camera_height_m": 1.3, "pitch_rad": 0.1})
        writer.write_calibration(channels.CALIBRATION, 0, intrinsics)
        for i in range(frames):
            t = 1_000_000_000 + i * 100_000_000
            writer.write_rgb(channels.COLOR, t, _textured_image(i))
            if depth:
                writer.write_depth(channels.DEPTH, t, np.full((HEIGHT, WIDTH), 3.0, np.float32) + 0.01 * i)
            for topic, message in channels.encode_ground_truth(i, t, _truth(i)).items():
                writer.write_json(topic, t, message)
    return path


def noisy_results(recording: Recording, seed: int = 0) -> Iterator[FrameResult]:
    """Ground-truth tracks as tracks; ground truth plus noise (yaw 0.3 rad, joints 4 px) as raw observations,
    and plus half that noise as the "filtered" values (a stand-in: these tests exercise the viewers, not a filter)."""
    rng = np.random.default_rng(seed)
    truth = recording.ground_truth()
    for frame in recording.frames():
        gt = truth[frame.index]
        ids, n = gt.tracks.ids, len(gt.tracks)
        noise_yaw, noise_joints = rng.normal(0, 0.3, n), rng.normal(0, 4.0, (n, 8, 2))
        heads = [HeadOrientation(ids, wrap_angle(gt.head.yaw_rad + s * noise_yaw), np.full(n, 2.0), np.full(n, s < 1))
                 for s in (1.0, 0.5)]
        skeletons = [Skeleton(ids, gt.skeleton.joints_px + s * noise_joints, np.full((n, 8), 0.9), gt.skeleton.visible,
                              np.full(n, s < 1)) for s in (1.0, 0.5)]
        tracks = Tracks(ids, gt.tracks.boxes, np.full(n, frame.index), np.full(n, TrackState.CONFIRMED, np.int8))
        yield FrameResult(frame, Detections(gt.tracks.boxes, np.ones(n), "test"), tracks, heads[0], heads[1],
                          skeletons[0], skeletons[1], gt)


def write_results(recording_path: Path, results_path: Path, seed: int = 0) -> Path:
    """Writes :func:`noisy_results` of a recording with the project's results sink."""
    with Recording(recording_path) as recording, McapResultsSink(results_path, recording, {"test": "noisy ground truth"}) as sink:
        for result in noisy_results(recording, seed):
            sink.write(result)
    return results_path


@pytest.fixture(scope="session")
def viz_recording(tmp_path_factory) -> Path:
    return write_recording(tmp_path_factory.mktemp("viz") / "small.mcap")


@pytest.fixture(scope="session")
def viz_results(viz_recording: Path, tmp_path_factory) -> Path:
    return write_results(viz_recording, tmp_path_factory.mktemp("viz") / "results.mcap")
