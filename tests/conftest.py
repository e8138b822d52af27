"""Shared fixtures: where the real data is, and a small recording written with the project's own writer."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from detta_studio.paths import SHARED_DATA

os.environ.setdefault("MPLBACKEND", "Agg")

# The Ctrl-C tests interrupt runs in this process and in child processes. A test runner started in the background
# (`cmd &` in a script) inherits SIGINT ignored, which Python then keeps and passes on to its children; give the
# tests the disposition a terminal user has.
signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data, or skip with the reason."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data folder {SHARED_DATA} is absent")
    return SHARED_DATA


@pytest.fixture(scope="session")
def tud_campus(shared_data: Path) -> Path:
    folder = shared_data / "mot15" / "TUD-Campus"
    if not (folder / "img1").is_dir():
        pytest.skip(f"{folder}/img1 is absent")
    return folder


def gradient_image(value: int, height: int = 48, width: int = 64) -> np.ndarray:
    """A deterministic RGB test image whose pixels differ per frame."""
    y, x = np.mgrid[0:height, 0:width]
    return np.stack([(x * 4 + value) % 256, (y * 5) % 256, np.full_like(x, value % 256)], axis=2).astype(np.uint8)


@pytest.fixture(scope="session")
def tud_recording(tud_campus: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """TUD-Campus (images, gt) imported into an MCAP, once per session."""
    from detta_studio.recording.importers import import_motchallenge

    path = tmp_path_factory.mktemp("tud") / "tud-campus.mcap"
    import_motchallenge(tud_campus, path, progress=False)
    return path


@pytest.fixture(scope="session")
def pets_video(shared_data: Path) -> Path:
    """PETS09-S2L1's video: ``DETTA_PETS_VIDEO``, else fetched once by ``../shared/data/get_pets_video.sh`` (from
    Debian's opencv-doc package); skipped with the script's message where it cannot be had."""
    if "DETTA_PETS_VIDEO" in os.environ:
        video = Path(os.environ["DETTA_PETS_VIDEO"])
        if not video.is_file():
            pytest.skip(f"DETTA_PETS_VIDEO={video} is absent")
        return video
    fetched = subprocess.run(["bash", str(shared_data / "get_pets_video.sh")], capture_output=True, text=True, timeout=600)
    if fetched.returncode != 0:
        pytest.skip(f"PETS09-S2L1 video unavailable: {fetched.stderr.strip()}")
    return Path(fetched.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="session")
def pets_recording(shared_data: Path, pets_video: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """PETS09-S2L1 (video, gt, Tsai calibration) imported into an MCAP, once per session."""
    from detta_studio.recording.importers import import_motchallenge

    path = tmp_path_factory.mktemp("pets") / "pets09-s2l1.mcap"
    import_motchallenge(shared_data / "mot15" / "PETS09-S2L1", path, video=pets_video, progress=False)
    return path


@pytest.fixture(scope="session")
def posetrack_file(shared_data: Path) -> Path:
    """The PoseTrack 2018 sample's COCO-style keypoint file (its images beside it)."""
    path = shared_data / "posetrack18_sample" / "annotations" / "test_posetrack18_val.json"
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return path
