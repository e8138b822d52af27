"""The synthetic scene: people posed frame by frame over the hall, rendered with exact ground truth, written to MCAP."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from detta_studio.geometry import project_points, wrap_angle
from detta_studio.progress import progress as progress_bar
from detta_studio.recording import channels
from detta_studio.synthetic.config import RENDERER_VERSION, SceneConfig
from detta_studio.synthetic.hall import LIGHT_DIRECTION, render_background
from detta_studio.synthetic.motion import Motion, VisitPlan, random_plans, sample_motion
from detta_studio.synthetic.people import Body, camera_rotation, pose_body
from detta_studio.synthetic.raycast import EMPTY, Canvas, PixelRays, Window
from detta_studio.recording.writer import McapWriter
from detta_studio.types import JOINT_NAMES, Frame, GroundTruth, HeadOrientation, Skeleton, Tracks, TrackState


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
class _Drawn:
    """A person drawn into a frame: ``label`` in the frame's person buffer, the visit, the posed body, and the
    canvas holding the person rendered alone."""

    label: int
    plan: VisitPlan
    motion: Motion
    body: Body
    canvas: Canvas


class SyntheticScene:
    """The scene of one :class:`SceneConfig`: the hall, the visits, and any frame rendered on demand.

    ``plans``: the visits to show; by default :func:`random_plans` of the config. Rendering frame ``i`` depends only
    on the config, the plans and ``i``, so frames can be rendered in any order.
    """

    def __init__(self, config: SceneConfig = SceneConfig(), plans: list[VisitPlan] | None = None) -> None:
        self.config = config
        self.intrinsics = config.intrinsics
        self.ground_plane = config.ground_plane
        self.plans = random_plans(config) if plans is None else list(plans)
        self.motions = [sample_motion(plan, config.fps) for plan in self.plans]
        self._rays = PixelRays(self.intrinsics)
        rows, cols = np.mgrid[0 : config.height, 0 : config.width]
        radius2 = ((cols - config.width / 2) ** 2 + (rows - config.height / 2) ** 2) / (config.width / 2) ** 2
        self._vignette = (1.0 - 0.16 * radius2).astype(np.float32)[..., None]  # the lens darkens the corners
        self._background = render_background(config, self._vignette)
        rotation = camera_rotation(self.ground_plane)
        self._light = (rotation @ LIGHT_DIRECTION).astype(np.float32)
        self._up = (rotation @ np.array([0.0, 0.0, 1.0])).astype(np.float32)

    def __len__(self) -> int:
        return self.config.frame_count

    def render(self, index: int) -> SyntheticFrame:
        """Renders frame ``index`` and its ground truth.

        Ground truth covers every person with at least one pixel in the image when rendered alone (so also people
        fully hidden behind others or furniture, with visibility 0), in id order:

        * box: the tight box of the person's pixels rendered alone (amodal: it covers the parts hidden by other
          people and furniture), clipped to the image; pixels (x, y, w, h).
        * visibility: pixels where the person is seen / pixels of the person rendered alone (both inside the image).
        * ``ground_xy`` / ``ground_velocity``: the body's position between the feet, m, and its velocity, m/s.
        * ``age``: frames since the visit began (which may precede the recording); ``state`` CONFIRMED.
        * head yaw: the project's convention (types.py), from the head's actual facing direction and the line of
          sight from the camera to the head, both projected on the ground plane; confidence 1.
        * joints: the 8 joints projected (px; the head joint is the centre of the head); ``visible`` is False outside
          the image and where the pixel at the joint shows something else (another person, furniture) or the
          person's own surface lies nearer than the joint's margin (:attr:`Body.joint_radii`: self-occlusion, e.g.
          the far shoulder in a side view); confidence 1.
        * ``head_size_px``: distance in the image between the projected crown of the head and the neck joint
          (about 0.28 m in 3-D), the head segment PCKh normalises by.
        """
        config = self.config
        rgb = self._background.rgb.copy()
        depth = self._background.depth.copy()
        labels = np.full(depth.shape, -1, np.int16)  # which drawn person each pixel shows
        parts = np.full(depth.shape, -1, np.int8)
        present = [(plan, motion, motion.row(index)) for plan, motion in zip(self.plans, self.motions)]
        present = [(plan, motion, motion.pose(row)) for plan, motion, row in present if row is not None]
        for _, _, state in present:
            self._cast_shadow(rgb, state.xy)
        drawn: list[_Drawn] = []
        for plan, motion, state in present:
            body = pose_body(plan.appearance, state, self.ground_plane)
            canvas = self._draw(body)
            if canvas is None:
                continue
            rows, cols = canvas.window.slices()
            nearer = canvas.depth < depth[rows, cols]
            depth[rows, cols][nearer] = canvas.depth[nearer]
            rgb[rows, cols][nearer] = (self._shade(canvas) * self._vignette[rows, cols])[nearer]
            labels[rows, cols][nearer] = len(drawn)
            parts[rows, cols][nearer] = canvas.part[nearer]
            drawn.append(_Drawn(len(drawn), plan, motion, body, canvas))

        noise = np.random.default_rng([config.seed, 1, index])
        image = cv2.GaussianBlur(rgb, (3, 3), 0.6)  # the lens's softness; also anti-aliases the edges
        image += noise.integers(-2, 3, image.shape, dtype=np.int8) * np.float32(1.0 / 255.0)  # sensor noise
        rgb8 = cv2.convertScaleAbs(image, alpha=255.0)  # rounds and saturates to uint8
        truth, joints_camera = self._ground_truth(index, drawn, depth, labels)
        ids = np.zeros(len(drawn) + 1, np.int64)  # by label; label -1 (the background) → the last entry, 0
        ids[: len(drawn)] = [person.plan.track_id for person in drawn]
        frame = Frame(config.timestamp_ns(index), index, rgb8, _sensor_depth(depth, config, noise), self.intrinsics, self.ground_plane)
        return SyntheticFrame(frame, truth, joints_camera, ids[labels], parts, depth)

    def frames(self) -> Iterator[SyntheticFrame]:
        """Renders every frame in order."""
        for index in range(len(self)):
            yield self.render(index)

    # -- rendering ----------------------------------------------------------------------------------------------
    def _draw(self, body: Body) -> Canvas | None:
        """Ray-casts a body alone into a canvas over its projected box (None when it is not in the image)."""
        windows = [primitive.window(self._rays) for primitive, _, _ in body.primitives]
        window = EMPTY
        for primitive_window in windows:
            window = window.union(primitive_window)
        window = window.clip(self._rays.image)
        if window.empty:
            return None
        canvas = Canvas(window)
        for (primitive, painter, part), primitive_window in zip(body.primitives, windows):
            canvas.draw(self._rays, primitive, painter, int(part), primitive_window)
        return canvas if np.isfinite(canvas.depth).any() else None

    def _shade(self, canvas: Canvas) -> np.ndarray:
        """(h, w, 3) float32 colour: albedo lit by the key light, a sky-floor hemisphere and ambient light."""
        diffuse = np.maximum(canvas.normal @ self._light, 0)
        hemisphere = 0.5 + 0.5 * (canvas.normal @ self._up)
        return canvas.albedo * (0.38 + 0.42 * diffuse + 0.26 * hemisphere)[..., None]

    def _cast_shadow(self, rgb: np.ndarray, xy: np.ndarray) -> None:
        """Darkens the floor under a person at ground position ``xy`` (a soft contact shadow, away from the light)."""
        centre = xy - 0.25 * LIGHT_DIRECTION[:2]
        corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * 0.9 + centre
        points = self.ground_plane.ground_to_camera(np.column_stack([corners, np.zeros(4)]))
        if (points[:, 2] < 0.2).any():
            return
        px = project_points(points, self.intrinsics)
        window = Window(int(px[:, 1].min()), int(px[:, 1].max()) + 1, int(px[:, 0].min()), int(px[:, 0].max()) + 1)
        window = window.clip(self._rays.image)
        if window.empty:
            return
        rows, cols = window.slices()
        floor = self._background.floor_xy[rows, cols]
        distance2 = np.sum((floor - centre.astype(np.float32)) ** 2 / np.float32([0.28, 0.2]) ** 2, axis=-1)
        rgb[rows, cols] *= (1.0 - 0.45 * np.exp(-np.nan_to_num(distance2, nan=1e6)))[..., None].astype(np.float32)

    # -- ground truth -------------------------------------------------------------------------------------------
    def _ground_truth(self, index: int, drawn: list[_Drawn], depth: np.ndarray, labels: np.ndarray) -> tuple[GroundTruth, np.ndarray]:
        """The frame's ground truth (see :meth:`render`) and the (N, 8, 3) camera-frame joints of its rows."""
        k = self.intrinsics
        drawn = sorted(drawn, key=lambda person: person.plan.track_id)
        n, joint_count = len(drawn), len(JOINT_NAMES)
        boxes, visibility = np.zeros((n, 4)), np.zeros(n)
        ground_xy, velocity, ages = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n, np.int64)
        yaws, head_sizes = np.zeros(n), np.zeros(n)
        joints_px, visible = np.zeros((n, joint_count, 2)), np.zeros((n, joint_count), bool)
        for i, person in enumerate(drawn):
            canvas, body = person.canvas, person.body
            alone = np.isfinite(canvas.depth)
            rows, cols = np.flatnonzero(alone.any(axis=1)), np.flatnonzero(alone.any(axis=0))
            boxes[i] = canvas.window.left + cols[0], canvas.window.top + rows[0], cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1
            visibility[i] = np.count_nonzero(labels == person.label) / np.count_nonzero(alone)
            row = person.motion.row(index)
            ground_xy[i], velocity[i], ages[i] = person.motion.xy[row], person.motion.velocity[row], index - person.motion.first_frame
            head_xy = self.ground_plane.camera_to_ground(body.joints[:1])[0, :2]
            facing = np.arctan2(body.head_forward[1], body.head_forward[0])
            yaws[i] = wrap_angle(facing - np.arctan2(-head_xy[1], -head_xy[0]))  # 0 = facing the line of sight back
            px = project_points(body.joints, k)
            col, line = np.floor(px[:, 0]).astype(int), np.floor(px[:, 1]).astype(int)
            inside = (col >= 0) & (col < k.width) & (line >= 0) & (line < k.height)
            col, line = np.clip(col, 0, k.width - 1), np.clip(line, 0, k.height - 1)
            unhidden = (labels[line, col] == person.label) & (depth[line, col] > body.joints[:, 2] - body.joint_radii)
            joints_px[i], visible[i] = px, inside & unhidden
            head_sizes[i] = np.linalg.norm(project_points(body.crown[None], k)[0] - px[1])
        ids = np.array([person.plan.track_id for person in drawn], np.int64)
        tracks = Tracks(ids, boxes, ages, np.full(n, TrackState.CONFIRMED, np.int8), ground_xy, velocity)
        head = HeadOrientation(ids, yaws, np.ones(n))
        skeleton = Skeleton(ids, joints_px, np.ones((n, joint_count)), visible)
        truth = GroundTruth(tracks, visibility, np.zeros(n, bool), head, skeleton, head_sizes)
        return truth, np.array([person.body.joints for person in drawn]).reshape(n, joint_count, 3)


def _sensor_depth(depth: np.ndarray, config: SceneConfig, rng: np.random.Generator) -> np.ndarray:
    """A structured-light sensor's view of the true depth (H, W) m: disparity noise (0.05 px) and 1/8 px
    quantisation, so the error grows with the square of the distance; a shadow band where the projector cannot
    reach, beside the right of nearer edges; and 0 (unknown) beyond ``max_depth_m`` or nearer than 0.5 m."""
    baseline_focal = 0.075 * config.fx  # projector-camera baseline (m) x focal length (px)
    disparity = baseline_focal / depth + rng.standard_normal(depth.shape, dtype=np.float32) * np.float32(0.05)
    disparity = np.round(disparity * 8.0) / 8.0
    with np.errstate(divide="ignore"):
        measured = np.where(disparity > 0, baseline_focal / disparity, 0).astype(np.float32)
    shadow = np.zeros(depth.shape, bool)
    inverse = 1.0 / depth
    for shift in range(1, 7):  # a pixel is in shadow if a nearer pixel up to 6 px to its left blocks the projector
        shadow[:, shift:] |= baseline_focal * (inverse[:, :-shift] - inverse[:, shift:]) > shift + 0.5
    valid = (depth >= 0.5) & (depth <= config.max_depth_m) & ~shadow
    return np.where(valid, measured, 0).astype(np.float32)


def render_synthetic_frame(config: SceneConfig, index: int) -> SyntheticFrame:
    """Renders one frame of the scene of ``config`` in memory (builds the whole scene first: to render many frames,
    keep a :class:`SyntheticScene`)."""
    return SyntheticScene(config).render(index)


def write_synthetic_recording(path: str | os.PathLike, config: SceneConfig = SceneConfig(), progress: bool = True) -> None:
    """Renders the scene of ``config`` and writes it to an MCAP file at ``path`` (atomically).

    Channels: ``/camera/color`` (JPEG), ``/camera/depth`` (16UC1, mm, 0 = unknown), ``/camera/calibration`` (once,
    at t = 0), ``/detta/gt/tracks``, ``/detta/gt/head``, ``/detta/gt/skeleton`` (every frame); metadata
    ``detta.recording`` (source, seed, fps, camera_height_m, pitch_rad, people, width, height, frames) and
    ``detta.config`` (the whole config). ``progress``: show a progress bar on a terminal.
    """
    scene = SyntheticScene(config)
    with McapWriter(path) as writer:
        recording = {"source": "synthetic", "renderer_version": RENDERER_VERSION, **{name: getattr(config, name) for name in ("seed", "fps", "camera_height_m", "pitch_rad", "people", "width", "height")}}
        writer.write_metadata(channels.METADATA_RECORDING, {**recording, "frames": config.frame_count})
        writer.write_config({"synthetic": config.to_dict()})
        writer.write_calibration(channels.CALIBRATION, 0, scene.intrinsics)
        for rendered in progress_bar(scene.frames(), desc="synthetic", total=len(scene), enabled=progress):
            frame = rendered.frame
            writer.write_rgb(channels.COLOR, frame.timestamp_ns, frame.rgb, quality=config.jpeg_quality)
            writer.write_depth(channels.DEPTH, frame.timestamp_ns, frame.depth)
            for topic, message in channels.encode_ground_truth(frame.index, frame.timestamp_ns, rendered.ground_truth).items():
                writer.write_json(topic, frame.timestamp_ns, message)
