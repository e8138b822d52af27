"""``detta run --realtime`` end to end: a video file at its real rate, an MCAP followed while another process writes
it, a stalled writer, a frame of another size, Ctrl-C, and the Foxglove WebSocket server seen by a real client."""

from __future__ import annotations

import asyncio
import http.server
import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from detta_studio.cli import main
from detta_studio.recording.reader import Recording

WRITER = Path(__file__).with_name("growing_mcap_writer.py")
PROJECT = Path(__file__).resolve().parents[2]


def environment() -> dict:
    return {**os.environ, "PYTHONPATH": f"{PROJECT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def results_frames(path: Path) -> list[int]:
    """Frame indices of a results MCAP's /detta/tracks messages (opening it checks it is a complete MCAP)."""
    with Recording(path) as results:
        return [message["frame"] for message in results.json_messages("/detta/tracks")]


def test_a_video_file_is_played_at_its_real_rate(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    video, fps, count = tmp_path / "clip.avi", 12.0, 24
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), fps, (160, 120))
    for index in range(count):
        image = np.full((120, 160, 3), 40, np.uint8)
        cv2.rectangle(image, (5 + 5 * index, 20), (35 + 5 * index, 100), (200, 180, 160), -1)
        writer.write(image)
    writer.release()
    out, stats = tmp_path / "clip-results.mcap", tmp_path / "clip.json"
    assert main(["run", str(video), "--out", str(out), "--realtime", "--detector", "hog", "--head", "none",
                 "--skeleton", "none", "--json", str(stats), "--no-progress"]) == 0
    stages = json.loads(stats.read_text())["stages"]
    report = json.loads(stats.read_text())["realtime"]
    assert report["target_hz"] == pytest.approx(fps)
    # The pipeline's read stage does not count the wait for the source's clock (83 ms a frame here): it is idle.
    assert stages["read"]["ms_per_frame"] == 0
    assert report["frames"] + report["dropped_frames"] == count
    frames = results_frames(out)
    assert len(frames) == report["frames"] and frames == sorted(frames)
    # Frames are released at the file's clock: the run cannot end sooner than its last frame's time in the video,
    # and it does not go as fast as it could (HOG on 160x120 frames runs at hundreds of frames per second).
    assert report["seconds"] >= frames[-1] / fps - 0.05
    assert report["achieved_hz"] < 2 * fps
    with Recording(out) as results:
        assert results.info.width == 160 and len(results) == report["frames"]
        assert np.allclose(np.diff(results.timestamps_ns), np.diff(np.asarray(frames)) * 1e9 / fps, atol=2e6)
    # The results of a live source are a results file like any run's: `detta report` names the video.
    page = tmp_path / "clip.html"
    assert main(["report", str(out), "--out", str(page)]) == 0
    assert str(video) in page.read_text()


class _MjpegStream(http.server.BaseHTTPRequestHandler):
    """An HTTP MJPEG camera stand-in: ``frames`` JPEGs 0.1 s apart, then either a stall (the connection stays open,
    silent) or a disconnect."""

    frames, stall = 12, True

    def do_GET(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
        self.end_headers()
        for index in range(self.frames):
            ok, jpeg = cv2.imencode(".jpg", np.full((120, 160, 3), 20 * index % 256, np.uint8))
            self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpeg) + jpeg.tobytes() + b"\r\n")
            self.wfile.flush()
            time.sleep(0.1)
        if self.stall:
            time.sleep(30)

    def log_message(self, *args) -> None:
        pass


@pytest.mark.parametrize("stall", [True, False], ids=["stall", "disconnect"])
def test_a_live_stream_that_stalls_or_disconnects_stops_the_run_with_one_line(stall: bool, tmp_path: Path,
                                                                               capsys: pytest.CaptureFixture) -> None:
    handler = type("Stream", (_MjpegStream,), {"stall": stall})
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    out, stats = tmp_path / "stream.mcap", tmp_path / "stream.json"
    started = time.monotonic()
    try:
        status = main(["run", f"http://127.0.0.1:{server.server_address[1]}/stream", "--out", str(out), "--realtime",
                       "--stall-timeout", "1.5", "--detector", "hog", "--head", "none", "--skeleton", "none",
                       "--json", str(stats), "--no-progress"])
    finally:
        server.shutdown()
        server.server_close()
    assert status == 0 and time.monotonic() - started < 60
    live = json.loads(stats.read_text())["realtime"]
    assert live["source"]["kind"] == "VideoSource" and not live["source"]["paced"]
    assert "stalled" in live["stopped_by"] or "stopped delivering" in live["stopped_by"]
    assert len([line for line in capsys.readouterr().out.splitlines() if line.startswith("stopped:")]) == 1
    assert live["frames"] + live["dropped_frames"] == _MjpegStream.frames
    with Recording(out) as results:  # a live source's frames are written into the results
        assert len(results) == live["frames"] and results.info.width == 160


def follow(small_scene: Path, tmp_path: Path, frames: int, extra: list[str], writer_args: list[str] = ()) -> tuple[int, dict, subprocess.Popen]:
    """Starts the writer process on a new file, runs ``detta run --realtime`` following it; (exit status, stats)."""
    growing = tmp_path / "growing.mcap"
    writer = subprocess.Popen([sys.executable, str(WRITER), str(small_scene), str(growing), "--frames", str(frames), *writer_args],
                              env=environment())
    deadline = time.monotonic() + 30
    while not (growing.exists() and growing.stat().st_size > 0) and time.monotonic() < deadline:
        time.sleep(0.01)
    out, stats = tmp_path / "followed.mcap", tmp_path / "followed.json"
    status = main(["run", str(growing), "--out", str(out), "--realtime", "--budget-ms", "100", "--detector", "depth",
                   "--tracker", "online", "--skeleton", "none", "--json", str(stats), "--no-progress", *extra])
    return status, json.loads(stats.read_text()), writer


def test_an_mcap_written_by_another_process_is_followed_until_the_writer_finishes(small_scene: Path, tmp_path: Path) -> None:
    status, report, writer = follow(small_scene, tmp_path, 25, [])
    try:
        assert status == 0
        assert writer.wait(timeout=30) == 0
    finally:
        writer.kill()
    live = report["realtime"]
    assert live["stopped_by"] == "end of source" and live["source"]["kind"] == "McapFollowSource"
    assert live["frames"] + live["dropped_frames"] == 25
    assert live["budget_ms"] == 100
    frames = results_frames(tmp_path / "followed.mcap")
    assert len(frames) == live["frames"]
    with Recording(tmp_path / "followed.mcap") as results:
        tracks = [message for message in results.json_messages("/detta/tracks")]
        assert results.intrinsics is not None  # the followed file's calibration is written beside the frames
    # Depth was paired and the ground plane read from the growing file: the depth detector found the people.
    assert max(len(message["ids"]) for message in tracks) >= 1


def test_a_stalled_writer_stops_the_run_with_one_line(small_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    started = time.monotonic()
    status, report, writer = follow(small_scene, tmp_path, 25, ["--stall-timeout", "1"], ["--stall-after", "8"])
    writer.kill()
    writer.wait()
    assert status == 0 and time.monotonic() - started < 60
    live = report["realtime"]
    assert "has not grown for 1 s" in live["stopped_by"]
    stopped = [line for line in capsys.readouterr().out.splitlines() if line.startswith("stopped:")]
    assert len(stopped) == 1
    assert 1 <= live["frames"] <= 8 and len(results_frames(tmp_path / "followed.mcap")) == live["frames"]


def test_frames_of_another_size_are_refused_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from detta_studio.recording.writer import McapWriter

    source = tmp_path / "sizes.mcap"
    with McapWriter(source) as writer:
        for index in range(6):
            size = (120, 160) if index < 3 else (150, 200)
            writer.write_rgb("/camera/color", index * 100_000_000, np.full((*size, 3), 30 * index, np.uint8))
    out = tmp_path / "sizes-results.mcap"
    assert main(["run", str(source), "--out", str(out), "--realtime", "--detector", "hog", "--head", "none",
                 "--skeleton", "none", "--no-progress"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "frame 3 is 200x150, the source started at 160x120: refused" in error[0]
    assert results_frames(out) == [0, 1, 2]  # what ran before the refusal is a complete results file


def test_ctrl_c_closes_the_results_mcap_cleanly(small_scene: Path, tmp_path: Path) -> None:
    out, stats = tmp_path / "interrupted.mcap", tmp_path / "interrupted.json"
    run = subprocess.Popen([sys.executable, "-m", "detta_studio", "run", str(small_scene), "--out", str(out), "--realtime",
                            "--tracker", "gt", "--skeleton", "none", "--json", str(stats), "--no-progress"],
                           env=environment(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in run.stdout:
            if line.startswith("real time: running"):
                break
        time.sleep(1.5)  # about half of the 30 frames
        run.send_signal(signal.SIGINT)
        stdout, stderr = run.communicate(timeout=60)
    finally:
        run.kill()
    assert run.returncode == 0, stderr
    live = json.loads(stats.read_text())["realtime"]
    assert live["stopped_by"] == "SIGINT" and "stopped: SIGINT" in stdout
    frames = results_frames(out)
    assert 1 <= len(frames) < 30 and len(frames) == live["frames"]


def test_the_foxglove_server_streams_the_run_to_a_websocket_client(small_scene: Path, tmp_path: Path) -> None:
    websockets = pytest.importorskip("websockets")  # a dependency of the project (pyproject dev extra)
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations

    run = subprocess.Popen([sys.executable, "-m", "detta_studio", "run", str(small_scene), "--out", str(tmp_path / "fox.mcap"),
                            "--realtime", "--tracker", "gt", "--skeleton", "none", "--foxglove-port", "0", "--no-progress"],
                           env=environment(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        for line in run.stdout:
            if line.startswith("Foxglove: open "):
                url = line.split()[2]
                break
        assert url is not None and url.startswith("ws://127.0.0.1:")

        async def watch() -> dict[str, list[tuple[int, bytes]]]:
            received: dict[str, list[tuple[int, bytes]]] = {}
            # foxglove-sdk 0.30 speaks the Foxglove WebSocket protocol under its new name, foxglove.sdk.v1 (the app
            # offers both); the messages are the same: serverInfo, advertise, subscribe, binary messageData.
            async with websockets.connect(url, subprotocols=["foxglove.websocket.v1", "foxglove.sdk.v1"], max_size=None) as socket:
                assert socket.subprotocol == "foxglove.sdk.v1"
                info = json.loads(await socket.recv())
                assert info["op"] == "serverInfo"
                channels = {}
                while not {"/camera/color", "/detta/annotations", "/detta/tracks"} <= set(channels):
                    message = json.loads(await socket.recv())
                    if message["op"] == "advertise":
                        channels.update({channel["topic"]: channel for channel in message["channels"]})
                assert channels["/detta/annotations"]["schemaName"] == "foxglove.ImageAnnotations"
                assert channels["/detta/tracks"]["encoding"] == "json"
                wanted = ["/camera/color", "/detta/annotations", "/detta/tracks", "/detta/head/filtered"]
                topics = {index: topic for index, topic in enumerate(wanted)}
                await socket.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": index, "channelId": channels[topic]["id"]} for index, topic in topics.items()]}))
                while sum(len(v) for v in received.values()) < 20:
                    data = await asyncio.wait_for(socket.recv(), timeout=30)
                    if isinstance(data, bytes) and data[0] == 0x01:  # messageData
                        subscription, log_time = struct.unpack_from("<IQ", data, 1)
                        received.setdefault(topics[subscription], []).append((log_time, data[13:]))
            return received

        received = asyncio.run(watch())
    finally:
        run.send_signal(signal.SIGINT)
        try:
            run.communicate(timeout=60)
        finally:
            run.kill()
    image = CompressedImage.FromString(received["/camera/color"][0][1])
    assert image.format == "jpeg"
    decoded = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (240, 320, 3)
    annotations = ImageAnnotations.FromString(received["/detta/annotations"][-1][1])
    assert len(annotations.points) + len(annotations.texts) > 0  # the ground-truth people's boxes and head arrows
    tracks = json.loads(received["/detta/tracks"][-1][1])
    assert tracks["ids"] and received["/detta/tracks"][-1][0] == tracks["timestamp_ns"]


def test_the_queue_drops_the_oldest_frames_and_reports_a_stall() -> None:
    from detta_studio.live.realtime import FrameQueue
    from detta_studio.live.sources import SourceEnded
    from detta_studio.types import Frame

    queue = FrameQueue(2)
    for index in range(5):
        queue.put(Frame(index, index, np.zeros((2, 2, 3), np.uint8)), float(index))
    assert queue.dropped == 3
    assert [queue.get(0.1)[0].index for _ in range(2)] == [3, 4]
    with pytest.raises(SourceEnded, match="no frame for 0.05 s"):
        queue.get(0.05)
    queue.finish()
    assert queue.get(0.05) is None


def test_workers_with_realtime_are_refused_with_one_line(small_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "live.mcap"
    assert main(["run", str(small_scene), "--out", str(out), "--realtime", "--workers", "2", "--no-progress"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "--workers 2: a real-time run is serial" in error[0]
    assert not out.exists()


def test_a_truncated_mcap_that_nobody_writes_is_refused_with_one_line(small_scene: Path, tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture) -> None:
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(small_scene.read_bytes()[: small_scene.stat().st_size // 2])
    an_hour_ago = time.time() - 3600
    os.utime(truncated, (an_hour_ago, an_hour_ago))
    out = tmp_path / "live.mcap"
    started = time.monotonic()
    assert main(["run", str(truncated), "--out", str(out), "--realtime", "--detector", "hog", "--head", "none",
                 "--skeleton", "none", "--no-progress"]) == 2
    assert time.monotonic() - started < 4  # refused at once, not after the 5 s stall timeout
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "truncated.mcap: not a finished MCAP file and unchanged for 36" in error[0]
    assert not out.exists()


def test_the_report_of_a_real_time_run_has_its_timing_and_frames_with_the_overlays(small_scene: Path, tmp_path: Path) -> None:
    """A real-time results file has no /detta/annotated_image: `detta report` draws the overlays from its channels,
    and the run's stats (timing per stage, the real-time figures) are stored in it as a finished run's are."""
    import base64

    from detta_studio.recording.results import stored_stats
    from detta_studio.report.html import frame_thumbnails

    out = tmp_path / "live.mcap"
    assert main(["run", str(small_scene), "--out", str(out), "--realtime", "--budget-ms", "200", "--detector", "depth",
                 "--head", "none", "--skeleton", "none", "--no-progress"]) == 0
    with Recording(out) as results:
        assert not results.has_topic("/detta/annotated_image")
        stats = stored_stats(results)
        plain = {index: results.frame(index).rgb for index in range(len(results))}
    assert stats is not None and stats["frames"] >= 1 and set(stats["stages"]) >= {"read", "track", "sinks"}
    assert stats["realtime"]["budget_ms"] == 200
    differences = []
    for index, uri in frame_thumbnails(out):
        thumbnail = cv2.imdecode(np.frombuffer(base64.b64decode(uri.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
        frame = cv2.resize(plain[index], thumbnail.shape[1::-1], interpolation=cv2.INTER_AREA)
        differences.append(np.abs(thumbnail.astype(int) - frame).max())
    assert max(differences) > 100  # boxes (and ground truth) drawn in, not the camera frames as they are
    assert main(["report", str(out), "--out", str(tmp_path / "report.html")]) == 0
    page = (tmp_path / "report.html").read_text()
    assert '"stats": null' not in page and '"budget_ms": 200' in page  # the page's summary carries the timing
