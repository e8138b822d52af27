"""Shared fixtures: where the real data is, and a small recording written with the project's own writer."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from detta_studio.paths import SHARED_DATA

os.environ.setdefault("MPLBACKEND", "Agg")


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
