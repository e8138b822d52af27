"""Fixtures of the live tests."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def small_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s of the synthetic RGB-D scene at 10 fps, 320x240 (colour, depth, calibration, ground truth)."""
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

    path = tmp_path_factory.mktemp("scene") / "scene.mcap"
    write_synthetic_recording(path, SceneConfig(seed=3, duration_s=3.0, fps=10.0, people=3, width=320, height=240, fx=262.5, fy=262.5),
                              progress=False)
    return path
