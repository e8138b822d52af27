"""People to analyse in the module tests: boxes as confirmed tracks, and TUD-Campus frames with their ground truth."""

from pathlib import Path

import cv2
import numpy as np

from detta_studio.recording.motchallenge import read_ground_truth
from detta_studio.types import Frame, Tracks, TrackState


def confirmed_tracks(boxes, first_id: int = 0) -> Tracks:
    """Confirmed tracks with ids ``first_id``, ``first_id + 1``, ... for (N, 4) boxes (x, y, w, h px)."""
    n = len(boxes)
    return Tracks(np.arange(first_id, first_id + n), np.array(boxes, float).reshape(n, 4), np.zeros(n, np.int64),
                  np.full(n, TrackState.CONFIRMED, np.int8))


def tud_campus_frames(tud_campus: Path, indices, first_id: int = 0):
    """(Frame, its ground-truth boxes as confirmed tracks) for each 0-based frame index of TUD-Campus."""
    truth = read_ground_truth(tud_campus / "gt" / "gt.txt")
    for index in indices:
        image = cv2.imread(str(tud_campus / "img1" / f"{index + 1:06d}.jpg"))[:, :, ::-1].copy()
        yield Frame(0, index, image), confirmed_tracks(truth[index].tracks.boxes, first_id)


def tud_campus_frame(tud_campus: Path, index: int, first_id: int = 0) -> tuple[Frame, Tracks]:
    """One frame of :func:`tud_campus_frames`."""
    return next(tud_campus_frames(tud_campus, [index], first_id))
