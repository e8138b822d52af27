"""The viewers' speed: logging frames with many people to an .rrd, the viser scrubber's frame rate, re-filtering.

Three figures, each with a side-by-side reference from the same run:

* **rrd**: seconds for the Rerun sink to log ``--frames`` frames of ``--people`` people (image, boxes, raw /
  filtered / ground-truth head arrows and skeletons, all curves) to an .rrd file, against bare JPEG encoding
  of the same images (the part no logger avoids), and against logging the same curve points row by row with
  ``rr.log`` instead of the sink's ``send_columns``.
* **scrubber**: frames per second :meth:`ViserApp.show_frame` renders while stepping through a recording with
  depth (decode, overlays, point cloud, markers, arrows), measured in the server without a browser and again with
  headless Chromium connected and drawing (on the same two cores), when ``/usr/bin/chromium`` is there.
* **refilter**: seconds to re-filter and re-score the whole ``--frames`` × ``--people`` sequence, what one move
  of a slider in the viser panel costs (target: under a second).
* **Rerun web view** (with Chromium): ``--web-frames`` frames logged to a served Rerun web viewer, sent in batches
  of 15 frames (what a live pipeline run sends) and of the whole replay (what ``detta rerun --serve`` sends); then
  seconds from opening the page in headless Chromium until it shows the camera image with every frame there.

The scene is generated: people walk across a 640x480 textured image, turn their heads, and have noisy raw and
smoothed skeletons; no data is read.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import platform
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from detta_studio.geometry import wrap_angle
from detta_studio.types import (
    JOINT_NAMES,
    Detections,
    Frame,
    FrameResult,
    GroundPlane,
    GroundTruth,
    HeadOrientation,
    Intrinsics,
    Skeleton,
    Tracks,
    TrackState,
)

if TYPE_CHECKING:
    from detta_studio.viz.rerun_sink import RerunConfig

WIDTH, HEIGHT, FPS = 640, 480, 15.0
JOINT_OFFSETS = np.array([[0.5, 0.08], [0.5, 0.18], [0.3, 0.22], [0.7, 0.22], [0.25, 0.38], [0.75, 0.38], [0.22, 0.52], [0.78, 0.52]])
"""Joint positions as fractions of the box (x of width, y of height)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=1000, help="frames logged to the .rrd and re-filtered (default 1000)")
    parser.add_argument("--people", type=int, default=20, help="people per frame (default 20)")
    parser.add_argument("--scrub-frames", type=int, default=150, help="frames the scrubber steps through (default 150)")
    parser.add_argument("--web-frames", type=int, default=300, help="frames served to the Rerun web viewer (default 300)")
    parser.add_argument("--no-browser", action="store_true", help="no Chromium: neither the connected scrubber nor the Rerun web view")


def _textures(count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """A few distinct (H, W, 3) uint8 images with camera-like texture, cycled through the frames."""
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH]
    base = np.stack([x * 255 // WIDTH, y * 255 // HEIGHT, (x + y) * 255 // (WIDTH + HEIGHT)], axis=2)
    return [np.clip(base // 2 + rng.integers(0, 96, base.shape), 0, 255).astype(np.uint8) for _ in range(count)]


def generated_results(frames: int, people: int, seed: int = 0, depth: bool = False) -> list[FrameResult]:
    """``frames`` frame results of ``people`` people walking across the image, with ground truth, raw
    observations (noisy) and filtered values (less noisy), all of them tracked every frame."""
    rng = np.random.default_rng(seed)
    images = _textures(8, rng)
    depth_image = np.full((HEIGHT, WIDTH), 4.0, np.float32) if depth else None
    intrinsics = Intrinsics(525.0, 525.0, WIDTH / 2, HEIGHT / 2, WIDTH, HEIGHT)
    ground = GroundPlane(1.35, 0.1)
    ids = np.arange(1, people + 1)
    start_x, speed = rng.uniform(0, WIDTH - 60, people), rng.uniform(-3, 3, people)
    size = rng.uniform(0.6, 1.2, people)
    results = []
    for i in range(frames):
        w, h = 60 * size, 160 * size
        x = np.mod(start_x + speed * i, WIDTH - w)
        y = 300 - h * 0.9 + 10 * np.sin(0.05 * i + ids)
        boxes = np.stack([x, y, w, h], axis=1)
        tracks = Tracks(ids, boxes, np.full(people, i), np.full(people, TrackState.CONFIRMED, np.int8))
        yaw = wrap_angle(0.03 * i + ids)
        joints = np.stack([x, y], 1)[:, None] + JOINT_OFFSETS[None] * np.stack([w, h], 1)[:, None]
        visible = rng.random((people, len(JOINT_NAMES))) > 0.1
        truth = GroundTruth(tracks, np.ones(people), np.zeros(people, bool), HeadOrientation(ids, yaw, np.ones(people)),
                            Skeleton(ids, joints, np.ones((people, 8)), visible), 0.1 * h)
        noise_yaw, noise_joints = rng.normal(0, 0.3, people), rng.normal(0, 4.0, (people, 8, 2))
        head_raw = HeadOrientation(ids, wrap_angle(yaw + noise_yaw), np.full(people, 2.0))
        head = HeadOrientation(ids, wrap_angle(yaw + 0.4 * noise_yaw), np.full(people, 2.0), rng.random(people) < 0.3)
        skeleton_raw = Skeleton(ids, joints + noise_joints, np.full((people, 8), 0.9), visible)
        skeleton = Skeleton(ids, joints + 0.4 * noise_joints, np.full((people, 8), 0.9), visible)
        frame = Frame(int(round(i * 1e9 / FPS)), i, images[i % len(images)], depth_image, intrinsics, ground)
        results.append(FrameResult(frame, Detections(boxes, np.ones(people), "bench"), tracks, head_raw, head,
                                   skeleton_raw, skeleton, truth))
    return results


def _time_rrd(results: list[FrameResult], path: Path) -> float:
    from detta_studio.viz.rerun_sink import RerunSink  # imported before the clock starts

    start = time.perf_counter()
    with RerunSink.open(path) as sink:
        for result in results:
            sink.write(result)
    return time.perf_counter() - start


def _time_bare_jpeg(results: list[FrameResult]) -> float:
    start = time.perf_counter()
    for result in results:
        cv2.imencode(".jpg", cv2.cvtColor(result.frame.rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
    return time.perf_counter() - start


def _time_row_by_row_curves(results: list[FrameResult], path: Path) -> tuple[float, int]:
    """The curve points the sink logs (yaw and joints, raw / filtered / truth, and their errors: 10 entities per
    person), logged with one ``rr.log`` call per entity and frame. Returns (seconds, calls)."""
    import rerun as rr  # imported (by the sink) before the clock starts

    stream = rr.RecordingStream("detta-bench")
    stream.save(str(path))
    calls = 0
    start = time.perf_counter()
    for result in results:
        stream.set_time("frame", sequence=result.frame.index)
        stream.set_time("time", timestamp=np.datetime64(result.frame.timestamp_ns, "ns"))
        truth = result.ground_truth
        for kind, head, skeleton in (("raw", result.head_raw, result.skeleton_raw), ("filtered", result.head, result.skeleton),
                                     ("gt", truth.head, truth.skeleton)):
            yaw_deg = np.rad2deg(head.yaw_rad)
            joints = skeleton.joints_px.reshape(len(skeleton), -1)
            errors = np.linalg.norm(skeleton.joints_px - truth.skeleton.joints_px, axis=2)
            yaw_error = np.rad2deg(np.abs(wrap_angle(head.yaw_rad - truth.head.yaw_rad)))
            for row, track_id in enumerate(head.track_ids):
                stream.log(f"curves/yaw_deg/track_{track_id}/{kind}", rr.Scalars(yaw_deg[row]))
                stream.log(f"curves/joints_px/track_{track_id}/{kind}", rr.Scalars(joints[row]))
                calls += 2
                if kind != "gt":
                    stream.log(f"curves/yaw_error_deg/track_{track_id}/{kind}", rr.Scalars(yaw_error[row]))
                    stream.log(f"curves/joint_error_px/track_{track_id}/{kind}", rr.Scalars(errors[row]))
                    calls += 2
    stream.flush()
    stream.disconnect()
    return time.perf_counter() - start, calls


def _write_recording_and_results(results: list[FrameResult], folder: Path) -> tuple[Path, Path]:
    from detta_studio.recording import channels
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import McapResultsSink
    from detta_studio.recording.writer import McapWriter

    recording_path, results_path = folder / "scene.mcap", folder / "results.mcap"
    ground = results[0].frame.ground_plane
    with McapWriter(recording_path) as writer:
        writer.write_metadata(channels.METADATA_RECORDING, {"source": "bench", "fps": FPS, "camera_height_m": ground.camera_height_m,
                                                            "pitch_rad": ground.pitch_rad})
        writer.write_calibration(channels.CALIBRATION, 0, results[0].frame.intrinsics)
        for result in results:
            t = result.frame.timestamp_ns
            writer.write_rgb(channels.COLOR, t, result.frame.rgb)
            writer.write_depth(channels.DEPTH, t, result.frame.depth)
            for topic, message in channels.encode_ground_truth(result.frame.index, t, result.ground_truth).items():
                writer.write_json(topic, t, message)
    with Recording(recording_path) as recording, McapResultsSink(results_path, recording, {"bench": "viz"}) as sink:
        for result in results:
            sink.write(result)
    return recording_path, results_path


CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _step_through(app, count: int) -> float:
    """Frames per second of :meth:`ViserApp.show_frame` over the first ``count`` frames."""
    start = time.perf_counter()
    for index in range(count):
        app.show_frame(index)
    app.server.flush()
    return count / (time.perf_counter() - start)


def _time_scrubber(recording_path: Path, results_path: Path, browser: bool) -> tuple[float, float | None, int]:
    """(frames/s without a client, frames/s with headless Chromium connected or None, frames)."""
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import read_results
    from detta_studio.viz.ports import free_port
    from detta_studio.viz.viser_app import ViserApp

    with Recording(results_path) as results:
        stored = read_results(results)
    with Recording(recording_path) as recording:
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner
            app = ViserApp(recording, stored, free_port())
        try:
            app.wait_idle(60)
            count = len(recording)
            alone = _step_through(app, count)
            connected = _with_browser(app, count) if browser and CHROMIUM.is_file() else None
            return alone, connected, count
        finally:
            with contextlib.redirect_stdout(io.StringIO()):
                app.stop()


def _with_browser(app, count: int) -> float:
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="detta-bench-chromium-") as profile, sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(profile, executable_path=str(CHROMIUM), headless=True,
                                                                args=CHROMIUM_FLAGS)
        context.route("**/*", lambda route: route.continue_() if route.request.url.startswith(("http://127.0.0.1", "ws://127.0.0.1"))
                      else route.abort())
        page = context.new_page()
        page.goto(app.url)
        page.get_by_text("re-filtered 1×").wait_for(timeout=120_000)
        try:
            return _step_through(app, count)
        finally:
            context.close()


SHOWN_IMAGE_COLOURS = 10_000
"""Distinct colours above which a screenshot of the Rerun viewer shows a camera image (its UI alone has ~1000)."""
WEB_VIEW_TIMEOUT_S = 420.0
"""Longest wait for the Rerun page to show the image (reported as infinite beyond)."""


def _time_rerun_web_view(results: list[FrameResult], sending: RerunConfig) -> tuple[float, float]:
    """(seconds to log ``results`` to a served Rerun web viewer, sent as ``sending`` says — its ``flush_every`` /
    ``flush_interval_s`` —, seconds from opening the viewer page in headless Chromium until it shows the camera
    image)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout
    from playwright.sync_api import sync_playwright

    from detta_studio.viz.rerun_sink import RerunSink
    from detta_studio.viz.rerun_viewer import RerunWebViewer

    with RerunWebViewer(0, 0) as viewer:
        start = time.perf_counter()
        with RerunSink.open(None, viewer.grpc_url, sending) as sink:
            for result in results:
                sink.write(result)
        log_s = time.perf_counter() - start
        with tempfile.TemporaryDirectory(prefix="detta-bench-chromium-") as profile, sync_playwright() as playwright:
            context = playwright.chromium.launch_persistent_context(profile, executable_path=str(CHROMIUM), headless=True,
                                                                    args=CHROMIUM_FLAGS, viewport={"width": 1280, "height": 800})
            context.route("**/*", lambda route: route.continue_() if route.request.url.startswith(("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:"))
                          else route.abort())
            try:
                page = context.new_page()
                start = time.perf_counter()
                page.goto(viewer.url)
                page.locator("canvas").first.wait_for(timeout=120_000)
                while time.perf_counter() - start < WEB_VIEW_TIMEOUT_S:
                    try:
                        png = page.screenshot(timeout=30_000)
                    except PlaywrightTimeout:  # the page is too busy ingesting to draw a screenshot: still loading
                        continue
                    shot = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
                    if len(np.unique(shot.reshape(-1, 3), axis=0)) > SHOWN_IMAGE_COLOURS:
                        return log_s, time.perf_counter() - start
                    time.sleep(0.5)
                return log_s, float("inf")  # not shown within WEB_VIEW_TIMEOUT_S
            finally:
                context.close()


def _time_refilter(results: list[FrameResult]) -> tuple[float, float]:
    """(seconds of the first re-filtering, best of three after it) over the whole sequence."""
    from detta_studio.filters import ScheduleConfig
    from detta_studio.recording.results import StoredResults
    from detta_studio.viz.tuning import CachedSequence, Tuning, refilter

    stored = StoredResults(
        path="generated", source={}, config={},
        detections={r.frame.index: r.detections for r in results}, tracks={r.frame.index: r.tracks for r in results},
        head_raw={r.frame.index: r.head_raw for r in results}, head={r.frame.index: r.head for r in results},
        skeleton_raw={r.frame.index: r.skeleton_raw for r in results}, skeleton={r.frame.index: r.skeleton for r in results},
        ground_truth={r.frame.index: r.ground_truth for r in results},
    )
    sequence = CachedSequence.from_results(stored, np.array([r.frame.timestamp_ns for r in results]))
    times = [refilter(sequence, Tuning(schedule=ScheduleConfig.every(stride))).seconds for stride in (1, 2, 3, 1)]
    return times[0], min(times[1:])


def run(args: argparse.Namespace) -> dict:
    from detta_studio.errors import DettaError

    if args.frames < 1 or args.people < 1 or args.scrub_frames < 1 or args.web_frames < 1:
        raise DettaError("--frames, --people, --scrub-frames and --web-frames must be >= 1")
    import rerun  # noqa: F401  (import time is not what is measured)

    results = generated_results(args.frames, args.people)
    with tempfile.TemporaryDirectory(prefix="detta-bench-viz-") as scratch:
        folder = Path(scratch)
        rrd_s = _time_rrd(results, folder / "sink.rrd")
        rrd_bytes = (folder / "sink.rrd").stat().st_size
        jpeg_s = _time_bare_jpeg(results)
        rows_s, calls = _time_row_by_row_curves(results, folder / "rows.rrd")
        first_refilter_s, refilter_s = _time_refilter(results)
        scrub = generated_results(args.scrub_frames, args.people, seed=1, depth=True)
        recording_path, results_path = _write_recording_and_results(scrub, folder)
        scrub_fps, scrub_browser_fps, scrubbed = _time_scrubber(recording_path, results_path, not args.no_browser)
    web = {}
    if not args.no_browser and CHROMIUM.is_file():
        from detta_studio.viz.options import LIVE_FLUSH_S
        from detta_studio.viz.rerun_sink import RerunConfig

        served = generated_results(args.web_frames, args.people, seed=2)
        for name, sending in (("live", RerunConfig(flush_interval_s=LIVE_FLUSH_S)), ("replay", RerunConfig(flush_every=args.web_frames))):
            log_s, view_s = _time_rerun_web_view(served, sending)
            web[name] = {"sent": f"every {LIVE_FLUSH_S * 1e3:.0f} ms" if name == "live" else f"{args.web_frames} at a time",
                         "log_seconds": log_s, "first_full_view_seconds": view_s}
    return {
        "frames": args.frames,
        "people": args.people,
        "image": f"{WIDTH}x{HEIGHT}",
        "rrd_seconds": rrd_s,
        "rrd_frames_per_s": args.frames / rrd_s,
        "rrd_megabytes": rrd_bytes / 1e6,
        "bare_jpeg_seconds": jpeg_s,
        "row_by_row_curve_seconds": rows_s,
        "row_by_row_curve_calls": calls,
        "refilter_first_seconds": first_refilter_s,
        "refilter_seconds": refilter_s,
        "scrubber_frames": scrubbed,
        "scrubber_frames_per_s": scrub_fps,
        "scrubber_with_browser_frames_per_s": scrub_browser_fps,
        "rerun_web_frames": args.web_frames,
        "rerun_web_view": web,
        "machine": f"{platform.machine()}, {cv2.getNumThreads()} OpenCV threads, Python {platform.python_version()}",
    }


def format_table(result: dict) -> str:
    frames, people = result["frames"], result["people"]
    return "\n".join([
        f"{frames} frames x {people} people, {result['image']} images",
        f"{'what':<58} {'seconds':>9}",
        f"{'Rerun sink: everything to an .rrd (' + format(result['rrd_megabytes'], '.0f') + ' MB)':<58} {result['rrd_seconds']:>9.2f}"
        f"   ({result['rrd_frames_per_s']:.0f} frames/s)",
        f"{'  reference: bare JPEG encoding of the same images':<58} {result['bare_jpeg_seconds']:>9.2f}",
        f"{'  reference: the curves alone, one rr.log per entity+frame':<58} {result['row_by_row_curve_seconds']:>9.2f}"
        f"   ({result['row_by_row_curve_calls']} calls)",
        f"{'re-filter + score the whole sequence (a slider move)':<58} {result['refilter_seconds']:>9.2f}"
        f"   (first: {result['refilter_first_seconds']:.2f})",
        f"viser scrubber over {result['scrubber_frames']} frames with depth: {result['scrubber_frames_per_s']:.1f} frames/s "
        "without a browser" + ("" if result["scrubber_with_browser_frames_per_s"] is None else
                               f", {result['scrubber_with_browser_frames_per_s']:.1f} frames/s with headless Chromium connected"),
        *(f"Rerun web viewer, {result['rerun_web_frames']} frames sent {w['sent']} ({name}): logged in "
          f"{w['log_seconds']:.1f} s, page to first full view {w['first_full_view_seconds']:.1f} s"
          for name, w in result.get("rerun_web_view", {}).items()),
    ])
