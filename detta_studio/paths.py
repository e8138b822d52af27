"""Where the project keeps generated files."""

from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
RECORDINGS_DIR = PROJECT_ROOT / "recordings"
"""Generated sample recordings (the synthetic scene); ignored by git except its README."""

SHARED_DATA = Path(os.environ.get("DETTA_SHARED_DATA") or PROJECT_ROOT.parent / "shared" / "data")
"""The real data beside the project (read at run time, never copied); the environment variable
``DETTA_SHARED_DATA`` points elsewhere (e.g. from a git worktree one level deeper)."""
