"""Where the project keeps generated files."""

from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
"""The checkout (or, for a wheel install, the site-packages folder) holding the package."""

IN_CHECKOUT = (PROJECT_ROOT / "pyproject.toml").is_file()
"""True when the package runs from a source checkout (editable install or PYTHONPATH), not from an installed wheel."""

RECORDINGS_DIR = (PROJECT_ROOT / "recordings" if IN_CHECKOUT else
                  Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "detta" / "recordings")
"""Generated sample recordings (the synthetic scene) and their caches: ``recordings/`` of the checkout (ignored by
git except its README), or ``~/.cache/detta/recordings`` (``$XDG_CACHE_HOME``) for a wheel install."""

SHARED_DATA = Path(os.environ.get("DETTA_SHARED_DATA") or PROJECT_ROOT.parent / "shared" / "data")
"""The real data beside the project (read at run time, never copied); the environment variable
``DETTA_SHARED_DATA`` points elsewhere (e.g. from a git worktree one level deeper, or for a wheel install)."""
