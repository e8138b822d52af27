"""The viser app behind ``detta view``: a recording (and optionally its results) in 3D and 2D, with live tuning of
the temporal filters.

* 3D scene, in the ground frame of :mod:`detta_studio.types` (x right, y forward, z up, metres): the camera
  frustum, the depth point cloud when the recording has depth and calibration, each track as a marker on the
  ground (track colour) with head arrows — raw blue, filtered purple, ground truth green — drawn from the
  head-yaw convention (yaw 0 faces the camera along the line of sight; +pi/2 turns towards the image's right).
* The camera image with the overlays rasterised by :func:`annotations.draw_annotations` (the same drawing
  Foxglove shows), a frame slider and a play/pause button.
* A panel with g, h and stride per attribute: every change re-runs :func:`tuning.refilter` on the cached raw
  observations, then updates the curves of the chosen track (x axis: seconds since the first frame) and the PCO /
  PCKh scores against ground truth. The "raw" column scores the module's observations on the track-frames it ran
  on, the "filtered" column every matched track-frame, as ``detta run`` / ``detta demo`` report them
  (:func:`detta_studio.report.summary.quality_of`).

One worker thread does all rendering and re-filtering (latest request wins), so slider storms never queue up.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import replace

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.geometry import pixels_to_ground
from detta_studio.recording.annotations import (
    FILTERED_COLOR,
    GROUND_TRUTH_COLOR,
    RAW_COLOR,
    draw_annotations,
    ground_truth_annotations,
    result_annotations,
    track_color,
)
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import StoredResults
from detta_studio.types import Frame, GroundPlane, HeadOrientation, Tracks, index_of
from detta_studio.viz.ports import LOOPBACK, check_port_free

HEAD_HEIGHT_M = {"truth": 1.55, "raw": 1.6, "filtered": 1.65}
"""Heights (m) at which the three kinds of head arrow are drawn over a track's ground marker (apart, so all show)."""
ARROW_LENGTH_M = 0.6
DEPTH_STEP_PX = 4
"""Every DEPTH_STEP_PX-th pixel of the depth image becomes a point of the cloud."""
FRAME_CACHE = 48
DEFAULT_FOV_RAD = np.deg2rad(55.0)
"""Vertical field of view drawn for a camera without calibration."""


def _rgb255(color: tuple[float, float, float]) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in color)


def facing_directions(ground_xy: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """(N, 2) unit ground-plane directions a head faces, from (N, 2) positions (m, camera at the origin) and
    (N,) yaw relative to the line of sight (the project's convention): the direction towards the camera,
    turned counter-clockwise (seen from above) by the yaw."""
    xy = np.asarray(ground_xy, np.float64).reshape(-1, 2)
    towards_camera = -xy / np.maximum(np.linalg.norm(xy, axis=1, keepdims=True), 1e-9)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.stack([c * towards_camera[:, 0] - s * towards_camera[:, 1], s * towards_camera[:, 0] + c * towards_camera[:, 1]], axis=1)


def camera_pose(ground: GroundPlane) -> tuple[np.ndarray, np.ndarray]:
    """(4,) wxyz rotation and (3,) position of the camera (OpenCV axes: x right, y down, z forward) in the
    ground frame."""
    import viser.transforms as transforms

    s, c = np.sin(ground.pitch_rad), np.cos(ground.pitch_rad)
    rotation = np.array([[1.0, 0.0, 0.0], [0.0, -s, c], [0.0, -c, -s]])  # columns: camera x, y, z in ground axes
    return transforms.SO3.from_matrix(rotation).wxyz, np.array([0.0, 0.0, ground.camera_height_m])


class ViewerState:
    """What the app shows, without the server: the recording, its results (or None), the frame cache, the
    cached sequence for re-filtering and its latest output. Thread-safe reads of frames."""

    def __init__(self, recording: Recording, stored: StoredResults | None) -> None:
        self.recording = recording
        self.stored = stored
        self.truth = stored.ground_truth if stored is not None else recording.ground_truth()
        self.timestamps_ns = recording.timestamps_ns
        self.ground = recording.ground_plane or GroundPlane(0.0, 0.0)
        self.has_geometry = recording.intrinsics is not None and recording.ground_plane is not None
        self._frames: OrderedDict[int, Frame] = OrderedDict()
        self._lock = threading.Lock()
        self.seconds = (self.timestamps_ns - self.timestamps_ns[0]) / 1e9 if len(self.timestamps_ns) else np.zeros(0)
        self.sequence = None
        self.refiltered = None
        self.raw_quality = None
        if stored is not None and (any(stored.head_raw) or any(stored.skeleton_raw)):
            from detta_studio.report.summary import quality_of
            from detta_studio.viz.tuning import CachedSequence

            self.sequence = CachedSequence.from_results(stored, self.timestamps_ns)
            quality = quality_of(stored)
            self.raw_quality = {part: quality[part]["raw"] if quality[part] else None for part in ("head", "skeleton")}

    def __len__(self) -> int:
        return len(self.timestamps_ns)

    def frame(self, index: int) -> Frame:
        """Decoded frame ``index`` (with depth), from a small LRU cache."""
        with self._lock:
            if index in self._frames:
                self._frames.move_to_end(index)
                return self._frames[index]
            frame = next(self.recording.frames(index, index + 1, prefetch=0))
            self._frames[index] = frame
            if len(self._frames) > FRAME_CACHE:
                self._frames.popitem(last=False)
            return frame

    def tracks(self, index: int) -> Tracks:
        if self.stored is not None:
            return self.stored.tracks.get(index, Tracks.empty())
        return Tracks.empty()

    def heads(self, index: int) -> tuple[HeadOrientation | None, HeadOrientation | None]:
        """(raw, filtered) head yaw of a frame; the filtered one from the latest re-filtering when there is one."""
        if self.stored is None:
            return None, None
        filtered = self.refiltered.head[index] if self.refiltered is not None else self.stored.head.get(index)
        return self.stored.head_raw.get(index), filtered

    def skeletons(self, index: int):
        if self.stored is None:
            return None, None
        filtered = self.refiltered.skeleton[index] if self.refiltered is not None else self.stored.skeleton.get(index)
        return self.stored.skeleton_raw.get(index), filtered

    def overlay_image(self, index: int) -> np.ndarray:
        """The frame with ground truth, raw and filtered results drawn in."""
        frame = self.frame(index)
        t = frame.timestamp_ns
        drawn = []
        truth = self.truth.get(index)
        if truth is not None:
            drawn.append(ground_truth_annotations(t, truth))
        (head_raw, head), (skeleton_raw, skeleton) = self.heads(index), self.skeletons(index)
        drawn.append(result_annotations(t, self.tracks(index), head, skeleton, head_raw, skeleton_raw))
        return draw_annotations(frame.rgb, *drawn)

    def ground_positions(self, tracks: Tracks) -> np.ndarray:
        """(N, 2) ground-plane positions (m) of tracks: their own, or their boxes' bottom centres projected."""
        if tracks.ground_xy is not None:
            return tracks.ground_xy
        if not self.has_geometry or len(tracks) == 0:
            return np.full((len(tracks), 2), np.nan)
        x, y, w, h = tracks.boxes.T
        return pixels_to_ground(np.stack([x + w / 2, y + h], axis=1), self.recording.intrinsics, self.ground)

    def point_cloud(self, frame: Frame) -> tuple[np.ndarray, np.ndarray] | None:
        """(P, 3) ground-frame points (m) and (P, 3) uint8 colours from the depth image, or None."""
        if frame.depth is None or frame.intrinsics is None:
            return None
        depth = frame.depth[::DEPTH_STEP_PX, ::DEPTH_STEP_PX]
        v, u = np.mgrid[0 : frame.height : DEPTH_STEP_PX, 0 : frame.width : DEPTH_STEP_PX]
        known = np.isfinite(depth) & (depth > 0)
        z = depth[known]
        k = frame.intrinsics
        camera = np.stack([(u[known] - k.cx) / k.fx * z, (v[known] - k.cy) / k.fy * z, z], axis=1)
        colors = frame.rgb[::DEPTH_STEP_PX, ::DEPTH_STEP_PX][known]
        return self.ground.camera_to_ground(camera).astype(np.float32), colors


class ViserApp:
    """The viser server and its GUI for one recording. :meth:`show_frame` renders a frame (the benchmark calls
    it directly); :meth:`request_frame` / :meth:`request_retune` hand work to the worker thread."""

    def __init__(self, recording: Recording, stored: StoredResults | None, port: int, host: str = LOOPBACK) -> None:
        import viser

        check_port_free(port, "--port", host)
        self.state = ViewerState(recording, stored)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        if self.server.get_port() != port:
            self.server.stop()
            raise DettaError(f"--port {port}: port {port} on {host} is in use; pick another one")
        self.host, self.port = host, port
        self.server.scene.set_up_direction("+z")
        self.recomputes = 0
        self._wanted_frame: int | None = None
        self._wanted_tuning = None
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._playing = threading.Event()
        self._labels: dict[int, object] = {}
        self._build_scene()
        self._build_gui()
        self._worker = threading.Thread(target=self._work, name="detta-view-worker", daemon=True)
        self._worker.start()
        self._player = threading.Thread(target=self._play, name="detta-view-player", daemon=True)
        self._player.start()
        if self.state.sequence is not None:
            self.request_retune()
        self.request_frame(0)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    # -- building -----------------------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        scene, state = self.server.scene, self.state
        intrinsics = state.recording.intrinsics
        fov = 2 * np.arctan2(intrinsics.height / 2, intrinsics.fy) if intrinsics else DEFAULT_FOV_RAD
        width, height = (intrinsics.width, intrinsics.height) if intrinsics else (state.recording.info.width, state.recording.info.height)
        wxyz, position = camera_pose(state.ground)
        scene.add_camera_frustum("/camera", fov=float(fov), aspect=width / max(height, 1), scale=0.4, wxyz=wxyz,
                                 position=position, color=(40, 40, 40))
        scene.add_grid("/ground", width=20.0, height=20.0, plane="xy", position=(0.0, 8.0, 0.0), cell_size=1.0)
        self.server.initial_camera.position = (-3.0, -5.0, 5.0)  # behind and above the camera, looking at the room
        self.server.initial_camera.look_at = (0.0, 4.0, 0.5)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)

    def _build_gui(self) -> None:
        import viser.uplot as uplot

        gui, state = self.server.gui, self.state
        gui.configure_theme(control_width="large", show_share_button=False)
        info = state.recording.info
        gui.add_markdown(f"**DetTA view** · `{info.path}` · {len(state)} frames, {info.width}×{info.height}"
                         + ("" if state.stored else " · ground truth only (pass --results for the pipeline's output)"))
        with gui.add_folder("Timeline"):
            self.frame_slider = gui.add_slider("frame", min=0, max=max(len(state) - 1, 1), step=1, initial_value=0)
            self.play_button = gui.add_button("Play")
        self.frame_slider.on_update(lambda _: self.request_frame(int(self.frame_slider.value)))
        self.play_button.on_click(lambda _: self._toggle_play())
        self.image = gui.add_image(np.zeros((max(info.height, 1), max(info.width, 1), 3), np.uint8), label="camera", format="jpeg",
                                   jpeg_quality=80)
        self.tuning_inputs: dict[str, object] = {}
        if state.sequence is None:
            gui.add_markdown("No raw observations to re-filter: open a results file with --results.")
            return
        from detta_studio.viz.tuning import Tuning

        base = Tuning.of_run(state.stored.config)
        self._base_tuning = base
        config = base.filter
        with gui.add_folder("Head yaw filter"):
            self._add_input("head_g", gui.add_slider("head g", 0.0, 1.0, 0.01, config.gh.head_g))
            self._add_input("head_h", gui.add_slider("head h", 0.0, 1.0, 0.005, config.gh.head_h))
            self._add_input("head_stride", gui.add_slider("head stride", 1, 10, 1, base.schedule.head_stride))
        with gui.add_folder("Skeleton filter"):
            self._add_input("body_g", gui.add_slider("body g", 0.0, 1.0, 0.01, config.gh.body_g))
            self._add_input("body_h", gui.add_slider("body h", 0.0, 1.0, 0.005, config.gh.body_h))
            self._add_input("wrist_g", gui.add_slider("wrist g", 0.0, 1.0, 0.01, config.gh.wrist_g))
            self._add_input("wrist_h", gui.add_slider("wrist h", 0.0, 1.0, 0.005, config.gh.wrist_h))
            self._add_input("skeleton_stride", gui.add_slider("skeleton stride", 1, 10, 1, base.schedule.skeleton_stride))
        self.metrics = gui.add_markdown("computing…")
        track_ids = sorted({int(i) for tracks in state.sequence.tracks for i in tracks.ids})
        self.track_choice = gui.add_dropdown("curves of track", [str(i) for i in track_ids] or ["-"],
                                             initial_value=str(track_ids[0]) if track_ids else "-")
        self.track_choice.on_update(lambda _: self._update_curves())
        seconds = state.seconds.astype(np.float64)
        empty = np.full(len(state), np.nan)
        x_scale = {"x": uplot.Scale(time=False)}  # uPlot's default x axis reads numbers as epoch dates

        def axes(unit: str) -> tuple:
            return (uplot.Axis(label="time since the first frame (s)"), uplot.Axis(label=unit))

        self.yaw_plot = gui.add_uplot(
            (seconds, empty, empty, empty),
            (uplot.Series(label="frame"),
             uplot.Series(label="raw", stroke=_css(RAW_COLOR), width=0, points={"show": True, "size": 3}),
             uplot.Series(label="filtered", stroke=_css(FILTERED_COLOR), width=2),
             uplot.Series(label="ground truth", stroke=_css(GROUND_TRUTH_COLOR), width=1)),
            title="head yaw (deg)", scales=x_scale, axes=axes("yaw (deg)"), aspect=2.0)
        self.error_plot = gui.add_uplot(
            (seconds, empty, empty),
            (uplot.Series(label="frame"),
             uplot.Series(label="raw", stroke=_css(RAW_COLOR), width=0, points={"show": True, "size": 3}),
             uplot.Series(label="filtered", stroke=_css(FILTERED_COLOR), width=2)),
            title="mean joint error vs ground truth (px)", scales=x_scale, axes=axes("px"), aspect=2.0)

    def _add_input(self, name: str, handle) -> None:
        self.tuning_inputs[name] = handle
        handle.on_update(lambda _: self.request_retune())

    # -- requests (any thread) ----------------------------------------------------------------------------------
    def request_frame(self, index: int) -> None:
        self._wanted_frame = int(np.clip(index, 0, len(self.state) - 1))
        self._wake.set()

    def request_retune(self) -> None:
        """Re-filters with the panel's current values (on the worker thread)."""
        if self.state.sequence is None:
            return
        values = {name: handle.value for name, handle in self.tuning_inputs.items()}
        strides = {"head_stride": int(values.pop("head_stride")), "skeleton_stride": int(values.pop("skeleton_stride"))}
        base = self._base_tuning
        gains = replace(base.filter.gh, **values)  # the remaining inputs are the g-h gains
        self._wanted_tuning = replace(base, filter=replace(base.filter, gh=gains), schedule=replace(base.schedule, **strides))
        self._wake.set()

    def _toggle_play(self) -> None:
        if self._playing.is_set():
            self._playing.clear()
            self.play_button.label = "Play"
        else:
            self._playing.set()
            self.play_button.label = "Pause"

    # -- worker -------------------------------------------------------------------------------------------------
    def _work(self) -> None:
        while not self._stop.is_set():
            if not self._wake.wait(0.2):
                continue
            self._wake.clear()
            tuning, self._wanted_tuning = self._wanted_tuning, None
            if tuning is not None:
                self._retune(tuning)
                if self._wanted_frame is None:
                    self._wanted_frame = int(self.frame_slider.value)
            index, self._wanted_frame = self._wanted_frame, None
            if index is not None:
                self.show_frame(index)

    def _play(self) -> None:
        fps = self.state.recording.info.fps or 10.0
        while not self._stop.is_set():
            if not self._playing.wait(0.2):
                continue
            start = time.perf_counter()
            index = (int(self.frame_slider.value) + 1) % len(self.state)
            self.frame_slider.value = index
            self.request_frame(index)
            time.sleep(max(0.0, 1.0 / fps - (time.perf_counter() - start)))

    def _retune(self, tuning) -> None:
        from detta_studio.viz.tuning import refilter

        self.state.refiltered = refilter(self.state.sequence, tuning)
        self.recomputes += 1
        self.metrics.content = _metrics_markdown(self.state.raw_quality, self.state.refiltered, self.recomputes)
        self._update_curves()

    def _update_curves(self) -> None:
        from detta_studio.viz.tuning import track_curves

        if self.state.refiltered is None or self.track_choice.value == "-":
            return
        curves = track_curves(self.state.sequence, self.state.refiltered, int(self.track_choice.value))
        seconds = self.state.seconds.astype(np.float64)
        self.yaw_plot.data = (seconds, curves["yaw_raw_deg"], open_at_wrap(curves["yaw_filtered_deg"]),
                              open_at_wrap(curves["yaw_truth_deg"]))
        self.error_plot.data = (seconds, curves["joint_error_raw_px"], curves["joint_error_filtered_px"])

    # -- one frame ----------------------------------------------------------------------------------------------
    def show_frame(self, index: int) -> None:
        """Renders frame ``index``: the overlaid image, the depth cloud, markers and head arrows."""
        state = self.state
        frame = state.frame(index)
        image = state.overlay_image(index)
        cloud = state.point_cloud(frame)
        scene = self.server.scene
        with self.server.atomic():
            self.image.image = image
            if cloud is not None and len(cloud[0]):
                scene.add_point_cloud("/depth", cloud[0], cloud[1], point_size=0.025, point_shape="square")
            self._show_people(index)

    def _show_people(self, index: int) -> None:
        state, scene = self.state, self.server.scene
        tracks = state.tracks(index)
        truth = state.truth.get(index)
        truth_tracks = truth.tracks if truth is not None else Tracks.empty()
        positions = state.ground_positions(tracks)
        truth_positions = state.ground_positions(truth_tracks)
        for name, xy, ids, color in (("/tracks", positions, tracks.ids, None), ("/truth", truth_positions, truth_tracks.ids, GROUND_TRUTH_COLOR)):
            known = np.isfinite(xy).all(axis=1)
            points = np.column_stack([xy[known], np.full(int(known.sum()), 0.05 if color is None else 0.02)])
            if color is None:
                colors = np.array([_rgb255(track_color(int(i))) for i in ids[known]], np.uint8).reshape(-1, 3)
            else:
                colors = np.tile(np.array(_rgb255(color), np.uint8), (len(points), 1))
            if len(points):
                scene.add_point_cloud(name, points.astype(np.float32), colors, point_size=0.35 if color is None else 0.5,
                                      point_shape="circle")
            else:
                scene.add_point_cloud(name, np.zeros((1, 3), np.float32), np.zeros((1, 3), np.uint8), visible=False)
        head_raw, head = state.heads(index)
        truth_head = truth.head if truth is not None else None
        for kind, heads, owners, xy, color in (("raw", head_raw, tracks.ids, positions, RAW_COLOR),
                                               ("filtered", head, tracks.ids, positions, FILTERED_COLOR),
                                               ("truth", truth_head, truth_tracks.ids, truth_positions, GROUND_TRUTH_COLOR)):
            self._show_arrows(kind, heads, owners, xy, color)
        self._show_labels(tracks.ids, positions)

    def _show_arrows(self, kind: str, heads: HeadOrientation | None, owners: np.ndarray, xy: np.ndarray, color) -> None:
        """Head arrows of one kind over the ground markers of their tracks (``owners`` (N,) ids at ``xy`` (N, 2) m)."""
        origin = np.zeros((0, 2))
        if heads is not None and len(owners):
            rows = index_of(owners, heads.track_ids)
            keep = rows >= 0
            keep[keep] = np.isfinite(xy[rows[keep]]).all(axis=1)
            origin, yaw = xy[rows[keep]], heads.yaw_rad[keep]
        if len(origin) == 0:
            self.server.scene.add_arrows(f"/heads/{kind}", np.zeros((1, 2, 3)), _rgb255(color), visible=False)
            return
        start = np.column_stack([origin, np.full(len(origin), HEAD_HEIGHT_M[kind])])
        end = start + np.column_stack([ARROW_LENGTH_M * facing_directions(origin, yaw), np.zeros(len(origin))])
        self.server.scene.add_arrows(f"/heads/{kind}", np.stack([start, end], axis=1), _rgb255(color),
                                     shaft_radius=0.02, head_radius=0.05, head_length=0.12)

    def _show_labels(self, ids: np.ndarray, xy: np.ndarray) -> None:
        """One id label per visible track, above its marker (labels of ended tracks are removed)."""
        shown = set()
        for track_id, position in zip(ids, xy):
            if not np.isfinite(position).all():
                continue
            track_id = int(track_id)
            shown.add(track_id)
            where = (float(position[0]), float(position[1]), 1.9)
            if track_id in self._labels:
                self._labels[track_id].position = where
            else:
                self._labels[track_id] = self.server.scene.add_label(f"/labels/{track_id}", str(track_id), position=where)
        for track_id in set(self._labels) - shown:
            self._labels.pop(track_id).remove()

    # -- life cycle ---------------------------------------------------------------------------------------------
    def wait_idle(self, timeout_s: float = 10.0) -> bool:
        """Waits until no frame or re-filtering request is pending (for tests and the benchmark)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._wanted_frame is None and self._wanted_tuning is None and not self._wake.is_set():
                time.sleep(0.05)
                if self._wanted_frame is None and self._wanted_tuning is None:
                    return True
            time.sleep(0.02)
        return False

    def stop(self) -> None:
        self._stop.set()
        self._playing.clear()
        self._worker.join(timeout=5)
        self._player.join(timeout=5)
        self.server.stop()


def _css(color: tuple[float, float, float]) -> str:
    r, g, b = _rgb255(color)
    return f"rgb({r}, {g}, {b})"


def _percent(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f} %"


def open_at_wrap(yaw_deg: np.ndarray) -> np.ndarray:
    """A (T,) yaw curve in degrees with NaN at each sample that jumps more than 180° from the previous finite one
    (the ±180° seam), so the plot leaves a gap there instead of a vertical line across the axis."""
    curve = np.array(yaw_deg, dtype=np.float64)
    finite = np.flatnonzero(np.isfinite(curve))
    jumps = finite[1:][np.abs(np.diff(curve[finite])) > 180.0]
    curve[jumps] = np.nan
    return curve


def _metrics_markdown(raw_quality: dict, refiltered, recomputes: int) -> str:
    """The scores table of the panel: PCO@45° and mean angular error for heads, PCKh@0.5 and mean offset for
    joints. Raw: the module's observations, on the track-frames it ran on (as the results file holds them);
    filtered: the re-filtered estimates on every matched track-frame (predictions included)."""
    lines = ["| | raw (analysed frames) | filtered (every frame) |", "|---|---|---|"]
    raw, filtered = raw_quality, refiltered.scores["filtered"]
    if raw["head"] is not None and filtered["head"] is not None:
        lines.append(f"| head PCO@45° | {_percent(raw['head']['pco'])} | {_percent(filtered['head']['pco'])} |")
        mae = [s["head"]["mae_deg"] for s in (raw, filtered)]
        lines.append("| head error | " + " | ".join("–" if v is None else f"{v:.1f}°" for v in mae) + " |")
    if raw["skeleton"] is not None and filtered["skeleton"] is not None:
        lines.append(f"| PCKh@0.5 | {_percent(raw['skeleton']['pckh']['mean'])} | {_percent(filtered['skeleton']['pckh']['mean'])} |")
        offset = [s["skeleton"]["offset_px"] for s in (raw, filtered)]
        lines.append("| joint offset | " + " | ".join("–" if v is None else f"{v:.1f} px" for v in offset) + " |")
    lines.append(f"\nre-filtered {recomputes}× · last in {1000 * refiltered.seconds:.0f} ms")
    return "\n".join(lines)
