"""The SQLite store: versions, conflicts, undo/redo per client, relabelling, and which recording a file belongs to."""

from __future__ import annotations

import sqlite3

import pytest

from annotator.model import Annotation
from annotator.store import AnnotationStore, RecordingIdentity, TrackConflict, VersionConflict
from detta_studio.errors import DettaError

IDENTITY = RecordingIdentity("rec.mcap", 20, 320, 240, 0, 1_900_000_000)
BOX = (10.0, 20.0, 30.0, 60.0)


@pytest.fixture
def store(tmp_path):
    with AnnotationStore(tmp_path / "a.sqlite", IDENTITY) as opened:
        yield opened


def test_versions_grow_and_stale_ones_conflict(store):
    first = store.put(Annotation(0, 1, BOX), None, "a")
    second = store.put(Annotation(0, 1, BOX, head_yaw_deg=30.0), first.version, "a")
    other = store.put(Annotation(3, 9, BOX), None, "b")
    assert 0 < first.version < second.version < other.version
    with pytest.raises(VersionConflict) as raised:
        store.put(Annotation(0, 1, BOX, head_yaw_deg=-30.0), first.version, "b")
    assert raised.value.rows[(0, 1)] == second
    assert store.get(0, 1).head_yaw_deg == 30.0
    with pytest.raises(VersionConflict):
        store.delete(0, 1, first.version, "b")
    assert store.delete(0, 1, second.version, "b") == second
    assert store.get(0, 1) is None


def test_the_file_is_wal_and_every_write_is_committed(store, tmp_path):
    store.put(Annotation(5, 2, BOX), None, "a")
    with sqlite3.connect(tmp_path / "a.sqlite") as other:  # another connection sees it without any save or close
        assert other.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert other.execute("SELECT frame, track_id FROM annotations").fetchall() == [(5, 2)]
        assert other.execute("SELECT COUNT(*) FROM edits").fetchone()[0] == 1


def test_undo_redo_are_per_client_and_a_new_edit_drops_the_redo(store):
    a1 = store.put(Annotation(0, 1, BOX), None, "a")
    store.put(Annotation(1, 1, BOX), None, "b")
    a2 = store.put(Annotation(0, 1, BOX, head_yaw_deg=90.0), a1.version, "a")
    assert store.undo("a").rows[(0, 1)].head_yaw_deg is None
    assert store.undo("a").rows == {(0, 1): None}
    assert store.undo("a").action == 0  # nothing left for a; b's row is untouched
    assert store.get(1, 1) is not None
    assert store.redo("a").rows[(0, 1)].head_yaw_deg is None
    store.put(Annotation(4, 4, BOX), None, "a")  # a new edit: the undone yaw can no longer be redone
    assert store.redo("a").action == 0
    assert store.get(0, 1).head_yaw_deg is None and a2.version > 0


def test_undo_refuses_when_someone_changed_the_row_since(store):
    row = store.put(Annotation(2, 3, BOX), None, "a")
    store.put(Annotation(2, 3, BOX, head_yaw_deg=10.0), row.version, "b")
    with pytest.raises(VersionConflict, match="changed since"):
        store.undo("a")
    assert store.get(2, 3).head_yaw_deg == 10.0
    store.undo("b")  # b undoes its own edit: the row is as a left it, so a may undo now
    assert store.undo("a").rows == {(2, 3): None}


def test_relabel_moves_rows_and_refuses_overlaps(store):
    for frame in range(5):
        store.put(Annotation(frame, 1, BOX), None, "a")
    store.put(Annotation(3, 2, BOX), None, "a")
    with pytest.raises(TrackConflict) as raised:
        store.relabel(1, 2, 0, 19, "a")
    assert raised.value.frames == [3]
    moved = store.relabel(1, 2, 0, 2, "a")
    assert sorted(moved.rows) == [(0, 1), (0, 2), (1, 1), (1, 2), (2, 1), (2, 2)]
    assert [r.frame for r in store.track(2)] == [0, 1, 2, 3]
    store.undo("a")
    assert [r.frame for r in store.track(1)] == [0, 1, 2, 3, 4]


def test_progress_per_track(store):
    joints = tuple((1.0, 1.0, 2) for _ in range(8))
    store.put(Annotation(0, 4, BOX, head_yaw_deg=0.0, joints=joints), None, "a")
    store.put(Annotation(3, 4, BOX, joints=joints[:7] + ((0.0, 0.0, 0),), keyframe=False), None, "a")
    summary = store.tracks()[0]
    assert (summary.frames, summary.keyframes, summary.heads, summary.skeletons, summary.complete_skeletons) == (2, 1, 1, 2, 1)
    assert (summary.first_frame, summary.last_frame) == (0, 3)
    assert store.counts()["next_track_id"] == 5


def test_a_store_belongs_to_one_recording(tmp_path):
    AnnotationStore(tmp_path / "a.sqlite", IDENTITY).close()
    renamed = RecordingIdentity("copy-of-rec.mcap", *list(vars(IDENTITY).values())[1:])
    AnnotationStore(tmp_path / "a.sqlite", renamed).close()  # a renamed copy of the recording is fine
    with pytest.raises(DettaError, match="holds annotations of rec.mcap"):
        AnnotationStore(tmp_path / "a.sqlite", RecordingIdentity("rec.mcap", 21, 320, 240, 0, 1_900_000_000))
    (tmp_path / "junk.sqlite").write_text("not a database at all" * 100)
    with pytest.raises(DettaError, match="not a usable annotation database"):
        AnnotationStore(tmp_path / "junk.sqlite", IDENTITY)
