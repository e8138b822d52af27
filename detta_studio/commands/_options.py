"""Flags and parser pieces shared by several commands (commands import these, never each other)."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def add_nested_commands(parser: argparse.ArgumentParser, dest: str, metavar: str,
                        nested: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None]]],
                        selected: str | None, description: str | None = None) -> None:
    """Nested subcommands (``detta eval mot``): ``nested`` maps each name to its one-line help and the function that
    adds its arguments (importing what they need). When ``selected`` names one, only that one's function runs; the
    others are listed with their help, so a command imports only the chosen nested command's modules. Each nested
    parser's description is ``description`` (default: its help line) unless its function sets another."""
    commands = parser.add_subparsers(dest=dest, metavar=metavar, required=True)
    for name, (help_line, add_arguments) in nested.items():
        if selected in nested and name != selected:
            commands.add_parser(name, help=help_line)
            continue
        sub = commands.add_parser(name, help=help_line, description=description or help_line,
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
        add_arguments(sub)


def add_source_arguments(parser: argparse.ArgumentParser) -> None:
    """The stages that make the observations of a recording source (``detta eval freeflight``, ``detta sweep``)."""
    from detta_studio.analyze import DEFAULT_SKELETON_MODULE

    stages = parser.add_argument_group("stages for synthetic / recording sources (observations are cached)")
    stages.add_argument("--tracker", default="gt", help="tracker, or gt for the ground-truth tracks (default gt: analysis "
                        "quality without tracking errors)")
    stages.add_argument("--detector", default="hog", help="detector when --tracker is not gt (default hog)")
    stages.add_argument("--head", default="biternion", help="head module, or none (default biternion)")
    stages.add_argument("--skeleton", default=DEFAULT_SKELETON_MODULE,
                        help=f"skeleton module, or none (default {DEFAULT_SKELETON_MODULE})")
    stages.add_argument("--head-options", default="{}", metavar="JSON", help="options of the head module")
    stages.add_argument("--skeleton-options", default="{}", metavar="JSON", help="options of the skeleton module")
    stages.add_argument("--speed-frames", type=int, default=150, help="frames the Hz of each stride is measured on (default 150)")
    stages.add_argument("--no-progress", action="store_true", help="no progress bars")


def source_pipeline_config(args: argparse.Namespace, filter_config=None):
    """The :class:`PipelineConfig` of a recording source's stages, from :func:`add_source_arguments`' flags."""
    from detta_studio.filters import FilterConfig
    from detta_studio.pipeline import PipelineConfig

    from detta_studio.pipeline_options import module_options

    options = module_options(args)
    return PipelineConfig(detector=args.detector, tracker=args.tracker, head=args.head, skeleton=args.skeleton,
                          filter=filter_config or FilterConfig(), **options)
