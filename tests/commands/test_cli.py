"""The ``detta`` entry point: one-line argument errors, a top-level help that imports no command, quiet pipes and
native libraries, and ``detta run``'s choice of detector."""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from detta_studio.cli import COMMANDS, build_parser, main, module_summary
from detta_studio.recording import channels
from detta_studio.recording.writer import McapWriter
from detta_studio.types import Detections


def _detta(*args: str, **options) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "detta_studio", *args], capture_output=True, text=True, timeout=120, **options)


def test_summaries_are_the_modules_first_docstring_paragraphs():
    for module_name in COMMANDS.values():
        source = Path(importlib.util.find_spec(module_name).origin).read_text()
        first_paragraph = ast.get_docstring(ast.parse(source)).split("\n\n")[0]
        assert module_summary(module_name) == " ".join(first_paragraph.split())
    # A summary that wraps onto a second line is shown whole, not cut at the line end.
    assert module_summary("detta_studio.commands.train").endswith("(the small skeleton net distilled from `blazepose`).")
    assert module_summary("detta_studio.bench.tracking").endswith("side by side on the same detections.")
    full = build_parser()  # every command's own arguments
    assert full.parse_args(["info", "x.mcap", "--json"]).json is True


def test_top_level_help_imports_no_command_module():
    probe = ("import sys\nfrom detta_studio.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
             "print(sorted(m for m in sys.modules if m.startswith('detta_studio.commands.')), file=sys.stderr)")
    shown = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert shown.stderr.strip() == "[]"
    assert all(name in shown.stdout for name in COMMANDS)


def test_a_benchmark_imports_only_its_own_module():
    probe = ("import sys\nfrom detta_studio.cli import main\ntry:\n    main(['bench', 'interpolation', '--help'])\n"
             "except SystemExit:\n    pass\nprint(sorted(m for m in sys.modules if m.startswith('detta_studio.bench.')), file=sys.stderr)")
    shown = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert shown.stderr.strip() == "['detta_studio.bench.interpolation']"


@pytest.mark.parametrize("argv, imported", [
    (["eval", "mot", "--help"], []),
    (["eval", "freeflight", "--help"], ["detta_studio.evaluate.freeflight"]),
    (["sweep", "gh", "--help"], ["detta_studio.evaluate.freeflight"]),
    (["train", "skeleton", "--help"], []),
])
def test_a_nested_command_builds_only_its_own_flags(argv, imported):
    """``detta eval mot`` builds no free-flight flags, so it imports no free-flight code (``eval freeflight`` does)."""
    probe = (f"import sys\nfrom detta_studio.cli import main\ntry:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
             "print(sorted(m for m in sys.modules if m.startswith(('detta_studio.evaluate.', 'detta_studio.training'))),"
             " file=sys.stderr)")
    shown = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert [m for m in ast.literal_eval(shown.stderr.strip()) if m == "detta_studio.evaluate.freeflight"] == imported
    assert "detta_studio.training" not in shown.stderr
    assert f"usage: detta {' '.join(argv[:2])}" in shown.stdout


@pytest.mark.parametrize("args, says", [
    (("run", "x.mcap", "--out", "y.mcap", "--no-such-flag"), "detta run: error: unrecognized arguments: --no-such-flag (see `detta run --help`)"),
    (("run", "--nope"), "detta run: error: unrecognized arguments: --nope (see `detta run --help`)"),
    (("run", "--stride=2"), "detta run: error: the following arguments are required: recording, --out"),
    (("track",), "detta track: error: the following arguments are required: recording (see `detta track --help`)"),
    (("export", "x.mcap", "--format", "gif", "--out", "y"), "argument --format: invalid choice: 'gif'"),
])
def test_argument_errors_are_one_line(args, says):
    shown = _detta(*args)
    assert shown.returncode == 2
    assert shown.stderr.strip().splitlines() == [shown.stderr.strip()] and says in shown.stderr


@pytest.fixture
def replayable(tmp_path):
    path = tmp_path / "replayable.mcap"
    with McapWriter(path) as writer:
        for i in range(6):
            t = i * 40_000_000
            writer.write_rgb(channels.COLOR, t, np.full((48, 64, 3), 20 * i, np.uint8))
            detections = Detections(np.array([[5.0, 4.0, 20.0, 36.0]]), np.array([0.9]), "public")
            writer.write_json(channels.PUBLIC_DETECTIONS, t, channels.encode_detections(i, t, detections))
    return path


def test_a_closed_pipe_ends_quietly(replayable):
    process = subprocess.Popen([sys.executable, "-m", "detta_studio", "info", str(replayable)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE)
    process.stdout.close()  # the reader is gone before the command prints (as `| head` after its lines)
    stderr = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141
    assert stderr == ""


def test_run_chooses_replay_when_the_recording_has_public_detections(replayable, tmp_path, capsys):
    assert main(["run", str(replayable), "--out", str(tmp_path / "r.mcap"), "--head", "none", "--skeleton", "none", "--no-progress"]) == 0
    assert "detector: replay (the recording has /detta/public_detections" in capsys.readouterr().out


def test_a_missing_camera_is_one_line(tmp_path):
    """OpenCV logs its own ERROR line for a camera index with no camera; the command's line is the only one."""
    shown = _detta("run", "99", "--out", str(tmp_path / "cam.mcap"), "--realtime")
    assert shown.returncode == 2
    assert shown.stderr.splitlines() == ["detta run: error: 99: cannot open as a video source (camera, stream or video file)"]
    assert not (tmp_path / "cam.mcap").exists()


def test_mediapipe_prints_nothing_on_stderr(capfd):
    from detta_studio.analyze.mediapipe_pose import MediapipeSkeleton

    capfd.readouterr()
    module = MediapipeSkeleton()
    found, _, _ = module.predict_crops(np.zeros((2, 256, 256, 3), np.uint8))
    module.close()
    assert not found.any()
    assert capfd.readouterr().err == ""


def test_sweep_names_its_sweeps_as_the_sweeps_do():
    """``detta sweep`` lists its sweeps without importing them: the same names and parameters as ``SWEEPS``."""
    from detta_studio.commands.sweep import SWEEP_PARAMETERS
    from detta_studio.evaluate.sweep import SWEEPS

    assert SWEEP_PARAMETERS == {kind: sweep.names for kind, sweep in SWEEPS.items()}
