"""The recordings of one folder, as the studio lists them: every ``*.mcap`` that is a recording (not a results
file), with frames, duration, size, channels, annotation progress and the results files computed on it.

:class:`Catalog` rescans the folder on every :meth:`Catalog.scan` (files dropped in appear at once) and reads each
file's summary only when its size or modification time changed. Files are named by their name inside the folder;
:meth:`Catalog.recording_path` / :meth:`Catalog.results_path` resolve a name only if the last scan listed it, so no
request parameter is ever used as a path.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from annotator.store import AnnotationStore, default_db_path
from detta_studio.errors import DettaError
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import METADATA_RESULTS

THUMBNAIL_WIDTH_PX = 240


@dataclass(frozen=True)
class FileSummary:
    """What the summary of one MCAP file says. ``identity``: (frames, first ns, last ns) of a recording, or of the
    recording a results file was computed on (``source``), to pair the two."""

    name: str
    size_bytes: int
    frames: int
    duration_s: float
    fps: float
    width: int
    height: int
    channels: dict[str, bool]
    identity: tuple[str, str, str]
    is_results: bool
    config: dict | None = None
    error: str | None = None


def _summarise(path: Path) -> FileSummary:
    """Reads one file's summary (no image is decoded); unreadable files get ``error`` set."""
    size = path.stat().st_size
    try:
        with Recording(path) as recording:
            info = recording.info
            is_results = METADATA_RESULTS in recording.metadata
            topics = set(recording.topics)
            if is_results:
                source = recording.metadata[METADATA_RESULTS]
                identity = (source.get("source_frames", ""), source.get("source_start_ns", ""), source.get("source_end_ns", ""))
                config = json.loads(recording.metadata.get(channels.METADATA_CONFIG, {}).get("json", "{}"))
            else:
                identity = (str(info.frame_count), str(info.start_ns), str(info.end_ns))
                config = None
            present = {
                "depth": info.depth_topic is not None,
                "calibration": info.calibration_topic is not None,
                "ground_plane": recording.ground_plane is not None,
                "ground_truth": channels.GT_TRACKS in topics,
                "public_detections": channels.PUBLIC_DETECTIONS in topics,
            }
            return FileSummary(path.name, size, info.frame_count, info.duration_s, info.fps, info.width, info.height,
                               present, identity, is_results, config)
    except DettaError as error:
        return FileSummary(path.name, size, 0, 0.0, 0.0, 0, 0, {}, ("", "", ""), False, error=str(error))


def annotation_progress(recording: Path) -> dict | None:
    """Counts of the annotation database beside ``recording`` (the annotator's store), None if there is none."""
    db = default_db_path(recording)
    if not db.is_file():
        return None
    try:
        with AnnotationStore(db, None) as store:
            counts = store.counts()
            tracks = store.tracks()
    except DettaError as error:
        return {"error": str(error)}
    return {"file": db.name, "rows": counts["rows"], "frames": counts["frames"], "tracks": len(tracks),
            "keyframes": counts["keyframes"], "heads": counts["heads"], "skeletons": counts["skeletons"]}


class Catalog:
    """The recordings and results files of ``folder`` (not its subfolders)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise DettaError(f"{self.folder}: no such folder")
        self._lock = threading.Lock()
        self._cache: dict[str, tuple[tuple[int, int], FileSummary]] = {}
        self._progress: dict[str, tuple[tuple, dict | None]] = {}
        self._recordings: dict[str, FileSummary] = {}
        self._results: dict[str, FileSummary] = {}

    def _summary(self, path: Path) -> FileSummary:
        stat = path.stat()
        key = (stat.st_size, stat.st_mtime_ns)
        cached = self._cache.get(path.name)
        if cached is None or cached[0] != key:
            cached = (key, _summarise(path))
            self._cache[path.name] = cached
        return cached[1]

    def _annotation_progress(self, recording: Path) -> dict | None:
        """:func:`annotation_progress`, read again only when the database (or its write-ahead log) changed: opening
        the store takes its write lock briefly, which the annotation tool should not meet every scan."""
        db = default_db_path(recording)
        key = tuple((f.stat().st_size, f.stat().st_mtime_ns) if f.is_file() else None
                    for f in (db, db.with_name(db.name + "-wal")))
        cached = self._progress.get(recording.name)
        if cached is None or cached[0] != key:
            cached = (key, annotation_progress(recording))
            self._progress[recording.name] = cached
        return cached[1]

    def scan(self) -> list[dict]:
        """Every recording of the folder, by name: its summary, annotation progress and results files (JSON types)."""
        with self._lock:
            summaries = []
            for path in sorted(self.folder.glob("*.mcap")):
                try:
                    summaries.append(self._summary(path))
                except FileNotFoundError:  # removed while scanning
                    continue
            self._cache = {name: value for name, value in self._cache.items() if (self.folder / name).is_file()}
            self._recordings = {s.name: s for s in summaries if not s.is_results}
            self._results = {s.name: s for s in summaries if s.is_results}
            listing = []
            for recording in self._recordings.values():
                results = [r for r in self._results.values() if r.identity == recording.identity and not recording.error]
                listing.append({
                    "name": recording.name, "size_bytes": recording.size_bytes, "frames": recording.frames,
                    "duration_s": recording.duration_s, "fps": recording.fps, "width": recording.width,
                    "height": recording.height, "channels": recording.channels, "error": recording.error,
                    "annotations": self._annotation_progress(self.folder / recording.name),
                    "results": [{"name": r.name, "size_bytes": r.size_bytes, "config": r.config} for r in results],
                })
            return listing

    def recording_path(self, name: str) -> Path:
        """The path of recording ``name`` of the last scan; DettaError for any other name."""
        if name not in self._recordings:
            self.scan()
        if name not in self._recordings or self._recordings[name].error:
            raise DettaError(f"{name}: not a recording of {self.folder}")
        return self.folder / name

    def results_path(self, name: str) -> Path:
        """The path of results file ``name`` of the last scan; DettaError for any other name."""
        if name not in self._results:
            self.scan()
        if name not in self._results:
            raise DettaError(f"{name}: not a results file of {self.folder}")
        return self.folder / name

    def results_of(self, name: str) -> str:
        """The recording a results file was computed on (its name), DettaError if none of the folder matches."""
        identity = self._results[name].identity if name in self._results else None
        for recording in self._recordings.values():
            if recording.identity == identity:
                return recording.name
        raise DettaError(f"{name}: its recording is not in {self.folder}")


def thumbnail_jpeg(recording: Path, width: int = THUMBNAIL_WIDTH_PX) -> bytes:
    """The recording's first frame, ``width`` px wide, as JPEG bytes."""
    with Recording(recording, depth_topic="") as opened:
        rgb = opened.frame(0).rgb
    height = max(1, round(rgb.shape[0] * width / rgb.shape[1]))
    small = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".jpg", np.ascontiguousarray(small[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 80])
    if not ok:
        raise DettaError(f"{recording}: cannot encode a thumbnail")
    return encoded.tobytes()
