"""The synthetic people: appearance, painters (clothes, skin, face, hair) and an articulated body posed by forward
kinematics into ray-castable primitives.

Body frame: metres, origin on the floor between the feet, x to the person's right, y forward (where the body faces),
z up. Sizes are those of a 1.75 m adult, scaled by :attr:`Appearance.height_m` and the width factors.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import cv2
import numpy as np

from detta_studio.synthetic.raycast import Ellipsoid, Painter, Primitive, RoundCone
from detta_studio.types import GroundPlane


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
    knees, in the trousers' colour). ``backpack``: its colour, or None. ``beard``: on the lower face, hair-coloured.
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

    def pick(palette: tuple) -> tuple[float, float, float]:
        return tuple(palette[rng.integers(len(palette))])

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


GESTURES = ("wave", "point", "talk")
"""What a standing person's arm may do; :attr:`PoseState.gesture` weights them in this order."""

MAX_HIP_SWING_RAD = 0.42  # hip flexion amplitude of a brisk walk
LEG_LENGTH_M = 0.86  # hip to ankle of a 1.75 m person


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_rotation(ground: GroundPlane) -> np.ndarray:
    """(3, 3) rotation taking ground-frame directions to camera-frame directions (see GroundPlane)."""
    s, c = np.sin(ground.pitch_rad), np.cos(ground.pitch_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, -s, -c], [0.0, c, -s]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _frame_along(axis: np.ndarray, width_hint: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose columns are (width, axis, thickness): ``axis`` exactly, width as near the hint as
    possible."""
    axis = _unit(axis)
    if abs(width_hint @ axis) > 0.95:  # nearly parallel: any perpendicular will do
        width_hint = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    width = _unit(width_hint - (width_hint @ axis) * axis)
    return np.stack([width, axis, np.cross(width, axis)], axis=1)


@dataclass(frozen=True)
class PoseState:
    """What the body's kinematics need in one frame (one row of a visit's motion).

    ``xy``: (2,) ground-plane position between the feet, m. ``heading``: direction the body faces, rad,
    counter-clockwise from the ground frame's +x. ``head_yaw``: head turn relative to the body, rad, + = to the
    person's left. ``head_pitch``: rad, + = down. ``gait_phase``: rad. ``hip_swing``: gait amplitude, rad (0 =
    standing). ``gesture``: (3,) weights in [0, 1] of :data:`GESTURES`, made by the ``gesture_arm`` (+1 right, -1
    left). ``point_azimuth``: where a point goes, rad from the body's forward, + = to the person's left.
    ``time_s``: scene time, s (drives waving and gesticulating).
    """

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
        # An arm points forward or to its own side: across the chest it would pass through the body.
        azimuth = float(np.clip(state.point_azimuth, -1.3, 0.35) if side > 0 else np.clip(state.point_azimuth, -0.35, 1.3))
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
    primitives: list[tuple[Primitive, Painter, Part]]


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
    offset = np.array([state.xy[0], state.xy[1], 0.0])
    cam_rotation = camera_rotation(ground)
    camera_position = np.array([0.0, 0.0, ground.camera_height_m])

    def cam(point: np.ndarray) -> np.ndarray:
        return cam_rotation @ (to_ground @ (point + lift) + offset - camera_position)

    def cam_axes(axes_body: np.ndarray) -> np.ndarray:
        return cam_rotation @ to_ground @ axes_body

    a = appearance
    skin, top, trousers = Solid(a.skin, 0.0), a.top, Solid(a.trousers, 0.07)
    long_sleeves = a.top_style in ("longsleeve", "jacket")
    upper_arm_paint = Solid(top, 0.06) if long_sleeves else Sleeve(top, a.skin, hem=0.55)
    forearm_paint = Solid(top, 0.06) if long_sleeves else skin
    thigh_paint = {"trousers": trousers, "shorts": Sleeve(a.trousers, a.skin, hem=0.6), "skirt": skin}[a.legwear]
    shin_paint = trousers if a.legwear == "trousers" else skin
    primitives: list[tuple[Primitive, Painter, Part]] = []

    def add(primitive: Primitive, painter: Painter, part: Part) -> None:
        primitives.append((primitive, painter, part))

    add(Ellipsoid(cam(pelvis), cam_axes(_rot_z(0.08 * amount * np.sin(state.gait_phase))), np.array([0.165 * hip_w, 0.11 * w, 0.12 * s])), trousers, Part.PELVIS)
    shirt = Top(top, a.top_style, a.second_colour)
    add(Ellipsoid(cam(body["torso"]), cam_axes(upper_rotation), np.array([0.162 * w, 0.108 * w, 0.3 * s])), shirt, Part.TORSO)
    add(Ellipsoid(cam(body["chest"]), cam_axes(upper_rotation), np.array([0.158 * shoulder_w, 0.106 * w, 0.15 * s])), shirt, Part.TORSO)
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
        add(RoundCone(cam(hip), cam(knee), 0.085 * w, 0.056 * w), thigh_paint, Part.THIGH)
        add(RoundCone(cam(knee), cam(ankle), 0.054 * w, 0.039 * w), shin_paint, Part.SHIN)
        add(RoundCone(cam(heel), cam(toe), foot_radius, 0.034 * w), Solid(a.shoes, 0.0), Part.FOOT)
        shoulder, elbow, wrist, fore = arms[side]
        add(RoundCone(cam(shoulder), cam(elbow), 0.054 * w, 0.039 * w), upper_arm_paint, Part.UPPER_ARM)
        add(RoundCone(cam(elbow), cam(wrist), 0.037 * w, 0.027 * w), forearm_paint, Part.FOREARM)
        waving = state.gesture_arm == side and state.gesture[GESTURES.index("wave")] > 0.5
        hand_axes = _frame_along(fore, np.array([1.0, 0.0, 0.0]) if waving else np.array([0.0, 1.0, 0.0]))  # the palm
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
        add(Ellipsoid(cam(pack), cam_axes(upper_rotation), np.array([0.14 * w, 0.08 * w, 0.19 * s])), Solid(a.backpack, 0.05), Part.BACKPACK)

    joints_body = [head_centre, body["neck_joint"], arms[-1][0], arms[1][0], arms[-1][1], arms[1][1], arms[-1][2], arms[1][2]]
    joints = np.stack([cam(p) for p in joints_body])
    # How far in front of each joint the body's own surface may be: the head's radius, the shoulders' bulk over
    # the base of the neck seen from the side, the shoulder and arm radii; plus slack. Metres.
    radii = np.array([0.17, 0.25, 0.17, 0.17, 0.11, 0.11, 0.1, 0.1]) * w
    crown = cam(head_centre + head_rotation @ np.array([0.0, 0.0, head_radii[2]]))
    head_forward = to_ground @ head_rotation @ np.array([0.0, 1.0, 0.0])
    return Body(joints, radii, crown, head_forward, primitives)
