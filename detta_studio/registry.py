"""The one shape of the project's registries: name → factory(config, ...), and ``make`` raising DettaError.

Detectors, trackers, analysis modules and temporal filters are each chosen by name from a :class:`Registry`
(what the CLI flags choose from); ``registry.make(name, config)`` builds one, with the registry's default
config when ``config`` is None. A registry is a ``dict``: ``name in registry``, ``list(registry)`` and
``registry[name]`` work as usual.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Generic, TypeVar

from detta_studio.errors import DettaError

Built = TypeVar("Built")


class Registry(dict[str, Callable[..., Built]], Generic[Built]):
    """``kind``: what the entries are, for messages ("tracker"); ``default_config``: builds the config used when
    :meth:`make` gets None; ``factories``: name → factory(config, *context)."""

    def __init__(self, kind: str, default_config: Callable[[], Any], factories: dict[str, Callable[..., Built]]) -> None:
        super().__init__(factories)
        self.kind = kind
        self.default_config = default_config

    def make(self, name: str, config: Any = None, *context: Any) -> Built:
        """A new instance of ``name`` built from ``config`` (None: the default) and any ``context`` the factories of
        this registry take (e.g. the recording, for detectors); DettaError for an unknown name."""
        if name not in self:
            raise DettaError(f"unknown {self.kind} {name!r} (choose from {', '.join(self)})")
        return self[name](self.default_config() if config is None else config, *context)
