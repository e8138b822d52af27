"""The demo's sample recording: the default synthetic scene, generated into ``recordings/`` on first use (other
seeds likewise, e.g. for training and evaluating the analysis models)."""

from __future__ import annotations

from pathlib import Path

from detta_studio.paths import RECORDINGS_DIR
from detta_studio.synthetic.config import SceneConfig


def sample_recording(directory: Path = RECORDINGS_DIR, progress: bool = True, seed: int = 0) -> Path:
    """Path of the synthetic recording ``synthetic-seed<seed>.mcap`` of the default scene (seed 0: the demo's),
    rendered first if it is missing or from an older renderer."""
    return rendered_recording(Path(directory) / f"synthetic-seed{seed}.mcap", SceneConfig(seed=seed), progress)


def rendered_recording(path: Path, config: SceneConfig, progress: bool = True) -> Path:
    """``path``, after rendering the scene of ``config`` into it if it is missing, unreadable or from an older
    renderer (a file of the current renderer is trusted to hold ``config``'s scene: name files by their config)."""
    from detta_studio.errors import DettaError
    from detta_studio.recording.reader import Recording
    from detta_studio.synthetic import RENDERER_VERSION, write_synthetic_recording

    path = Path(path)
    if path.is_file():
        try:
            with Recording(path) as recording:
                if recording.metadata.get("detta.recording", {}).get("renderer_version") == str(RENDERER_VERSION):
                    return path
        except DettaError:
            pass  # unreadable: render it again
    write_synthetic_recording(path, config, progress=progress)
    return path
