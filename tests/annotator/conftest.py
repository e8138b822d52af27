"""Recordings and apps for the annotator's tests: a small JPEG recording with ground truth (two walkers), a results
MCAP of it (tracks, filtered head yaw and joints), and a factory of apps with their TestClient."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from annotator.app import AnnotatorConfig, create_app
from tests.annotator.recordings import write_recording, write_results

@pytest.fixture(scope="session")
def recording_path(tmp_path_factory) -> Path:
    return write_recording(tmp_path_factory.mktemp("recording") / "walkers.mcap")


@pytest.fixture(scope="session")
def results_path(tmp_path_factory, recording_path) -> Path:
    return write_results(tmp_path_factory.mktemp("results") / "walkers-results.mcap", recording_path)


@pytest.fixture
def make_client(tmp_path, recording_path):
    """``make_client(**config)`` → a TestClient of a fresh app (its own database in tmp_path unless given)."""
    clients = []

    def make(**overrides) -> TestClient:
        config = AnnotatorConfig(recording=recording_path, db=overrides.pop("db", tmp_path / "annotations.sqlite"), **overrides)
        client = TestClient(create_app(config), base_url="http://127.0.0.1")
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for client in clients:
        client.__exit__(None, None, None)
        client.app.state.close()


@pytest.fixture
def client(make_client) -> TestClient:
    return make_client()
