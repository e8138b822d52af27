"""Filling the frames between a track's keyframes: straight lines, or the project's g-h filter.

A track's keyframes (rows a person set or imported) are turned into a (K, D) array of values over time: the box
``x, y, w, h`` (px), the head yaw (radians, an angular column) and the 8 joints' ``x, y`` (px), NaN where a
keyframe lacks the attribute or the joint is not labelled. An interpolator maps that to values at the frames in
between; an attribute is filled in a gap only where both keyframes around it have it. A filled joint is visible
(v = 2) where both keyframes see it, occluded (v = 1) otherwise.

Interpolators are registered by name in :data:`INTERPOLATORS`; each is
``f(key_times_s (K,), key_values (K, D), angular (D,) bool, times_s (F,)) -> (F, D)``, where every time in
``times_s`` lies strictly between two keyframe times.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from annotator.model import NOT_LABELLED, OCCLUDED, VISIBLE, Annotation, wrap_degrees
from detta_studio.filters import FilterConfig, GHFilter, filter_sequence
from detta_studio.geometry import wrap_angle
from detta_studio.types import JOINT_NAMES

_BOX, _YAW, _JOINTS = slice(0, 4), 4, slice(5, 5 + 2 * len(JOINT_NAMES))
COLUMNS = 5 + 2 * len(JOINT_NAMES)
ANGULAR = np.zeros(COLUMNS, bool)
ANGULAR[_YAW] = True


def _gaps(key_times_s: np.ndarray, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each time: the index of the keyframe before it, and the fraction (0..1) of the way to the next one."""
    before = np.clip(np.searchsorted(key_times_s, times_s, side="right") - 1, 0, len(key_times_s) - 2)
    span = key_times_s[before + 1] - key_times_s[before]
    return before, (times_s - key_times_s[before]) / span


def linear(key_times_s: np.ndarray, key_values: np.ndarray, angular: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Straight lines between neighbouring keyframes in time; angles along the shorter arc."""
    before, fraction = _gaps(key_times_s, times_s)
    start, end = key_values[before], key_values[before + 1]
    step = np.where(angular, wrap_angle(end - start), end - start)
    values = start + fraction[:, None] * step
    return np.where(angular, wrap_angle(values), values)


def _gains_h() -> np.ndarray:
    """(D,) the g-h filter's h per column: the paper's values of :class:`~detta_studio.filters.FilterConfig`
    (boxes and the body joints ``body_h``, wrists ``wrist_h``, head yaw ``head_h``)."""
    config = FilterConfig().gh
    per_joint = np.full(len(JOINT_NAMES), config.body_h)
    per_joint[[JOINT_NAMES.index("left_wrist"), JOINT_NAMES.index("right_wrist")]] = config.wrist_h
    h = np.full(COLUMNS, config.body_h)
    h[_YAW] = config.head_h
    h[_JOINTS] = np.repeat(per_joint, 2)
    return h


def gh(key_times_s: np.ndarray, key_values: np.ndarray, angular: np.ndarray, times_s: np.ndarray,
       h: np.ndarray | None = None) -> np.ndarray:
    """The project's g-h filter (:mod:`detta_studio.filters`) run over the keyframes forward in time and, again,
    backward; each frame in between blends the two predictions by its place in the gap (all forward next to the
    earlier keyframe, all backward next to the later one), angles along the shorter arc.

    ``g = 1``: keyframes are ground truth, so the filter's state passes through each of them; ``h`` (D,) defaults
    to the paper's per attribute (:func:`_gains_h`), so each pass carries the velocity it learnt from the keyframes
    before it into the gap. With ``h = 0`` this is :func:`linear`.
    """
    timeline = np.concatenate([key_times_s, times_s])
    order = np.argsort(timeline, kind="stable")
    observed = np.full((len(timeline), key_values.shape[1]), np.nan)
    observed[: len(key_times_s)] = key_values
    times, values = timeline[order], observed[order]
    h = _gains_h() if h is None else h
    forward = filter_sequence(GHFilter(COLUMNS, 1.0, h, angular), times, values)
    backward = filter_sequence(GHFilter(COLUMNS, 1.0, h, angular), -times[::-1], values[::-1])[::-1]
    wanted = np.argsort(order)[len(key_times_s):]  # where each of ``times_s`` landed in the timeline
    _, fraction = _gaps(key_times_s, times_s)
    start, end = forward[wanted], backward[wanted]
    step = np.where(angular, wrap_angle(end - start), end - start)
    blended = start + fraction[:, None] * step
    return np.where(angular, wrap_angle(blended), blended)


INTERPOLATORS: dict[str, Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]] = {
    "linear": linear,
    "gh": gh,
}
"""Interpolation method name → function (see the module docstring)."""


def _values(rows: list[Annotation]) -> tuple[np.ndarray, np.ndarray]:
    """Rows → (K, D) values (NaN = missing) and (K, 8) joint visibility codes."""
    values = np.full((len(rows), COLUMNS), np.nan)
    codes = np.zeros((len(rows), len(JOINT_NAMES)), np.int64)
    for i, row in enumerate(rows):
        values[i, _BOX] = row.box
        if row.head_yaw_deg is not None:
            values[i, _YAW] = np.radians(row.head_yaw_deg)
        if row.joints is not None:
            joints = np.array(row.joints, np.float64)
            codes[i] = joints[:, 2]
            xy = np.where((codes[i] != NOT_LABELLED)[:, None], joints[:, :2], np.nan)
            values[i, _JOINTS] = xy.ravel()
    return values, codes


def fill(rows: list[Annotation], method: str, times_s: np.ndarray, first: int = 0, last: int | None = None) -> list[Annotation]:
    """Rows for every frame strictly between two consecutive keyframes of one track within frames ``first..last``.

    ``rows``: the track's rows (any order; only keyframes are used). ``times_s``: (frames,) time of every frame of
    the recording, seconds. Returns new rows (``keyframe=False``, ``source='interpolated'``); boxes are always
    filled, head yaw and joints where both keyframes of the gap have them.
    """
    if method not in INTERPOLATORS:
        raise ValueError(f"interpolation method {method!r}: expected one of {', '.join(INTERPOLATORS)}")
    last = len(times_s) - 1 if last is None else last
    keys = sorted((r for r in rows if r.keyframe and first <= r.frame <= last), key=lambda r: r.frame)
    frames = np.array([f for a, b in zip(keys, keys[1:]) for f in range(a.frame + 1, b.frame)], np.int64)
    if len(frames) == 0:
        return []
    key_frames = np.array([r.frame for r in keys])
    key_values, key_codes = _values(keys)
    values = INTERPOLATORS[method](times_s[key_frames], key_values, ANGULAR, times_s[frames])
    before, _ = _gaps(times_s[key_frames], times_s[frames])
    # An attribute is filled only where both keyframes of the gap have it.
    missing = np.isnan(key_values[before]) | np.isnan(key_values[before + 1])
    values[missing] = np.nan
    codes = np.where((key_codes[before] == VISIBLE) & (key_codes[before + 1] == VISIBLE), VISIBLE, OCCLUDED)
    codes[np.isnan(values[:, _JOINTS].reshape(len(frames), -1, 2)).any(axis=2)] = NOT_LABELLED
    filled = []
    for i, frame in enumerate(frames):
        start, end = keys[before[i]], keys[before[i] + 1]
        yaw = values[i, _YAW]
        joints = None
        if start.joints is not None and end.joints is not None:
            xy = values[i, _JOINTS].reshape(-1, 2)
            joints = tuple((0.0, 0.0, NOT_LABELLED) if codes[i, j] == NOT_LABELLED else (float(x), float(y), int(codes[i, j]))
                           for j, (x, y) in enumerate(xy))
            if all(v == NOT_LABELLED for _, _, v in joints):
                joints = None
        filled.append(Annotation(
            frame=int(frame), track_id=start.track_id, box=tuple(float(v) for v in values[i, _BOX]),
            head_yaw_deg=None if np.isnan(yaw) else wrap_degrees(np.degrees(yaw)), joints=joints,
            ignore=start.ignore or end.ignore, keyframe=False, source="interpolated",
        ))
    return filled
