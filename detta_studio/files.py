"""Output files: checked before anything is written, and appearing only when complete.

Every command that writes goes through :func:`check_outputs` (before it starts working) and writes through
:func:`atomic_output` or a :class:`CompleteOrDiscard` writer built on :func:`temporary_beside` /
:func:`replace_atomically`. The rules, stated once:

- an output may not be one of the command's inputs, by resolved path or by inode (hard links, symlinks);
- an output that exists must be a regular file: a folder, device, FIFO or socket is refused, never replaced;
- missing parent folders are created; a parent that is not a folder (or cannot be created or written) is refused;
- an existing regular output is replaced atomically: readers see the old file or the complete new one, and a
  failure leaves the old file (or nothing) and no ``<name>.tmp-<pid>`` file behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
from collections.abc import Iterable, Iterator
from pathlib import Path

from detta_studio.errors import DettaError

OUTPUT_RULES = ("Outputs: an existing regular file is replaced atomically (the new file appears complete or not\n"
                "at all); an output that is one of the inputs (same path, hard link or symlink), a folder, a\n"
                "device or a FIFO is refused; missing parent folders are created.")
"""The rules above in one sentence (broken into lines), for ``--help``."""

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str:
    """'a folder', 'a FIFO', ... for a non-regular file mode."""
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _same_file(a: Path, b: Path) -> bool:
    """True when ``a`` and ``b`` are the same file: equal resolved paths, or the same inode (hard link)."""
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _check_parent(target: Path, label: str) -> None:
    """Refuses a target whose nearest existing ancestor is not a writable folder."""
    ancestor = target.absolute().parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        if ancestor.is_symlink():
            raise DettaError(f"{label}: {ancestor} is a broken symlink, not a folder")
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise DettaError(f"{label}: {ancestor} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise DettaError(f"{label}: cannot write in folder {ancestor}")


def check_output(path: str | os.PathLike, inputs: Iterable[str | os.PathLike | None] = (), flag: str | None = None) -> Path:
    """The output ``path`` as a :class:`Path`, after checking the rules of this module against ``inputs`` (paths
    that do not exist, and None, are ignored). Raises :class:`DettaError`: one line naming ``flag`` and the path."""
    if str(path) == "":
        raise DettaError(f"{flag or 'output'}: empty path")
    target = Path(path)
    label = f"{flag} {target}" if flag else str(target)
    try:
        mode = os.stat(target).st_mode
    except (FileNotFoundError, NotADirectoryError):
        mode = None  # the parent check below names what is wrong
    except OSError as error:
        raise DettaError(f"{label}: cannot use as an output ({error.strerror})") from None
    if mode is not None and not stat.S_ISREG(mode):
        raise DettaError(f"{label}: is {_kind(mode)}; refusing to replace it (name a regular file)")
    for source in inputs:
        if source is not None and str(source) != "" and Path(source).exists() and _same_file(target, Path(source)):
            raise DettaError(f"{label}: is the input {source}; refusing to overwrite an input (write elsewhere)")
    _check_parent(target, label)
    return target


def check_input_file(path: str | os.PathLike, what: str = "file") -> Path:
    """``path`` as a :class:`Path` when it is an existing regular file (or a symlink to one); else DettaError naming
    it and saying what it is instead (no such file, a folder, a FIFO, ...). ``what`` names the expected kind."""
    target = Path(path)
    try:
        mode = os.stat(target).st_mode
    except (FileNotFoundError, NotADirectoryError):
        raise DettaError(f"{target}: no such file" + ("" if what == "file" else f" (expected a {what})")) from None
    except OSError as error:
        raise DettaError(f"{target}: cannot read ({error.strerror})") from None
    if not stat.S_ISREG(mode):
        raise DettaError(f"{target}: is {_kind(mode)}, not a {what}")
    return target


def check_outputs(outputs: dict[str, str | os.PathLike | None], inputs: Iterable[str | os.PathLike | None] = ()) -> None:
    """Checks every output of a command (``{flag: path or None}``) with :func:`check_output` against its inputs,
    and that no two outputs name the same file."""
    inputs = list(inputs)
    named = [(flag, Path(path)) for flag, path in outputs.items() if path is not None]
    for number, (flag, path) in enumerate(named):
        check_output(path, inputs, flag)
        for other_flag, other in named[:number]:
            if path.absolute() == other.absolute() or (path.exists() and _same_file(path, other)):
                raise DettaError(f"{flag} {path}: the same file as {other_flag}; give each output its own file")


def temporary_beside(path: str | os.PathLike) -> Path:
    """Checks ``path`` as an output (:func:`check_output`), creates its missing parent folders, and returns the
    temporary path beside it (``<name>.tmp-<pid>``) to write to before :func:`replace_atomically`."""
    target = check_output(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise DettaError(f"{target}: cannot create its folder ({error.strerror})") from None
    return target.with_name(f"{target.name}.tmp-{os.getpid()}")


def replace_atomically(temporary: Path, target: str | os.PathLike) -> None:
    """Moves the finished ``temporary`` onto ``target`` (checked again: a target that became a folder, device or
    FIFO meanwhile is not replaced, and ``temporary`` is deleted)."""
    try:
        check_output(target)
    except DettaError:
        temporary.unlink(missing_ok=True)
        raise
    os.replace(temporary, target)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yields a temporary path beside ``path``; moves it onto ``path`` when the block ends without an exception,
    deletes it otherwise. Readers of ``path`` never see a half-written file (see the module's rules)."""
    temporary = temporary_beside(path)
    try:
        yield temporary
        replace_atomically(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def write_json(path: str | os.PathLike, data: object) -> None:
    """Writes ``data`` as indented JSON to ``path``, atomically (see :func:`atomic_output`)."""
    with atomic_output(path) as temporary:
        temporary.write_text(json.dumps(data, indent=2) + "\n")


class CompleteOrDiscard:
    """Mixin for writers of files that appear only when complete: as a context manager, ``close()`` (finish the
    file) when the block ends normally, ``abort()`` (discard the partial file) when it raises."""

    def close(self) -> None:
        raise NotImplementedError

    def abort(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
