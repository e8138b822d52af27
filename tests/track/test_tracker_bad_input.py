"""Bad input to the trackers: NaN and empty boxes, empty frames, duplicated and backwards timestamps."""

from __future__ import annotations

import numpy as np
import pytest

from detta_studio.errors import DettaError
from detta_studio.geometry import iou_matrix
from detta_studio.track import TRACKERS, make_tracker
from detta_studio.track.online import COLUMNS, TENTATIVE, association_pairs
from detta_studio.types import Detections

GOOD = [100.0, 50.0, 40.0, 100.0]


@pytest.mark.parametrize("name", list(TRACKERS))
def test_nan_and_degenerate_boxes_are_dropped(name):
    tracker = make_tracker(name)
    bad = Detections([GOOD, [np.nan, 1, 2, 3], [10, 10, 0, 50], [10, 10, 30, -5], [5, 5, 20, 40]],
                     [0.97, 0.97, 0.97, 0.97, np.nan])
    for t in range(5):
        tracks = tracker.update(bad, t * 66_666_667)
    assert len(tracks) == 1
    np.testing.assert_allclose(tracks.boxes[0], GOOD, atol=1e-6)
    assert np.isfinite(tracks.boxes).all()


@pytest.mark.parametrize("name", list(TRACKERS))
def test_empty_frames_and_empty_start(name):
    tracker = make_tracker(name)
    assert len(tracker.update(Detections.empty(), 0)) == 0
    for t in range(1, 4):
        tracker.update(Detections([GOOD], [0.97]), t * 66_666_667)
    assert len(tracker.update(Detections([GOOD], [0.97]), 4 * 66_666_667)) == 1
    # Empty frames: the track is kept (lost, not reported) for a while, then deleted.
    for t in range(5, 60):
        tracks = tracker.update(Detections.empty(), t * 66_666_667)
        assert len(tracks) == 0
    assert len(tracker) == 0


@pytest.mark.parametrize("name", list(TRACKERS))
def test_duplicated_timestamp_is_a_zero_step(name):
    tracker = make_tracker(name)
    moving = [Detections([[100.0 + 5 * t, 50, 40, 100]], [0.97]) for t in range(6)]
    for t in range(5):
        last = tracker.update(moving[t], t * 66_666_667)
    repeated = tracker.update(moving[4], 4 * 66_666_667)  # the same frame time again: no prediction step
    assert repeated.ids.tolist() == last.ids.tolist()
    np.testing.assert_allclose(repeated.boxes, last.boxes, atol=1.0)


@pytest.mark.parametrize("name", list(TRACKERS))
def test_backwards_timestamp_raises_a_clear_error(name):
    tracker = make_tracker(name)
    tracker.update(Detections([GOOD], [0.97]), 1_000_000_000)
    with pytest.raises(DettaError, match="earlier than the previous"):
        tracker.update(Detections([GOOD], [0.97]), 999_000_000)
    tracker.reset()
    assert len(tracker.update(Detections([GOOD], [0.97]), 5)) <= 1  # usable again after reset()


def test_unknown_tracker_name():
    with pytest.raises(DettaError, match="unknown tracker"):
        make_tracker("kalman9000")


def test_association_similarity_uses_the_project_iou():
    rng = np.random.default_rng(2)
    table = np.zeros((6, COLUMNS))
    table[:, 0:2] = rng.uniform(50, 150, (6, 2))  # centres
    table[:, 2:4] = rng.uniform(20, 80, (6, 2))  # sizes
    table[:, 22] = TENTATIVE + 1  # confirmed
    boxes = np.column_stack([rng.uniform(20, 150, (9, 2)), rng.uniform(20, 80, (9, 2))])
    ranks = np.full(9, 0.99)
    rows, cols, values = association_pairs(table, boxes, ranks, 0.0, 0.7, 0.3, 0.0001, 0.5, 1.0)  # no buffer: plain IoU
    similarity = np.zeros((6, 9))
    similarity[rows, cols] = values
    predicted = np.column_stack([table[:, 0:2] - table[:, 2:4] / 2, table[:, 2:4]])
    iou = iou_matrix(predicted, boxes)
    bonus = min(table.shape[0], len(boxes)) + 1
    np.testing.assert_allclose(np.where(similarity > 0, similarity - bonus, 0.0), np.where(iou >= 0.0001, iou, 0.0), atol=1e-12)
