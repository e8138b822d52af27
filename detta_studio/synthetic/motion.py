"""Where the synthetic people go and what they do: visit plans, their per-frame sampling, and random visits.

A :class:`VisitPlan` is a readable description (waypoints, speed, stops with gestures, glances); :func:`sample_motion`
turns it into a :class:`Motion`, arrays over the scene's frames. Positions are ground-plane metres (see
:mod:`detta_studio.types`); angles radians, counter-clockwise seen from above.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d

from detta_studio.geometry import wrap_angle
from detta_studio.synthetic.config import SceneConfig
from detta_studio.synthetic.hall import clear_of_obstacles
from detta_studio.synthetic.people import GESTURES, LEG_LENGTH_M, MAX_HIP_SWING_RAD, Appearance, PoseState, random_appearance


@dataclass(frozen=True)
class Stop:
    """A pause at waypoint ``at`` (index into :attr:`VisitPlan.waypoints`) for ``duration_s`` seconds.

    ``face_camera``: turn the body towards the camera. ``gesture``: ``wave``, ``point``, ``talk`` or None, with
    ``arm`` ``left`` or ``right``; ``point_azimuth_rad``: where a point goes, relative to the body's forward
    direction (+ = to the person's left, counter-clockwise seen from above); an arm points at most 20° across.
    """

    at: int
    duration_s: float
    face_camera: bool = False
    gesture: str | None = None
    arm: str = "right"
    point_azimuth_rad: float = 0.0


@dataclass(frozen=True)
class Glance:
    """From ``start_s`` seconds after the visit begins, the head turns to: ``ahead`` (along the body), ``camera``
    (towards the camera, as far as ±90° relative to the body allows) or ``angle`` (``yaw_rad`` relative to the body,
    + = to the person's left). ``pitch_rad``: + = looking down."""

    start_s: float
    kind: str
    yaw_rad: float = 0.0
    pitch_rad: float = 0.0


@dataclass(frozen=True)
class VisitPlan:
    """One person's walk through the scene: from ``waypoints[0]`` (at scene time ``start_s``, s) along the
    ``waypoints`` (K >= 2, 2) ground-plane metres at ``speed_mps``, pausing at ``stops`` (at waypoints 1 … K-1),
    looking as ``glances`` say. The visit ends at the last waypoint: plans should end beyond the view."""

    track_id: int
    appearance: Appearance
    start_s: float
    waypoints: np.ndarray
    speed_mps: float
    stops: tuple[Stop, ...] = ()
    glances: tuple[Glance, ...] = (Glance(0.0, "ahead"),)

    def __post_init__(self) -> None:
        waypoints = np.asarray(self.waypoints, dtype=np.float64)
        if waypoints.ndim != 2 or waypoints.shape[1] != 2 or len(waypoints) < 2:
            raise ValueError(f"VisitPlan {self.track_id}: waypoints must be (K >= 2, 2), got shape {waypoints.shape}")
        if np.any(np.linalg.norm(np.diff(waypoints, axis=0), axis=1) < 1e-3):
            raise ValueError(f"VisitPlan {self.track_id}: consecutive waypoints must differ")
        if self.speed_mps <= 0:
            raise ValueError(f"VisitPlan {self.track_id}: speed_mps must be positive, got {self.speed_mps}")
        for stop in self.stops:
            if not 1 <= stop.at < len(waypoints) or stop.duration_s <= 0:
                raise ValueError(f"VisitPlan {self.track_id}: {stop} must be at a waypoint 1..{len(waypoints) - 1} and last > 0 s")
        if not self.glances or any(g.kind not in ("ahead", "camera", "angle") for g in self.glances):
            raise ValueError(f"VisitPlan {self.track_id}: glances must be 'ahead', 'camera' or 'angle' (at least one)")


SMOOTH_PATH_S = 0.35  # temporal smoothing of positions (rounds corners, eases in and out of stops), s
SMOOTH_HEADING_S = 0.25  # of the body's heading, s
SMOOTH_HEAD_S = 0.12  # of head turns, s
WALKING_SPEED_MPS = 0.3  # slower than this the body keeps its heading (m/s)


@dataclass(frozen=True)
class Motion:
    """A visit sampled at the scene's frames ``first_frame … first_frame + F − 1`` (may extend beyond the recording).

    ``xy``: (F, 2) ground-plane position of the body (between the feet), m. ``velocity``: (F, 2) m/s.
    ``heading``: (F,) direction the body faces, rad, counter-clockwise from the ground frame's +x.
    ``head_yaw``: (F,) head turn relative to the body, rad, + = to the person's left, within ±pi/2.
    ``head_pitch``: (F,) rad, + = down. ``gait_phase``: (F,) rad. ``hip_swing``: (F,) gait amplitude, rad (0 =
    standing). ``gesture``: (F, 3) weights in [0, 1] of :data:`GESTURES`. ``gesture_arm``: (F,) +1 right, -1 left.
    ``point_azimuth``: (F,) rad, as :attr:`Stop.point_azimuth_rad`. ``time_s``: (F,) scene time of each row, s.
    """

    first_frame: int
    time_s: np.ndarray
    xy: np.ndarray
    velocity: np.ndarray
    heading: np.ndarray
    head_yaw: np.ndarray
    head_pitch: np.ndarray
    gait_phase: np.ndarray
    hip_swing: np.ndarray
    gesture: np.ndarray
    gesture_arm: np.ndarray
    point_azimuth: np.ndarray

    @property
    def last_frame(self) -> int:
        return self.first_frame + len(self.xy) - 1

    def row(self, frame_index: int) -> int | None:
        """The row of ``frame_index``, or None when the person is not in the scene then."""
        row = frame_index - self.first_frame
        return row if 0 <= row < len(self.xy) else None

    def pose(self, row: int) -> PoseState:
        """What the body's kinematics need at ``row``."""
        return PoseState(
            self.xy[row], float(self.heading[row]), float(self.head_yaw[row]), float(self.head_pitch[row]),
            float(self.gait_phase[row]), float(self.hip_swing[row]), self.gesture[row],
            int(self.gesture_arm[row]), float(self.point_azimuth[row]), float(self.time_s[row]),
        )


def _smooth(values: np.ndarray, sigma_s: float, fps: float) -> np.ndarray:
    return gaussian_filter1d(values, sigma_s * fps, axis=0, mode="nearest")


def _toward_camera(xy: np.ndarray) -> np.ndarray:
    """(F,) the ground-plane direction (rad) from positions (F, 2) to the camera at the origin."""
    return np.arctan2(-xy[:, 1], -xy[:, 0])


def sample_motion(plan: VisitPlan, fps: float) -> Motion:
    """Samples a visit at the scene's frame rate: smoothed path, heading, gait, head turns and gestures."""
    waypoints = np.asarray(plan.waypoints, dtype=np.float64)
    stops = {stop.at: stop for stop in plan.stops}
    key_times, key_points, stop_spans = [plan.start_s], [waypoints[0]], []
    for k in range(1, len(waypoints)):
        key_times.append(key_times[-1] + np.linalg.norm(waypoints[k] - waypoints[k - 1]) / plan.speed_mps)
        key_points.append(waypoints[k])
        if k in stops:
            stop_spans.append((key_times[-1], key_times[-1] + stops[k].duration_s, stops[k]))
            key_times.append(key_times[-1] + stops[k].duration_s)
            key_points.append(waypoints[k])
    start_s, end_s = key_times[0], key_times[-1]
    first, last = int(np.ceil(start_s * fps)), int(np.floor(end_s * fps))
    pad = int(np.ceil(3 * SMOOTH_PATH_S * fps)) + 1
    frames = np.arange(first - pad, last + pad + 1)
    t = frames / fps
    times, points = np.asarray(key_times), np.asarray(key_points)
    # Beyond the ends the person keeps walking, so smoothing does not slow them down at the edges of the scene.
    entry = (waypoints[1] - waypoints[0]) / np.linalg.norm(waypoints[1] - waypoints[0])
    leave = (waypoints[-1] - waypoints[-2]) / np.linalg.norm(waypoints[-1] - waypoints[-2])
    xy = np.stack([np.interp(t, times, points[:, 0]), np.interp(t, times, points[:, 1])], axis=1)
    xy += np.minimum(t - start_s, 0)[:, None] * plan.speed_mps * entry + np.maximum(t - end_s, 0)[:, None] * plan.speed_mps * leave
    xy = _smooth(xy, SMOOTH_PATH_S, fps)
    velocity = np.gradient(xy, 1.0 / fps, axis=0)
    speed = np.linalg.norm(velocity, axis=1)

    heading = np.where(speed > WALKING_SPEED_MPS, np.arctan2(velocity[:, 1], velocity[:, 0]), np.nan)
    for begin, end, stop in stop_spans:
        if stop.face_camera:
            turning = (t > begin + 0.3) & (t < end - 0.4)
            heading[turning] = _toward_camera(xy[turning])
    valid = np.flatnonzero(~np.isnan(heading))
    heading = heading[valid[np.clip(np.searchsorted(valid, np.arange(len(t)), side="right") - 1, 0, None)]]
    heading = _smooth(np.unwrap(heading), SMOOTH_HEADING_S, fps)

    hip_swing = MAX_HIP_SWING_RAD * np.clip(speed / 1.2, 0, 1.15)
    stride_m = 4 * LEG_LENGTH_M * (plan.appearance.height_m / 1.75) * np.sin(np.maximum(hip_swing, 1e-3))
    gait_phase = np.cumsum(2 * np.pi * speed / stride_m / fps)

    glances = sorted(plan.glances, key=lambda g: g.start_s)
    active = np.clip(np.searchsorted([g.start_s for g in glances], t - start_s, side="right") - 1, 0, None)
    yaw_target = np.zeros(len(t))
    pitch_target = np.array([glances[i].pitch_rad for i in active])
    for i, glance in enumerate(glances):
        rows = active == i
        if glance.kind == "camera":
            yaw_target[rows] = wrap_angle(_toward_camera(xy[rows]) - heading[rows])
        elif glance.kind == "angle":
            yaw_target[rows] = glance.yaw_rad
    head_yaw = np.clip(_smooth(np.clip(yaw_target, -1.5, 1.5), SMOOTH_HEAD_S, fps), -np.pi / 2, np.pi / 2)
    head_pitch = _smooth(pitch_target, SMOOTH_HEAD_S, fps)

    gesture = np.zeros((len(t), len(GESTURES)))
    gesture_arm = np.ones(len(t), np.int8)
    point_azimuth = np.zeros(len(t))
    for begin, end, stop in stop_spans:
        if stop.gesture is None or end - begin < 1.6:
            continue
        ramp = np.interp(t, [begin + 0.4, begin + 0.9, end - 0.8, end - 0.3], [0, 1, 1, 0], left=0, right=0)
        gesture[:, GESTURES.index(stop.gesture)] = np.maximum(gesture[:, GESTURES.index(stop.gesture)], ramp)
        during = (t >= begin) & (t <= end)
        gesture_arm[during] = 1 if stop.arm == "right" else -1
        point_azimuth[during] = stop.point_azimuth_rad
    keep = slice(pad, len(t) - pad)
    return Motion(
        first_frame=first,
        time_s=t[keep],
        xy=xy[keep],
        velocity=velocity[keep],
        heading=heading[keep],
        head_yaw=head_yaw[keep],
        head_pitch=head_pitch[keep],
        gait_phase=gait_phase[keep],
        hip_swing=hip_swing[keep],
        gesture=gesture[keep],
        gesture_arm=gesture_arm[keep],
        point_azimuth=point_azimuth[keep],
    )


MIN_CLEARANCE_M = 0.6  # random visits keep people at least this far apart (m)


def _edge_point(rng: np.random.Generator, half_view: float) -> np.ndarray:
    """Where a visit enters or leaves: 1.1 m beyond the left or right edge of the view (``half_view``: tan of half
    the horizontal field of view), 1.4-8.5 m ahead, inside the hall's side walls."""
    y = rng.uniform(1.4, min(8.5, 5.4 / half_view))
    return np.array([rng.choice([-1.0, 1.0]) * (half_view * y + 1.1), y])


def random_plan(rng: np.random.Generator, track_id: int, start_s: float, appearance: Appearance, half_view: float) -> VisitPlan:
    """A random visit: in from beyond an edge of the view, through 1-3 points in view (pausing at about half of
    them, maybe turning to the camera and gesturing), out beyond an edge; glances change every 0.8-3 s.

    Paths are redrawn until they keep clear of the pillars and the counter (the last of 100 draws is kept)."""
    for _ in range(100):
        entry, leave = _edge_point(rng, half_view), _edge_point(rng, half_view)
        inner_count = int(rng.integers(1, 4))
        y = rng.uniform(1.8, 9.2, inner_count)
        inner = np.column_stack([np.clip(rng.uniform(-0.9, 0.9, inner_count) * half_view * y, -6.0, 6.0), y])
        inner = inner[np.argsort(inner @ (leave - entry))]
        waypoints = np.array([entry, *inner, leave])
        if clear_of_obstacles(waypoints) and np.all(np.linalg.norm(np.diff(waypoints, axis=0), axis=1) > 0.5):
            break
    speed = float(rng.uniform(0.9, 1.5))
    stops = []
    for k in range(1, 1 + inner_count):
        if rng.random() < 0.5:
            arm = str(rng.choice(["left", "right"]))
            stops.append(
                Stop(
                    at=k,
                    duration_s=float(rng.uniform(1.5, 5.0)),
                    face_camera=bool(rng.random() < 0.5),
                    gesture=[None, *GESTURES][rng.choice(4, p=[0.3, 0.25, 0.25, 0.2])],
                    arm=arm,
                    point_azimuth_rad=float(rng.uniform(-0.3, 1.2)) * (1.0 if arm == "left" else -1.0),  # its own side
                )
            )
    duration_s = np.sum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1)) / speed + sum(stop.duration_s for stop in stops)
    glances, t = [], 0.0
    while t < duration_s:
        kind = str(rng.choice(["ahead", "camera", "angle"], p=[0.35, 0.3, 0.35]))
        glances.append(Glance(t, kind, float(rng.uniform(-np.pi / 2, np.pi / 2)), float(rng.uniform(-0.1, 0.2))))
        t += float(rng.uniform(0.8, 3.0))
    return VisitPlan(track_id, appearance, start_s, waypoints, speed, tuple(stops), tuple(glances))


def _closest_approach(a: Motion, b: Motion) -> float:
    """Closest approach (m) of two visits over the frames both are in the scene (inf if they never meet)."""
    first, last = max(a.first_frame, b.first_frame), min(a.last_frame, b.last_frame)
    if first > last:
        return np.inf
    rows = np.arange(first, last + 1)
    return float(np.min(np.linalg.norm(a.xy[rows - a.first_frame] - b.xy[rows - b.first_frame], axis=1)))


def random_plans(config: SceneConfig) -> list[VisitPlan]:
    """The visits of ``config.people`` walkers, each visiting the scene again and again over the recording (the
    first visits are under way when it starts). A visit that would bring two people closer than
    :data:`MIN_CLEARANCE_M` is redrawn (up to 30 times). Usually each visit is someone new; sometimes the same
    person comes back (with a new id). Track ids are 1, 2, … in the order the visits begin; visits entirely before
    or after the recording are left out."""
    rng = np.random.default_rng(config.seed)
    accepted: list[tuple[VisitPlan, Motion]] = []
    for _slot in range(config.people):
        start_s = -float(rng.uniform(0.0, 9.0))
        appearance = random_appearance(rng)
        while start_s < config.duration_s:
            for _attempt in range(30):
                plan = random_plan(rng, 0, start_s, appearance, config.half_view_slope)
                motion = sample_motion(plan, config.fps)
                if all(_closest_approach(motion, other) >= MIN_CLEARANCE_M for _, other in accepted):
                    break
            accepted.append((plan, motion))
            start_s = motion.time_s[-1] + float(rng.uniform(0.5, 3.0))
            if rng.random() > 0.3:
                appearance = random_appearance(rng)
    in_recording = [(p, m) for p, m in accepted if m.last_frame >= 0 and m.first_frame < config.frame_count]
    in_recording.sort(key=lambda pm: (pm[1].first_frame, pm[0].start_s))
    return [replace(plan, track_id=i + 1) for i, (plan, _) in enumerate(in_recording)]
