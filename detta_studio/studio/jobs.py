"""Pipeline runs started from the studio: queued, run one at a time on a worker thread, observable, cancellable.

A run is :func:`~detta_studio.pipeline.run_pipeline` on a recording of the folder with the project's results sink
(the results MCAP appears beside the recording only when complete, with its stats in ``detta.stats``) and one
more sink that counts frames and stops the run when it is cancelled (the results sink then discards its file).
"""

from __future__ import annotations

import itertools
import queue
import threading
import time
import traceback
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from detta_studio.analyze import DEFAULT_SKELETON_MODULE
from detta_studio.errors import DettaError


@dataclass(frozen=True)
class RunOptions:
    """What the studio's run form sets: stage names as the ``detta run`` flags take them, one stride for both
    modules, the filter kind, and ``max_frames`` (0 = every frame)."""

    detector: str = "hog"
    tracker: str = "online"
    head: str = "biternion"
    skeleton: str = DEFAULT_SKELETON_MODULE
    stride: int = 1
    filter: str = "gh"
    max_frames: int = 0

    def pipeline_config(self):
        """The :class:`~detta_studio.pipeline.PipelineConfig` of these options; DettaError naming an unknown stage
        name or a bad value (checked against the registries, before anything is loaded)."""
        from detta_studio.analyze import HEAD_MODULES, SKELETON_MODULES
        from detta_studio.detect import DETECTORS
        from detta_studio.filters import FilterConfig
        from detta_studio.pipeline import GROUND_TRUTH_TRACKER, NO_MODULE, PipelineConfig, ScheduleConfig
        from detta_studio.track import TRACKERS

        known = {"tracker": [*TRACKERS, GROUND_TRUTH_TRACKER], "head": [*HEAD_MODULES, NO_MODULE],
                 "skeleton": [*SKELETON_MODULES, NO_MODULE]}
        for name, choices in known.items():
            if getattr(self, name) not in choices:
                raise DettaError(f"{name} {getattr(self, name)!r}: choose from {', '.join(choices)}")
        unknown = [d for d in self.detector.split(",") if d.strip() not in DETECTORS]
        if unknown:
            raise DettaError(f"detector {', '.join(unknown)!r}: choose from {', '.join(DETECTORS)}")
        try:
            schedule = ScheduleConfig(head_stride=self.stride, skeleton_stride=self.stride)
            filter_config = FilterConfig(kind=self.filter)
        except ValueError as error:
            raise DettaError(str(error)) from None
        return PipelineConfig(detector=self.detector, tracker=self.tracker, head=self.head, skeleton=self.skeleton,
                              filter=filter_config, schedule=schedule)


class RunCancelled(Exception):
    """Raised inside a run's frame loop when the run was cancelled."""


@dataclass
class PipelineRun:
    """One run: ``state`` is queued → running → done | failed | cancelled; ``frames_done`` of ``frames_total``."""

    id: int
    recording_path: Path
    results: str
    options: RunOptions
    state: str = "queued"
    frames_done: int = 0
    frames_total: int = 0
    error: str | None = None
    started_at: float | None = None
    finished_at: float | None = None
    cancel: threading.Event = field(default_factory=threading.Event, repr=False)

    @property
    def recording(self) -> str:
        return self.recording_path.name

    def to_json(self) -> dict:
        elapsed = None
        if self.started_at is not None:
            elapsed = (self.finished_at or time.time()) - self.started_at
        return {"id": self.id, "recording": self.recording, "results": self.results, "options": vars(self.options),
                "state": self.state, "frames_done": self.frames_done, "frames_total": self.frames_total,
                "error": self.error, "elapsed_s": elapsed}


class _CountFrames:
    """A sink that counts the frames of a run and stops it once cancelled."""

    def __init__(self, run: PipelineRun) -> None:
        self.run = run

    def write(self, result) -> None:
        self.run.frames_done += 1
        if self.run.cancel.is_set():
            raise RunCancelled


def results_name(recording: Path, taken: set[str] = frozenset(), now: datetime | None = None) -> str:
    """A new results file name beside ``recording``: ``NAME.run-YYYYMMDD-HHMMSS.mcap`` (UTC; -2, -3… when that
    file exists or is in ``taken``, the names of runs not written yet)."""
    stamp = (now or datetime.now(timezone.utc)).strftime("%Y%m%d-%H%M%S")
    name, copy = f"{recording.stem}.run-{stamp}.mcap", 2
    while name in taken or (recording.parent / name).exists():
        name, copy = f"{recording.stem}.run-{stamp}-{copy}.mcap", copy + 1
    return name


class RunQueue:
    """Runs :class:`PipelineRun` s in submission order on one worker thread (the machine's cores go to the run)."""

    def __init__(self) -> None:
        self._runs: dict[int, PipelineRun] = {}
        self._ids = itertools.count(1)
        self._pending: queue.Queue[PipelineRun | None] = queue.Queue()
        self._lock = threading.Lock()
        self._worker = threading.Thread(target=self._work, name="studio-runs", daemon=True)
        self._worker.start()

    def submit(self, recording: Path, options: RunOptions) -> PipelineRun:
        """Queues a run of ``options`` on ``recording``; checks the options first (DettaError)."""
        options.pipeline_config()
        with self._lock:
            taken = {run.results for run in self._runs.values() if run.state in ("queued", "running")}
            run = PipelineRun(next(self._ids), recording, results_name(recording, taken), options)
            self._runs[run.id] = run
        self._pending.put(run)
        return run

    def get(self, run_id: int) -> PipelineRun:
        if run_id not in self._runs:
            raise DettaError(f"run {run_id}: no such run")
        return self._runs[run_id]

    def all(self) -> list[PipelineRun]:
        return list(self._runs.values())

    def cancel(self, run_id: int) -> PipelineRun:
        """Asks a queued or running run to stop; a queued one never starts."""
        run = self.get(run_id)
        run.cancel.set()
        return run

    def close(self, timeout_s: float = 30.0) -> None:
        """Cancels every run and waits for the worker to end (closing twice is harmless)."""
        for run in self._runs.values():
            run.cancel.set()
        if self._worker.is_alive():
            self._pending.put(None)
            self._worker.join(timeout_s)

    def _work(self) -> None:
        while (run := self._pending.get()) is not None:
            if run.cancel.is_set():
                run.state, run.finished_at = "cancelled", time.time()
                continue
            run.state, run.started_at = "running", time.time()
            try:
                self._execute(run)
                run.state = "done"
            except RunCancelled:
                run.state = "cancelled"
            except DettaError as error:
                run.state, run.error = "failed", str(error)
            except Exception as error:  # a bug in a stage: the studio stays up and shows it
                run.state, run.error = "failed", f"{type(error).__name__}: {error}"
                traceback.print_exc()
            run.finished_at = time.time()

    @staticmethod
    def _execute(run: PipelineRun) -> None:
        from detta_studio.pipeline import run_pipeline
        from detta_studio.recording.reader import Recording
        from detta_studio.recording.results import McapResultsSink

        config = run.options.pipeline_config()
        recording_path = run.recording_path
        with Recording(recording_path) as recording:
            stop = len(recording) if run.options.max_frames <= 0 else min(run.options.max_frames, len(recording))
            run.frames_total = stop
            with McapResultsSink(recording_path.parent / run.results, recording, config.to_json()) as sink:
                stats = run_pipeline(recording, config, [sink, _CountFrames(run)], progress=False, frames=(0, stop))
                sink.write_stats(stats.to_json(config, recording_path.name))
