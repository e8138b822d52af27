"""The demo's sample recording: the default synthetic scene, generated into ``recordings/`` on first use."""

from __future__ import annotations

from pathlib import Path

from detta_studio.paths import RECORDINGS_DIR


def sample_recording(directory: Path = RECORDINGS_DIR, progress: bool = True) -> Path:
    """Path of the default synthetic recording (seed 0), rendered first if it is missing or from an older renderer."""
    from detta_studio.errors import DettaError
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.synthetic import RENDERER_VERSION, SceneConfig, write_synthetic_recording

    path = Path(directory) / "synthetic-seed0.mcap"
    if path.is_file():
        try:
            with Recording(path) as recording:
                if recording.metadata.get("detta.recording", {}).get("renderer_version") == str(RENDERER_VERSION):
                    return path
        except DettaError:
            pass  # unreadable: render it again
    write_synthetic_recording(path, SceneConfig(), progress=progress)
    return path
