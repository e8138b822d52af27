"""One recording of a batch: the pipeline, optional evaluation against ground truth, and its two outputs.

Outputs, in ``OUT/<name>/``:

* ``results.mcap`` — the results MCAP of ``detta run`` (written to a temporary name and renamed when complete);
* ``stats.json`` — ``detta run``'s stats JSON (timing, config) plus ``"evaluation"`` and ``"batch"``; written
  atomically, and last. It is the completion mark.

**Valid outputs** (what ``--resume`` skips): ``stats.json`` reads as JSON of this :data:`FORMAT`, its ``batch``
record names the same pipeline configuration and evaluation setting, the input's size and modification time are
unchanged, and ``results.mcap`` has the size and SHA-256 the record gives. A run first removes any earlier
``stats.json``, then the other outputs and temporary leftovers (of a worker that died), so that at every moment a
``stats.json`` describes exactly the ``results.mcap`` beside it.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path

from detta_studio.errors import DettaError

RESULTS_FILE = "results.mcap"
STATS_FILE = "stats.json"
FORMAT = 2
"""Version of the ``batch`` record in ``stats.json``; outputs of another version are not valid for ``--resume``."""


@dataclass(frozen=True)
class RecordingJob:
    """What one task does: run ``config`` on the recording at ``path`` into the folder ``out``; ``evaluate``:
    score against the recording's ground truth (MOT when tracking, PCO and PCKh of the filtered attributes)."""

    name: str
    path: str
    config: object  # PipelineConfig (imported lazily: this module is imported by the CLI)
    out: str
    evaluate: bool = False


class TracksCollector:
    """A sink that keeps each frame's tracks (by 0-based frame index), for the MOT scores."""

    def __init__(self) -> None:
        self.tracks: dict = {}

    def write(self, result) -> None:
        self.tracks[result.frame.index] = result.tracks


def _sha256(path: Path) -> str:
    with open(path, "rb") as stream:
        return hashlib.file_digest(stream, "sha256").hexdigest()


def _source_record(path: str) -> dict:
    try:
        status = os.stat(path)
    except OSError as error:
        raise DettaError(f"{path}: cannot read ({error.strerror})") from None
    return {"path": str(path), "size": status.st_size, "mtime_ns": status.st_mtime_ns}


def _unchanged(recorded: dict, current: dict) -> bool:
    """The same input file content, by size and modification time (the path may be spelt differently)."""
    return (recorded["size"], recorded["mtime_ns"]) == (current["size"], current["mtime_ns"])


def partial_outputs(folder: Path) -> list[Path]:
    """Temporary files left in a recording's output folder by an attempt that did not finish (the atomic writers
    of :mod:`detta_studio.files` and the MCAP writer name them ``<file>.tmp-<pid>``)."""
    return sorted(folder.glob("*.tmp-*")) if folder.is_dir() else []


def remove_outputs(folder: Path) -> None:
    """Removes a recording's outputs, completion mark first, and any temporary leftovers."""
    for path in (folder / STATS_FILE, folder / RESULTS_FILE, *partial_outputs(folder)):
        path.unlink(missing_ok=True)


def finished_outputs(job: RecordingJob) -> dict | None:
    """The stored ``stats.json`` when the outputs in ``job.out`` are complete and valid for ``job`` (see the module
    docstring), else None."""
    folder = Path(job.out)
    try:
        stats = json.loads((folder / STATS_FILE).read_text())
        record = stats["batch"]
        results = folder / RESULTS_FILE
        valid = (record["format"] == FORMAT and record["config"] == job.config.to_json() and record["evaluate"] == job.evaluate
                 and _unchanged(record["source"], _source_record(job.path)) and results.stat().st_size == record["results"]["size"]
                 and _sha256(results) == record["results"]["sha256"])
    except (OSError, ValueError, KeyError, TypeError, DettaError):
        return None
    return stats if valid else None


def _evaluation(truth: dict, tracks: TracksCollector | None, quality, frames: int) -> dict:
    """The evaluation record: MOT summary and TrackEval's raw counts (for combining), attribute results and the
    accumulators' states (for pooling)."""
    from detta_studio.evaluate import mot

    if not truth:
        return {"ground_truth": False, "mot": None, "attributes": None}
    record: dict = {"ground_truth": True, "mot": None}
    if tracks is not None:
        scored = mot.evaluate_sequence(truth, tracks.tracks, frames)
        record["mot"] = {**mot.strip_raw(scored), "raw": mot.raw_to_json(scored["raw"])}
    record["attributes"] = {
        **quality.result(),
        "state": {"skeleton": {name: a.state() for name, a in quality.skeleton.items()},
                  "head": {name: a.state() for name, a in quality.head.items()}},
    }
    return record


def run_recording(job: RecordingJob, resume: bool = False) -> dict:
    """Runs one recording (or, with ``resume``, returns its valid earlier outputs' stats with ``"skipped": True``).
    Returns the ``stats.json`` content; its ``batch.usage`` gives the run's wall time and this process's CPU time
    (user + system, every thread) in seconds, from the start to just before ``stats.json`` is written. Raises
    DettaError for a missing or unreadable recording."""
    from detta_studio.evaluate.quality import AttributeQualitySink
    from detta_studio.files import write_json
    from detta_studio.pipeline import GROUND_TRUTH_TRACKER, run_pipeline
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import McapResultsSink

    if resume:
        stored = finished_outputs(job)
        if stored is not None:
            return {**stored, "skipped": True}
    started_s, started_cpu = time.perf_counter(), os.times()
    folder = Path(job.out)
    folder.mkdir(parents=True, exist_ok=True)
    remove_outputs(folder)
    source = _source_record(job.path)
    config = job.config
    tracks = quality = None
    sinks = []
    if job.evaluate:
        quality = AttributeQualitySink()
        sinks.append(quality)
        if config.tracker != GROUND_TRUTH_TRACKER:  # ground-truth tracks would score themselves
            tracks = TracksCollector()
            sinks.append(tracks)
    results = folder / RESULTS_FILE
    with Recording(job.path) as recording:
        with McapResultsSink(results, recording, config.to_json()) as sink:
            stats = run_pipeline(recording, config, [sink, *sinks], progress=False)
        truth = recording.ground_truth() if job.evaluate else {}
        frames = len(recording)
    report = stats.to_json(config, job.path)
    if job.evaluate:
        report["evaluation"] = _evaluation(truth, tracks, quality, frames)
    report["batch"] = {
        "format": FORMAT,
        "name": job.name,
        "config": config.to_json(),
        "evaluate": job.evaluate,
        "source": source,
        "results": {"file": RESULTS_FILE, "size": results.stat().st_size, "sha256": _sha256(results)},
        "worker": {"host": socket.gethostname(), "pid": os.getpid()},
    }
    ended_cpu = os.times()
    report["batch"]["usage"] = {"wall_s": time.perf_counter() - started_s,
                                "cpu_s": ended_cpu.user - started_cpu.user + ended_cpu.system - started_cpu.system}
    write_json(folder / STATS_FILE, report)
    return {**report, "skipped": False}
