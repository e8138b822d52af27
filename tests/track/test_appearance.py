"""``online``'s appearance: colour histograms re-identify a person after an occlusion longer than ``max_lost_s``."""

from __future__ import annotations

import numpy as np

from detta_studio.track.base import colour_histograms
from detta_studio.track.online import OnlineConfig, OnlineTracker
from detta_studio.types import Detections, Frame

FPS = 25
OCCLUDED = range(20, 60)  # frames without person A's detection: 1.6 s, longer than max_lost_s (1 s)


def _scene(second_colour: tuple[int, int, int] = (200, 30, 30)) -> list[tuple[Detections, Frame]]:
    """80 frames, 320 × 240: person A (red torso; from the occlusion on ``second_colour``) walks right at 40 px/s,
    person B (blue) stands still far away; A is not detected during OCCLUDED."""
    sequence = []
    for t in range(80):
        rgb = np.full((240, 320, 3), 128, np.uint8)
        a = np.array([20 + 40 * t / FPS, 60, 40, 100])
        b = np.array([250, 70, 40, 100])
        for box, colour in ((a, (200, 30, 30) if t < OCCLUDED.start else second_colour), (b, (30, 30, 200))):
            x, y, w, h = box.astype(int)
            rgb[y : y + h, x : x + w] = colour
        boxes = np.array([b] if t in OCCLUDED else [a, b], float)
        stamp = int(t * 1e9 / FPS)
        sequence.append((Detections(boxes, np.full(len(boxes), 0.9), "test"), Frame(stamp, t, rgb)))
    return sequence


def _ids_of_a(sequence: list[tuple[Detections, Frame]], with_frames: bool) -> tuple[int, int]:
    """Person A's track id just before and just after the occlusion."""
    tracker = OnlineTracker()
    ids = {}
    for detections, frame in sequence:
        tracks = tracker.update(detections, frame.timestamp_ns, frame if with_frames else None)
        if frame.index in (OCCLUDED.start - 1, OCCLUDED.stop):
            nearest = np.argmin(np.abs(tracks.boxes[:, 0] - detections.boxes[0, 0]))
            ids[frame.index] = int(tracks.ids[nearest])
    return ids[OCCLUDED.start - 1], ids[OCCLUDED.stop]


def test_occluded_person_keeps_their_id_with_frames_and_not_without():
    assert len(OCCLUDED) / FPS > OnlineConfig().motion.max_lost_s
    sequence = _scene()
    before, after = _ids_of_a(sequence, with_frames=True)
    assert before == after
    before, after = _ids_of_a(sequence, with_frames=False)
    assert before != after


def test_a_differently_coloured_person_is_not_re_identified():
    before, after = _ids_of_a(_scene(second_colour=(30, 200, 30)), with_frames=True)
    assert before != after


def test_colour_histograms_are_normalised_and_read_bgr_views_as_rgb():
    rgb = np.zeros((50, 40, 3), np.uint8)
    rgb[:, :, 0] = 255  # pure red
    boxes = np.array([[0.0, 0.0, 40.0, 50.0], [100.0, 100.0, 10.0, 10.0]])  # the second lies outside the image
    histograms = colour_histograms(rgb, boxes)
    assert histograms.shape == (2, 32) and np.allclose(histograms.sum(axis=1), 1.0)
    assert histograms[0, 3] == 1.0  # hue bin 0 (red), saturation bin 3 (saturated)
    assert np.allclose(histograms[1], 1 / 32)  # empty region: uniform
    bgr_view = np.ascontiguousarray(rgb[:, :, ::-1])[:, :, ::-1]  # an RGB view of a BGR image, as decoded
    assert np.array_equal(colour_histograms(bgr_view, boxes), histograms)
