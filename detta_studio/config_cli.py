"""Configuration dataclasses ↔ command-line flags, 1:1.

Every field of a config dataclass becomes one flag: ``--<prefix><field-name>`` (underscores as dashes) unless the
field's metadata names another (``field(..., metadata={"flag": "--filter"})``); the help text is
``metadata["help"]``, the choices ``metadata["choices"]``; bool fields get ``--x/--no-x``; a field holding a
nested config dataclass contributes its fields' flags. Defaults are the
dataclass's own, so the CLI and the library cannot drift apart.
"""

from __future__ import annotations

import argparse
from dataclasses import MISSING, fields, is_dataclass
from typing import Any


def _flag(field_, prefix: str) -> str:
    return field_.metadata.get("flag") or "--" + (prefix + field_.name).replace("_", "-")


def _default(field_) -> Any:
    if field_.default is not MISSING:
        return field_.default
    if field_.default_factory is not MISSING:
        return field_.default_factory()
    raise TypeError(f"{field_.name}: a field needs a default to become a flag")


def _nested(field_) -> type | None:
    """The dataclass type of a field whose default is a dataclass (its fields become flags too), else None."""
    default = _default(field_)
    return type(default) if is_dataclass(default) else None


def add_config_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup, config_class: type, prefix: str = "",
                         skip: tuple[str, ...] = (), flag_prefix: str | None = None) -> None:
    """Adds one flag per field of ``config_class`` (except ``skip``); values land in ``args.<prefix><field>``.
    A field holding a nested config dataclass adds that one's fields, into ``args.<prefix><field>_<name>``, with
    the flags the nested fields name (``metadata["flag"]``) or ``--<flag prefix><name>`` (the outer field's
    ``metadata["flag_prefix"]``, default ``<field>_``)."""
    flag_prefix = prefix if flag_prefix is None else flag_prefix
    for field_ in fields(config_class):
        if field_.name in skip:
            continue
        nested = _nested(field_)
        if nested is not None:
            add_config_arguments(parser, nested, f"{prefix}{field_.name}_",
                                 flag_prefix=flag_prefix + field_.metadata.get("flag_prefix", f"{field_.name}_"))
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
        parser.add_argument(_flag(field_, flag_prefix), **options)


def config_from_arguments(config_class: type, args: argparse.Namespace, prefix: str = "", **overrides: Any) -> Any:
    """Builds ``config_class`` from the flags :func:`add_config_arguments` added (``overrides`` win)."""
    values = {}
    for field_ in fields(config_class):
        nested = None if field_.name in overrides else _nested(field_)
        if nested is not None:
            values[field_.name] = config_from_arguments(nested, args, f"{prefix}{field_.name}_")
        elif hasattr(args, prefix + field_.name):
            values[field_.name] = getattr(args, prefix + field_.name)
    values.update(overrides)
    return config_class(**values)
