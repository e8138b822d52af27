"""The output-path guard of detta_studio.files: what it refuses, and that atomic writes leave nothing behind."""

from __future__ import annotations

import os
import stat

import pytest

from detta_studio.errors import DettaError
from detta_studio.files import atomic_output, check_input_file, check_output, check_outputs, write_json


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "input.mcap").write_bytes(b"recording bytes")
    os.link(tmp_path / "input.mcap", tmp_path / "hard.mcap")
    os.symlink("input.mcap", tmp_path / "sym.mcap")
    os.mkfifo(tmp_path / "pipe")
    (tmp_path / "sub").mkdir()
    return tmp_path


@pytest.mark.parametrize("name, says", [
    ("input.mcap", "is the input"), ("hard.mcap", "is the input"), ("sym.mcap", "is the input"),
    ("pipe", "is a FIFO"), ("sub", "is a folder"), ("input.mcap/x.json", "is not a folder"), ("", "empty path"),
])
def test_refused_outputs_name_the_path(folder, name, says):
    with pytest.raises(DettaError, match=says):
        check_output(folder / name if name else "", [folder / "input.mcap"], "--out")


def test_devices_are_refused_and_left_alone():
    with pytest.raises(DettaError, match="/dev/null: is a character device"):
        check_output("/dev/null")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_two_outputs_naming_one_file_are_refused(folder):
    with pytest.raises(DettaError, match="--json .*the same file as --out"):
        check_outputs({"--out": folder / "a.txt", "--json": folder / "a.txt"})
    check_outputs({"--out": folder / "a.txt", "--json": None, "--rrd": folder / "b.rrd"}, [folder / "missing"])


def test_missing_parents_are_created_and_a_failed_write_leaves_the_old_file(folder):
    write_json(folder / "new" / "deeper" / "x.json", {"a": 1})
    assert (folder / "new" / "deeper" / "x.json").read_text() == '{\n  "a": 1\n}\n'
    target = folder / "old.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_output(target) as temporary:
            temporary.write_text("half")
            raise RuntimeError("crash while writing")
    assert target.read_text() == "old"
    assert not list(folder.glob("*.tmp-*"))


def test_a_target_that_became_a_folder_meanwhile_is_not_replaced(folder):
    target = folder / "late"
    with pytest.raises(DettaError, match="is a folder"):
        with atomic_output(target) as temporary:
            temporary.write_text("data")
            target.mkdir()
    assert target.is_dir() and not list(folder.glob("*.tmp-*"))


def test_inputs_must_be_regular_files(folder):
    assert check_input_file(folder / "sym.mcap") == folder / "sym.mcap"
    for name, says in (("missing", r"no such file \(expected a recording\)"), ("sub", "is a folder, not a recording"), ("pipe", "is a FIFO")):
        with pytest.raises(DettaError, match=says):
            check_input_file(folder / name, "recording")
