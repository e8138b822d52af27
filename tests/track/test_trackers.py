"""Both trackers on synthetic detections: id persistence through an occlusion, ids per instance, ground plane."""

from __future__ import annotations

import numpy as np
import pytest
from tests.rgbd_scene import GROUND, INTRINSICS, person_box

from detta_studio.track import TRACKERS, make_tracker
from detta_studio.types import Detections, Frame

FPS = 15.0


def stamp(index: int) -> int:
    return int(round(index * 1e9 / FPS))


def walkers(frames: int, missing: dict[int, range] | None = None, noise_px: float = 1.0, seed: int = 0) -> list[Detections]:
    """Person 0 walks right (6 px/frame) in front of person 1, who stands; ``missing`` drops a person's
    detections in some frames (an occlusion)."""
    rng = np.random.default_rng(seed)
    missing = missing or {}
    result = []
    for t in range(frames):
        boxes = []
        for person, box in enumerate(([40.0 + 6.0 * t, 100.0, 50.0, 120.0], [500.0, 80.0, 55.0, 130.0])):
            if t in missing.get(person, ()):
                continue
            boxes.append(np.array(box) + rng.normal(0, noise_px, 4) * [1, 1, 0.3, 0.3])
        result.append(Detections(np.array(boxes).reshape(-1, 4), np.full(len(boxes), 0.97), "test"))
    return result


def ids_by_frame(tracker_name: str, detections: list[Detections]) -> list[dict[int, np.ndarray]]:
    tracker = make_tracker(tracker_name)
    return [dict(zip(out.ids.tolist(), out.boxes)) for out in (tracker.update(d, stamp(t)) for t, d in enumerate(detections))]


def id_near(frame: dict[int, np.ndarray], x: float) -> int | None:
    """The id whose box's left edge is within 25 px of ``x``."""
    found = [i for i, box in frame.items() if abs(box[0] - x) < 25]
    return found[0] if len(found) == 1 else None


@pytest.mark.parametrize("name", list(TRACKERS))
def test_id_survives_a_short_occlusion(name):
    detections = walkers(40, missing={0: range(15, 21)})  # 6 frames = 0.4 s without the walker
    frames = ids_by_frame(name, detections)
    before = {id_near(frames[t], 40 + 6 * t) for t in range(5, 15)}
    after = {id_near(frames[t], 40 + 6 * t) for t in range(22, 40)}
    standing = {id_near(frames[t], 500) for t in range(5, 40)}
    assert len(before) == 1 and None not in before
    assert after == before  # the same person keeps the same id after the gap
    assert len(standing) == 1 and None not in standing and standing != before


@pytest.mark.parametrize("name", list(TRACKERS))
def test_ids_belong_to_the_instance_and_reset_restarts_them(name):
    detections = walkers(10)
    first, second = make_tracker(name), make_tracker(name)
    ids_first = [first.update(d, stamp(t)).ids.tolist() for t, d in enumerate(detections)]
    ids_second = [second.update(d, stamp(t)).ids.tolist() for t, d in enumerate(detections)]
    assert ids_first == ids_second  # no counter shared between instances
    first.reset()
    again = [first.update(d, stamp(t)).ids.tolist() for t, d in enumerate(detections)]
    assert again == ids_first


@pytest.mark.parametrize("name", list(TRACKERS))
def test_ground_plane_position_and_velocity(name):
    # A person walking at 1 m/s along the ground x axis, 5 m in front of the camera.
    tracker = make_tracker(name)
    rgb = np.zeros((INTRINSICS.height, INTRINSICS.width, 3), np.uint8)
    for t in range(30):
        x = -1.5 + t / FPS
        frame = Frame(stamp(t), t, rgb, None, INTRINSICS, GROUND)
        tracks = tracker.update(Detections(person_box(x, 5.0)[None], [0.97]), stamp(t), frame)
    assert len(tracks) == 1 and tracks.ground_xy is not None
    np.testing.assert_allclose(tracks.ground_xy[0], [x, 5.0], atol=0.15)
    np.testing.assert_allclose(tracks.ground_velocity[0], [1.0, 0.0], atol=0.25)
    without_geometry = make_tracker(name).update(Detections(person_box(0.0, 5.0)[None], [0.97]), 0, None)
    assert without_geometry.ground_xy is None
