"""MOTChallenge text files: ``seqinfo.ini``, ``det/det.txt``, ``gt/gt.txt`` and tracker results.

Rows are ``frame, id, left, top, width, height, conf, x, y, z`` with 1-based frames and pixel boxes. In ground
truth, ``conf`` 1 marks a counted box and 0 one to ignore; MOT16+ files add a class column (8th) and a visibility
column (9th), which are used when present. Frames here are returned 0-based (``frame - 1``).
"""

from __future__ import annotations

import configparser
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.files import atomic_output
from detta_studio.types import Detections, GroundTruth, Tracks, TrackState


MAX_FPS = 10_000.0
"""Highest frame rate accepted from a file or flag (frames/s): beyond it frame times collapse onto each other."""
MAX_ID = 2**31 - 1
"""Largest track id (absolute value) a MOTChallenge row may carry."""
MAX_BOX_PX = 1e6
"""Largest box coordinate or size (absolute value, px) a MOTChallenge row may carry."""


@dataclass(frozen=True)
class SequenceInfo:
    """The ``[Sequence]`` section of a MOTChallenge ``seqinfo.ini``."""

    name: str
    fps: float
    length: int
    width: int
    height: int
    image_dir: str = "img1"


def read_seqinfo(path: str | os.PathLike) -> SequenceInfo:
    """Parses ``seqinfo.ini``; raises DettaError naming the file and the missing or bad field."""
    parser = configparser.ConfigParser()
    try:
        parser.read_string(Path(path).read_text())
        section = parser["Sequence"]
        info = SequenceInfo(
            name=section.get("name", Path(path).parent.name),
            fps=float(section["frameRate"]),
            length=int(section["seqLength"]),
            width=int(section["imWidth"]),
            height=int(section["imHeight"]),
            image_dir=section.get("imDir", "img1"),
        )
    except (OSError, configparser.Error) as error:
        raise DettaError(f"{path}: cannot read seqinfo ({error})") from None
    except KeyError as error:
        raise DettaError(f"{path}: missing field {error.args[0]}") from None
    except ValueError as error:
        raise DettaError(f"{path}: bad value ({error})") from None
    if not (math.isfinite(info.fps) and 0 < info.fps <= MAX_FPS):
        raise DettaError(f"{path}: frameRate {info.fps:g}: expected a frame rate in (0, {MAX_FPS:g}] frames/s")
    for name, value in (("seqLength", info.length), ("imWidth", info.width), ("imHeight", info.height)):
        if value < 1:
            raise DettaError(f"{path}: {name} {value}: expected a positive integer")
    return info


def read_mot_rows(path: str | os.PathLike) -> np.ndarray:
    """Reads a MOTChallenge file into an (N, C) float64 array, C >= 7 (CRLF or LF line endings, blank lines skipped).

    A row that is not numbers, has fewer than 7 columns, a frame that is not a positive integer, an id that is
    not an integer within :data:`MAX_ID`, a non-finite box, a box value beyond :data:`MAX_BOX_PX` or a box of zero
    or negative size raises DettaError naming the file and line.
    """
    rows: list[list[float]] = []
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise DettaError(f"{path}: cannot read ({error})") from None
    width = None
    for number, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        fields = line.replace(" ", "").split(",")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise DettaError(f"{path}:{number}: not a comma-separated row of numbers: {line[:80]!r}") from None
        if len(values) < 7:
            raise DettaError(f"{path}:{number}: expected at least 7 columns (frame,id,left,top,width,height,conf), got {len(values)}")
        if not all(np.isfinite(values[:6])):
            raise DettaError(f"{path}:{number}: non-finite frame, id or box")
        if values[0] < 1 or values[0] != int(values[0]) or values[0] > MAX_ID:
            raise DettaError(f"{path}:{number}: frame {values[0]:g} is not a positive integer (up to {MAX_ID})")
        if values[1] != int(values[1]) or abs(values[1]) > MAX_ID:
            raise DettaError(f"{path}:{number}: id {values[1]:g} is not an integer in -{MAX_ID}..{MAX_ID}")
        if max(abs(v) for v in values[2:6]) > MAX_BOX_PX:
            raise DettaError(f"{path}:{number}: box {', '.join(f'{v:g}' for v in values[2:6])} has a value beyond ±{MAX_BOX_PX:g} px")
        if values[4] <= 0 or values[5] <= 0:
            raise DettaError(f"{path}:{number}: box of zero or negative size ({values[4]:g} x {values[5]:g})")
        width = len(values) if width is None else min(width, len(values))
        rows.append(values)
    if not rows:
        return np.zeros((0, 10))
    return np.array([r[:width] for r in rows], dtype=np.float64)


def read_detections(path: str | os.PathLike, source: str = "public") -> dict[int, Detections]:
    """``det.txt`` → detections by 0-based frame."""
    rows = read_mot_rows(path)
    frames = rows[:, 0].astype(np.int64) - 1
    return {int(f): Detections(rows[frames == f, 2:6], rows[frames == f, 6], source) for f in np.unique(frames)}


def read_ground_truth(path: str | os.PathLike) -> dict[int, GroundTruth]:
    """``gt.txt`` → ground truth by 0-based frame. ``conf == 0`` rows are kept with ``ignore=True``; in MOT16+
    files, rows whose class (8th column) is not a pedestrian (1) are ignored too. Columns 8–9 of MOT15 files with
    world coordinates (not -1) become ``ground_xy`` (metres, as the file gives them)."""
    rows, frames, ids = _rows_with_unique_ids(path)
    ignore = rows[:, 6] == 0
    visibility = np.ones(len(rows))
    is_mot16 = rows.shape[1] >= 9 and np.all(np.isin(rows[:, 7], np.arange(1, 13))) and np.all(rows[:, 8] >= 0) and np.all(rows[:, 8] <= 1)
    if is_mot16:
        ignore |= rows[:, 7] != 1
        visibility = rows[:, 8].copy()
    has_world = rows.shape[1] >= 9 and not is_mot16 and np.any(rows[:, 7] != -1)
    truth = {}
    for frame in np.unique(frames):
        selected = frames == frame
        n = int(selected.sum())
        tracks = Tracks(
            ids=ids[selected],
            boxes=rows[selected, 2:6],
            age=np.zeros(n, np.int64),
            state=np.full(n, TrackState.CONFIRMED, np.int8),
            ground_xy=rows[selected, 7:9] if has_world else None,
        )
        truth[int(frame)] = GroundTruth(tracks, visibility[selected], ignore[selected])
    return truth


def _rows_with_unique_ids(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows of a ``gt.txt`` / results file with their 0-based frames and ids; DettaError naming the file when
    an id appears twice in one frame."""
    rows = read_mot_rows(path)
    frames = rows[:, 0].astype(np.int64) - 1
    ids = rows[:, 1].astype(np.int64)
    unique, counts = np.unique(np.stack([frames, ids], axis=1), axis=0, return_counts=True)
    if np.any(counts > 1):
        frame, track_id = (int(v) for v in unique[np.argmax(counts > 1)])
        raise DettaError(f"{path}: id {track_id} appears twice in frame {frame + 1}")
    return rows, frames, ids


def write_tracks(path: str | os.PathLike, tracks_by_frame: dict[int, Tracks]) -> None:
    """Writes tracker results in MOTChallenge format (``frame,id,left,top,width,height,1,-1,-1,-1``, 1-based frames)."""
    lines = []
    for frame in sorted(tracks_by_frame):
        tracks = tracks_by_frame[frame]
        for track_id, (x, y, w, h) in zip(tracks.ids, tracks.boxes):
            lines.append(f"{frame + 1},{track_id},{x:.2f},{y:.2f},{w:.2f},{h:.2f},1,-1,-1,-1\n")
    with atomic_output(path) as temporary:
        temporary.write_text("".join(lines))


@dataclass(frozen=True)
class Sequence:
    """One MOTChallenge sequence folder: its info, public detections and (where found) ground truth, 0-based frames."""

    folder: Path
    info: SequenceInfo
    detections: dict[int, Detections]
    ground_truth: dict[int, GroundTruth] | None


def read_sequence(folder: str | os.PathLike, gt_root: str | os.PathLike | None = None) -> Sequence:
    """Reads ``folder/seqinfo.ini``, ``folder/det/det.txt`` and the ground truth ``gt/gt.txt`` from ``folder`` or,
    when given, from ``gt_root/<sequence folder name>/gt/gt.txt`` (a tree of the same layout)."""
    folder = Path(folder)
    info = read_seqinfo(folder / "seqinfo.ini")
    det_path = folder / "det" / "det.txt"
    if not det_path.is_file():
        raise DettaError(f"{folder}: no det/det.txt")
    gt_path = (Path(gt_root) / folder.name if gt_root else folder) / "gt" / "gt.txt"
    truth = read_ground_truth(gt_path) if gt_path.is_file() else None
    return Sequence(folder, info, read_detections(det_path), truth)


def find_sequences(root: str | os.PathLike, names: list[str] | None = None) -> list[Path]:
    """Sequence folders (those holding a ``seqinfo.ini``) directly under ``root``, sorted by name; ``names`` selects
    some (DettaError for a name that is not there)."""
    root = Path(root)
    if (root / "seqinfo.ini").is_file():
        folders = [root]
    elif root.is_dir():
        folders = sorted(p for p in root.iterdir() if (p / "seqinfo.ini").is_file())
    else:
        raise DettaError(f"{root}: no such folder")
    if names:
        by_name = {p.name: p for p in folders}
        missing = [n for n in names if n not in by_name]
        if missing:
            raise DettaError(f"{root}: no sequence {', '.join(missing)} (have: {', '.join(by_name) or 'none'})")
        folders = [by_name[n] for n in names]
    if not folders:
        raise DettaError(f"{root}: no MOTChallenge sequence folders (with seqinfo.ini)")
    return folders


def read_tracks(path: str | os.PathLike) -> dict[int, Tracks]:
    """Tracker results in MOTChallenge format → tracks by 0-based frame (ids from the 2nd column)."""
    rows, frames, ids = _rows_with_unique_ids(path)
    result = {}
    for frame in np.unique(frames):
        selected = frames == frame
        n = int(selected.sum())
        result[int(frame)] = Tracks(ids[selected], rows[selected, 2:6], np.zeros(n, np.int64), np.full(n, TrackState.CONFIRMED, np.int8))
    return result
