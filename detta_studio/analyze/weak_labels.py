"""Weak head-yaw labels from walking direction (Benfold & Reid's idea): a person walking steadily usually looks
where they go. From a track's positions over a few frames we take the direction of motion, keep it only where the
person moves fast and straight enough, and express it in the project's head-yaw convention (types.py): relative to
the line of sight from the camera to the person, ``0`` = towards the camera, ``+pi/2`` = towards image right.

Two ways to get the motion:

* **ground plane** (calibrated camera): positions in metres on the ground, the camera's position and its image-right
  axis on the same plane (e.g. from a Tsai calibration, :mod:`detta_studio.recording.tsai`);
* **image plane** (no calibration): the box's bottom centre and height, with an assumed person height and focal
  length to turn pixels per second into lateral and radial metres per second (a rough approximation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from detta_studio.geometry import wrap_angle


@dataclass(frozen=True)
class WalkingConfig:
    """When a walking direction counts as a label.

    ``half_window_s``: seconds on each side of the labelled frame (rounded to frames, at least 1; all those frames
    must be present, consecutive).
    ``min_speed_m_s``: slower motion is not used. ``max_turn_rad``: the heading of the first and second half of the
    window may differ by at most this much (straight walking only).
    """

    half_window_s: float = 0.45
    min_speed_m_s: float = 0.5
    max_turn_rad: float = math.radians(25.0)


def yaw_from_heading(heading_xy: np.ndarray, line_of_sight_xy: np.ndarray, right_xy: np.ndarray) -> np.ndarray:
    """Head yaw (N,) rad in the project's convention from directions on a horizontal plane.

    ``heading_xy``: (N, 2) where the person faces. ``line_of_sight_xy``: (N, 2) from the camera to the person.
    ``right_xy``: (2,) or (N, 2), any direction with a positive component towards the image's right; the yaw's sign
    follows it. Lengths do not matter.
    """
    heading = np.asarray(heading_xy, dtype=np.float64).reshape(-1, 2)
    sight = np.asarray(line_of_sight_xy, dtype=np.float64).reshape(-1, 2)
    sight = sight / np.linalg.norm(sight, axis=1, keepdims=True)
    perpendicular = np.stack([sight[:, 1], -sight[:, 0]], axis=1)
    flip = np.sign(np.sum(perpendicular * np.broadcast_to(np.asarray(right_xy, dtype=np.float64), sight.shape), axis=1))
    perpendicular *= np.where(flip == 0, 1.0, flip)[:, None]  # now pointing towards image right
    toward_camera = -sight
    return wrap_angle(np.arctan2(np.sum(heading * perpendicular, axis=1), np.sum(heading * toward_camera, axis=1)))


def walking_headings(frames: np.ndarray, positions: np.ndarray, fps: float, config: WalkingConfig = WalkingConfig()) -> np.ndarray:
    """Heading of one track at each of its frames, (N, 2) unit vectors, NaN where not confident.

    ``frames``: (N,) int frame indices, sorted, unique. ``positions``: (N, 2) metres (ground plane or the image-plane
    stand-in). The velocity is a least-squares line over the window; it counts when the window is complete, the
    speed is at least ``min_speed_m_s`` and the two half-windows' headings differ by at most ``max_turn_rad``.
    """
    frames = np.asarray(frames, dtype=np.int64)
    positions = np.asarray(positions, dtype=np.float64)
    k = max(1, int(round(config.half_window_s * fps)))
    result = np.full((len(frames), 2), np.nan)
    if len(frames) < 2 * k + 1:
        return result
    # Windows of 2k+1 consecutive rows; complete when the frame numbers are consecutive too.
    starts = np.arange(len(frames) - 2 * k)
    rows = starts[:, None] + np.arange(2 * k + 1)[None, :]
    complete = frames[rows[:, -1]] - frames[rows[:, 0]] == 2 * k
    offsets_s = (np.arange(2 * k + 1) - k) / fps
    window = positions[rows]  # (W, 2k+1, 2)
    velocity = np.einsum("t,wtd->wd", offsets_s, window - window.mean(axis=1, keepdims=True)) / np.sum(offsets_s**2)
    first = window[:, k] - window[:, 0]
    second = window[:, -1] - window[:, k]
    turn = np.abs(wrap_angle(np.arctan2(second[:, 1], second[:, 0]) - np.arctan2(first[:, 1], first[:, 0])))
    speed = np.linalg.norm(velocity, axis=1)
    good = complete & (speed >= config.min_speed_m_s) & (turn <= config.max_turn_rad) & np.isfinite(speed)
    centre = starts + k
    result[centre[good]] = velocity[good] / speed[good, None]
    return result


def image_plane_motion(boxes: np.ndarray, image_width: int, person_height_m: float = 1.75, focal_px: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Image-plane stand-in for ground positions when there is no calibration.

    ``boxes``: (N, 4) ``x, y, w, h`` px of one track. Assumes the person is ``person_height_m`` tall and a pinhole
    camera with ``focal_px`` (default: the image width, about 53° horizontal field of view) looking horizontally.
    Returns (positions (N, 2), line of sight (N, 2)) in a top-view frame (x = camera right, y = depth), metres.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    focal = float(focal_px or image_width)
    depth = focal * person_height_m / boxes[:, 3]
    lateral = (boxes[:, 0] + boxes[:, 2] / 2 - image_width / 2) * depth / focal
    positions = np.stack([lateral, depth], axis=1)
    return positions, positions.copy()
