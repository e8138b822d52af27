"""Small recordings for the annotator's tests: two walkers in JPEG frames with ground truth, and a results MCAP."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import McapResultsSink
from detta_studio.recording.writer import McapWriter
from detta_studio.types import Detections, FrameResult, GroundTruth, HeadOrientation, Skeleton, Tracks, TrackState

WIDTH, HEIGHT, FRAMES, FPS = 320, 240, 30, 10.0


def frame_time_ns(index: int) -> int:
    return int(round(index * 1e9 / FPS))


def walker_boxes(index: int) -> np.ndarray:
    """(2, 4) boxes of the two walkers of frame ``index`` (ids 1 and 2), px."""
    return np.array([[20.0 + 4 * index, 60.0, 40.0, 120.0], [250.0 - 3 * index, 70.0, 36.0, 110.0]])


def walker_joints(box: np.ndarray) -> np.ndarray:
    """(8, 2) plausible upper-body joints inside a box, px."""
    x, y, w, h = box
    layout = [(0.5, 0.1), (0.5, 0.22), (0.25, 0.25), (0.75, 0.25), (0.2, 0.42), (0.8, 0.42), (0.18, 0.58), (0.82, 0.58)]
    return np.array([[x + fx * w, y + fy * h] for fx, fy in layout])


def image(index: int) -> np.ndarray:
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
    rgb = np.stack([(xx + 5 * index) % 256, (yy * 2) % 256, np.full_like(xx, 90)], axis=2).astype(np.uint8)
    for x, y, w, h in walker_boxes(index).astype(int):
        rgb[max(y, 0):y + h, max(x, 0):x + w] = (200, 60, 60)
    return rgb


def write_recording(path: Path, with_truth: bool = True) -> Path:
    with McapWriter(path) as writer:
        writer.write_metadata(channels.METADATA_RECORDING, {"source": "test", "fps": FPS})
        for i in range(FRAMES):
            t = frame_time_ns(i)
            writer.write_rgb(channels.COLOR, t, image(i), quality=80)
            if with_truth:
                tracks = Tracks([1, 2], walker_boxes(i), [0, 0], [TrackState.CONFIRMED] * 2)
                truth = GroundTruth(tracks, [1.0, 1.0], [False, i == 0])
                for topic, message in channels.encode_ground_truth(i, t, truth).items():
                    writer.write_json(topic, t, message)
    return path


def write_results(path: Path, recording_path: Path) -> Path:
    """What `detta run` writes for the walkers recording (through the project's results sink): tracks 7 (confirmed)
    and 8 (tentative), filtered yaw and joints for track 7 (one joint unseen, one outside the image)."""
    with Recording(recording_path) as recording, McapResultsSink(path, recording, {"test": True}) as sink:
        for frame in recording.frames():
            boxes = walker_boxes(frame.index)
            tracks = Tracks([7, 8], boxes, [frame.index, 0], [TrackState.CONFIRMED, TrackState.TENTATIVE])
            head = HeadOrientation([7], [np.pi / 2], [1.0])
            joints = walker_joints(boxes[0])[None]
            joints[0, 7] = (-30.0, 50.0)  # outside the image: becomes unlabelled
            visible = np.ones((1, 8), bool)
            visible[0, 6] = False  # not seen: becomes occluded
            skeleton = Skeleton([7], joints, np.full((1, 8), 0.9), visible)
            sink.write(FrameResult(frame, Detections(boxes, [0.9, 0.4], "test"), tracks, head_raw=head, head=head,
                                   skeleton_raw=skeleton, skeleton=skeleton))
    return path


def joints_payload(box, occluded: int | None = None) -> list[list[float]]:
    """8 × [x, y, v] inside ``box``; joint ``occluded`` gets v = 1."""
    return [[float(x), float(y), 1 if i == occluded else 2] for i, (x, y) in enumerate(walker_joints(np.asarray(box)))]
