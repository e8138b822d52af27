"""The ``detta`` command: one entry point, one module per subcommand under :mod:`detta_studio.commands`.

Each command module has a docstring (its help), ``add_arguments(parser)`` and ``run(args) -> int``; it imports
heavy libraries inside ``run`` so that ``detta --help`` stays fast. User errors (:class:`DettaError`) print one
line on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from detta_studio import __version__
from detta_studio.errors import DettaError

COMMANDS: dict[str, str] = {
    "demo": "detta_studio.commands.demo",
    "import": "detta_studio.commands.import_recording",
    "info": "detta_studio.commands.info",
    "synth": "detta_studio.commands.synth",
    "rerun": "detta_studio.commands.rerun_view",
    "view": "detta_studio.commands.view",
    "bench": "detta_studio.commands.bench",
    "annotate": "detta_studio.commands.annotate",
    "export": "detta_studio.commands.export",
    "import-gt": "detta_studio.commands.import_gt",
    "run": "detta_studio.commands.run",
    "train": "detta_studio.commands.train",
    "track": "detta_studio.commands.track",
    "eval": "detta_studio.commands.eval",
    "sweep": "detta_studio.commands.sweep",
    "batch": "detta_studio.commands.batch",
}
"""Subcommand name → module implementing it."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="detta", description="DetTA Studio: detect, track and analyse people in MCAP recordings.")
    parser.add_argument("--version", action="version", version=f"detta-studio {__version__}")
    subcommands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        summary = (module.__doc__ or "").strip().splitlines()[0]
        subparser = subcommands.add_parser(name, help=summary, description=(module.__doc__ or "").strip(),
                                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(subparser)
        subparser.set_defaults(run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except DettaError as error:
        print(f"detta {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"detta {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
