"""Multi-person trackers behind one interface, registered by name.

A tracker turns each frame's :class:`~detta_studio.types.Detections` into :class:`~detta_studio.types.Tracks` with
ids that stay the same for the same person. Δt comes from the timestamps (ns); the frame is optional (it gives
the camera geometry for ground-plane positions, and the pixels for the ``mdl`` tracker's appearance model).
Handling of bad input (NaN or empty boxes, empty frames, duplicated or backwards timestamps) is described in
:mod:`detta_studio.track.base`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from detta_studio.registry import Registry
from detta_studio.track.mdl import MdlConfig, MdlTracker
from detta_studio.track.online import OnlineConfig, OnlineTracker
from detta_studio.types import Detections, Frame, Tracks


class Tracker(Protocol):
    """``update`` once per frame, in time order; ``reset`` before an unrelated sequence."""

    def update(self, detections: Detections, timestamp_ns: int, frame: Frame | None = None) -> Tracks: ...

    def reset(self) -> None: ...


@dataclass(frozen=True)
class TrackingConfig:
    """Configuration of every tracker; :func:`make_tracker` picks the part for the tracker it builds."""

    online: OnlineConfig = field(default_factory=OnlineConfig)
    mdl: MdlConfig = field(default_factory=MdlConfig)


TRACKERS: Registry[Tracker] = Registry("tracker", TrackingConfig, {
    "mdl": lambda config: MdlTracker(config.mdl),
    "online": lambda config: OnlineTracker(config.online),
})
"""Tracker name → factory taking a :class:`TrackingConfig`."""


def make_tracker(name: str, config: TrackingConfig | None = None) -> Tracker:
    """A new tracker instance by name (its own ids and state); DettaError for an unknown name."""
    return TRACKERS.make(name, config)
