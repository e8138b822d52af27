"""The skeleton modules keep mediapipe's and TFLite's native start-up lines (absl warnings, "Created TensorFlow Lite
XNNPACK delegate") off the command's stderr, also once a pose is found (the landmark calculators open then)."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_skeleton_modules_print_nothing_on_stderr(tmp_path):
    done = subprocess.run([sys.executable, "-m", "detta_studio", "bench", "analysis", "--repeats", "1",
                           "--modules", "skeleton.mediapipe,skeleton.blazepose", "--json", str(tmp_path / "a.json")],
                          cwd=REPO, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    assert '"skeleton.mediapipe"' in (tmp_path / "a.json").read_text()  # it ran the module, poses found included
    assert done.stderr == ""
