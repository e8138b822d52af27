"""``depth``: an upper-body detector on depth images, after Jafari et al. (ICRA'14), the paper's close-range detector.

1. **ROIs from the depth map and the ground plane.** Every ``pixel_stride``-th depth pixel is back-projected to 3D
   and expressed in the ground frame; points between ``min_point_height_m`` and ``max_height_m`` above the ground
   (the floor removed) are accumulated on a ground grid of ``cell_m`` cells, each weighted by the metric area its
   pixel covers (``z²·stride²/(fx·fy)``, so a near and a far person weigh the same). Connected groups of cells
   with at least ``min_cell_area_m2`` are candidate objects; an object whose highest point lies between
   ``min_height_m`` and ``max_height_m`` and whose footprint is at most ``max_footprint_m`` across is an ROI.
2. **Depth-template verification.** The depth patch of the ROI's upper body (from its top down ``upper_body_m``,
   ``window_width_m`` wide, placed with the ROI's 3D position) is resized to the template's grid and made binary:
   pixels within ``foreground_depth_m`` of the ROI's distance are the person. It is compared with a
   head-and-shoulders template — a silhouette drawn from average body proportions (head 0.2 m wide and 0.25 m
   tall, shoulders 0.45 m wide), not learnt from data — searched over small horizontal shifts; the agreement is
   the share of template cells that agree, in [0, 1], and ROIs below ``min_score`` are dropped. The reported
   score maps the agreement through a logistic (``score_midpoint``, ``score_scale``).
3. Boxes cover the whole person, from the top of the head to the ground point below the ROI, ``person_width_m``
   wide.

Needs the frame's depth, intrinsics and ground plane: a frame without depth yields no detections, a frame without
intrinsics or ground plane raises DettaError.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from detta_studio.errors import DettaError
from detta_studio.geometry import ground_to_pixels
from detta_studio.types import Detections, Frame


@dataclass(frozen=True)
class DepthConfig:
    """Parameters of the ``depth`` detector (metres unless stated)."""

    pixel_stride: int = 2
    """Use every n-th depth pixel in both directions for the ROI search."""
    max_range_m: float = 10.0
    """Depth beyond this is ignored."""
    cell_m: float = 0.1
    """Ground-grid cell size."""
    min_cell_area_m2: float = 0.004
    """A cell is occupied when the surface seen above it covers at least this much."""
    min_point_height_m: float = 0.3
    """Points lower than this above the ground are floor or clutter."""
    min_height_m: float = 1.0
    max_height_m: float = 2.2
    """Height range of a person's top (sitting to tall)."""
    max_footprint_m: float = 1.2
    """Objects wider or deeper than this on the ground are not one person."""
    upper_body_m: float = 0.7
    window_width_m: float = 0.8
    foreground_depth_m: float = 0.35
    template_cells: tuple[int, int] = (24, 24)
    """Template grid, rows × columns."""
    max_shift_m: float = 0.1
    """Horizontal search range of the template around the ROI centre."""
    min_score: float = 0.78
    """Template agreement needed, in [0, 1]. Chosen on the synthetic scene of seed 1 (not the demo's seed 0) to keep
    most people's ROIs and none of anything else's (the scores: BENCHMARKS.md, "Figures that were in docstrings").
    A limit: a bare, headless cylinder of about a person's width and height agrees as well as a person and passes."""
    score_midpoint: float = 0.75
    score_scale: float = 0.025
    """Reported score = 1 / (1 + exp(−(agreement − score_midpoint) / score_scale)): 0.5 about where other objects
    stop, 0.77 at ``min_score``, 0.98 at 0.85 — so that the trackers' score thresholds (chosen on MOT15's
    Faster R-CNN scores, whose median is about 0.97) treat a clear head-and-shoulders match as a confident detection."""
    person_width_m: float = 0.55


def head_and_shoulders_template(cfg: DepthConfig) -> np.ndarray:
    """(rows, cols) float 0/1 silhouette of a head and shoulders in a window ``window_width_m`` wide and
    ``upper_body_m`` tall whose top edge is the top of the head."""
    rows, cols = cfg.template_cells
    y = (np.arange(rows) + 0.5) / rows * cfg.upper_body_m  # metres below the top of the head
    x = ((np.arange(cols) + 0.5) / cols - 0.5) * cfg.window_width_m  # metres from the centre line
    yy, xx = np.meshgrid(y, x, indexing="ij")
    head = (xx / 0.10) ** 2 + ((yy - 0.125) / 0.125) ** 2 <= 1.0
    neck = (np.abs(xx) <= 0.06) & (yy > 0.2) & (yy <= 0.3)
    # Shoulders: widening from the neck (0.3 m below the top) to 0.45 m across at 0.4 m, then the torso.
    half_width = np.clip(0.06 + (yy - 0.28) / 0.12 * (0.225 - 0.06), 0.06, 0.225)
    torso = (yy > 0.28) & (np.abs(xx) <= half_width)
    return (head | neck | torso).astype(np.float64)


class DepthUpperBodyDetector:
    """The ``depth`` detector (see the module docstring)."""

    def __init__(self, config: DepthConfig | None = None) -> None:
        self.config = config or DepthConfig()
        self.template = head_and_shoulders_template(self.config)

    def detect(self, frame: Frame) -> Detections:
        cfg = self.config
        empty = Detections(np.zeros((0, 4)), np.zeros(0), "depth")
        if frame.depth is None:
            return empty
        if frame.intrinsics is None or frame.ground_plane is None:
            raise DettaError(f"depth detector: frame {frame.index} has no {'intrinsics' if frame.intrinsics is None else 'ground plane'} "
                             "(needs camera calibration and camera_height_m/pitch_rad metadata)")
        rois = self._regions_of_interest(frame)
        if len(rois) == 0:
            return empty
        centres, tops = rois[:, :2], rois[:, 2]
        scores, shifts = self._verify(frame, centres, tops)
        keep = scores >= cfg.min_score
        if not keep.any():
            return empty
        centres, tops, scores, shifts = centres[keep], tops[keep], scores[keep], shifts[keep]
        confidence = 1.0 / (1.0 + np.exp(-(scores - cfg.score_midpoint) / cfg.score_scale))
        return Detections(self._boxes(frame, centres, tops, shifts), confidence, "depth")

    def _regions_of_interest(self, frame: Frame) -> np.ndarray:
        """(K, 3) ROIs: ground ``x, y`` of the object's centre (m) and the height of its top (m)."""
        cfg = self.config
        intrinsics, ground = frame.intrinsics, frame.ground_plane
        step = max(1, int(cfg.pixel_stride))
        depth = frame.depth[::step, ::step].astype(np.float64)
        v, u = np.mgrid[0 : frame.depth.shape[0] : step, 0 : frame.depth.shape[1] : step]
        valid = np.isfinite(depth) & (depth > 0) & (depth < cfg.max_range_m)
        z = depth[valid]
        camera = np.stack([(u[valid] - intrinsics.cx) / intrinsics.fx * z, (v[valid] - intrinsics.cy) / intrinsics.fy * z, z], axis=1)
        points = ground.camera_to_ground(camera)
        above = (points[:, 2] >= cfg.min_point_height_m) & (points[:, 2] <= cfg.max_height_m + 0.3)
        points, z = points[above], z[above]
        if len(points) == 0:
            return np.zeros((0, 3))
        area = z * z * step * step / (intrinsics.fx * intrinsics.fy)
        origin = points[:, :2].min(axis=0)
        cells = np.floor((points[:, :2] - origin) / cfg.cell_m).astype(np.int64)
        shape = tuple(cells.max(axis=0) + 1)
        flat = np.ravel_multi_index((cells[:, 0], cells[:, 1]), shape)
        covered = np.bincount(flat, weights=area, minlength=int(np.prod(shape))).reshape(shape)
        top = np.full(int(np.prod(shape)), -np.inf)
        np.maximum.at(top, flat, points[:, 2])
        top = top.reshape(shape)
        occupied = covered >= cfg.min_cell_area_m2
        labels, count = ndimage.label(occupied, structure=np.ones((3, 3)))
        if count == 0:
            return np.zeros((0, 3))
        index = np.arange(1, count + 1)
        heights = np.asarray(ndimage.maximum(top, labels, index)).reshape(-1)
        centre = np.asarray(ndimage.center_of_mass(covered, labels, index)).reshape(-1, 2)
        extents = np.array([[s.stop - s.start for s in region] for region in ndimage.find_objects(labels)], dtype=np.float64)
        person = (heights >= cfg.min_height_m) & (heights <= cfg.max_height_m) & (extents.max(axis=1) * cfg.cell_m <= cfg.max_footprint_m)
        centre_xy = origin + (centre[person] + 0.5) * cfg.cell_m
        return np.column_stack([centre_xy, heights[person]])

    def _verify(self, frame: Frame, centres: np.ndarray, tops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Template score (K,) in [0, 1] of each ROI and the horizontal shift (K,) m where it is best."""
        cfg = self.config
        rows, cols = cfg.template_cells
        intrinsics, ground = frame.intrinsics, frame.ground_plane
        # Window corners in the image: top-left and bottom-right, at the ROI's distance.
        half = cfg.window_width_m / 2 + cfg.max_shift_m
        shift_cells = int(round(cfg.max_shift_m / cfg.window_width_m * cols))
        wide_cols = cols + 2 * shift_cells
        top_left = ground_to_pixels(centres + [-half, 0.0], intrinsics, ground, tops)
        bottom_right = ground_to_pixels(centres + [half, 0.0], intrinsics, ground, tops - cfg.upper_body_m)
        distance = ground.ground_to_camera(np.column_stack([centres, tops - cfg.upper_body_m / 2]))[:, 2]
        scores = np.zeros(len(centres))
        shifts = np.zeros(len(centres))
        height, width = frame.depth.shape
        template_cells = self.template.size
        for k in range(len(centres)):  # one resize per region of interest
            x0, y0 = np.floor(top_left[k]).astype(int)
            x1, y1 = np.ceil(bottom_right[k]).astype(int)
            if not (0 <= x1 and x0 < width and 0 <= y1 and y0 < height) or x1 - x0 < 4 or y1 - y0 < 4:
                continue
            patch = np.full((y1 - y0, x1 - x0), np.nan, np.float32)
            cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
            patch[cy0 - y0 : cy1 - y0, cx0 - x0 : cx1 - x0] = frame.depth[cy0:cy1, cx0:cx1]
            grid = cv2.resize(np.nan_to_num(patch, nan=0.0), (wide_cols, rows), interpolation=cv2.INTER_NEAREST)
            foreground = (np.abs(grid - distance[k]) <= cfg.foreground_depth_m).astype(np.float64)
            windows = np.lib.stride_tricks.sliding_window_view(foreground, (rows, cols))[0]  # (shifts, rows, cols)
            agreement = 1.0 - np.abs(windows - self.template).sum(axis=(1, 2)) / template_cells
            best = int(np.argmax(agreement))
            scores[k] = agreement[best]
            shifts[k] = (best - shift_cells) / cols * cfg.window_width_m
        return scores, shifts

    def _boxes(self, frame: Frame, centres: np.ndarray, tops: np.ndarray, shifts: np.ndarray) -> np.ndarray:
        cfg = self.config
        intrinsics, ground = frame.intrinsics, frame.ground_plane
        axis = centres + np.column_stack([shifts, np.zeros(len(shifts))])
        head = ground_to_pixels(axis, intrinsics, ground, tops)
        feet = ground_to_pixels(axis, intrinsics, ground)
        distance = ground.ground_to_camera(np.column_stack([axis, tops / 2]))[:, 2]
        width_px = cfg.person_width_m * intrinsics.fx / distance
        return np.column_stack([feet[:, 0] - width_px / 2, head[:, 1], width_px, feet[:, 1] - head[:, 1]])

