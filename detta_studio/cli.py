"""The ``detta`` command: one entry point, one module per subcommand under :mod:`detta_studio.commands`.

Each command module has a docstring (its help), ``add_arguments(parser)`` and ``run(args) -> int``; it imports
heavy libraries inside ``run``. Only the module of the command being run is imported (``detta --help`` reads the
other modules' first docstring lines from their source), so the top-level help stays fast. User errors
(:class:`DettaError`) and argument errors print one line on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import inspect
import os
import sys
from pathlib import Path

from detta_studio import __version__
from detta_studio.errors import DettaError
from detta_studio.files import OUTPUT_RULES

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
    "studio": "detta_studio.commands.studio",
    "report": "detta_studio.commands.report",
    "data": "detta_studio.commands.data",
    "batch": "detta_studio.commands.batch",
}
"""Subcommand name → module implementing it."""

QUIET_NATIVE_LOGS = {"GLOG_minloglevel": "2", "TF_CPP_MIN_LOG_LEVEL": "3", "ABSL_MIN_LOG_LEVEL": "2",
                     "OPENCV_FFMPEG_LOGLEVEL": "-8", "OPENCV_LOG_LEVEL": "SILENT"}
"""Environment that silences the info/warning lines native code prints on stderr (mediapipe's glog, TFLite and
absl; OpenCV and its FFmpeg, e.g. "moov atom not found" for a truncated MP4, or OpenCV's own ERROR line for a
camera index with no camera): the command's own one-line error says what is wrong. Set before any command imports those libraries (a value the user set is kept)."""


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line naming the command, plus where to read its help."""

    def parse_known_args(self, args=None, namespace=None):
        self._words = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(args, namespace)

    def error(self, message: str):
        unknown = self._unknown_flags()
        if unknown and message.startswith("the following arguments are required"):
            message = f"unrecognized arguments: {' '.join(unknown)}"  # the mistyped flag, not its consequence
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")

    def _unknown_flags(self) -> list[str]:
        """The words of the parsed command line that look like flags this parser does not know (before ``--``)."""
        words = getattr(self, "_words", [])
        words = words[:words.index("--")] if "--" in words else words
        return [word for word in words
                if word.startswith("-") and not self._negative_number_matcher.match(word)
                and not any(known.startswith(word.split("=", 1)[0]) for known in self._option_string_actions)]


def docstring_summary(doc: str | None) -> str:
    """A docstring's first paragraph (up to its first blank line) as one line: a command's help in listings."""
    return " ".join((doc or "").strip().split("\n\n", 1)[0].split())


def module_summary(module_name: str) -> str:
    """The summary (:func:`docstring_summary`) of a module's docstring, read from its source without importing it."""
    spec = importlib.util.find_spec(module_name)
    source = Path(spec.origin).read_text(encoding="utf-8") if spec and spec.origin else ""
    return docstring_summary(ast.get_docstring(ast.parse(source))) if source else ""


def add_command(subcommands, name: str, module_name: str, selected: str | None = None) -> None:
    """Adds the full parser of one command: its help text, arguments and ``run``. A module whose
    ``add_arguments`` takes ``selected`` gets the word after the command (its nested subcommand, e.g. the benchmark
    of ``detta bench io``), so that it can import only that one."""
    module = importlib.import_module(module_name)
    doc = (module.__doc__ or "").strip()
    subparser = subcommands.add_parser(name, help=docstring_summary(doc), description=doc, epilog=OUTPUT_RULES,
                                       formatter_class=argparse.RawDescriptionHelpFormatter)
    if "selected" in inspect.signature(module.add_arguments).parameters:
        module.add_arguments(subparser, selected=selected)
    else:
        module.add_arguments(subparser)
    subparser.set_defaults(run=module.run)
    _add_output_rules(subparser)


def _add_output_rules(parser: argparse.ArgumentParser) -> None:
    """Ends the help of ``parser``'s nested subcommands (``eval mot``, ``bench io``, ...) with the output rules too."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for nested in action.choices.values():
                nested.epilog = nested.epilog or OUTPUT_RULES
                _add_output_rules(nested)


def build_parser(command: str | None = None, selected: str | None = None) -> ArgumentParser:
    """The ``detta`` parser. Only ``command``'s module is imported and given its arguments (every command when
    None); the others are listed with their one-line summaries. ``selected``: the word after the command."""
    parser = ArgumentParser(prog="detta", description="DetTA Studio: detect, track and analyse people in MCAP recordings.",
                            epilog=OUTPUT_RULES)
    parser.add_argument("--version", action="version", version=f"detta-studio {__version__}")
    subcommands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        if command is None or name == command:
            add_command(subcommands, name, module_name, selected)
        else:
            subcommands.add_parser(name, help=module_summary(module_name))
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    for variable, value in QUIET_NATIVE_LOGS.items():
        os.environ.setdefault(variable, value)
    try:
        return _run(argv)
    except BrokenPipeError:
        # The reader of stdout went away (e.g. `detta info ... | head`): stop quietly, as other Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


def _run(argv: list[str]) -> int:
    """Parses ``argv`` and runs the command; a DettaError becomes one line on stderr and status 2."""
    words = [word for word in argv if not word.startswith("-")]
    command, selected = (words + [None, None])[:2]
    parser = build_parser(command if command in COMMANDS else "", selected)
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        parser.exit(2, f"detta {args.command}: error: unrecognized arguments: {' '.join(unknown)} "
                       f"(see `detta {args.command} --help`)\n")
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
