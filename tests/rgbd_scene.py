"""A tiny ray-cast RGB-D scene for detector tests: a ground plane and standing people (cylinder body, sphere head)."""

from __future__ import annotations

import numpy as np

from detta_studio.geometry import ground_to_pixels, pixel_rays
from detta_studio.types import Frame, GroundPlane, Intrinsics

INTRINSICS = Intrinsics(fx=400.0, fy=400.0, cx=160.0, cy=120.0, width=320, height=240)
GROUND = GroundPlane(camera_height_m=1.4, pitch_rad=0.15)
BODY_RADIUS_M, BODY_TOP_M = 0.2, 1.45
HEAD_RADIUS_M, HEAD_CENTRE_M = 0.11, 1.62
PERSON_TOP_M = HEAD_CENTRE_M + HEAD_RADIUS_M


def render(people_xy: list[tuple[float, float]], index: int = 0, intrinsics: Intrinsics = INTRINSICS,
           ground: GroundPlane = GROUND) -> Frame:
    """A frame whose depth (m) shows the ground and a person standing at each ground position ``(x, y)`` m."""
    v, u = np.mgrid[0 : intrinsics.height, 0 : intrinsics.width]
    rays_cam = pixel_rays(np.stack([u.ravel() + 0.5, v.ravel() + 0.5], axis=1), intrinsics)  # z = 1: t is depth
    direction = ground.camera_to_ground(rays_cam) - ground.camera_to_ground(np.zeros((1, 3)))
    origin = np.array([0.0, 0.0, ground.camera_height_m])
    depth = np.full(len(rays_cam), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = -origin[2] / direction[:, 2]
    depth = np.where(t_ground > 0, t_ground, depth)
    for x, y in people_xy:
        centre = np.array([x, y])
        # Body: infinite vertical cylinder, kept between the ground and BODY_TOP_M.
        o, d = origin[:2] - centre, direction[:, :2]
        a, b, c = (d * d).sum(1), 2 * (d * o).sum(1), (o * o).sum() - BODY_RADIUS_M**2
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (-b - np.sqrt(disc)) / (2 * a)
        z = origin[2] + t * direction[:, 2]
        hit = (disc >= 0) & (t > 0) & (z >= 0) & (z <= BODY_TOP_M)
        depth = np.where(hit & (t < depth), t, depth)
        # Head: sphere.
        o3 = origin - np.array([x, y, HEAD_CENTRE_M])
        a3, b3, c3 = (direction * direction).sum(1), 2 * (direction * o3).sum(1), (o3 * o3).sum() - HEAD_RADIUS_M**2
        disc3 = b3 * b3 - 4 * a3 * c3
        with np.errstate(invalid="ignore"):
            t3 = (-b3 - np.sqrt(disc3)) / (2 * a3)
        hit3 = (disc3 >= 0) & (t3 > 0)
        depth = np.where(hit3 & (t3 < depth), t3, depth)
    depth = np.where(np.isfinite(depth), depth, 0.0).reshape(intrinsics.height, intrinsics.width).astype(np.float32)
    rgb = np.full((intrinsics.height, intrinsics.width, 3), 128, np.uint8)
    return Frame(timestamp_ns=index * 66_666_667, index=index, rgb=rgb, depth=depth, intrinsics=intrinsics, ground_plane=ground)


def person_box(x: float, y: float, intrinsics: Intrinsics = INTRINSICS, ground: GroundPlane = GROUND) -> np.ndarray:
    """The ground-truth box x, y, w, h (px) of the person at ``(x, y)``: head top to feet, body width."""
    top = ground_to_pixels(np.array([[x, y]]), intrinsics, ground, PERSON_TOP_M)[0]
    feet = ground_to_pixels(np.array([[x, y]]), intrinsics, ground)[0]
    distance = ground.ground_to_camera(np.array([[x, y, 0.9]]))[0, 2]
    width = 2 * BODY_RADIUS_M * intrinsics.fx / distance
    return np.array([feet[0] - width / 2, top[1], width, feet[1] - top[1]])
