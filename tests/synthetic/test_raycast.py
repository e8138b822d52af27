"""The synthetic scene's ray caster against brute-force geometry."""

import numpy as np
import pytest

from detta_studio.synthetic.raycast import Canvas, Ellipsoid, PixelRays, RoundCone, Window
from detta_studio.types import Intrinsics

INTRINSICS = Intrinsics(525.0, 525.0, 160.0, 120.0, 320, 240)


def _distance_to_round_cone(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius_a: float, radius_b: float) -> np.ndarray:
    """Signed distance (m) of (N, 3) points to the round cone, as the union of the spheres swept from a to b (which
    is the convex hull of the end spheres), sampled finely along the axis."""
    s = np.linspace(0.0, 1.0, 401)
    centres = a + s[:, None] * (b - a)
    radii = radius_a + s * (radius_b - radius_a)
    return np.min(np.linalg.norm(points[:, None, :] - centres[None], axis=-1) - radii[None], axis=1)


def _hit_points(rays: PixelRays, depth: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(np.isfinite(depth))
    z = depth[rows, cols]
    return np.stack([rays.x[cols] * z, rays.y[rows] * z, z], axis=1)


@pytest.mark.parametrize("seed", range(4))
def test_round_cone_hits_lie_on_its_surface_and_misses_stay_outside(seed):
    rng = np.random.default_rng(seed)
    rays = PixelRays(INTRINSICS)
    a = rng.uniform([-0.3, -0.3, 2.0], [0.3, 0.3, 3.0])
    b = a + rng.normal(size=3) * 0.3
    radius_a, radius_b = rng.uniform(0.04, 0.15, 2)
    cone = RoundCone(a, b, radius_a, radius_b)
    depth, normal, surface = cone.intersect(rays, rays.image)
    hit = np.isfinite(depth)
    assert hit.sum() > 200
    sample = rng.choice(np.count_nonzero(hit), 200, replace=False)
    points = _hit_points(rays, depth)[sample]
    assert np.abs(_distance_to_round_cone(points, a, b, radius_a, radius_b)).max() < 2e-3
    # The normal is the distance field's gradient.
    step = 1e-4
    gradient = np.stack(
        [(_distance_to_round_cone(points + step * e, a, b, radius_a, radius_b) - _distance_to_round_cone(points - step * e, a, b, radius_a, radius_b)) / (2 * step) for e in np.eye(3)],
        axis=1,
    )
    assert np.min(np.sum(gradient / np.linalg.norm(gradient, axis=1, keepdims=True) * normal[hit][sample], axis=1)) > 0.99
    assert surface[hit][:, 0].min() >= 0.0 and surface[hit][:, 0].max() <= 1.0
    # Its window holds every pixel it covers.
    window = cone.window(rays)
    rows, cols = np.nonzero(hit)
    # Rays that miss, near the silhouette (inside the window), never enter the cone.
    near_misses = np.zeros_like(hit)
    near_misses[window.clip(rays.image).slices()] = True
    misses = np.argwhere(near_misses & ~hit)
    misses = misses[rng.choice(len(misses), 40, replace=False)]
    directions = rays.unit[misses[:, 0], misses[:, 1]]
    samples = (directions[:, None, :] * np.linspace(1.0, 4.0, 300)[None, :, None]).reshape(-1, 3)
    assert _distance_to_round_cone(samples, a, b, radius_a, radius_b).min() > -1e-3
    assert window.top <= rows.min() and rows.max() < window.bottom and window.left <= cols.min() and cols.max() < window.right


def test_ellipsoid_hits_satisfy_its_equation_and_the_window_holds_them():
    rng = np.random.default_rng(7)
    rays = PixelRays(INTRINSICS)
    rotation, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    ellipsoid = Ellipsoid(np.array([0.2, -0.1, 2.5]), rotation, np.array([0.3, 0.1, 0.2]))
    depth, normal, surface = ellipsoid.intersect(rays, rays.image)
    hit = np.isfinite(depth)
    points = _hit_points(rays, depth)
    offset = points - ellipsoid.centre
    assert np.abs(np.einsum("ni,ij,nj->n", offset, ellipsoid.quadric, offset) - 1.0).max() < 1e-3
    assert np.abs(np.linalg.norm(surface[hit], axis=1) - 1.0).max() < 1e-3
    assert np.min(np.sum(normal[hit] * (-points / np.linalg.norm(points, axis=1, keepdims=True)), axis=1)) > -1e-3  # faces the camera
    window = ellipsoid.window(rays)
    rows, cols = np.nonzero(hit)
    assert window.top <= rows.min() and rows.max() < window.bottom and window.left <= cols.min() and cols.max() < window.right
    assert window.bottom - window.top <= rows.max() - rows.min() + 5  # and is tight


def test_canvas_keeps_the_nearest_surface():
    rays = PixelRays(INTRINSICS)
    canvas = Canvas(Window(0, 240, 0, 320))
    far = Ellipsoid(np.array([0.0, 0.0, 3.0]), np.eye(3), np.full(3, 0.3))
    near = Ellipsoid(np.array([0.0, 0.0, 2.0]), np.eye(3), np.full(3, 0.1))
    canvas.draw(rays, near, lambda s: np.ones_like(s), part=1)
    canvas.draw(rays, far, lambda s: np.zeros_like(s), part=2)
    assert canvas.part[120, 160] == 1 and canvas.depth[120, 160] == pytest.approx(1.9, abs=1e-3)
    assert canvas.part[120, 160 + 40] == 2  # beside the near sphere, the far one shows
    assert canvas.part[5, 5] == -1 and np.isinf(canvas.depth[5, 5])


def test_a_cut_round_cone_shows_only_the_kept_side():
    rays = PixelRays(INTRINSICS)
    a, b = np.array([0.0, -0.2, 2.5]), np.array([0.0, 0.3, 2.5])  # vertical in the image, axis along +y (down)
    whole = RoundCone(a, b, 0.1, 0.15)
    cut = RoundCone(a, b, 0.1, 0.15, cut=(np.array([0.0, 1.0, 0.0]), 0.1))  # keeps y <= 0.1 m
    depth_whole, _, _ = whole.intersect(rays, rays.image)
    depth_cut, _, _ = cut.intersect(rays, rays.image)
    kept = _hit_points(rays, depth_cut)
    assert kept[:, 1].max() <= 0.1 + 1e-4
    below = _hit_points(rays, depth_whole)
    assert below[:, 1].max() > 0.3  # the whole cone reaches further
    both = np.isfinite(depth_cut)
    assert np.allclose(depth_cut[both], depth_whole[both])  # where kept, it is the same surface
