"""The viser app: geometry of the 3D scene, rendering and re-filtering in process, and the command's bad input."""

from __future__ import annotations

import socket
import subprocess
import sys

import numpy as np
import pytest

from detta_studio.errors import DettaError
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import read_results
from detta_studio.types import GroundPlane
from detta_studio.viz.ports import free_port
from detta_studio.viz.viser_app import ViewerState, camera_pose, facing_directions
from tests.viz.conftest import write_recording


def test_facing_follows_the_head_yaw_convention():
    ahead = np.array([[0.0, 3.0]])  # straight in front of the camera
    np.testing.assert_allclose(facing_directions(ahead, np.array([0.0])), [[0.0, -1.0]], atol=1e-12)  # at the camera
    np.testing.assert_allclose(facing_directions(ahead, np.array([np.pi / 2])), [[1.0, 0.0]], atol=1e-12)  # image right
    np.testing.assert_allclose(facing_directions(ahead, np.array([np.pi])), [[0.0, 1.0]], atol=1e-12)  # away
    left = np.array([[-3.0, 3.0]])  # ahead-left: yaw 0 still points back along the line of sight
    np.testing.assert_allclose(facing_directions(left, np.array([0.0])), [[np.sqrt(0.5), -np.sqrt(0.5)]], atol=1e-12)


def test_camera_pose_looks_forward_and_down_from_its_height():
    import viser.transforms as transforms

    wxyz, position = camera_pose(GroundPlane(1.4, 0.2))
    rotation = transforms.SO3(wxyz).as_matrix()
    np.testing.assert_allclose(position, [0.0, 0.0, 1.4])
    np.testing.assert_allclose(rotation @ [0, 0, 1], [0.0, np.cos(0.2), -np.sin(0.2)], atol=1e-9)  # optical axis
    np.testing.assert_allclose(rotation @ [1, 0, 0], [1.0, 0.0, 0.0], atol=1e-9)  # image right = ground x


def test_state_projects_tracks_to_the_ground_and_depth_to_points(viz_recording, viz_results):
    state = ViewerState(Recording(viz_recording), read_results(Recording(viz_results)))
    positions = state.ground_positions(state.tracks(3))
    assert positions.shape == (2, 2) and (positions[:, 1] > 0).all()  # in front of the camera
    points, colors = state.point_cloud(state.frame(3))
    assert len(points) == (120 // 4) * (160 // 4) and colors.dtype == np.uint8
    image = state.overlay_image(3)
    assert image.shape == (120, 160, 3) and not np.array_equal(image, state.frame(3).rgb)


def test_app_renders_and_refilters_in_process(viz_recording, viz_results):
    from detta_studio.viz.viser_app import ViserApp

    app = ViserApp(Recording(viz_recording), read_results(Recording(viz_results)), free_port())
    try:
        assert app.wait_idle()
        assert app.recomputes == 1 and "re-filtered 1×" in app.metrics.content
        first = app.metrics.content
        app.tuning_inputs["head_g"].value = 0.05
        assert app.wait_idle()
        assert app.recomputes == 2 and app.metrics.content != first
        app.show_frame(10)
    finally:
        app.stop()


def _detta(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "detta_studio", *args], capture_output=True, text=True, timeout=120)


def test_results_of_another_recording_are_refused(viz_results, tmp_path):
    other = write_recording(tmp_path / "other.mcap", frames=10, depth=False)
    result = _detta("view", str(other), "--results", str(viz_results), "--port", str(free_port()))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "results of" in result.stderr and "not of" in result.stderr and "other.mcap" in result.stderr


def test_a_results_file_without_tracks_is_refused(viz_recording, tmp_path):
    not_results = write_recording(tmp_path / "plain.mcap", frames=5, depth=False)
    result = _detta("view", str(viz_recording), "--results", str(not_results), "--port", str(free_port()))
    assert result.returncode == 2 and "not a results file" in result.stderr and "Traceback" not in result.stderr


def test_a_results_file_missing_its_tracks_channel_is_refused(viz_recording, tmp_path):
    from detta_studio.recording import channels
    from detta_studio.recording.results import METADATA_RESULTS
    from detta_studio.recording.writer import McapWriter

    broken = tmp_path / "broken.mcap"
    with McapWriter(broken) as writer:
        writer.write_metadata(METADATA_RESULTS, {"source_recording": str(viz_recording)})
        writer.write_rgb(channels.COLOR, 0, np.zeros((8, 8, 3), np.uint8))
    result = _detta("view", str(viz_recording), "--results", str(broken), "--port", str(free_port()))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "broken.mcap: no channel /detta/tracks" in result.stderr


def test_a_port_in_use_is_refused(viz_recording):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = _detta("view", str(viz_recording), "--port", str(port))
    assert result.returncode == 2 and f"--port {port}: port {port} on 127.0.0.1 is in use" in result.stderr


def test_the_port_check_accepts_a_free_port_and_refuses_nonsense():
    from detta_studio.viz.ports import check_port_free

    check_port_free(free_port(), "--port")
    with pytest.raises(DettaError, match="not a TCP port"):
        check_port_free(70000, "--port")

