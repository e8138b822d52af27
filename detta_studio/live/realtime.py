"""Real-time runs: frames at the source's clock, a short queue, and each frame's results out within a budget.

:func:`run_realtime` runs the ordinary pipeline (:func:`~detta_studio.pipeline.run_pipeline`) on a
:class:`~detta_studio.live.sources.FrameSource` with three things added:

* a **reader thread** takes the frames at the source's own clock — a recording or video file is replayed at its
  recorded rate (frame k is released at ``start + (t_k − t_0)``), a live source delivers as frames come — into a
  :class:`FrameQueue` that never holds more than ``queue_frames`` frames: when the pipeline falls behind, the oldest
  waiting frame is dropped and counted;
* the **deadline scheduler** (:class:`~detta_studio.live.deadline.DeadlinePlanner`) chooses each frame's analyses so
  that its results leave within ``budget_ms`` of the frame's arrival (default: one frame period);
* a **latency sink**, the last sink, stamps when each frame's results have left every other sink.

Before the clock starts, every stage runs a few times on the first frame (:func:`warm_up`: compilation, first-call
set-up), the garbage collector's survivors are frozen (``gc.freeze``: the models, the recording's index and its
ground truth are never scanned again, so a full collection during the run takes milliseconds, not a frame or more),
and the reader thread, the source's clock, starts only when the pipeline, set up, asks for its first frame.
Ctrl-C (SIGINT) or SIGTERM stops the run after the frame in progress: the outputs are closed normally (a valid
results MCAP up to the last frame); a second Ctrl-C interrupts at once. A live source that stalls
(``stall_timeout_s`` without a frame) or disconnects ends the run the same way, with one line saying so.
"""

from __future__ import annotations

import gc
import itertools
import signal
import threading
import time
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.live.deadline import DeadlinePlanner
from detta_studio.live.sources import DEFAULT_STALL_TIMEOUT_S, SourceEnded, describe
from detta_studio.types import Frame, FrameResult

END_OF_SOURCE = "end of source"

DEFAULT_QUEUE_FRAMES = 2
"""Frames the queue between the source and the pipeline holds at most."""


@dataclass(frozen=True)
class RealtimeConfig:
    """``budget_ms``: time from a frame's arrival until its results have left (None = one frame period of the
    source); ``queue_frames``: frames waiting at most; ``stall_timeout_s``: a source silent this long has stalled."""

    budget_ms: float | None = None
    queue_frames: int = DEFAULT_QUEUE_FRAMES
    stall_timeout_s: float = DEFAULT_STALL_TIMEOUT_S

    def __post_init__(self) -> None:
        if self.budget_ms is not None and self.budget_ms <= 0:
            raise ValueError("the budget must be > 0 ms")
        if self.queue_frames < 1:
            raise ValueError("the queue must hold at least 1 frame")
        if self.stall_timeout_s <= 0:
            raise ValueError("the stall timeout must be > 0 s")


class FrameQueue:
    """A bounded FIFO of (frame, arrival time) between the reader thread and the pipeline. :meth:`put` drops the
    oldest waiting frame when full (``dropped`` counts them); :meth:`finish` ends the stream, with the line that
    says why when it did not end normally (``error`` for bad input)."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._items: deque = deque()
        self._condition = threading.Condition()
        self.dropped = 0
        self.finished = False
        self.reason: str | None = None  # why a live source ended early
        self.error: BaseException | None = None  # bad input from the source (DettaError)

    def put(self, frame: Frame, arrival_s: float) -> None:
        with self._condition:
            if len(self._items) >= self.capacity:
                self._items.popleft()
                self.dropped += 1
            self._items.append((frame, arrival_s))
            self._condition.notify()

    def finish(self, reason: str | None = None, error: BaseException | None = None) -> None:
        with self._condition:
            self.finished, self.reason, self.error = True, reason, error
            self._condition.notify()

    def get(self, timeout_s: float) -> tuple[Frame, float] | None:
        """The oldest waiting (frame, arrival); None when the stream has ended. Raises :class:`SourceEnded` after
        ``timeout_s`` without a frame."""
        with self._condition:
            if not self._condition.wait_for(lambda: self._items or self.finished, timeout_s):
                raise SourceEnded(f"no frame for {timeout_s:g} s: the source stalled")
            return self._items.popleft() if self._items else None


@dataclass
class RealtimeStats:
    """What a real-time run measured: per processed frame its latency (arrival → results out, s); frames dropped
    by the queue; the budget and target rate; why it stopped; the deadline scheduler's report."""

    source: dict
    budget_s: float | None = None
    target_hz: float | None = None
    latencies_s: list[float] = field(default_factory=list)
    arrivals_s: list[float] = field(default_factory=list)
    finished_s: list[float] = field(default_factory=list)
    dropped_frames: int = 0
    stopped_by: str = END_OF_SOURCE
    refused: str | None = None  # the line refusing bad input from the source
    scheduler: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        latencies = 1e3 * np.asarray(self.latencies_s, np.float64)
        frames = len(latencies)
        span = (self.finished_s[-1] - self.arrivals_s[0]) if frames > 1 else 0.0
        achieved = (frames - 1) / (self.finished_s[-1] - self.finished_s[0]) if frames > 1 and self.finished_s[-1] > self.finished_s[0] else None
        budget_ms = None if self.budget_s is None else 1e3 * self.budget_s
        return {
            "source": self.source,
            "budget_ms": budget_ms,
            "target_hz": self.target_hz,
            "achieved_hz": achieved,
            "frames": frames,
            "seconds": span,
            "dropped_frames": self.dropped_frames,
            "latency_ms": {"p50": float(np.percentile(latencies, 50)) if frames else None,
                           "p95": float(np.percentile(latencies, 95)) if frames else None,
                           "max": float(latencies.max()) if frames else None},
            "over_budget_frames": int((latencies > budget_ms).sum()) if budget_ms is not None else None,
            "stopped_by": self.stopped_by,
            "scheduler": self.scheduler,
        }


def format_realtime(report: dict) -> str:
    """The real-time figures of a run as a few lines."""
    latency = report["latency_ms"]
    number = lambda value, digits=1: "–" if value is None else f"{value:.{digits}f}"  # noqa: E731
    lines = [f"real time: {report['frames']} frames, target {number(report['target_hz'])} Hz, achieved "
             f"{number(report['achieved_hz'])} Hz, budget {number(report['budget_ms'])} ms; latency p50 "
             f"{number(latency['p50'])} / p95 {number(latency['p95'])} / max {number(latency['max'])} ms; "
             f"{report['dropped_frames']} dropped, {report['over_budget_frames']} over budget; stopped by {report['stopped_by']}"]
    for name, module in report["scheduler"].items():
        lines.append(f"{name}: effective stride {number(module['effective_stride'], 2)}, "
                     f"{100 * (module['share'] or 0):.0f} % of track-frames analysed, "
                     f"phase-locked in {100 * (module['locked_share'] or 0):.0f} % of frames")
    return "\n".join(lines)


def results_sink(path, recording, config, source_name: str = ""):
    """The results MCAP of a real-time run: no ``/detta/annotated_image`` and no ``/detta/gt/annotations`` (drawing
    them would take much of a frame's time; viewers draw the results' ImageAnnotations themselves, ``detta rerun``
    draws the ground truth from its channels). ``recording`` None: a live source named ``source_name`` (its frames
    are written)."""
    from detta_studio.recording.results import McapResultsSink

    return McapResultsSink(path, recording, config.to_json(), annotated_images=False, ground_truth_annotations=False,
                           source_name=source_name)


class _LatencySink:
    """The last sink: a frame's results have left when it is called. It also tells the deadline planner what the
    modules observed of the tracks they analysed and the filters' estimates after it (the residual that weighs
    each head's priority)."""

    def __init__(self, planner: DeadlinePlanner, stats: RealtimeStats, arrivals: dict[int, float], clock) -> None:
        self.planner, self.stats, self.arrivals, self.clock = planner, stats, arrivals, clock

    def write(self, result: FrameResult) -> None:
        now = self.clock()
        arrival = self.arrivals.pop(result.frame.index)
        self.planner.end_frame(now)
        for name, observation, estimate in (("head", result.head_raw, result.head), ("skeleton", result.skeleton_raw, result.skeleton)):
            if name in self.planner.modules:
                self.planner.observe(name, observation, estimate)
        self.stats.latencies_s.append(now - arrival)
        self.stats.arrivals_s.append(arrival)
        self.stats.finished_s.append(now)


class _Stop:
    """SIGINT / SIGTERM ask the run to stop after the frame in progress (a second SIGINT interrupts at once)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal: str | None = None
        self._previous: dict = {}

    def __enter__(self) -> _Stop:
        if threading.current_thread() is threading.main_thread():
            for number in (signal.SIGINT, signal.SIGTERM):
                self._previous[number] = signal.signal(number, self._handle)
        return self

    def _handle(self, number, frame) -> None:
        if self.event.is_set() and number == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signal.Signals(number).name
        self.event.set()

    def __exit__(self, *exc: object) -> None:
        for number, previous in self._previous.items():
            signal.signal(number, previous)


WARM_UP_CALLS = 3
"""Calls of each stage on the first frame before the clock starts (compilation, first-call set-up)."""


def warm_up(stages, frame: Frame) -> dict[str, tuple[float, int]]:
    """Runs every stage a few times on ``frame`` (the tracker on a copy of the detections, the modules on the
    detections as confirmed tracks) so that compilation and first-call set-up happen before the real-time clock
    starts; then resets the tracker and the modules' cost records. Returns per module (seconds, crops) of its
    fastest warm-up call after the first, to seed the deadline scheduler's cost model."""
    from detta_studio.types import Detections, Tracks, TrackState

    detections = Detections.empty()
    if stages.detector is not None:
        for _ in range(WARM_UP_CALLS):
            detections = stages.detector.detect(frame)
    if stages.tracker is not None:
        stages.tracker.reset()
        for step in range(WARM_UP_CALLS):
            stages.tracker.update(detections, frame.timestamp_ns + step * 50_000_000, frame)
        stages.tracker.reset()
    height = frame.height
    boxes = detections.boxes if len(detections) else np.array([[frame.width / 3, height / 6, frame.width / 6, height / 1.5]])
    count = len(boxes)
    tracks = Tracks(np.arange(count), boxes, np.zeros(count, np.int64), np.full(count, TrackState.CONFIRMED, np.int8))
    measured = {}
    for name, module in (("head", stages.head), ("skeleton", stages.skeleton)):
        if module is not None:
            calls = []
            for _ in range(WARM_UP_CALLS):
                module.analyze(frame, tracks)
                calls.append((module.cost.last_call_s, module.cost.last_crops))
            measured[name] = min(calls[1:], key=lambda call: call[0])
            module.cost.reset()
    return measured


def _read_frames(frames: Iterator[Frame], source, queue: FrameQueue, stop: threading.Event, clock) -> None:
    """The reader thread: the source's frames into the queue at the source's clock."""
    try:
        start_s = first_ns = None
        for frame in frames:
            if stop.is_set():
                break
            if source.paced:
                if start_s is None:
                    start_s, first_ns = clock(), frame.timestamp_ns
                release = start_s + (frame.timestamp_ns - first_ns) / 1e9
                while not stop.is_set() and (wait := release - clock()) > 0:
                    stop.wait(min(wait, 0.1))
            queue.put(frame, clock())
        queue.finish()
    except SourceEnded as ended:
        queue.finish(reason=str(ended))
    except DettaError as error:
        queue.finish(error=error)
    except Exception as error:  # a source's own failure: one line, a clean stop
        queue.finish(error=DettaError(f"{source.name}: {type(error).__name__}: {error}"))


def run_realtime(source, config, realtime: RealtimeConfig = RealtimeConfig(), sinks: Iterable = (), recording=None,
                 stages=None, planner: DeadlinePlanner | None = None,
                 announce=lambda line: print(line, flush=True)):
    """Runs the pipeline in real time on ``source``; ``recording``: the finished recording behind it (its ground
    truth goes to the sinks), else None. Returns (:class:`~detta_studio.pipeline.PipelineStats`,
    :class:`RealtimeStats`). A stall, a disconnect or Ctrl-C end the run normally (``stopped_by`` says which); bad
    input from the source (e.g. a frame of another size) ends it too, with the one line in ``refused`` (the caller
    closes its outputs, then reports it as an error). ``planner``: a prebuilt deadline planner (default: a new one
    on the modules the stages have)."""
    from detta_studio.pipeline import build_stages, run_pipeline

    clock = time.perf_counter
    stages = stages or build_stages(config, recording)
    modules = [name for name, module in (("head", stages.head), ("skeleton", stages.skeleton)) if module is not None]
    planner = planner or DeadlinePlanner(modules, clock=clock)
    stats = RealtimeStats(describe(source))
    queue = FrameQueue(realtime.queue_frames)
    arrivals: dict[int, float] = {}
    budget: list[float] = []  # resolved at the first frame (a followed file tells its rate only then)

    def frames(stop: _Stop) -> Iterator[Frame]:
        reader.start()  # the source's clock starts when the pipeline, set up, asks for its first frame
        while not stop.event.is_set():
            item = queue.get(realtime.stall_timeout_s)
            if item is None:
                return
            frame, arrival = item
            if not budget:
                if realtime.budget_ms is None and not source.fps:
                    raise DettaError(f"{source.name}: the source's frame rate is unknown: give --budget-ms")
                budget.append(realtime.budget_ms / 1e3 if realtime.budget_ms is not None else 1.0 / source.fps)
                stats.budget_s, stats.target_hz = budget[0], source.fps
            arrivals[frame.index] = arrival
            planner.begin_frame(deadline_s=arrival + budget[0])
            yield frame

    def guarded(stop: _Stop) -> Iterator[Frame]:
        try:
            yield from frames(stop)
        except SourceEnded as ended:
            stats.stopped_by = str(ended)

    with _Stop() as stop:
        source_frames = source.frames()
        try:
            first = next(source_frames, None)
            if first is None:
                raise DettaError(f"{source.name}: no frames")
        except (SourceEnded, DettaError) as error:
            source.close()
            raise DettaError(str(error)) from None
        for name, (seconds, crops) in warm_up(stages, first).items():
            planner.record_cost(name, seconds, crops)
        for name in modules:
            planner.bind_cost(name, getattr(stages, name).cost)
        announce(f"real time: running on {source.name} (Ctrl-C stops after the frame in progress)")
        reader = threading.Thread(target=_read_frames, args=(itertools.chain([first], source_frames), source, queue, stop.event, clock),
                                  name="detta-source", daemon=True)
        gc.collect()
        gc.freeze()  # what exists now (models, the recording's index, ground truth) is never scanned again
        try:
            pipeline_stats = run_pipeline(recording, config, [*sinks, _LatencySink(planner, stats, arrivals, clock)],
                                          progress=False, stages=stages, source=guarded(stop),
                                          schedulers=lambda attribute, slots: planner.scheduler(attribute))
        finally:
            gc.unfreeze()
            stop.event.set()
            if reader.is_alive():
                reader.join(timeout=1.0)
            if not reader.is_alive():
                source.close()  # a reader still blocked inside the source is left to end with the process
    if stop.signal is not None:
        stats.stopped_by = stop.signal
    elif queue.reason is not None:
        stats.stopped_by = queue.reason
    stats.dropped_frames = queue.dropped
    stats.scheduler = planner.report()
    if queue.error is not None and stop.signal is None:
        stats.stopped_by = stats.refused = str(queue.error)
    elif stats.stopped_by != END_OF_SOURCE:
        announce(f"stopped: {stats.stopped_by}")
    return pipeline_stats, stats
