"""The public datasets the project's real-data tests, benchmarks and evaluations read, and a check of a local copy.

:data:`MANIFEST_PATH` (``datasets.json``) lists per dataset its official source, licence, what uses it and the
expected files under a data folder (default ``../shared/data``): single files with their SHA-256, and folders of
many files with their file count and one digest (:func:`folder_digest`). :func:`check_data` compares a folder
with it and says what is missing or differs (``detta data check DIR``).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

MANIFEST_PATH = Path(__file__).with_name("datasets.json")


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def folder_digest(folder: Path) -> tuple[int, str]:
    """(number of files, SHA-256 of the lines ``"<sha256 of file>  <path relative to folder>\\n"`` over every file
    below ``folder`` in sorted path order) — one checksum for a folder of many files."""
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    lines = "".join(f"{file_sha256(p)}  {p.relative_to(folder).as_posix()}\n" for p in files)
    return len(files), hashlib.sha256(lines.encode()).hexdigest()


def load_manifest() -> dict:
    return json.loads(MANIFEST_PATH.read_text())


@dataclass
class DatasetCheck:
    """What :func:`check_data` found for one dataset: ``missing`` and ``differing`` relative paths (files or
    folders) and how many entries were as expected of ``expected``."""

    name: str
    expected: int
    missing: list[str] = field(default_factory=list)
    differing: list[str] = field(default_factory=list)

    @property
    def status(self) -> str:
        if len(self.missing) == self.expected:
            return "absent"
        if self.missing or self.differing:
            return "incomplete" if self.missing else "differs"
        return "ok"


def check_data(root: str | os.PathLike, names: list[str] | None = None, manifest: dict | None = None) -> list[DatasetCheck]:
    """Checks the datasets ``names`` (default: all of the manifest) under ``root`` (each in ``root/<name>/``)."""
    manifest = manifest or load_manifest()
    checks = []
    for name in names or list(manifest):
        spec = manifest[name]
        base = Path(root) / name
        check = DatasetCheck(name, len(spec.get("files", {})) + len(spec.get("folders", {})))
        for relative, expected in spec.get("files", {}).items():
            path = base / relative
            if not path.is_file():
                check.missing.append(relative)
            elif file_sha256(path) != expected:
                check.differing.append(relative)
        for relative, expected in spec.get("folders", {}).items():
            path = base / relative
            if not path.is_dir():
                check.missing.append(relative + "/")
                continue
            count, digest = folder_digest(path)
            if digest != expected["sha256"]:
                check.differing.append(f"{relative}/ ({count} files, expected {expected['files']})")
        checks.append(check)
    return checks
