"""Configuration dataclasses ↔ command-line flags, 1:1.

Every field of a config dataclass becomes one flag: ``--<prefix><field-name>`` (underscores as dashes) unless the
field's metadata names another (``field(..., metadata={"flag": "--filter"})``); the help text is
``metadata["help"]``, the choices ``metadata["choices"]``; bool fields get ``--x/--no-x``. Defaults are the
dataclass's own, so the CLI and the library cannot drift apart.
"""

from __future__ import annotations

import argparse
from dataclasses import MISSING, fields
from typing import Any


def _flag(field_, prefix: str) -> str:
    return field_.metadata.get("flag") or "--" + (prefix + field_.name).replace("_", "-")


def _default(field_) -> Any:
    if field_.default is not MISSING:
        return field_.default
    if field_.default_factory is not MISSING:
        return field_.default_factory()
    raise TypeError(f"{field_.name}: a field needs a default to become a flag")


def add_config_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup, config_class: type, prefix: str = "",
                         skip: tuple[str, ...] = ()) -> None:
    """Adds one flag per field of ``config_class`` (except ``skip``); values land in ``args.<prefix><field>``."""
    for field_ in fields(config_class):
        if field_.name in skip:
            continue
        default = _default(field_)
        options: dict[str, Any] = {"dest": prefix + field_.name, "default": default, "help": field_.metadata.get("help", "")}
        if isinstance(default, bool):
            options["action"] = argparse.BooleanOptionalAction
        else:
            options["type"] = type(default)
            if "choices" in field_.metadata:
                options["choices"] = list(field_.metadata["choices"])
            options["help"] += f" (default {default})"
        parser.add_argument(_flag(field_, prefix), **options)


def config_from_arguments(config_class: type, args: argparse.Namespace, prefix: str = "", **overrides: Any) -> Any:
    """Builds ``config_class`` from the flags :func:`add_config_arguments` added (``overrides`` win)."""
    values = {f.name: getattr(args, prefix + f.name) for f in fields(config_class) if hasattr(args, prefix + f.name)}
    values.update(overrides)
    return config_class(**values)
