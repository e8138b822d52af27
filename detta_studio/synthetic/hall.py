"""The hall the synthetic people walk through, ray-cast once per scene: a tiled floor, walls with panels, windows,
posters and doors, a ceiling with light fittings, two pillars, a counter and a bench. Ground-frame metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from detta_studio.synthetic.config import SceneConfig


@dataclass(frozen=True)
class Room:
    """The hall's layout, ground-frame metres."""

    left_wall_x: float = -7.0
    right_wall_x: float = 7.5
    back_wall_y: float = 12.5
    ceiling_z: float = 3.4
    door_x: tuple[float, float] = (-1.6, -0.4)  # the open door in the back wall
    door_top_z: float = 2.2
    pillars: tuple[tuple[float, float], ...] = ((-2.9, 6.6), (3.4, 9.0))  # centres of floor-to-ceiling cylinders
    pillar_radius: float = 0.32
    counter: tuple[float, float, float, float] = (-5.2, -2.6, 10.5, 11.3)  # x0, x1, y0, y1; 1.05 m high
    bench: tuple[float, float, float, float] = (1.2, 3.6, 11.9, 12.4)  # 0.45 m high


ROOM = Room()
LIGHT_DIRECTION = np.array([-0.35, -0.6, 1.0]) / np.linalg.norm([-0.35, -0.6, 1.0])
"""Unit ground-frame direction towards the key light: above, behind the camera and to the left."""


def obstacles() -> list[tuple[float, float, float]]:
    """Circles (x, y, radius, m) that walkers keep clear of: the pillars and the counter."""
    x0, x1, y0, y1 = ROOM.counter
    counter = [(x, (y0 + y1) / 2, (y1 - y0) / 2 + 0.2) for x in np.linspace(x0 + 0.3, x1 - 0.3, 4)]
    return [(x, y, ROOM.pillar_radius) for x, y in ROOM.pillars] + counter


def clear_of_obstacles(waypoints: np.ndarray, margin: float = 0.45) -> bool:
    """Whether a path along (K, 2) waypoints (m) keeps ``margin`` m clear of every obstacle."""
    for cx, cy, radius in obstacles():
        for a, b in zip(waypoints[:-1], waypoints[1:]):
            ab = b - a
            u = np.clip(np.dot([cx, cy] - a, ab) / np.dot(ab, ab), 0, 1)
            if np.linalg.norm(a + u * ab - [cx, cy]) < radius + margin:
                return False
    return True


@dataclass(frozen=True)
class Background:
    """The static hall: ``rgb`` (H, W, 3) float32 lit colour, ``depth`` (H, W) float32 camera z (m),
    ``floor_xy`` (H, W, 2) float32 ground-plane coordinates of floor pixels (NaN elsewhere)."""

    rgb: np.ndarray
    depth: np.ndarray
    floor_xy: np.ndarray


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
            disc = b * b - a * (px * px + py * py - room.pillar_radius**2)
            hit(np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / a, np.inf), 6)
        for (x0, x1, y0, y1), top, surface in ((room.counter, 1.05, 7), (room.bench, 0.45, 8)):  # boxes
            near = np.maximum(np.maximum(np.minimum(x0 / dx, x1 / dx), np.minimum(y0 / dy, y1 / dy)), np.minimum(-h / dz, (top - h) / dz))
            far = np.minimum(np.minimum(np.maximum(x0 / dx, x1 / dx), np.maximum(y0 / dy, y1 / dy)), np.maximum(-h / dz, (top - h) / dz))
            hit(np.where(near < far, near, np.inf), surface)

    colour = np.zeros((*dx.shape, 3))
    shading = np.ones(dx.shape)
    light = LIGHT_DIRECTION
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
            normal = np.stack([x - centre[:, 0], y - centre[:, 1]], axis=1) / room.pillar_radius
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


def render_background(config: SceneConfig, vignette: np.ndarray) -> Background:
    """The hall, colour anti-aliased by 2x2 supersampling and darkened by ``vignette`` (H, W, 1); depth and floor
    coordinates at pixel centres."""
    colour, _, _ = _trace_background(config, 2)
    _, depth, floor_xy = _trace_background(config, 1)
    rgb = cv2.resize(colour, (config.width, config.height), interpolation=cv2.INTER_AREA) * vignette
    return Background(rgb, depth, floor_xy)
