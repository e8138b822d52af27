"""Which recordings a batch runs over, under which names, with which pipeline configuration.

An input is a folder (its ``*.mcap`` files), a glob pattern (``'data/**/*.mcap'``, quoted), an ``.mcap`` file, or
a manifest: a text file (``.txt``, ``.list``) with one path per line (``#`` starts a comment), or a JSON file
holding a list whose entries are paths or objects ``{"path": ..., "name": ..., "options": {...}}``. Relative paths
in a manifest are relative to the manifest's folder. ``options`` are ``detta run`` flags without their dashes,
e.g. ``{"stride": 2, "filter": "kalman", "adaptive": true, "head-options": {"threads": 1}}``: they override the
batch's own flags for that recording only, parsed by the very same flags (so types and choices are checked).

Each recording's outputs go to ``OUT/<name>/``; the name is the file's stem unless the manifest gives one.
"""

from __future__ import annotations

import argparse
import copy
import glob
import json
from dataclasses import dataclass, field
from pathlib import Path

from detta_studio.errors import DettaError

MANIFEST_SUFFIXES = {".txt", ".list", ".json"}


@dataclass(frozen=True)
class BatchItem:
    """One recording of a batch: ``name`` (its output folder), ``path``, and the manifest's flag overrides."""

    name: str
    path: str
    options: dict = field(default_factory=dict)
    origin: str = ""
    """Where it was listed (the manifest, or the command line), for error messages."""


def _manifest_entry(entry, index: int, manifest: Path) -> BatchItem:
    where = f"{manifest}: entry {index + 1}"
    if isinstance(entry, str):
        entry = {"path": entry}
    if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
        raise DettaError(f"{where}: expected a path or an object with a \"path\" string")
    unknown = set(entry) - {"path", "name", "options"}
    if unknown:
        raise DettaError(f"{where}: unknown field(s) {', '.join(sorted(unknown))} (path, name, options)")
    options = entry.get("options", {})
    if not isinstance(options, dict):
        raise DettaError(f"{where}: \"options\" must be an object of detta run flags")
    path = manifest.parent / entry["path"]
    name = entry.get("name", Path(entry["path"]).stem)
    return BatchItem(str(name), str(path), options, where)


def read_manifest(path: Path) -> list[BatchItem]:
    """The recordings a manifest lists (see the module docstring for the two formats)."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise DettaError(f"{path}: cannot read the manifest ({error})") from None
    if path.suffix.lower() == ".json":
        try:
            entries = json.loads(text)
        except json.JSONDecodeError as error:
            raise DettaError(f"{path}: not JSON ({error})") from None
        if not isinstance(entries, list):
            raise DettaError(f"{path}: expected a JSON list of recordings")
        return [_manifest_entry(entry, index, path) for index, entry in enumerate(entries)]
    items = []
    for number, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if line:
            items.append(BatchItem(Path(line).stem, str(path.parent / line), {}, f"{path}: line {number}"))
    return items


def find_recordings(inputs: list[str]) -> list[BatchItem]:
    """The recordings named by ``inputs`` (folders, globs, files, manifests), in the given order, each folder and
    glob sorted. DettaError for an input that names nothing, or for two recordings with the same path or name."""
    items: list[BatchItem] = []
    for text in inputs:
        path = Path(text)
        if path.is_dir():
            found = sorted(p for p in path.glob("*.mcap") if p.is_file())
            if not found:
                raise DettaError(f"{path}: no .mcap files in this folder")
            items += [BatchItem(p.stem, str(p), {}, str(path)) for p in found]
        elif path.is_file() and path.suffix.lower() in MANIFEST_SUFFIXES:
            items += read_manifest(path)
        elif path.is_file():
            items.append(BatchItem(path.stem, str(path), {}, "the command line"))
        elif glob.has_magic(text):
            found = sorted(Path(p) for p in glob.glob(text, recursive=True) if Path(p).is_file())
            if not found:
                raise DettaError(f"{text}: the pattern matches no file")
            items += [BatchItem(p.stem, str(p), {}, text) for p in found]
        else:
            raise DettaError(f"{text}: no such file or folder")
    if not items:
        raise DettaError("no recordings to run (the manifests are empty)")
    _check_unique(items)
    return items


def _check_unique(items: list[BatchItem]) -> None:
    by_name: dict[str, BatchItem] = {}
    by_path: dict[Path, BatchItem] = {}
    for item in items:
        if not item.name or "/" in item.name or item.name.startswith("."):
            raise DettaError(f"{item.origin}: name {item.name!r} cannot be an output folder name")
        resolved = Path(item.path).resolve()
        if resolved in by_path:
            raise DettaError(f"{item.path}: listed twice ({by_path[resolved].origin} and {item.origin})")
        if item.name in by_name:
            raise DettaError(f"{item.path} and {by_name[item.name].path}: the same output name {item.name!r} "
                             "(give names in a JSON manifest)")
        by_name[item.name] = by_path[resolved] = item


def check_outside(items: list[BatchItem], out: Path) -> None:
    """DettaError when an input lies inside the output folder (a batch never writes over its inputs)."""
    root = out.resolve()
    for item in items:
        if Path(item.path).resolve().is_relative_to(root):
            raise DettaError(f"{item.path}: an input inside the output folder {out}")


class _FlagParser(argparse.ArgumentParser):
    """An argument parser whose errors are DettaErrors (for flags read from a manifest)."""

    def error(self, message: str):
        raise DettaError(message)


def _tokens(options: dict) -> list[str]:
    """Manifest options → command-line tokens for the pipeline flags (``{"adaptive": false}`` → ``--no-adaptive``)."""
    tokens = []
    for key, value in options.items():
        flag = "--" + str(key).lstrip("-").replace("_", "-")
        if isinstance(value, bool):
            tokens.append(flag if value else "--no-" + flag[2:])
        elif isinstance(value, (dict, list)):
            tokens += [flag, json.dumps(value)]
        else:
            tokens += [flag, str(value)]
    return tokens


def item_configs(items: list[BatchItem], args: argparse.Namespace) -> dict[str, object]:
    """Each recording's :class:`~detta_studio.pipeline.PipelineConfig`: the batch's flags (``args``) with the
    manifest's options for that recording parsed over them. DettaError naming the entry for a bad option."""
    from detta_studio.pipeline_options import add_pipeline_arguments, pipeline_config_from_arguments

    parser = _FlagParser(prog="manifest options", add_help=False, allow_abbrev=False)
    add_pipeline_arguments(parser)
    configs = {}
    for item in items:
        namespace = args
        if item.options:
            try:
                namespace = parser.parse_args(_tokens(item.options), namespace=copy.copy(args))
            except DettaError as error:
                raise DettaError(f"{item.origin} ({item.name}): options: {error}") from None
        try:
            configs[item.name] = _with_default_detector(item, namespace, pipeline_config_from_arguments(namespace))
        except DettaError as error:
            raise DettaError(f"{item.origin} ({item.name}): {error}") from None
    return configs


def _with_default_detector(item: BatchItem, namespace: argparse.Namespace, config):
    """``config`` with the detector ``detta run`` would choose for the recording when no ``--detector`` was given
    (a recording that cannot be opened keeps the default: its task then reports why)."""
    import contextlib
    import io

    from detta_studio.pipeline_options import with_default_detector
    from detta_studio.recording.reader import Recording

    try:
        with Recording(item.path) as recording, contextlib.redirect_stdout(io.StringIO()):
            return with_default_detector(namespace, config, recording)
    except DettaError:
        return config
