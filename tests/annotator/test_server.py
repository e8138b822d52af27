"""Running the server: loopback detection, sockets, and `detta annotate`'s one-line errors."""

from __future__ import annotations

import pytest

from annotator.server import is_loopback, listen, url_of
from detta_studio.cli import main
from detta_studio.errors import DettaError


def test_loopback_names():
    assert all(is_loopback(h) for h in ("127.0.0.1", "127.3.2.1", "localhost", "::1", "[::1]"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "192.168.1.5", "::", "example.com"))


def test_a_taken_port_is_a_user_error():
    first = listen("127.0.0.1", 0)
    try:
        port = int(url_of(first).rsplit(":", 1)[1].strip("/"))
        with pytest.raises(DettaError, match=f"cannot listen on 127.0.0.1:{port}"):
            listen("127.0.0.1", port)
    finally:
        first.close()


def test_annotate_reports_bad_input_in_one_line(tmp_path, recording_path, capsys):
    assert main(["annotate", str(tmp_path / "missing.mcap")]) == 2
    assert "missing.mcap: no such file" in capsys.readouterr().err
    assert main(["annotate", str(recording_path), "--port", "70000"]) == 2
    assert "--port 70000" in capsys.readouterr().err
    assert main(["annotate", str(recording_path), "--db", str(tmp_path), "--port", "0"]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["annotate", str(recording_path), "--db", str(tmp_path / "a.sqlite"), "--results", str(recording_path)]) == 2
    assert "not a results MCAP" in capsys.readouterr().err
