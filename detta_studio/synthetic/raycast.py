"""Vectorised ray casting of ellipsoids and round cones into z-buffers: the synthetic scene's renderer.

Rays start at the camera centre (camera frame of :mod:`detta_studio.types`: metres, x right, y down, z forward) and
pass through pixel centres, ``(col + 0.5, row + 0.5)`` in the project's image convention. A primitive is intersected
only with the rays of the pixels inside its projected bounding box, in one numpy pass, and written into a
:class:`Canvas` where it is nearer than what the canvas already holds.

Every hit also yields *surface coordinates* that a painter turns into an albedo, so colours stick to the surface as
the body moves: for an :class:`Ellipsoid` the hit point in its unit-sphere frame, for a :class:`RoundCone` the
position along its axis (0 at ``a``, 1 at ``b``) and the unit normal's components across the axis.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from detta_studio.types import Intrinsics

NEAR_M = 0.15
"""Primitives reaching nearer than this camera depth (m) are not drawn."""

Painter = Callable[[np.ndarray], np.ndarray]
"""Maps (N, 3) float32 surface coordinates of N hit pixels to (N, 3) float32 albedo in [0, 1]."""


@dataclass(frozen=True)
class Window:
    """Rows ``top:bottom`` and columns ``left:right`` of the image (pixel indices, end exclusive)."""

    top: int
    bottom: int
    left: int
    right: int

    @property
    def empty(self) -> bool:
        return self.bottom <= self.top or self.right <= self.left

    def clip(self, other: Window) -> Window:
        """The intersection of two windows (possibly empty)."""
        return Window(max(self.top, other.top), min(self.bottom, other.bottom), max(self.left, other.left), min(self.right, other.right))

    def union(self, other: Window) -> Window:
        """The smallest window holding both."""
        if self.empty:
            return other
        if other.empty:
            return self
        return Window(min(self.top, other.top), max(self.bottom, other.bottom), min(self.left, other.left), max(self.right, other.right))

    def slices(self, origin: Window | None = None) -> tuple[slice, slice]:
        """Index slices of this window in an array that covers ``origin`` (the whole image if None)."""
        top, left = (0, 0) if origin is None else (origin.top, origin.left)
        return slice(self.top - top, self.bottom - top), slice(self.left - left, self.right - left)


EMPTY = Window(0, 0, 0, 0)


class PixelRays:
    """The camera rays through every pixel centre of an image.

    ``x``, ``y``: (W,) and (H,) float32 ray slopes X/Z and Y/Z of columns and rows (ray ``(x, y, 1)``).
    ``unit``: (H, W, 3) float32 unit ray directions.
    """

    def __init__(self, intrinsics: Intrinsics) -> None:
        self.intrinsics = intrinsics
        self.image = Window(0, intrinsics.height, 0, intrinsics.width)
        self.x = ((np.arange(intrinsics.width) + 0.5 - intrinsics.cx) / intrinsics.fx).astype(np.float32)
        self.y = ((np.arange(intrinsics.height) + 0.5 - intrinsics.cy) / intrinsics.fy).astype(np.float32)
        rays = np.stack(np.broadcast_arrays(self.x[None, :], self.y[:, None], np.float32(1.0)), axis=-1)
        self.unit = (rays / np.linalg.norm(rays, axis=-1, keepdims=True)).astype(np.float32)

    def window_of_slopes(self, x_min: float, x_max: float, y_min: float, y_max: float) -> Window:
        """The pixels whose centres' slopes lie in the given ranges, with a 1 px margin, not clipped to the image."""
        k = self.intrinsics
        left = int(np.ceil(k.fx * x_min + k.cx - 0.5)) - 1
        right = int(np.floor(k.fx * x_max + k.cx - 0.5)) + 2
        top = int(np.ceil(k.fy * y_min + k.cy - 0.5)) - 1
        bottom = int(np.floor(k.fy * y_max + k.cy - 0.5)) + 2
        return Window(top, bottom, left, right)


def _slope_range(c_u: float, c_z: float, e_uu: float, e_uz: float, e_zz: float) -> tuple[float, float]:
    """Range of u/z over an ellipsoid, from its centre (c_u, c_z) and the (u, z) block of E = R·diag(r²)·Rᵀ.

    A plane through the camera ``u − s·z = 0`` touches the ellipsoid where ``(c_u − s·c_z)² = e_uu − 2s·e_uz +
    s²·e_zz``; its two roots bound the projection.
    """
    a = c_z * c_z - e_zz
    b = c_u * c_z - e_uz
    c = c_u * c_u - e_uu
    root = np.sqrt(max(b * b - a * c, 0.0))
    return (b - root) / a, (b + root) / a


def sphere_window(rays: PixelRays, centre: np.ndarray, radius: float) -> Window:
    """The pixels a sphere may cover (not clipped to the image; empty if it reaches nearer than NEAR_M)."""
    if centre[2] - radius < NEAR_M:
        return EMPTY
    r2 = radius * radius
    x_range = _slope_range(centre[0], centre[2], r2, 0.0, r2)
    y_range = _slope_range(centre[1], centre[2], r2, 0.0, r2)
    return rays.window_of_slopes(*x_range, *y_range)


class Ellipsoid:
    """An ellipsoid: ``centre`` (3,) m, ``rotation`` (3, 3) whose columns are its axes in the camera frame,
    ``radii`` (3,) m. Surface coordinates: the hit point in the unit-sphere frame (|p| = 1)."""

    def __init__(self, centre: np.ndarray, rotation: np.ndarray, radii: np.ndarray) -> None:
        self.centre = np.asarray(centre, dtype=np.float64)
        self.rotation = np.asarray(rotation, dtype=np.float64)
        self.radii = np.asarray(radii, dtype=np.float64)
        self.to_unit = (self.rotation / self.radii).T  # M = diag(1/r)·Rᵀ maps p − c into the unit sphere
        self.quadric = self.to_unit.T @ self.to_unit  # G = MᵀM: (p − c)ᵀ G (p − c) = 1 on the surface

    def window(self, rays: PixelRays) -> Window:
        """The pixels the ellipsoid may cover (not clipped to the image; empty if it reaches nearer than NEAR_M)."""
        spread = (self.rotation * self.radii**2) @ self.rotation.T  # E = R·diag(r²)·Rᵀ
        c = self.centre
        if c[2] - np.sqrt(spread[2, 2]) < NEAR_M:
            return EMPTY
        x_range = _slope_range(c[0], c[2], spread[0, 0], spread[0, 2], spread[2, 2])
        y_range = _slope_range(c[1], c[2], spread[1, 1], spread[1, 2], spread[2, 2])
        return rays.window_of_slopes(*x_range, *y_range)

    def intersect(self, rays: PixelRays, window: Window) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest hits of the window's rays: depth (h, w) float32 camera z in m (inf = miss), unit normals
        (h, w, 3) float32, surface coordinates (h, w, 3) float32."""
        rows, cols = window.slices()
        x = rays.x[cols][None, :]
        y = rays.y[rows][:, None]
        g = self.quadric.astype(np.float32)
        gc = (self.quadric @ self.centre).astype(np.float32)
        # p = z·(x, y, 1); (p − c)ᵀG(p − c) = 1  ⇔  A z² + 2 B z + C = 0
        gd = (g[0, 0] * x + g[0, 1] * y + g[0, 2], g[1, 0] * x + g[1, 1] * y + g[1, 2], g[2, 0] * x + g[2, 1] * y + g[2, 2])
        a = gd[0] * x + gd[1] * y + gd[2]
        b = -(gc[0] * x + gc[1] * y + gc[2])
        c = np.float32(self.centre @ gc - 1.0)
        discriminant = b * b - a * c
        hit = discriminant > 0
        z = np.where(hit, (-b - np.sqrt(np.maximum(discriminant, 0))) / a, np.inf).astype(np.float32)
        zf = np.where(hit, z, 0)
        normal = np.stack([zf * gd[0] - gc[0], zf * gd[1] - gc[1], zf * gd[2] - gc[2]], axis=-1)
        normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
        m = self.to_unit.astype(np.float32)
        mc = (self.to_unit @ self.centre).astype(np.float32)
        point = np.stack(np.broadcast_arrays(zf * x, zf * y, zf), axis=-1)
        surface = point @ m.T - mc
        return z, normal, surface


class RoundCone:
    """The convex hull of two spheres (a tapered capsule): centres ``a``, ``b`` (3,) m, radii ``radius_a``,
    ``radius_b`` m. Surface coordinates: (s, n·e1, n·e2) with s ∈ [0, 1] along a→b and e1, e2 across the axis.

    The intersection follows Inigo Quilez's closed form for rounded cones (iquilezles.org, "intersectors").
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, radius_a: float, radius_b: float, cut: tuple[np.ndarray, float] | None = None) -> None:
        """``cut``: (n, d) keeps only the part where n·p <= d (open there, like a skirt's hem); the camera must be
        on the kept side, so no ray sees the inside."""
        self.a = np.asarray(a, dtype=np.float64)
        self.b = np.asarray(b, dtype=np.float64)
        self.radius_a = float(radius_a)
        self.radius_b = float(radius_b)
        self.cut = cut

    def window(self, rays: PixelRays) -> Window:
        """The pixels the cone may cover: it is the convex hull of its end spheres, so the union of theirs."""
        end_a, end_b = sphere_window(rays, self.a, self.radius_a), sphere_window(rays, self.b, self.radius_b)
        return EMPTY if end_a.empty or end_b.empty else end_a.union(end_b)

    def _across(self) -> np.ndarray:
        """(2, 3) unit vectors perpendicular to the axis and to each other."""
        axis = (self.b - self.a) / np.linalg.norm(self.b - self.a)
        helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = helper - (helper @ axis) * axis
        e1 /= np.linalg.norm(e1)
        e2 = np.array([axis[1] * e1[2] - axis[2] * e1[1], axis[2] * e1[0] - axis[0] * e1[2], axis[0] * e1[1] - axis[1] * e1[0]])
        return np.stack([e1, e2])

    def intersect(self, rays: PixelRays, window: Window) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`Ellipsoid.intersect`."""
        d = rays.unit[window.slices()]
        ba = self.b - self.a
        oa, ob = -self.a, -self.b  # the rays start at the camera centre
        ra, rb = self.radius_a, self.radius_b
        rr = ra - rb
        m0, m1, m5, m7 = float(ba @ ba), float(ba @ oa), float(oa @ oa), float(ob @ ob)
        m2 = d @ ba.astype(np.float32)
        m3 = d @ oa.astype(np.float32)
        m6 = d @ ob.astype(np.float32)
        d2 = m0 - rr * rr
        k2 = d2 - m2 * m2
        k1 = d2 * m3 - m1 * m2 + m2 * (rr * ra)
        k0 = d2 * m5 - m1 * m1 + 2.0 * m1 * rr * ra - m0 * ra * ra
        h = k1 * k1 - k0 * k2
        with np.errstate(divide="ignore", invalid="ignore"):  # k2 = 0: a ray along the axis, which meets a cap
            t_body = (-np.sqrt(np.maximum(h, 0)) - k1) / k2
        y = (m1 - ra * rr) + t_body * m2
        on_body = (h > 0) & (y > 0) & (y < d2)
        h1 = m3 * m3 - m5 + ra * ra
        h2 = m6 * m6 - m7 + rb * rb
        t_a = np.where(h1 > 0, -m3 - np.sqrt(np.maximum(h1, 0)), np.inf)
        t_b = np.where(h2 > 0, -m6 - np.sqrt(np.maximum(h2, 0)), np.inf)
        t = np.where(on_body, t_body, np.where(h > 0, np.minimum(t_a, t_b), np.inf)).astype(np.float32)
        if self.cut is not None:
            cut_normal, cut_offset = self.cut
            t = np.where(t * (d @ np.asarray(cut_normal, np.float32)) <= cut_offset, t, np.inf)
        hit = np.isfinite(t)
        tf = np.where(hit, t, 0)[..., None]
        point = tf * d
        along = (point - self.a.astype(np.float32)) @ (ba / m0).astype(np.float32)
        body_normal = d2 * (point + oa.astype(np.float32)) - ba.astype(np.float32) * y[..., None]
        cap_normal = np.where((t_a <= t_b)[..., None], point - self.a.astype(np.float32), point - self.b.astype(np.float32))
        normal = np.where(on_body[..., None], body_normal, cap_normal)
        normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
        surface = np.concatenate([np.clip(along, 0, 1)[..., None], normal @ self._across().T.astype(np.float32)], axis=-1)
        z = np.where(hit, t * d[..., 2], np.inf).astype(np.float32)
        return z, normal.astype(np.float32), surface.astype(np.float32)


Primitive = Ellipsoid | RoundCone


class Canvas:
    """A z-buffer over a window of the image.

    ``depth``: (h, w) float32 camera z, m (inf where empty). ``normal``: (h, w, 3) float32 unit camera-frame normals.
    ``albedo``: (h, w, 3) float32 in [0, 1]. ``part``: (h, w) int16 part label (-1 where empty).
    """

    def __init__(self, window: Window) -> None:
        height, width = window.bottom - window.top, window.right - window.left
        self.window = window
        self.depth = np.full((height, width), np.inf, np.float32)
        self.normal = np.zeros((height, width, 3), np.float32)
        self.albedo = np.zeros((height, width, 3), np.float32)
        self.part = np.full((height, width), -1, np.int16)

    def draw(self, rays: PixelRays, primitive: Primitive, painter: Painter, part: int, window: Window | None = None) -> None:
        """Ray-casts ``primitive`` and writes its hits painted by ``painter`` where it is nearest.

        ``window``: the primitive's own :meth:`window`, when the caller has it already."""
        window = (primitive.window(rays) if window is None else window).clip(self.window)
        if window.empty:
            return
        z, normal, surface = primitive.intersect(rays, window)
        rows, cols = window.slices(self.window)
        nearer = z < self.depth[rows, cols]
        if not nearer.any():
            return
        self.depth[rows, cols][nearer] = z[nearer]
        self.normal[rows, cols][nearer] = normal[nearer]
        self.albedo[rows, cols][nearer] = painter(surface[nearer])
        self.part[rows, cols][nearer] = part
