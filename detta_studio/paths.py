"""Where the project keeps generated files."""

from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
"""The checkout holding the package (for a wheel install: the site-packages folder)."""

RECORDINGS_DIR = (PROJECT_ROOT / "recordings" if (PROJECT_ROOT / "pyproject.toml").is_file()
                  else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "detta" / "recordings")
"""Generated sample recordings (the synthetic scene) and caches: ``recordings/`` of the checkout (ignored by git
except its README), or, for a wheel install, ``~/.cache/detta/recordings`` (``$XDG_CACHE_HOME`` if set), never
site-packages."""

SHARED_DATA = Path(os.environ.get("DETTA_SHARED_DATA") or PROJECT_ROOT.parent / "shared" / "data")
"""The real data beside the project (read at run time, never copied); the environment variable
``DETTA_SHARED_DATA`` points elsewhere (e.g. from a git worktree one level deeper, or for a wheel install)."""
