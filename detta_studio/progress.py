"""Progress bars: one place that decides when they show (on a terminal, unless turned off)."""

from __future__ import annotations

from collections.abc import Iterable

from tqdm import tqdm


def progress(iterable: Iterable | None = None, *, desc: str, total: int | None = None, unit: str = "frame", enabled: bool = True) -> tqdm:
    """A tqdm bar on stderr, shown only when stderr is a terminal and ``enabled``."""
    return tqdm(iterable, desc=desc, total=total, unit=unit, disable=None if enabled else True, dynamic_ncols=True)
