"""A procedurally rendered RGB-D recording of walking, looking and gesturing people, with exact ground truth.

The project's demo data and the test fixture of every stage: a hall seen from a robot's head camera (about 1.35 m
high, pitched slightly down, Asus-Xtion-like intrinsics), through which people walk along paths on the ground plane:
they enter from beyond the left or right edge of the view, stop, turn their heads, wave, point and
gesticulate, occlude one another and leave again. Everything is a function of :class:`SceneConfig` (its ``seed``).

How it is made:

* **Bodies** are articulated from ellipsoids and round cones (tapered capsules; see :mod:`.raycast`): head with
  face, hair, nose and ears, neck, torso, pelvis, upper and lower arms, hands, thighs, shins, feet, sometimes a
  backpack. Every pixel is ray-cast against the primitives whose projected box covers it, into a per-person z-buffer
  (which also gives each person's pixels when rendered alone), then composited by depth over a static background
  rendered once (tiled floor, walls with windows, posters and a door, ceiling lights, pillars, furniture).
* **Motion** is planned per *visit* (:class:`VisitPlan`: waypoints, walking speed, stops with gestures, glances) and
  sampled per frame into a :class:`Motion`: smooth paths, a gait whose phase follows the distance walked, arm swing,
  head turns relative to the body within ±90°.
* **Ground truth** is computed from the same geometry: see :class:`SyntheticFrame` and
  :meth:`SyntheticScene.render` for the exact definitions (boxes, visibility, yaw, joints, head size).

Ids: every visit is one track id, numbered 1, 2, … in the order the visits begin. A person keeps the id while in
the scene, also while briefly out of view or occluded; a person who leaves the scene and comes back later (the
same appearance, which happens) is a new visit with a new id.
"""

from __future__ import annotations

import enum
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d
from tqdm import tqdm

from detta_studio.geometry import project_points, wrap_angle
from detta_studio.recording import channels
from detta_studio.recording.raycast import EMPTY, Canvas, Ellipsoid, PixelRays, RoundCone, Window
from detta_studio.recording.writer import McapWriter
from detta_studio.types import (
    JOINT_NAMES,
    Frame,
    GroundPlane,
    GroundTruth,
    HeadOrientation,
    Intrinsics,
    Skeleton,
    Tracks,
    TrackState,
)


@dataclass(frozen=True)
class SceneConfig:
    """Everything that determines a synthetic recording."""

    seed: int = 0
    """Seeds every random choice (people, paths, noise): the same config gives the same bytes."""
    width: int = 640
    """Image width, pixels."""
    height: int = 480
    """Image height, pixels."""
    fps: float = 15.0
    """Frame rate, frames per second."""
    duration_s: float = 20.0
    """Length of the recording, seconds (``round(duration_s * fps)`` frames)."""
    people: int = 6
    """How many people are in the scene at a time: each walks visit after visit (pausing off-scene in between)."""
    camera_height_m: float = 1.35
    """Height of the optical centre above the floor, metres."""
    pitch_rad: float = 0.10
    """Downward tilt of the optical axis below the horizontal, radians."""
    fx: float = 525.0
    """Focal length along x, pixels (an Asus Xtion's colour camera at 640x480)."""
    fy: float = 525.0
    """Focal length along y, pixels."""
    max_depth_m: float = 9.5
    """Depth beyond this range is reported as unknown (0), metres."""
    jpeg_quality: int = 90
    """Quality of the colour frames' JPEG encoding, 1-100."""

    @property
    def frame_count(self) -> int:
        return int(round(self.duration_s * self.fps))

    @property
    def intrinsics(self) -> Intrinsics:
        """Pinhole intrinsics with the principal point at the image centre, no distortion."""
        return Intrinsics(self.fx, self.fy, self.width / 2.0, self.height / 2.0, self.width, self.height)

    @property
    def ground_plane(self) -> GroundPlane:
        return GroundPlane(self.camera_height_m, self.pitch_rad)

    def timestamp_ns(self, index: int) -> int:
        """Capture time of frame ``index``: ``round(index · 1e9 / fps)`` ns."""
        return int(round(index * 1e9 / self.fps))


class Part(enum.IntEnum):
    """Body parts, as labelled in :attr:`SyntheticFrame.parts`."""

    HEAD = 0
    HAIR = 1
    NOSE = 2
    EAR = 3
    NECK = 4
    TORSO = 5
    PELVIS = 6
    UPPER_ARM = 7
    FOREARM = 8
    HAND = 9
    THIGH = 10
    SHIN = 11
    FOOT = 12
    BACKPACK = 13


HEAD_PARTS = (Part.HEAD, Part.HAIR, Part.NOSE, Part.EAR)
"""The parts that make up the head (what a head crop shows)."""


# ----------------------------------------------------------------------------------------------------------------
# Appearance and painters
# ----------------------------------------------------------------------------------------------------------------

SKIN_TONES = ((0.94, 0.79, 0.68), (0.88, 0.69, 0.56), (0.78, 0.58, 0.44), (0.64, 0.46, 0.33), (0.48, 0.33, 0.23), (0.34, 0.23, 0.16))
HAIR_COLOURS = ((0.06, 0.05, 0.05), (0.16, 0.11, 0.07), (0.32, 0.21, 0.12), (0.70, 0.57, 0.34), (0.58, 0.57, 0.55), (0.42, 0.18, 0.08))
TROUSER_COLOURS = ((0.19, 0.25, 0.40), (0.10, 0.10, 0.11), (0.58, 0.52, 0.38), (0.33, 0.33, 0.35), (0.13, 0.15, 0.26), (0.30, 0.22, 0.16))
SHOE_COLOURS = ((0.08, 0.08, 0.08), (0.85, 0.85, 0.83), (0.30, 0.20, 0.12), (0.20, 0.20, 0.24))


@dataclass(frozen=True)
class Appearance:
    """What a person looks like. Colours are RGB in [0, 1].

    ``height_m``: standing height, m. ``build``: width relative to an average body (about 0.9-1.15);
    ``shoulders`` and ``hips``: their widths relative to that (figures differ). ``hair_style``: ``short``, ``long``
    or ``bald``. ``top_style``: ``tshirt``, ``longsleeve``, ``striped`` or ``jacket`` (``second_colour`` is the
    stripes' or the shirt's under the jacket). ``legwear``: ``trousers``, ``shorts`` (bare shins) or ``skirt`` (to the
    knees, in the trousers' colour). ``backpack``: its colour, or None.
    """

    height_m: float
    build: float
    shoulders: float
    hips: float
    skin: tuple[float, float, float]
    hair: tuple[float, float, float]
    hair_style: str
    top: tuple[float, float, float]
    top_style: str
    second_colour: tuple[float, float, float]
    trousers: tuple[float, float, float]
    legwear: str
    shoes: tuple[float, float, float]
    backpack: tuple[float, float, float] | None
    beard: bool


def _random_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    """A clothing colour: any hue, muted or saturated, dark to light (HSV sampled, returned as RGB)."""
    hue = rng.uniform(0, 180)
    saturation = rng.choice([rng.uniform(0.05, 0.25), rng.uniform(0.35, 0.85)])
    value = rng.uniform(0.25, 0.92)
    hsv = np.uint8([[[hue, saturation * 255, value * 255]]])
    return tuple(float(c) / 255.0 for c in cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0])


def random_appearance(rng: np.random.Generator) -> Appearance:
    """Draws a plausible person: a figure (broader shoulders or broader hips, taller or shorter on average), a skin
    tone, hair, and an outfit."""
    pick = lambda palette: tuple(palette[rng.integers(len(palette))])  # noqa: E731
    broad_shoulders = rng.random() < 0.5
    if broad_shoulders:
        height, shoulders, hips = rng.normal(1.78, 0.07), rng.uniform(1.0, 1.07), rng.uniform(0.95, 1.02)
        hair_style = str(rng.choice(["short", "long", "bald"], p=[0.78, 0.1, 0.12]))
        legwear = str(rng.choice(["trousers", "shorts"], p=[0.85, 0.15]))
    else:
        height, shoulders, hips = rng.normal(1.65, 0.07), rng.uniform(0.88, 0.96), rng.uniform(1.02, 1.1)
        hair_style = str(rng.choice(["short", "long"], p=[0.3, 0.7]))
        legwear = str(rng.choice(["trousers", "shorts", "skirt"], p=[0.6, 0.1, 0.3]))
    return Appearance(
        height_m=float(np.clip(height, 1.5, 1.97)),
        build=float(rng.uniform(0.92, 1.12)),
        shoulders=float(shoulders),
        hips=float(hips),
        skin=pick(SKIN_TONES),
        hair=pick(HAIR_COLOURS),
        hair_style=hair_style,
        top=_random_colour(rng),
        top_style=str(rng.choice(["tshirt", "longsleeve", "striped", "jacket"], p=[0.35, 0.25, 0.15, 0.25])),
        second_colour=_random_colour(rng),
        trousers=pick(TROUSER_COLOURS) if legwear != "skirt" else _random_colour(rng),
        legwear=legwear,
        shoes=pick(SHOE_COLOURS),
        backpack=_random_colour(rng) if rng.random() < 0.25 else None,
        beard=bool(broad_shoulders and hair_style != "long" and rng.random() < 0.25),
    )


def _folds(surface: np.ndarray, strength: float) -> np.ndarray:
    """(N,) a smooth brightness modulation that moves with the surface (cloth folds), about 1 ± strength."""
    return 1.0 + strength * np.sin(9.0 * surface[:, 0] + 4.0 * surface[:, 1]) * np.cos(5.0 * surface[:, 2] - 3.0 * surface[:, 0])


@dataclass(frozen=True)
class Solid:
    """One colour with gentle folds."""

    colour: tuple[float, float, float]
    folds: float = 0.05

    def __call__(self, surface: np.ndarray) -> np.ndarray:
        return np.asarray(self.colour, np.float32) * _folds(surface, self.folds)[:, None]


@dataclass(frozen=True)
class Sleeve:
    """A limb (round cone) clothed from its start up to ``hem`` (0..1 along the axis), bare beyond."""

    cloth: tuple[float, float, float]
    skin: tuple[float, float, float]
    hem: float

    def __call__(self, surface: np.ndarray) -> np.ndarray:
        clothed = (surface[:, 0] < self.hem)[:, None]
        cloth = np.asarray(self.cloth, np.float32) * _folds(surface, 0.06)[:, None]
        return np.where(clothed, cloth, np.asarray(self.skin, np.float32))


@dataclass(frozen=True)
class Top:
    """The torso's clothing (an ellipsoid's unit-sphere coordinates: x right, y forward, z up)."""

    colour: tuple[float, float, float]
    style: str
    second_colour: tuple[float, float, float]

    def __call__(self, surface: np.ndarray) -> np.ndarray:
        base = np.asarray(self.colour, np.float32)
        second = np.asarray(self.second_colour, np.float32)
        colour = np.broadcast_to(base, surface.shape).copy()
        if self.style == "striped":
            colour[np.sin(surface[:, 2] * 14.0) > 0.2] = second
        elif self.style == "jacket":  # open at the front, showing the shirt beneath
            colour[(surface[:, 1] > 0.55) & (np.abs(surface[:, 0]) < 0.22)] = second
        return colour * _folds(surface, 0.06)[:, None]


@dataclass(frozen=True)
class Face:
    """Paints a head ellipsoid (unit-sphere coordinates: x right, y forward = the face, z up): skin on the face,
    hair on top and at the back down to a hairline, eyes, eyebrows, mouth, sometimes a beard."""

    skin: tuple[float, float, float]
    hair: tuple[float, float, float]
    hair_style: str
    beard: bool

    def __call__(self, surface: np.ndarray) -> np.ndarray:
        x, y, z = surface[:, 0], surface[:, 1], surface[:, 2]
        skin = np.asarray(self.skin, np.float32)
        hair = np.asarray(self.hair, np.float32)
        colour = np.broadcast_to(skin, surface.shape).copy()
        front = np.clip((y + 0.15) / 0.75, 0.0, 1.0)  # 0 at the back and sides, 1 on the face
        back_line = {"short": -0.25, "long": -1.1, "bald": 0.55}[self.hair_style]
        front_line = 0.62 if self.hair_style != "bald" else 1.1
        hairline = back_line + (front_line - back_line) * front * front * (3 - 2 * front)
        colour[z > hairline] = hair
        on_face = y > 0.55
        for side in (-1.0, 1.0):
            eye = on_face & (((x - side * 0.36) / 0.15) ** 2 + ((z - 0.14) / 0.085) ** 2 < 1.0)
            colour[eye] = (0.93, 0.92, 0.90)
            iris = on_face & (((x - side * 0.35) / 0.08) ** 2 + ((z - 0.14) / 0.08) ** 2 < 1.0)
            colour[iris] = (0.10, 0.07, 0.06)
            brow = on_face & (((x - side * 0.36) / 0.2) ** 2 + ((z - 0.31) / 0.05) ** 2 < 1.0)
            colour[brow] = hair * 0.8
        mouth = on_face & ((x / 0.26) ** 2 + ((z + 0.47) / 0.065) ** 2 < 1.0)
        colour[mouth] = skin * np.float32([0.72, 0.45, 0.45])
        if self.beard:
            colour[(y > 0.25) & (z < -0.38) & (z > -0.95 + 0.5 * (1 - y)) & ~mouth] = hair
        return colour


# ----------------------------------------------------------------------------------------------------------------
# Visits: plans and sampled motion
# ----------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Stop:
    """A pause at waypoint ``at`` (index into :attr:`VisitPlan.waypoints`) for ``duration_s`` seconds.

    ``face_camera``: turn the body towards the camera. ``gesture``: ``wave``, ``point``, ``talk`` or None, with
    ``arm`` ``left`` or ``right``; ``point_azimuth_rad``: where a point goes, relative to the body's forward
    direction (+ = to the person's left, counter-clockwise seen from above).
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
    ``waypoints`` (K, 2) ground-plane metres at ``speed_mps``, pausing at ``stops``, looking as ``glances`` say."""

    track_id: int
    appearance: Appearance
    start_s: float
    waypoints: np.ndarray
    speed_mps: float
    stops: tuple[Stop, ...] = ()
    glances: tuple[Glance, ...] = (Glance(0.0, "ahead"),)


GESTURES = ("wave", "point", "talk")

SMOOTH_PATH_S = 0.35  # temporal smoothing of positions (rounds corners, eases in and out of stops), s
SMOOTH_HEADING_S = 0.25  # of the body's heading, s
SMOOTH_HEAD_S = 0.12  # of head turns, s
WALKING_SPEED_MPS = 0.3  # slower than this the body keeps its heading (m/s)
MAX_HIP_SWING_RAD = 0.42  # hip flexion amplitude at a brisk walk
LEG_LENGTH_M = 0.86  # hip to ankle of a 1.75 m person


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


# ----------------------------------------------------------------------------------------------------------------
# The body: forward kinematics and primitives
# ----------------------------------------------------------------------------------------------------------------


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _camera_rotation(ground: GroundPlane) -> np.ndarray:
    """(3, 3) rotation taking ground-frame directions to camera-frame directions (see GroundPlane)."""
    s, c = np.sin(ground.pitch_rad), np.cos(ground.pitch_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, -s, -c], [0.0, c, -s]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _frame_along(axis: np.ndarray, width_hint: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose columns are (width, axis, thickness): ``axis`` exactly, width as near the hint."""
    axis = _unit(axis)
    width = width_hint - (width_hint @ axis) * axis
    width = _unit(width if np.linalg.norm(width) > 1e-6 else np.cross(axis, [0.0, 0.0, 1.0]) + [1e-3, 0, 0])
    return np.stack([width, axis, np.cross(width, axis)], axis=1)


@dataclass(frozen=True)
class PoseState:
    """One frame of a :class:`Motion` (the scalars the body's kinematics need)."""

    xy: np.ndarray
    heading: float
    head_yaw: float
    head_pitch: float
    gait_phase: float
    hip_swing: float
    gesture: np.ndarray
    gesture_arm: int
    point_azimuth: float
    time_s: float

    @classmethod
    def of(cls, motion: Motion, row: int) -> PoseState:
        return cls(
            motion.xy[row], float(motion.heading[row]), float(motion.head_yaw[row]), float(motion.head_pitch[row]),
            float(motion.gait_phase[row]), float(motion.hip_swing[row]), motion.gesture[row],
            int(motion.gesture_arm[row]), float(motion.point_azimuth[row]), float(motion.time_s[row]),
        )


def _arm_directions(side: int, state: PoseState) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (body frame: x right, y forward, z up) of the upper arm and forearm of the arm on ``side``
    (+1 right, -1 left), blending the walking swing with the gesture the arm makes."""
    swing_amount = state.hip_swing / MAX_HIP_SWING_RAD
    leg_phase = state.gait_phase + (0.0 if side > 0 else np.pi)  # an arm swings with the opposite leg
    swing = 0.38 * swing_amount * np.sin(leg_phase) - 0.04
    bend = 0.22 + 0.35 * swing_amount * max(0.0, np.sin(leg_phase))
    upper = _unit(np.array([side * 0.16, np.sin(swing), -np.cos(swing)]))
    fore = _unit(np.array([side * 0.1, np.sin(swing + bend), -np.cos(swing + bend)]))
    weight = state.gesture if state.gesture_arm == side else np.zeros(len(GESTURES))
    t = state.time_s
    if weight.sum() > 0:
        sway = 0.45 * np.sin(2 * np.pi * 1.7 * t)
        azimuth = state.point_azimuth
        targets = {
            "wave": (_unit(np.array([side * 0.9, 0.3, -0.05])), _unit(np.array([side * np.sin(sway), 0.25, np.cos(sway)]))),
            "point": (_unit(np.array([-np.sin(azimuth), np.cos(azimuth), 0.05])),) * 2,
            "talk": (
                _unit(np.array([side * 0.2, 0.25, -0.95])),
                _unit(np.array([side * 0.25, 0.95, 0.15 + 0.35 * np.sin(2 * np.pi * 1.1 * t + side)])),
            ),
        }
        rest = 1.0 - weight.sum()
        upper = _unit(rest * upper + sum(w * targets[g][0] for g, w in zip(GESTURES, weight)))
        fore = _unit(rest * fore + sum(w * targets[g][1] for g, w in zip(GESTURES, weight)))
    return upper, fore


@dataclass(frozen=True)
class Body:
    """One person posed in one frame: the GT joints and the primitives that draw them, in the camera frame.

    ``joints``: (8, 3) camera-frame positions, m, in :data:`JOINT_NAMES` order. ``joint_radii``: (8,) how far the
    body's surface may lie in front of each joint, m (the margin of the occlusion test). ``crown``: (3,) top of the
    head along its up axis. ``head_forward``: (3,) unit ground-frame direction the face looks.
    ``primitives``: (primitive, painter, part) triples.
    """

    joints: np.ndarray
    joint_radii: np.ndarray
    crown: np.ndarray
    head_forward: np.ndarray
    primitives: list


def pose_body(appearance: Appearance, state: PoseState, ground: GroundPlane) -> Body:
    """Forward kinematics: poses an articulated body and returns its joints and primitives (camera frame)."""
    s = appearance.height_m / 1.75  # lengths scale with height
    w = s * appearance.build  # widths also with build
    shoulder_w, hip_w = w * appearance.shoulders, w * appearance.hips
    hs = s**0.4  # heads vary less than bodies
    amount = state.hip_swing / MAX_HIP_SWING_RAD
    body = {}  # named points in the body frame: x right, y forward, z up, origin on the floor between the feet

    # Legs: hip flexion ± swing, knee bent most early in the swing phase, the foot about square to the shin.
    legs = {}
    for side in (-1, 1):
        phase = state.gait_phase + (0.0 if side < 0 else np.pi)
        hip_angle = state.hip_swing * np.sin(phase)
        knee_angle = 0.05 + 2.3 * state.hip_swing * max(0.0, np.cos(phase + 0.4)) ** 2
        shin_angle = hip_angle - knee_angle
        hip = np.array([side * 0.09 * hip_w, 0.0, 0.93 * s])
        knee = hip + 0.43 * s * _unit(np.array([side * 0.02, np.sin(hip_angle), -np.cos(hip_angle)]))
        ankle = knee + 0.43 * s * np.array([0.0, np.sin(shin_angle), -np.cos(shin_angle)])
        foot = np.array([0.0, np.cos(shin_angle - 0.25), np.sin(shin_angle - 0.25)])
        legs[side] = (hip, knee, ankle, ankle - 0.04 * s * foot, ankle + 0.15 * s * foot)
    foot_radius = 0.042 * w
    lowest = min(min(leg[3][2], leg[4][2]) for leg in legs.values()) - foot_radius
    lift = np.array([0.0, 0.0, -lowest])  # the lowest foot touches the floor

    # Upper body: a slight forward lean while walking and shoulders counter-rotating against the hips.
    pelvis = np.array([0.0, -0.01 * s, 0.93 * s])
    upper_rotation = _rot_z(-0.12 * amount * np.sin(state.gait_phase)) @ _rot_x(-0.06 * amount)

    def spine(point: np.ndarray) -> np.ndarray:
        return pelvis + upper_rotation @ (point - pelvis)

    body["torso"] = spine(np.array([0.0, 0.0, 1.18 * s]))
    body["chest"] = spine(np.array([0.0, -0.005 * s, 1.3 * s]))
    body["neck_joint"] = spine(np.array([0.0, -0.01 * s, 1.455 * s]))
    body["neck_base"] = spine(np.array([0.0, -0.015 * s, 1.42 * s]))
    body["shoulder_top"] = {side: spine(np.array([side * 0.155 * shoulder_w, -0.012 * s, 1.4 * s])) for side in (-1, 1)}
    pivot = spine(np.array([0.0, -0.005 * s, 1.555 * s]))
    head_rotation = _rot_z(state.head_yaw) @ _rot_x(-state.head_pitch)
    head_radii = np.array([0.077, 0.097, 0.113]) * hs
    body["head"] = pivot + head_rotation @ np.array([0.0, 0.012, 0.075]) * hs
    arms = {}
    for side in (-1, 1):
        shoulder = spine(np.array([side * 0.175 * shoulder_w, -0.01 * s, 1.425 * s]))
        upper, fore = _arm_directions(side, state)
        elbow = shoulder + 0.29 * s * upper
        wrist = elbow + 0.255 * s * fore
        arms[side] = (shoulder, elbow, wrist, fore)

    # Body frame → ground frame → camera frame.
    heading = state.heading - np.pi / 2  # the body's forward (+y) points along the heading
    to_ground = _rot_z(heading)
    lean = upper_rotation
    offset = np.array([state.xy[0], state.xy[1], 0.0])
    cam_rotation = _camera_rotation(ground)
    camera_position = np.array([0.0, 0.0, ground.camera_height_m])

    def cam(point: np.ndarray) -> np.ndarray:
        return cam_rotation @ (to_ground @ (point + lift) + offset - camera_position)

    def cam_axes(axes_body: np.ndarray) -> np.ndarray:
        return cam_rotation @ to_ground @ axes_body

    a = appearance
    sleeve_hem = {"tshirt": 0.55, "striped": 0.55}.get(a.top_style, 2.0)
    skin, top = Solid(a.skin, 0.0), a.top
    primitives: list = []

    def add(primitive, painter, part: Part) -> None:
        primitives.append((primitive, painter, part))

    trousers = Solid(a.trousers, 0.07)
    add(Ellipsoid(cam(pelvis), cam_axes(_rot_z(0.08 * amount * np.sin(state.gait_phase))), np.array([0.165 * hip_w, 0.11 * w, 0.12 * s])), trousers, Part.PELVIS)
    shirt = Top(top, a.top_style, a.second_colour)
    add(Ellipsoid(cam(body["torso"]), cam_axes(lean), np.array([0.162 * w, 0.108 * w, 0.3 * s])), shirt, Part.TORSO)
    add(Ellipsoid(cam(body["chest"]), cam_axes(lean), np.array([0.158 * shoulder_w, 0.106 * w, 0.15 * s])), shirt, Part.TORSO)
    if a.legwear == "skirt":  # a flared cone cut open at the hem, swinging out with the knees
        knees_y = [legs[side][1][1] for side in (-1, 1)]
        hem_z = 0.56 * s
        hem = np.array([0.0, float(np.mean(knees_y)), hem_z - 0.08 * s])
        hem_radius = max(0.23 * hip_w, abs(knees_y[0] - knees_y[1]) / 2 + 0.09 * w)
        down = cam_axes(np.array([0.0, 0.0, -1.0]))
        cut = (down, float(down @ cam(np.array([0.0, 0.0, hem_z]))))
        add(RoundCone(cam(pelvis + [0.0, 0.0, 0.02 * s]), cam(hem), 0.19 * hip_w, hem_radius, cut), trousers, Part.PELVIS)
    for side in (-1, 1):  # the shoulders slope from the neck to the arms
        add(RoundCone(cam(body["neck_base"]), cam(body["shoulder_top"][side]), 0.07 * w, 0.068 * w), Solid(top, 0.03), Part.TORSO)
    add(RoundCone(cam(body["neck_base"]), cam(pivot), 0.058 * w, 0.048 * w), skin, Part.NECK)
    for side in (-1, 1):
        hip, knee, ankle, heel, toe = legs[side]
        bare_thigh = {"trousers": 2.0, "shorts": 0.6, "skirt": -1.0}[a.legwear]
        add(RoundCone(cam(hip), cam(knee), 0.085 * w, 0.056 * w), Sleeve(a.trousers, a.skin, bare_thigh), Part.THIGH)
        add(RoundCone(cam(knee), cam(ankle), 0.054 * w, 0.039 * w), trousers if a.legwear == "trousers" else skin, Part.SHIN)
        add(RoundCone(cam(heel), cam(toe), foot_radius, 0.034 * w), Solid(a.shoes, 0.0), Part.FOOT)
        shoulder, elbow, wrist, fore = arms[side]
        add(RoundCone(cam(shoulder), cam(elbow), 0.054 * w, 0.039 * w), Sleeve(top, a.skin, sleeve_hem), Part.UPPER_ARM)
        add(RoundCone(cam(elbow), cam(wrist), 0.037 * w, 0.027 * w), Sleeve(top, a.skin, 2.0 if sleeve_hem > 1 else -1.0), Part.FOREARM)
        hand_axes = _frame_along(fore, np.array([0.0, 1.0, 0.0]) if state.gesture[0] < 0.5 else np.array([1.0, 0.0, 0.0]))
        add(Ellipsoid(cam(wrist + 0.075 * s * fore), cam_axes(hand_axes), np.array([0.042 * w, 0.085 * s, 0.02 * w])), skin, Part.HAND)

    head_axes = cam_axes(head_rotation)
    head_centre = body["head"]
    add(Ellipsoid(cam(head_centre), head_axes, head_radii), Face(a.skin, a.hair, a.hair_style, a.beard), Part.HEAD)
    if a.hair_style != "bald":
        cap = head_centre + head_rotation @ (np.array([0.0, -0.09, 0.1]) * head_radii)
        add(Ellipsoid(cam(cap), head_axes, head_radii * np.array([1.06, 1.0, 0.98])), Solid(a.hair, 0.08), Part.HAIR)
    if a.hair_style == "long":
        tail = head_centre + head_rotation @ (np.array([0.0, -0.45, -0.6]) * head_radii)
        add(Ellipsoid(cam(tail), head_axes, head_radii * np.array([0.95, 0.55, 0.95])), Solid(a.hair, 0.08), Part.HAIR)
    nose = head_centre + head_rotation @ (np.array([0.0, 0.93, -0.12]) * head_radii)
    add(Ellipsoid(cam(nose), head_axes, np.array([0.012, 0.022, 0.026]) * hs), skin, Part.NOSE)
    for side in (-1, 1):
        ear = head_centre + head_rotation @ (np.array([side * 0.96, -0.05, -0.02]) * head_radii)
        add(Ellipsoid(cam(ear), head_axes, np.array([0.012, 0.024, 0.03]) * hs), skin, Part.EAR)
    if a.backpack is not None:
        pack = spine(np.array([0.0, -0.17 * w, 1.24 * s]))
        add(Ellipsoid(cam(pack), cam_axes(lean), np.array([0.14 * w, 0.08 * w, 0.19 * s])), Solid(a.backpack, 0.05), Part.BACKPACK)

    joints_body = [head_centre, body["neck_joint"], arms[-1][0], arms[1][0], arms[-1][1], arms[1][1], arms[-1][2], arms[1][2]]
    joints = np.stack([cam(p) for p in joints_body])
    # How far in front of each joint the body's own surface may be: the head's radius, the shoulders' bulk over
    # the base of the neck seen from the side, the shoulder and arm radii; plus slack. Metres.
    radii = np.array([0.17, 0.25, 0.17, 0.17, 0.11, 0.11, 0.1, 0.1]) * w
    crown = cam(head_centre + head_rotation @ np.array([0.0, 0.0, head_radii[2]]))
    head_forward = to_ground @ head_rotation @ np.array([0.0, 1.0, 0.0])
    return Body(joints, radii, crown, head_forward, primitives)


# ----------------------------------------------------------------------------------------------------------------
# The scene
# ----------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SyntheticFrame:
    """One rendered frame and its exact ground truth.

    ``frame``: the camera frame as a recording gives it (RGB before JPEG; depth in metres with the sensor noise
    model, 0 = unknown). ``ground_truth``: see :meth:`SyntheticScene.render`. ``joints_camera``: (N, 8, 3) the GT
    joints in the camera frame, m, rows as the ground truth's. ``person_ids``: (H, W) int64, the track id of the
    person seen at each pixel, 0 for the background. ``parts``: (H, W) int8 :class:`Part` seen at each pixel, -1 for
    the background. ``true_depth``: (H, W) float32 noise-free camera z of what each pixel sees, m.
    """

    frame: Frame
    ground_truth: GroundTruth
    joints_camera: np.ndarray
    person_ids: np.ndarray
    parts: np.ndarray
    true_depth: np.ndarray


@dataclass(frozen=True)
class _Room:
    """The hall's layout, ground-frame metres."""

    left_wall_x: float = -7.0
    right_wall_x: float = 7.5
    back_wall_y: float = 12.5
    ceiling_z: float = 3.4
    door_x: tuple[float, float] = (-1.6, -0.4)  # the open door in the back wall
    door_top_z: float = 2.2
    pillars: tuple[tuple[float, float], ...] = ((-2.9, 6.6), (3.4, 9.0))  # centres; radius PILLAR_RADIUS_M
    counter: tuple[float, float, float, float] = (-5.2, -2.6, 10.5, 11.3)  # x0, x1, y0, y1; 1.05 m high
    bench: tuple[float, float, float, float] = (1.2, 3.6, 11.9, 12.4)  # 0.45 m high


PILLAR_RADIUS_M = 0.32
ROOM = _Room()
LIGHT_GROUND = np.array([-0.35, -0.6, 1.0]) / np.linalg.norm([-0.35, -0.6, 1.0])  # towards the light, ground frame


class SyntheticScene:
    """The scene of one :class:`SceneConfig`: background, people and their visits; renders any frame on demand.

    ``plans``: the visits to show; by default drawn from ``config.seed``. Rendering frame ``i`` depends only on the
    config, the plans and ``i``, so frames can be rendered in any order.
    """

    def __init__(self, config: SceneConfig = SceneConfig(), plans: list[VisitPlan] | None = None) -> None:
        self.config = config
        self.intrinsics = config.intrinsics
        self.ground_plane = config.ground_plane
        self.rays = PixelRays(self.intrinsics)
        self.plans = _random_plans(config) if plans is None else list(plans)
        self.motions = [sample_motion(plan, config.fps) for plan in self.plans]
        rows, cols = np.mgrid[0 : config.height, 0 : config.width]
        radius2 = ((cols - config.width / 2) ** 2 + (rows - config.height / 2) ** 2) / (config.width / 2) ** 2
        self._vignette = (1.0 - 0.16 * radius2).astype(np.float32)[..., None]  # the lens darkens the corners
        self._background = _render_background(config, self._vignette)
        rotation = _camera_rotation(self.ground_plane)
        self._light = (rotation @ LIGHT_GROUND).astype(np.float32)
        self._up = (rotation @ np.array([0.0, 0.0, 1.0])).astype(np.float32)

    def __len__(self) -> int:
        return self.config.frame_count

    def render(self, index: int) -> SyntheticFrame:
        """Renders frame ``index`` and its ground truth.

        Ground truth covers every person with at least one pixel in the image when rendered alone (so also people
        fully hidden behind others, with visibility 0), in id order:

        * box: the tight box of the person's pixels rendered alone (amodal with respect to occlusion by other people
          and furniture), clipped to the image; pixels (x, y, w, h).
        * visibility: pixels where the person is seen / pixels of the person rendered alone (both inside the image).
        * ``ground_xy`` / ``ground_velocity``: the body's position between the feet, m, and its velocity, m/s.
        * ``age``: frames since the visit began (which may precede the recording); ``state`` CONFIRMED.
        * head yaw: the project's convention (types.py), from the head's actual facing direction and the line of
          sight from the camera to the head, both projected on the ground plane.
        * joints: the 8 joints projected (px); ``visible`` is False outside the image and where the pixel at the
          joint shows something else (another person, furniture) or the person's own surface lies nearer than the
          joint's margin (:attr:`Body.joint_radii`: self-occlusion, e.g. the far shoulder); confidence 1.
        * ``head_size_px``: distance in the image between the projected crown of the head and the neck joint
          (about 0.28 m in 3-D), the head segment PCKh normalises by.
        """
        config = self.config
        background = self._background
        rgb = background.rgb.copy()
        depth = background.depth.copy()
        person_row = np.full(depth.shape, -1, np.int16)
        parts = np.full(depth.shape, -1, np.int8)
        present = [(plan, motion, motion.row(index)) for plan, motion in zip(self.plans, self.motions)]
        present = [(plan, motion, PoseState.of(motion, row)) for plan, motion, row in present if row is not None]
        for _, _, state in present:
            self._cast_shadow(rgb, state.xy)
        people = []
        for row, (plan, motion, state) in enumerate(present):
            body = pose_body(plan.appearance, state, self.ground_plane)
            canvas = self._draw(body)
            if canvas is None:
                continue
            rows, cols = canvas.window.slices()
            nearer = canvas.depth < depth[rows, cols]
            depth[rows, cols][nearer] = canvas.depth[nearer]
            rgb[rows, cols][nearer] = (self._shade(canvas) * self._vignette[rows, cols])[nearer]
            person_row[rows, cols][nearer] = row
            parts[rows, cols][nearer] = canvas.part[nearer]
            people.append((row, plan, motion, body, canvas))

        noise = np.random.default_rng([config.seed, 1, index])
        image = cv2.GaussianBlur(rgb, (3, 3), 0.6)  # the lens's softness; also anti-aliases the edges
        image += noise.integers(-2, 3, image.shape, dtype=np.int8) * np.float32(1.0 / 255.0)  # sensor noise
        rgb8 = cv2.convertScaleAbs(image, alpha=255.0)  # rounds and saturates to uint8
        truth, joints_camera = self._ground_truth(index, people, depth, person_row)
        ids = np.zeros(len(present) + 1, np.int64)
        ids[[row for row, *_ in people]] = [plan.track_id for _, plan, *_ in people]
        frame = Frame(
            config.timestamp_ns(index), index, rgb8, _sensor_depth(depth, config, noise), self.intrinsics, self.ground_plane
        )
        return SyntheticFrame(frame, truth, joints_camera, ids[person_row], parts, depth)

    def frames(self) -> Iterator[SyntheticFrame]:
        """Renders every frame in order."""
        for index in range(len(self)):
            yield self.render(index)

    # -- rendering ----------------------------------------------------------------------------------------------
    def _draw(self, body: Body) -> Canvas | None:
        """Ray-casts a body alone into a canvas over its projected box (None when it is not in the image)."""
        windows = [primitive.window(self.rays) for primitive, _, _ in body.primitives]
        window = EMPTY
        for w in windows:
            window = window.union(w)
        window = window.clip(self.rays.image)
        if window.empty:
            return None
        canvas = Canvas(window)
        for (primitive, painter, part), primitive_window in zip(body.primitives, windows):
            canvas.draw(self.rays, primitive, painter, int(part), primitive_window)
        return canvas if np.isfinite(canvas.depth).any() else None

    def _shade(self, canvas: Canvas) -> np.ndarray:
        """(h, w, 3) float32 colour: albedo lit by a key light, a sky-floor hemisphere and ambient light."""
        diffuse = np.maximum(canvas.normal @ self._light, 0)
        hemisphere = 0.5 + 0.5 * (canvas.normal @ self._up)
        return canvas.albedo * (0.38 + 0.42 * diffuse + 0.26 * hemisphere)[..., None]

    def _cast_shadow(self, rgb: np.ndarray, xy: np.ndarray) -> None:
        """Darkens the floor under a person (a soft contact shadow, slightly away from the light)."""
        background = self._background
        centre = xy - 0.25 * LIGHT_GROUND[:2]
        corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * 0.9 + centre
        points = self.ground_plane.ground_to_camera(np.column_stack([corners, np.zeros(4)]))
        if (points[:, 2] < 0.2).any():
            return
        px = project_points(points, self.intrinsics)
        window = Window(int(px[:, 1].min()), int(px[:, 1].max()) + 1, int(px[:, 0].min()), int(px[:, 0].max()) + 1).clip(self.rays.image)
        if window.empty:
            return
        rows, cols = window.slices()
        floor = background.floor_xy[rows, cols]
        distance2 = np.sum((floor - centre.astype(np.float32)) ** 2 / np.float32([0.28, 0.2]) ** 2, axis=-1)
        factor = 1.0 - 0.45 * np.exp(-np.nan_to_num(distance2, nan=1e6))
        rgb[rows, cols] *= factor[..., None].astype(np.float32)

    # -- ground truth -------------------------------------------------------------------------------------------
    def _ground_truth(self, index: int, people: list, depth: np.ndarray, person_row: np.ndarray) -> tuple[GroundTruth, np.ndarray]:
        """The frame's ground truth (see :meth:`render`) and the (N, 8, 3) camera-frame joints of its rows."""
        k = self.intrinsics
        people = sorted(people, key=lambda p: p[1].track_id)
        boxes, visibility, ground_xy, velocity, ages, yaws, joints_px, visible, head_sizes = ([] for _ in range(9))
        for row, plan, motion, body, canvas in people:
            alone = np.isfinite(canvas.depth)
            r = np.flatnonzero(alone.any(axis=1))
            c = np.flatnonzero(alone.any(axis=0))
            top, left = canvas.window.top + r[0], canvas.window.left + c[0]
            boxes.append([left, top, c[-1] - c[0] + 1, r[-1] - r[0] + 1])
            visibility.append(np.count_nonzero(person_row == row) / np.count_nonzero(alone))
            mrow = motion.row(index)
            ground_xy.append(motion.xy[mrow])
            velocity.append(motion.velocity[mrow])
            ages.append(index - motion.first_frame)
            head_xy = self.ground_plane.camera_to_ground(body.joints[:1])[0, :2]
            facing = np.arctan2(body.head_forward[1], body.head_forward[0])
            yaws.append(float(wrap_angle(facing - np.arctan2(-head_xy[1], -head_xy[0]))))
            px = project_points(body.joints, k)
            col, line = np.floor(px[:, 0]).astype(int), np.floor(px[:, 1]).astype(int)
            inside = (col >= 0) & (col < k.width) & (line >= 0) & (line < k.height)
            col, line = np.clip(col, 0, k.width - 1), np.clip(line, 0, k.height - 1)
            seen = (person_row[line, col] == row) & (depth[line, col] > body.joints[:, 2] - body.joint_radii)
            joints_px.append(px)
            visible.append(inside & seen)
            crown = project_points(body.crown[None], k)[0]
            head_sizes.append(float(np.linalg.norm(crown - px[1])))
        n = len(people)
        ids = np.array([plan.track_id for _, plan, *_ in people], np.int64)
        tracks = Tracks(
            ids=ids,
            boxes=np.array(boxes, np.float64).reshape(n, 4),
            age=np.array(ages, np.int64),
            state=np.full(n, TrackState.CONFIRMED, np.int8),
            ground_xy=np.array(ground_xy).reshape(n, 2),
            ground_velocity=np.array(velocity).reshape(n, 2),
        )
        head = HeadOrientation(ids, np.array(yaws).reshape(n), np.ones(n))
        skeleton = Skeleton(
            ids, np.array(joints_px).reshape(n, len(JOINT_NAMES), 2), np.ones((n, len(JOINT_NAMES))),
            np.array(visible, bool).reshape(n, len(JOINT_NAMES)),
        )
        truth = GroundTruth(tracks, np.array(visibility).reshape(n), np.zeros(n, bool), head, skeleton, np.array(head_sizes).reshape(n))
        return truth, np.array([body.joints for _, _, _, body, _ in people]).reshape(n, len(JOINT_NAMES), 3)


def _sensor_depth(depth: np.ndarray, config: SceneConfig, rng: np.random.Generator) -> np.ndarray:
    """A structured-light sensor's view of the true depth (H, W) m: disparity noise and 1/8 px quantisation (so the
    error grows with the square of the distance), a shadow band beside near edges, and 0 (unknown) beyond
    ``max_depth_m`` or nearer than 0.5 m."""
    baseline_focal = 0.075 * config.fx  # projector-camera baseline (m) x focal length (px)
    disparity = baseline_focal / depth + rng.standard_normal(depth.shape, dtype=np.float32) * np.float32(0.05)
    disparity = np.round(disparity * 8.0) / 8.0
    with np.errstate(divide="ignore"):
        measured = np.where(disparity > 0, baseline_focal / disparity, 0).astype(np.float32)
    # The projector sits beside the camera: surfaces just right of a nearer edge get no pattern.
    shadow = np.zeros(depth.shape, bool)
    inverse = 1.0 / depth
    for shift in range(1, 7):
        shadow[:, shift:] |= baseline_focal * (inverse[:, :-shift] - inverse[:, shift:]) > shift + 0.5
    valid = (depth >= 0.5) & (depth <= config.max_depth_m) & ~shadow
    return np.where(valid, measured, 0).astype(np.float32)


# ----------------------------------------------------------------------------------------------------------------
# Random visits
# ----------------------------------------------------------------------------------------------------------------

HALF_FOV_SLOPE = 0.6  # people with |x| < 0.6·y are roughly in the image (the camera's half view is 0.61 at 640 px)


def _obstacles() -> list[tuple[float, float, float]]:
    """Circles (x, y, radius, m) that walkers keep clear of: the pillars and the counter."""
    x0, x1, y0, y1 = ROOM.counter
    counter = [(x, (y0 + y1) / 2, (y1 - y0) / 2 + 0.2) for x in np.linspace(x0 + 0.3, x1 - 0.3, 4)]
    return [(x, y, PILLAR_RADIUS_M) for x, y in ROOM.pillars] + counter


def _clear_of_obstacles(waypoints: np.ndarray, margin: float = 0.45) -> bool:
    for cx, cy, radius in _obstacles():
        for a, b in zip(waypoints[:-1], waypoints[1:]):
            ab = b - a
            u = np.clip(np.dot([cx, cy] - a, ab) / np.dot(ab, ab), 0, 1)
            if np.linalg.norm(a + u * ab - [cx, cy]) < radius + margin:
                return False
    return True


def _edge_point(rng: np.random.Generator) -> np.ndarray:
    """Where a visit enters or leaves: beyond the left or right edge of the view, 1.4-8.5 m from the camera."""
    y = rng.uniform(1.4, 8.5)
    side = rng.choice([-1.0, 1.0])
    return np.array([side * (HALF_FOV_SLOPE * y + 1.1), y])


def _random_plan(rng: np.random.Generator, track_id: int, start_s: float, appearance: Appearance) -> VisitPlan:
    """A random walk: in from an edge, through 1-3 points in view (pausing at some), out at an edge."""
    for _ in range(100):
        entry, leave = _edge_point(rng), _edge_point(rng)
        inner_count = int(rng.integers(1, 4))
        y = rng.uniform(1.8, 9.2, inner_count)
        inner = np.column_stack([rng.uniform(-0.55, 0.55, inner_count) * y, y])
        inner = inner[np.argsort(inner @ (leave - entry))]
        waypoints = np.array([entry, *inner, leave])
        if _clear_of_obstacles(waypoints) and np.all(np.linalg.norm(np.diff(waypoints, axis=0), axis=1) > 0.5):
            break
    stops = []
    for k in range(1, 1 + inner_count):
        if rng.random() < 0.5:
            stops.append(
                Stop(
                    at=k,
                    duration_s=float(rng.uniform(1.5, 5.0)),
                    face_camera=bool(rng.random() < 0.5),
                    gesture=[None, *GESTURES][rng.choice(4, p=[0.3, 0.25, 0.25, 0.2])],
                    arm=str(rng.choice(["left", "right"])),
                    point_azimuth_rad=float(rng.uniform(-1.0, 1.0)),
                )
            )
    glances, t = [], 0.0
    while t < 60.0:
        kind = str(rng.choice(["ahead", "camera", "angle"], p=[0.35, 0.3, 0.35]))
        glances.append(Glance(t, kind, float(rng.uniform(-np.pi / 2, np.pi / 2)), float(rng.uniform(-0.1, 0.2))))
        t += float(rng.uniform(0.8, 3.0))
    return VisitPlan(track_id, appearance, start_s, waypoints, float(rng.uniform(0.9, 1.5)), tuple(stops), tuple(glances))


def _min_distance(a: Motion, b: Motion) -> float:
    """Closest approach (m) of two visits over the frames both are in the scene (inf if they never meet)."""
    first, last = max(a.first_frame, b.first_frame), min(a.last_frame, b.last_frame)
    if first > last:
        return np.inf
    rows = np.arange(first, last + 1)
    return float(np.min(np.linalg.norm(a.xy[rows - a.first_frame] - b.xy[rows - b.first_frame], axis=1)))


def _random_plans(config: SceneConfig) -> list[VisitPlan]:
    """``config.people`` walkers, each visiting the scene again and again over the recording; visits that would
    bring two people closer than 0.6 m are redrawn (a few tries)."""
    rng = np.random.default_rng(config.seed)
    accepted: list[tuple[VisitPlan, Motion]] = []
    for slot in range(config.people):
        start_s = -float(rng.uniform(0.0, 9.0))  # the first visits are under way when the recording starts
        appearance = random_appearance(rng)
        while start_s < config.duration_s:
            for _attempt in range(30):
                plan = _random_plan(rng, 0, start_s, appearance)
                motion = sample_motion(plan, config.fps)
                if all(_min_distance(motion, other) >= 0.6 for _, other in accepted):
                    break
            accepted.append((plan, motion))
            start_s = motion.time_s[-1] + float(rng.uniform(0.5, 3.0))
            if rng.random() > 0.3:  # usually someone new; sometimes the same person comes back (with a new id)
                appearance = random_appearance(rng)
    in_recording = [
        (plan, motion) for plan, motion in accepted if motion.last_frame >= 0 and motion.first_frame < config.frame_count
    ]
    in_recording.sort(key=lambda pm: (pm[1].first_frame, pm[0].start_s))
    return [VisitPlan(i + 1, p.appearance, p.start_s, p.waypoints, p.speed_mps, p.stops, p.glances) for i, (p, _) in enumerate(in_recording)]


# ----------------------------------------------------------------------------------------------------------------
# The background
# ----------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Background:
    """The static hall: ``rgb`` (H, W, 3) float32 lit colour, ``depth`` (H, W) float32 camera z (m),
    ``floor_xy`` (H, W, 2) float32 ground-plane coordinates of floor pixels (NaN elsewhere)."""

    rgb: np.ndarray
    depth: np.ndarray
    floor_xy: np.ndarray = field(repr=False)


def _tile_hash(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """A deterministic pseudo-random value in [0, 1) per integer pair (for per-tile colour variation)."""
    h = (i.astype(np.int64) * 73856093) ^ (j.astype(np.int64) * 19349663)
    return ((h * 2654435761) % 1000003) / 1000003.0


def _floor_colour(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """0.6 m tiles, each a little different, with grout lines; brighter pools under the ceiling lights."""
    tile = 0.6
    u, v = x / tile, y / tile
    grout = np.minimum(np.abs(u - np.round(u)), np.abs(v - np.round(v))) * tile < 0.008
    tint = 0.93 + 0.1 * _tile_hash(np.floor(u), np.floor(v))
    colour = tint[:, None] * np.array([0.74, 0.71, 0.66])
    colour[grout] = (0.47, 0.45, 0.42)
    pools = sum(np.exp(-((x - lx) ** 2 + (y - ly) ** 2) / 6.0) for lx in (-3.0, 0.0, 3.0) for ly in (4.0, 7.0, 10.0))
    return colour * (0.8 + 0.15 * pools)[:, None]


def _ceiling_colour(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Ceiling panels with light fittings on a 3 m grid (the fittings glow)."""
    lit = (np.abs(((x + 1.5) % 3.0) - 1.5) < 0.6) & (np.abs(((y - 1.0) % 3.0) - 1.5) < 0.3)
    return np.where(lit[:, None], (1.0, 1.0, 0.96), (0.62, 0.62, 0.6))


def _back_wall_colour(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Wall panels, a skirting board, a band of windows, two posters, a wooden door and the open door's frame."""
    room = ROOM
    colour = np.broadcast_to(np.array([0.80, 0.78, 0.73]), (len(x), 3)).copy()
    colour[np.abs(((x + 0.8) % 1.6) - 0.8) > 0.79] *= 0.8
    windows = (x > 2.8) & (x < 7.0) & (z > 0.9) & (z < 2.7)
    mullions = (np.abs(((x - 2.8) % 0.8) - 0.4) > 0.37) | (np.abs(z - 1.8) < 0.03)
    colour[windows] = (0.74, 0.84, 0.94)
    colour[windows & mullions] = (0.35, 0.36, 0.38)
    for (x0, x1, z0, z1), ink in (((-4.6, -3.4, 1.1, 2.3), (0.78, 0.25, 0.18)), ((0.4, 1.2, 1.3, 2.0), (0.16, 0.32, 0.62))):
        poster = (x > x0) & (x < x1) & (z > z0) & (z < z1)
        inset = (x > x0 + 0.06) & (x < x1 - 0.06) & (z > z0 + 0.06) & (z < z1 - 0.06)
        colour[poster] = (0.95, 0.95, 0.93)
        colour[inset] = ink
        colour[inset & (np.abs(((z - z0) % 0.14) - 0.07) < 0.02) & (z < z0 + 0.4)] = (0.95, 0.95, 0.93)
    colour[(x > -6.5) & (x < -5.5) & (z < 2.1)] = (0.45, 0.30, 0.18)
    (d0, d1), top, width = room.door_x, room.door_top_z, 0.07
    frame = (np.abs(x - d0) < width) | (np.abs(x - d1) < width) | (np.abs(z - top) < width)
    colour[frame & (x > d0 - width) & (x < d1 + width) & (z < top + width)] = (0.32, 0.32, 0.34)
    colour[z < 0.12] = (0.3, 0.28, 0.26)
    return colour


def _plain_colour(z: np.ndarray, colour: tuple, skirting: float, skirting_colour: tuple = (0.3, 0.28, 0.26)) -> np.ndarray:
    """A plain surface with a darker band below ``skirting`` m."""
    return np.where((z < skirting)[:, None], skirting_colour, colour)


def _trace_background(config: SceneConfig, scale: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray-casts the hall with ``scale`` x ``scale`` rays per pixel: colour (sH, sW, 3) in [0, 1], camera z (sH, sW)
    in m, floor ground-plane xy (sH, sW, 2) (NaN off the floor)."""
    k = config.intrinsics
    xs = ((np.arange(k.width * scale) + 0.5) / scale - k.cx) / k.fx
    ys = ((np.arange(k.height * scale) + 0.5) / scale - k.cy) / k.fy
    sp, cp = np.sin(config.pitch_rad), np.cos(config.pitch_rad)
    # Camera ray (x, y, 1) in the ground frame (x right, y forward, z up): its parameter t is the camera z.
    dx = np.broadcast_to(xs[None, :], (len(ys), len(xs)))
    dy = np.broadcast_to(cp - sp * ys[:, None], dx.shape)
    dz = np.broadcast_to(-sp - cp * ys[:, None], dx.shape)
    h = config.camera_height_m
    room = ROOM
    t = np.full(dx.shape, np.inf)
    kind = np.zeros(dx.shape, np.int8)  # what each ray hits: 1 floor, 2 ceiling, 3 back wall, 4 corridor, 5 side
    # walls, 6 pillars, 7 counter, 8 bench

    def hit(candidate: np.ndarray, surface: int) -> None:
        nearer = (candidate > 0) & (candidate < t)
        t[nearer] = candidate[nearer]
        kind[nearer] = surface

    with np.errstate(divide="ignore", invalid="ignore"):
        hit(np.where(dz < 0, -h / dz, np.inf), 1)
        hit(np.where(dz > 0, (room.ceiling_z - h) / dz, np.inf), 2)
        back = room.back_wall_y / dy
        bx, bz = back * dx, h + back * dz
        through_door = (bx > room.door_x[0]) & (bx < room.door_x[1]) & (bz < room.door_top_z)
        hit(np.where(through_door, np.inf, back), 3)
        hit(np.where(through_door, (room.back_wall_y + 3.0) / dy, np.inf), 4)
        hit(np.where(dx < 0, room.left_wall_x / dx, np.where(dx > 0, room.right_wall_x / dx, np.inf)), 5)
        for px, py in room.pillars:  # vertical cylinders from floor to ceiling
            a = dx * dx + dy * dy
            b = -(dx * px + dy * py)
            disc = b * b - a * (px * px + py * py - PILLAR_RADIUS_M**2)
            hit(np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / a, np.inf), 6)
        for (x0, x1, y0, y1), top, surface in ((room.counter, 1.05, 7), (room.bench, 0.45, 8)):  # boxes
            near = np.maximum(np.maximum(np.minimum(x0 / dx, x1 / dx), np.minimum(y0 / dy, y1 / dy)), np.minimum(-h / dz, (top - h) / dz))
            far = np.minimum(np.minimum(np.maximum(x0 / dx, x1 / dx), np.maximum(y0 / dy, y1 / dy)), np.maximum(-h / dz, (top - h) / dz))
            hit(np.where(near < far, near, np.inf), surface)

    colour = np.zeros((*dx.shape, 3))
    shading = np.ones(dx.shape)
    light = LIGHT_GROUND
    for surface in range(1, 9):
        where = kind == surface
        tt = t[where]
        x, y, z = tt * dx[where], tt * dy[where], h + tt * dz[where]
        if surface == 1:
            colour[where], shading[where] = _floor_colour(x, y), 0.45 + 0.6 * light[2]
        elif surface == 2:
            colour[where] = _ceiling_colour(x, y)
        elif surface in (3, 4):
            colour[where] = _back_wall_colour(x, z) if surface == 3 else 0.2
            shading[where] = (0.45 + 0.6 * -light[1]) * (0.92 + 0.08 * np.clip(z / 2.5, 0, 1))
        elif surface == 5:
            colour[where] = _plain_colour(z, (0.70, 0.71, 0.70), 0.12)
            shading[where] = 0.45 + 0.6 * np.abs(light[0])
        elif surface == 6:
            centre = np.array(room.pillars)[np.argmin([(x - px) ** 2 + (y - py) ** 2 for px, py in room.pillars], axis=0)]
            normal = np.stack([x - centre[:, 0], y - centre[:, 1]], axis=1) / PILLAR_RADIUS_M
            colour[where] = _plain_colour(z, (0.86, 0.85, 0.82), 0.15, (0.35, 0.34, 0.33))
            shading[where] = 0.45 + 0.6 * np.maximum(normal @ light[:2], 0)
        elif surface == 7:
            colour[where] = _plain_colour(z, (0.85, 0.85, 0.86), 1.0, (0.38, 0.42, 0.55))  # a desk top on a blue front
            shading[where] = np.where(z > 1.04, 0.45 + 0.6 * light[2], 0.45 + 0.6 * -light[1])
        else:
            slats = (np.abs((x % 0.5) - 0.25) < 0.22) & (z > 0.4)
            colour[where] = np.where(slats[:, None], (0.5, 0.33, 0.2), (0.25, 0.25, 0.27))
            shading[where] = np.where(z > 0.44, 0.45 + 0.6 * light[2], 0.45 + 0.6 * -light[1])
    colour = np.clip(colour * shading[..., None], 0, 1)
    floor = kind == 1
    floor_xy = np.where(floor[..., None], np.stack([t * dx, t * dy], axis=-1), np.nan)
    return colour.astype(np.float32), t.astype(np.float32), floor_xy.astype(np.float32)


def _render_background(config: SceneConfig, vignette: np.ndarray) -> _Background:
    """The hall, colour anti-aliased by 2x2 supersampling and darkened by ``vignette`` (H, W, 1); depth and floor
    coordinates at pixel centres."""
    colour, _, _ = _trace_background(config, 2)
    _, depth, floor_xy = _trace_background(config, 1)
    rgb = cv2.resize(colour, (config.width, config.height), interpolation=cv2.INTER_AREA) * vignette
    return _Background(rgb, depth, floor_xy)


# ----------------------------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------------------------


def render_synthetic_frame(config: SceneConfig, index: int) -> SyntheticFrame:
    """Renders one frame of the scene of ``config`` in memory (builds the scene; reuse a :class:`SyntheticScene`
    to render many)."""
    return SyntheticScene(config).render(index)


def write_synthetic_recording(path: str | Path, config: SceneConfig = SceneConfig(), progress: bool = True) -> None:
    """Renders the scene of ``config`` and writes it to an MCAP file at ``path`` (atomically).

    Channels: ``/camera/color`` (JPEG), ``/camera/depth`` (16UC1, mm, 0 = unknown), ``/camera/calibration`` (once),
    ``/detta/gt/tracks``, ``/detta/gt/head``, ``/detta/gt/skeleton`` (every frame), and metadata
    ``detta.recording`` (source, seed, fps, camera_height_m, pitch_rad, people, …) and ``detta.config``.
    """
    scene = SyntheticScene(config)
    with McapWriter(path) as writer:
        writer.write_metadata(
            channels.METADATA_RECORDING,
            {
                "source": "synthetic",
                "seed": config.seed,
                "fps": config.fps,
                "camera_height_m": config.camera_height_m,
                "pitch_rad": config.pitch_rad,
                "people": config.people,
                "width": config.width,
                "height": config.height,
                "frames": config.frame_count,
            },
        )
        writer.write_config({"synthetic": {name: getattr(config, name) for name in config.__dataclass_fields__}})
        writer.write_calibration(channels.CALIBRATION, 0, scene.intrinsics)
        for rendered in tqdm(scene.frames(), total=len(scene), desc="synthetic", unit="frame", disable=None if progress else True):
            frame = rendered.frame
            writer.write_rgb(channels.COLOR, frame.timestamp_ns, frame.rgb, quality=config.jpeg_quality)
            writer.write_depth(channels.DEPTH, frame.timestamp_ns, frame.depth)
            for topic, message in channels.encode_ground_truth(frame.index, frame.timestamp_ns, rendered.ground_truth).items():
                writer.write_json(topic, frame.timestamp_ns, message)
