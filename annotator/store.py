"""The annotation store: one SQLite file (WAL) per recording, every edit committed at once, an append-only edit log.

Tables:

* ``annotations`` — the current rows, one per (frame, track id), with the row's ``version``.
* ``edits`` — every change ever made: the row before and after (JSON, NULL = absent). An edit's id is the version
  it gives the row, so versions only grow and a stale version never matches again, not even after a delete and a
  re-create.
* ``actions`` — one user step (a PUT, a relabel, an interpolation, a prefill, an undo…) grouping its edits, with
  the client (browser tab) that made it, for undo/redo per client.
* ``meta`` — which recording the file belongs to (frame count, image size, first and last timestamps, content id).

Every write is one ``BEGIN IMMEDIATE`` … ``COMMIT`` transaction with ``synchronous=FULL``: once a call returns, the
change is on disk, and a killed process loses at most the call in flight. Writers that expect a version get
:class:`VersionConflict` when the row has moved on (the optimistic concurrency the REST API exposes as 409).
Undo reverts a client's latest action only if none of its rows changed since; redo re-applies the action undone
last; a new action drops what could have been redone.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from annotator.model import Annotation
from detta_studio.types import JOINT_NAMES
from detta_studio.errors import DettaError

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS annotations (
    frame INTEGER NOT NULL,
    track_id INTEGER NOT NULL,
    x REAL NOT NULL, y REAL NOT NULL, w REAL NOT NULL, h REAL NOT NULL,
    head_yaw_deg REAL,
    joints TEXT,
    joints_labelled INTEGER NOT NULL,
    ignore INTEGER NOT NULL,
    keyframe INTEGER NOT NULL,
    source TEXT NOT NULL,
    version INTEGER NOT NULL,
    PRIMARY KEY (frame, track_id)
) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS annotations_by_track ON annotations (track_id, frame);
CREATE TABLE IF NOT EXISTS actions (
    id INTEGER PRIMARY KEY,
    client TEXT NOT NULL,
    kind TEXT NOT NULL,
    label TEXT NOT NULL,
    created_ns INTEGER NOT NULL,
    state TEXT NOT NULL,
    target INTEGER
);
CREATE INDEX IF NOT EXISTS actions_by_client ON actions (client, kind, state, id);
CREATE TABLE IF NOT EXISTS edits (
    id INTEGER PRIMARY KEY,
    action INTEGER NOT NULL,
    frame INTEGER NOT NULL,
    track_id INTEGER NOT NULL,
    before TEXT,
    after TEXT
);
CREATE INDEX IF NOT EXISTS edits_by_row ON edits (frame, track_id, id);
CREATE INDEX IF NOT EXISTS edits_by_action ON edits (action, id);
"""

_COLUMNS = "frame, track_id, x, y, w, h, head_yaw_deg, joints, ignore, keyframe, source, version"
_STORED_COLUMNS = _COLUMNS + ", joints_labelled"


def default_db_path(recording_path: str | os.PathLike) -> Path:
    """Where a recording's annotations live unless told otherwise: ``NAME.annotations.sqlite`` beside ``NAME.mcap``."""
    path = Path(recording_path)
    return path.with_name(f"{path.stem}.annotations.sqlite")


@dataclass(frozen=True)
class RecordingIdentity:
    """What ties a store to its recording: name (for messages), frame count, image size, first/last timestamps (ns),
    and the content id of its first frames (:attr:`Recording.content_id`; "" in stores made before it existed,
    which are then matched without it)."""

    name: str
    frames: int
    width: int
    height: int
    first_ns: int
    last_ns: int
    content_id: str = ""

    @classmethod
    def of(cls, recording) -> RecordingIdentity:
        """The identity of an open :class:`~detta_studio.recording.reader.Recording`."""
        info = recording.info
        return cls(recording.path.name, info.frame_count, info.width, info.height, info.start_ns, info.end_ns,
                   recording.content_id)

    def describe(self) -> str:
        content = f", content id {self.content_id}" if self.content_id else ""
        return f"{self.name} ({self.frames} frames {self.width}x{self.height}, {self.first_ns}..{self.last_ns} ns{content})"


def _identity_from_meta(stored: dict[str, str]) -> RecordingIdentity:
    """The identity a store's ``meta`` table records."""
    return RecordingIdentity(stored["name"], int(stored["frames"]), int(stored["width"]), int(stored["height"]),
                             int(stored["first_ns"]), int(stored["last_ns"]), stored.get("content_id", ""))


class VersionConflict(Exception):
    """Rows changed since the caller last saw them. ``rows``: (frame, track id) → the current row or None."""

    def __init__(self, message: str, rows: dict[tuple[int, int], Annotation | None]) -> None:
        super().__init__(message)
        self.rows = rows


class TrackConflict(Exception):
    """A track operation would put two boxes of one id into a frame. ``frames``: the frames where it would."""

    def __init__(self, message: str, frames: list[int]) -> None:
        super().__init__(message)
        self.frames = frames


@dataclass(frozen=True)
class ActionResult:
    """What one write did: its action id (0 = nothing to do) and the rows it touched, as they are now."""

    action: int
    rows: dict[tuple[int, int], Annotation | None]
    label: str = ""


@dataclass(frozen=True)
class TrackSummary:
    """Annotation progress of one track: rows (frames with a box), keyframes, rows with a head yaw, rows with joints,
    rows whose 8 joints are all labelled, and the first and last frame."""

    track_id: int
    frames: int
    keyframes: int
    heads: int
    skeletons: int
    complete_skeletons: int
    first_frame: int
    last_frame: int


def _row(record: tuple) -> Annotation:
    frame, track_id, x, y, w, h, yaw, joints, ignore, keyframe, source, version = record
    return Annotation(
        frame=frame, track_id=track_id, box=(x, y, w, h), head_yaw_deg=yaw,
        joints=None if joints is None else tuple((jx, jy, int(v)) for jx, jy, v in json.loads(joints)),
        ignore=bool(ignore), keyframe=bool(keyframe), source=source, version=version,
    )


def _record(annotation: Annotation) -> tuple:
    """A row as the values of :data:`_STORED_COLUMNS`."""
    joints, labelled = None, 0
    if annotation.joints is not None:
        joints = json.dumps([[float(x), float(y), int(v)] for x, y, v in annotation.joints])
        labelled = sum(1 for _, _, v in annotation.joints if v)
    return (annotation.frame, annotation.track_id, *annotation.box, annotation.head_yaw_deg, joints,
            int(annotation.ignore), int(annotation.keyframe), annotation.source, annotation.version, labelled)


def _content_json(annotation: Annotation | None) -> str | None:
    return None if annotation is None else json.dumps(annotation.content(), separators=(",", ":"))


def _from_content_json(frame: int, track_id: int, text: str | None) -> Annotation | None:
    return None if text is None else Annotation.from_content(frame, track_id, json.loads(text))


class AnnotationStore:
    """The annotations of one recording in a SQLite file; safe to share between threads (one lock per store).

    Opening a file made for another recording raises :class:`DettaError`. ``identity`` of None opens any store
    (read-only tools that do not have the recording at hand).
    """

    def __init__(self, path: str | os.PathLike, identity: RecordingIdentity | None) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise DettaError(f"{self.path}: is a folder, not an annotation database")
        if identity is None and not self.path.is_file():
            raise DettaError(f"{self.path}: no such annotation database")
        self._lock = threading.Lock()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        except (OSError, sqlite3.OperationalError) as error:
            raise DettaError(f"{self.path}: cannot open or create the annotation database ({error}); pass another --db") from None
        try:
            self._db.execute("PRAGMA busy_timeout = 10000")
            self._db.execute("PRAGMA journal_mode = WAL")
            self._db.execute("PRAGMA synchronous = FULL")
            with self._transaction() as db:
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        db.execute(statement)
                self._check_identity(db, identity)
        except sqlite3.DatabaseError as error:
            self._db.close()
            raise DettaError(f"{self.path}: not a usable annotation database ({error}); pass another --db") from None
        except DettaError:
            self._db.close()
            raise
        self.identity = identity or self._stored_identity()

    # -- plumbing -----------------------------------------------------------------------------------------------
    @contextlib.contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        """One write transaction, committed on success and rolled back on any exception."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    @contextlib.contextmanager
    def _reading(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            yield self._db

    def _check_identity(self, db: sqlite3.Connection, identity: RecordingIdentity | None) -> None:
        stored = dict(db.execute("SELECT key, value FROM meta").fetchall())
        if not stored:
            if identity is None:
                raise DettaError(f"{self.path}: not an annotation database (no recording recorded in it)")
            values = {**{k: str(v) for k, v in vars(identity).items()}, "schema_version": str(SCHEMA_VERSION)}
            db.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", values.items())
            return
        if stored.get("schema_version") != str(SCHEMA_VERSION):
            raise DettaError(f"{self.path}: annotation database schema {stored.get('schema_version')}, expected {SCHEMA_VERSION}")
        if identity is None:
            return
        mine = _identity_from_meta(stored)
        if not (mine.content_id and identity.content_id):
            mine, identity = replace(mine, content_id=""), replace(identity, content_id="")
        if replace(mine, name="") != replace(identity, name=""):
            raise DettaError(f"{self.path}: holds annotations of {mine.describe()}, not of {identity.describe()}; "
                             "pass another --db")

    def _stored_identity(self) -> RecordingIdentity:
        with self._reading() as db:
            stored = dict(db.execute("SELECT key, value FROM meta").fetchall())
        return _identity_from_meta(stored)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def __enter__(self) -> AnnotationStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- reading ------------------------------------------------------------------------------------------------
    def get(self, frame: int, track_id: int) -> Annotation | None:
        with self._reading() as db:
            return self._current(db, (frame, track_id))

    def frame(self, frame: int) -> list[Annotation]:
        """The rows of one frame, by track id."""
        return self.frames(frame, frame)

    def frames(self, first: int, last: int) -> list[Annotation]:
        """The rows of frames ``first..last`` (inclusive), by frame and track id."""
        with self._reading() as db:
            records = db.execute(f"SELECT {_COLUMNS} FROM annotations WHERE frame BETWEEN ? AND ? ORDER BY frame, track_id",
                                 (first, last)).fetchall()
        return [_row(r) for r in records]

    def track(self, track_id: int, first: int = 0, last: int | None = None) -> list[Annotation]:
        """The rows of one track in frames ``first..last`` (inclusive; all by default), by frame."""
        last = 2**62 if last is None else last
        with self._reading() as db:
            records = db.execute(
                f"SELECT {_COLUMNS} FROM annotations WHERE track_id = ? AND frame BETWEEN ? AND ? ORDER BY frame",
                (track_id, first, last),
            ).fetchall()
        return [_row(r) for r in records]

    def all(self) -> list[Annotation]:
        """Every row, by frame and track id."""
        with self._reading() as db:
            records = db.execute(f"SELECT {_COLUMNS} FROM annotations ORDER BY frame, track_id").fetchall()
        return [_row(r) for r in records]

    def tracks(self) -> list[TrackSummary]:
        """Progress per track, by track id."""
        with self._reading() as db:
            records = db.execute(
                "SELECT track_id, COUNT(*), SUM(keyframe), COUNT(head_yaw_deg), COUNT(joints), "
                f"SUM(joints_labelled = {len(JOINT_NAMES)}), MIN(frame), MAX(frame) "
                "FROM annotations GROUP BY track_id ORDER BY track_id"
            ).fetchall()
        return [TrackSummary(*(int(v) for v in record)) for record in records]

    def counts(self) -> dict[str, int]:
        """``rows``, ``frames`` (with at least one row), ``tracks``, ``keyframes``, ``heads``, ``skeletons``, and
        ``next_track_id`` (one more than the largest id in use)."""
        with self._reading() as db:
            rows, frames, tracks, keyframes, heads, skeletons, largest = db.execute(
                "SELECT COUNT(*), COUNT(DISTINCT frame), COUNT(DISTINCT track_id), COALESCE(SUM(keyframe), 0), "
                "COUNT(head_yaw_deg), COUNT(joints), MAX(track_id) FROM annotations"
            ).fetchone()
        return {"rows": rows, "frames": frames, "tracks": tracks, "keyframes": keyframes, "heads": heads,
                "skeletons": skeletons, "next_track_id": 0 if largest is None else largest + 1}

    def actions(self, limit: int = 50) -> list[dict]:
        """The latest actions, newest first: id, client, kind, label, created_ns, state, edits."""
        with self._reading() as db:
            records = db.execute(
                "SELECT a.id, a.client, a.kind, a.label, a.created_ns, a.state, "
                "(SELECT COUNT(*) FROM edits e WHERE e.action = a.id) FROM actions a ORDER BY a.id DESC LIMIT ?",
                (limit,),
            ).fetchall()
        names = ("id", "client", "kind", "label", "created_ns", "state", "edits")
        return [dict(zip(names, record)) for record in records]

    # -- writing: one row ---------------------------------------------------------------------------------------
    def put(self, annotation: Annotation, expected_version: int | None, client: str = "") -> Annotation:
        """Writes one row if its current version is ``expected_version`` (None = the row must not exist yet).
        Returns the stored row with its new version; raises :class:`VersionConflict` otherwise."""
        with self._transaction() as db:
            self._expect(db, [(annotation.key, expected_version)])
            action = self._new_action(db, client, "edit", f"edit track {annotation.track_id} in frame {annotation.frame}")
            return self._write(db, action, [(annotation.key, annotation)])[annotation.key]

    def delete(self, frame: int, track_id: int, expected_version: int, client: str = "") -> Annotation:
        """Deletes one row if it is at ``expected_version``; returns the deleted row; :class:`VersionConflict` otherwise."""
        key = (frame, track_id)
        with self._transaction() as db:
            current = self._expect(db, [(key, expected_version)])[key]
            action = self._new_action(db, client, "edit", f"delete track {track_id} in frame {frame}")
            self._write(db, action, [(key, None)])
            return current

    # -- writing: many rows, one action -------------------------------------------------------------------------
    def add(self, rows: list[Annotation], client: str, label: str) -> ActionResult:
        """Adds rows where their (frame, track id) has none yet (others are skipped); one undoable action."""
        with self._transaction() as db:
            existing = {key for key in ((r.frame, r.track_id) for r in rows) if self._current(db, key) is not None}
            fresh = {r.key: r for r in rows if r.key not in existing}
            if not fresh:
                return ActionResult(0, {}, label)
            action = self._new_action(db, client, "edit", label)
            return ActionResult(action, self._write(db, action, list(fresh.items())), label)

    def relabel(self, track_id: int, to_track_id: int, first: int, last: int, client: str = "") -> ActionResult:
        """Moves the rows of ``track_id`` in frames ``first..last`` to ``to_track_id``: changes an id (one frame or
        all), splits a track (from a frame on, to a new id) or merges two (all of one into the other). Raises
        :class:`TrackConflict` if ``to_track_id`` already has a box in any of those frames."""
        with self._transaction() as db:
            moving = [_row(r) for r in db.execute(
                f"SELECT {_COLUMNS} FROM annotations WHERE track_id = ? AND frame BETWEEN ? AND ? ORDER BY frame",
                (track_id, first, last))]
            frames = [r.frame for r in moving]
            taken = [f for (f,) in db.execute(
                "SELECT frame FROM annotations WHERE track_id = ? AND frame IN "
                "(SELECT frame FROM annotations WHERE track_id = ? AND frame BETWEEN ? AND ?) ORDER BY frame",
                (to_track_id, track_id, first, last))]
            if taken:
                shown = ", ".join(map(str, taken[:10])) + (" …" if len(taken) > 10 else "")
                raise TrackConflict(f"track {to_track_id} already has a box in frame(s) {shown}", taken)
            if not moving:
                return ActionResult(0, {})
            label = f"track {track_id} → {to_track_id} in frames {frames[0]}..{frames[-1]}"
            action = self._new_action(db, client, "edit", label)
            changes = [(r.key, None) for r in moving] + [((r.frame, to_track_id), replace(r, track_id=to_track_id)) for r in moving]
            return ActionResult(action, self._write(db, action, changes), label)

    def replace_rows(self, rows: list[Annotation], keep_keyframes: bool, client: str, label: str) -> ActionResult:
        """Writes rows whatever is there (skipping unchanged ones, and existing keyframes when ``keep_keyframes``);
        one undoable action. What interpolation uses."""
        with self._transaction() as db:
            changes = []
            for row in rows:
                current = self._current(db, row.key)
                if current is not None and ((keep_keyframes and current.keyframe) or current.content() == row.content()):
                    continue
                changes.append((row.key, row))
            if not changes:
                return ActionResult(0, {}, label)
            action = self._new_action(db, client, "edit", label)
            return ActionResult(action, self._write(db, action, changes), label)

    def delete_track(self, track_id: int, first: int, last: int, client: str = "") -> ActionResult:
        """Deletes the rows of one track in frames ``first..last``; one undoable action."""
        with self._transaction() as db:
            keys = [(f, track_id) for (f,) in db.execute(
                "SELECT frame FROM annotations WHERE track_id = ? AND frame BETWEEN ? AND ? ORDER BY frame", (track_id, first, last))]
            if not keys:
                return ActionResult(0, {})
            label = f"delete track {track_id} in frames {keys[0][0]}..{keys[-1][0]}"
            action = self._new_action(db, client, "edit", label)
            return ActionResult(action, self._write(db, action, [(key, None) for key in keys]), label)

    # -- undo / redo --------------------------------------------------------------------------------------------
    def undo(self, client: str = "") -> ActionResult:
        """Reverts ``client``'s latest action. Raises :class:`VersionConflict` if any of its rows is no longer as
        the action left it (the action stays done); returns action 0 when there is nothing to undo."""
        return self._step(client, "undo")

    def redo(self, client: str = "") -> ActionResult:
        """Re-applies the action ``client`` undid last. Raises :class:`VersionConflict` if any of its rows changed
        since the undo; returns action 0 when there is nothing to redo."""
        return self._step(client, "redo")

    def _step(self, client: str, kind: str) -> ActionResult:
        """Undo (restore each row's state before the action) or redo (restore its state after it)."""
        state, order = ("done", "DESC") if kind == "undo" else ("undone", "ASC")
        with self._transaction() as db:
            found = db.execute(f"SELECT id, label FROM actions WHERE client = ? AND kind = 'edit' AND state = ? "
                               f"ORDER BY id {order} LIMIT 1", (client, state)).fetchone()
            if found is None:
                return ActionResult(0, {})
            target, label = found
            before, after = {}, {}
            for frame, track_id, old, new in db.execute(
                    "SELECT frame, track_id, before, after FROM edits WHERE action = ? ORDER BY id", (target,)):
                before.setdefault((frame, track_id), old)
                after[(frame, track_id)] = new
            expected, restored = (after, before) if kind == "undo" else (before, after)
            changed = {}
            for key, text in expected.items():
                current = self._current(db, key)
                if (None if current is None else current.content()) != (None if text is None else json.loads(text)):
                    changed[key] = current
            if changed:
                frame, track_id = next(iter(changed))
                raise VersionConflict(f"cannot {kind} “{label}”: track {track_id} in frame {frame} was changed since", changed)
            action = self._new_action(db, client, kind, f"{kind} {label}", target)
            rows = self._write(db, action, [(key, _from_content_json(*key, text)) for key, text in restored.items()])
            db.execute("UPDATE actions SET state = ? WHERE id = ?", ("undone" if kind == "undo" else "done", target))
            return ActionResult(action, rows, f"{kind} {label}")

    # -- internals ----------------------------------------------------------------------------------------------
    @staticmethod
    def _current(db: sqlite3.Connection, key: tuple[int, int]) -> Annotation | None:
        record = db.execute(f"SELECT {_COLUMNS} FROM annotations WHERE frame = ? AND track_id = ?", key).fetchone()
        return None if record is None else _row(record)

    def _expect(self, db: sqlite3.Connection, expected: list[tuple[tuple[int, int], int | None]]) -> dict:
        """The current rows of ``expected`` keys, after checking each is at the expected version (None = absent)."""
        current = {key: self._current(db, key) for key, _ in expected}
        stale = {key: current[key] for key, version in expected
                 if (current[key].version if current[key] is not None else None) != version}
        if stale:
            (frame, track_id), row = next(iter(stale.items()))
            version = dict(expected)[(frame, track_id)]
            now = f"is at version {row.version}" if row is not None else "does not exist"
            wanted = "it not to exist" if version is None else f"version {version}"
            raise VersionConflict(f"track {track_id} in frame {frame} {now}; the request expected {wanted} "
                                  "(changed elsewhere: reload it)", stale)
        return current

    @staticmethod
    def _new_action(db: sqlite3.Connection, client: str, kind: str, label: str, target: int | None = None) -> int:
        if kind == "edit":
            db.execute("UPDATE actions SET state = 'dropped' WHERE client = ? AND kind = 'edit' AND state = 'undone'", (client,))
        cursor = db.execute("INSERT INTO actions (client, kind, label, created_ns, state, target) VALUES (?, ?, ?, ?, 'done', ?)",
                            (client, kind, label, time.time_ns(), target))
        return int(cursor.lastrowid)

    def _write(self, db: sqlite3.Connection, action: int, changes: list[tuple[tuple[int, int], Annotation | None]]) -> dict:
        """Applies (key, new row or None) changes in order, logging each as an edit whose id is the row's new
        version. Returns each touched key's final row (None = deleted)."""
        (largest,) = db.execute("SELECT COALESCE(MAX(id), 0) FROM edits").fetchone()
        edits, final = [], {}
        for version, (key, new) in enumerate(changes, largest + 1):
            before = final[key] if key in final else self._current(db, key)
            stored = None if new is None else replace(new, frame=key[0], track_id=key[1], version=version)
            edits.append((version, action, key[0], key[1], _content_json(before), _content_json(stored)))
            final[key] = stored
        deletions = [key for key, row in final.items() if row is None]
        upserts = [_record(row) for row in final.values() if row is not None]
        db.executemany("DELETE FROM annotations WHERE frame = ? AND track_id = ?", deletions)
        db.executemany(f"INSERT OR REPLACE INTO annotations ({_STORED_COLUMNS}) VALUES ({', '.join('?' * 13)})", upserts)
        db.executemany("INSERT INTO edits (id, action, frame, track_id, before, after) VALUES (?, ?, ?, ?, ?, ?)", edits)
        return final
