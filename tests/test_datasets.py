"""`detta data check`: the manifest of the public datasets against a folder — what is missing, what differs."""

from __future__ import annotations

import hashlib
import subprocess
import sys

from detta_studio.datasets import check_data, folder_digest, load_manifest


def _manifest(tmp_path):
    """A manifest of one dataset made from files written here: one file, one folder of two files."""
    base = tmp_path / "good" / "toy"
    (base / "frames").mkdir(parents=True)
    (base / "info.txt").write_text("hello\n")
    (base / "frames" / "a.jpg").write_bytes(b"a")
    (base / "frames" / "b.jpg").write_bytes(b"b")
    count, digest = folder_digest(base / "frames")
    return {"toy": {"title": "toy", "source": "here", "licence": "none", "layout": "toy/…", "used_by": "this test",
                    "files": {"info.txt": hashlib.sha256(b"hello\n").hexdigest()},
                    "folders": {"frames": {"files": count, "sha256": digest}}}}


def test_complete_missing_and_differing(tmp_path):
    manifest = _manifest(tmp_path)
    assert check_data(tmp_path / "good", manifest=manifest)[0].status == "ok"
    (tmp_path / "empty").mkdir()
    assert check_data(tmp_path / "empty", manifest=manifest)[0].status == "absent"
    (tmp_path / "good" / "toy" / "frames" / "b.jpg").write_bytes(b"changed")
    (tmp_path / "good" / "toy" / "info.txt").unlink()
    check = check_data(tmp_path / "good", manifest=manifest)[0]
    assert check.status == "incomplete"
    assert check.missing == ["info.txt"] and check.differing == ["frames/ (2 files, expected 2)"]


def test_the_shared_data_matches_the_manifest(shared_data):
    checks = {check.name: check for check in check_data(shared_data)}
    assert set(checks) == set(load_manifest())
    assert {name: check.status for name, check in checks.items()} == dict.fromkeys(checks, "ok")


def test_command_exit_status_and_what_it_says(tmp_path):
    (tmp_path / "data").mkdir()
    command = [sys.executable, "-m", "detta_studio", "data", "check"]
    missing = subprocess.run([*command, str(tmp_path / "data"), "--dataset", "penn_action"], capture_output=True, text=True, timeout=120)
    assert missing.returncode == 1
    assert "penn_action          absent" in missing.stdout and "missing: labels/" in missing.stdout
    assert "source: http://dreamdragon.github.io/PennAction/" in missing.stdout
    absent = subprocess.run([*command, str(tmp_path / "nope")], capture_output=True, text=True, timeout=120)
    assert absent.returncode == 2 and "no such folder" in absent.stderr
