"""The DetTA pipeline: frames → detect → track → analyse (scheduled, free-flight) → filter → sinks.

:func:`run_pipeline` is a function of (recording, config): it builds its stages from the registries
(:func:`detta_studio.detect.make_detector`, :func:`detta_studio.track.make_tracker`,
:func:`detta_studio.analyze.make_head_module` / ``make_skeleton_module``), keeps no global state, and hands one
:class:`~detta_studio.types.FrameResult` per frame to each sink (the results MCAP, a viewer, metric
accumulators); stages never call a viewer or write files. It returns :class:`PipelineStats`: seconds and Hz per
stage and end to end, and how many tracks each module analysed.

The clock is the recording's: Δt for trackers and filters comes from frame timestamps. Per frame:

1. ``detect`` the people, ``track`` them (or take the recording's ground-truth tracks: ``tracker="gt"``);
2. per analysis module, its :class:`~detta_studio.filters.AnalysisStep`: the scheduler (by default the
   :class:`~detta_studio.filters.FreeFlightScheduler`: every ``stride``-th frame per track, staggered; new tracks
   at once; adaptive if asked) picks the confirmed tracks to analyse now, the module runs on those crops only;
3. the filters fold the new observations in and predict every other live track (``predicted`` in the result).

Serial (the default) or pipelined (``workers``: the stages of consecutive frames overlapped in threads, the module
calls of up to three consecutive frames side by side on the run's module threads, each module as several instances
of itself); the results are the same.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from detta_studio.analyze import DEFAULT_SKELETON_MODULE
from detta_studio.errors import DettaError
from detta_studio.filters import ATTRIBUTES, AnalysisStep, FilterConfig, SchedulerFactory
from detta_studio.filters import ScheduleConfig as ScheduleConfig  # part of PipelineConfig: importable from here
from detta_studio.filters.slots import TrackSlots
from detta_studio.types import Detections, Frame, FrameResult, GroundTruth, Tracks, TrackState

if TYPE_CHECKING:
    from detta_studio.analyze import AnalysisModule
    from detta_studio.detect import Detector
    from detta_studio.track import Tracker

GROUND_TRUTH_TRACKER = "gt"
"""Tracker name that takes the recording's ground-truth tracks instead of detecting and tracking."""

NO_MODULE = "none"
"""Module name that turns an analysis module off."""

STAGES = ("read", "detect", "track", "head", "skeleton", "filter", "sinks")
"""Timed stages, in order. ``head`` / ``skeleton``: scheduling and the module; ``filter``: both filters."""


@dataclass(frozen=True)
class PipelineConfig:
    """Everything a run depends on; written into every output. Module options are passed to the module's config
    dataclass (see :mod:`detta_studio.analyze`); detector and tracker configs are their packages' own."""

    detector: str = field(default="hog", metadata={"help": "detector name, or names fused with NMS (e.g. hog,depth)"})
    tracker: str = field(default="online", metadata={"help": f"tracker name, or '{GROUND_TRUTH_TRACKER}' for the recording's ground-truth tracks"})
    head: str = field(default="biternion", metadata={"help": f"head-orientation module, or '{NO_MODULE}'"})
    skeleton: str = field(default=DEFAULT_SKELETON_MODULE, metadata={"help": f"skeleton module, or '{NO_MODULE}'"})
    head_options: dict = field(default_factory=dict)
    skeleton_options: dict = field(default_factory=dict)
    filter: FilterConfig = field(default_factory=FilterConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    detection: Any = None
    tracking: Any = None

    def to_json(self) -> dict:
        """The configuration as plain JSON types (nested dataclasses as dicts), with the detector's and tracker's
        default configs written out where the run uses them and ``detection`` / ``tracking`` are None."""
        config = self
        if self.tracker != GROUND_TRUTH_TRACKER and (self.detection is None or self.tracking is None):
            from detta_studio.detect import DetectionConfig
            from detta_studio.track import TrackingConfig

            config = replace(self, detection=self.detection or DetectionConfig(), tracking=self.tracking or TrackingConfig())
        return json.loads(json.dumps(asdict(config), default=str))


class Sink(Protocol):
    """Consumes the pipeline's results; the results MCAP (:class:`~detta_studio.recording.results.McapResultsSink`),
    viewers and metric accumulators are sinks. ``write`` is called once per frame, in frame order, always from the
    same thread — in a pipelined run not the caller's."""

    def write(self, result: FrameResult) -> None: ...


@dataclass
class Stages:
    """The stage instances of one run (each owns its ids, counters and state); None where switched off (no
    detector or tracker with ground-truth tracks)."""

    detector: Detector | None
    tracker: Tracker | None
    head: AnalysisModule | None
    skeleton: AnalysisModule | None

    def module(self, attribute: str) -> AnalysisModule | None:
        """The analysis module of ``attribute`` ("head" or "skeleton")."""
        return self.head if attribute == "head" else self.skeleton


@dataclass
class PipelineStats:
    """What a run measured. ``seconds``: wall time per stage summed over frames (in an overlapped run the stages'
    times overlap: their sum exceeds ``wall_s``); ``analysed``: (track, frame) analyses per module;
    ``per_frame_s`` / ``per_frame_analyses``: each module's time and number of analyses per frame; ``latency_s``:
    per frame, from the start of its reading to the end of its sinks (a live source's frames: from when the pipeline
    got the frame, its wait for the source's clock not counted, nor in ``seconds["read"]``); ``module_cost``: the
    modules' own cost records."""

    frames: int = 0
    wall_s: float = 0.0
    seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(STAGES, 0.0))
    analysed: dict[str, int] = field(default_factory=lambda: {"head": 0, "skeleton": 0})
    track_frames: int = 0
    track_ids: set = field(default_factory=set)
    per_frame_s: dict[str, list[float]] = field(default_factory=lambda: {"head": [], "skeleton": []})
    per_frame_analyses: dict[str, list[int]] = field(default_factory=lambda: {"head": [], "skeleton": []})
    latency_s: list[float] = field(default_factory=list)
    module_cost: dict[str, dict] = field(default_factory=dict)

    def to_json(self, config: PipelineConfig | None = None, recording: str | None = None) -> dict:
        """Per stage ``{"seconds", "ms_per_frame", "hz"}`` (Hz = frames per second of that stage alone) and end to
        end; analyses per module and per frame; the config used."""
        def rate(seconds: float) -> float | None:
            return self.frames / seconds if seconds > 0 else None

        analysis = self.seconds["head"] + self.seconds["skeleton"] + self.seconds["filter"]
        report = {
            "recording": recording,
            "frames": self.frames,
            "seconds": self.wall_s,
            "hz": rate(self.wall_s),
            "stages": {name: {"seconds": s, "ms_per_frame": 1e3 * s / max(self.frames, 1), "hz": rate(s)}
                       for name, s in self.seconds.items()},
            "analysis_stage_hz": rate(analysis),
            "analysed": {name: {"track_frames": count, "per_frame": count / max(self.frames, 1),
                                "share": count / max(self.track_frames, 1)} for name, count in self.analysed.items()},
            "tracks": {"ids": len(self.track_ids), "track_frames": self.track_frames},
            "latency_ms": _percentiles_ms(self.latency_s),
            "module_cost": self.module_cost,
            "per_frame_cost_cv": {name: _coefficient_of_variation(times) for name, times in self.per_frame_s.items() if times},
            "per_frame_analyses_cv": {name: _coefficient_of_variation(counts) for name, counts in self.per_frame_analyses.items() if counts},
        }
        if config is not None:
            report["config"] = config.to_json()
        return report


def _percentiles_ms(seconds: list[float]) -> dict[str, float | None]:
    """``{"p50", "p95"}`` of per-frame latencies, ms (None without frames)."""
    if not seconds:
        return {"p50": None, "p95": None}
    p50, p95 = np.percentile(np.asarray(seconds) * 1e3, [50, 95])
    return {"p50": float(p50), "p95": float(p95)}


def _coefficient_of_variation(values: list[float]) -> float | None:
    """std / mean of per-frame costs (0 = the same cost every frame)."""
    array = np.asarray(values, dtype=np.float64)
    return float(array.std() / array.mean()) if len(array) and array.mean() > 0 else None


FRAMES_AHEAD = 2
"""How many frames a pipelined run's analysis stage starts beyond the oldest one it has not finished (where the
schedules allow it: :meth:`_FrameStages.lookahead`), each module call whole on one instance: up to three frames'
calls queue on the module threads, so a thread done with one takes up the next at once, and no call's fixed cost
is paid twice for a split. The price: about one frame period more latency. Chosen on TUD-Campus timings
(BENCHMARKS.md, "Pipelined run: whole module calls, two frames ahead, ...")."""

PIPELINED_READER_PREFETCH = 0
"""Frames the reader decodes ahead on threads of its own in a pipelined run: none. The source stage is a thread of
its own there, so decoding frame t+1 in it already overlaps frame t's analysis, and the reader's decoding threads
would only compete with the module threads for the GIL and the cores (measured: BENCHMARKS.md, "Pipelined run:
whole module calls, two frames ahead, ..."). Serial runs keep the reader's default
(:meth:`~detta_studio.recording.reader.Recording.frames`)."""

PIPELINED_MODULE_OPTIONS = {"biternion": {"threads": 1}}
"""Module name → the options each instance of it gets in a pipelined run with two or more instances per module
(``workers`` >= 2) unless the run's own options set them: one intra-op thread for the head module (OpenVINO or ONNX Runtime)
(serial: the library's default, one per core), as ``blazepose`` has by default, so that the instances side by side
do not oversubscribe the cores. The results are the same as serial's (a test compares the streams)."""


def module_options(name: str, options: dict, workers: int | None) -> dict:
    """The options of module ``name`` in a run: ``options``, over :data:`PIPELINED_MODULE_OPTIONS` in a pipelined
    run with two or more instances per module."""
    pipelined = PIPELINED_MODULE_OPTIONS.get(name, {}) if workers is not None and workers >= 2 else {}
    return pipelined | options


def build_stages(config: PipelineConfig, recording, workers: int | None = None) -> Stages:
    """Builds the detector, tracker and analysis modules named in ``config`` (None where switched off) for a run with
    ``workers`` (see :func:`run_pipeline`): with ``workers`` >= 2 each module is that many instances side by side,
    each on a frame's tracks or a share of them (:class:`~detta_studio.analyze.sharded.ShardedModule`), with the
    options of :func:`module_options`."""
    detector = tracker = None
    if config.tracker != GROUND_TRUTH_TRACKER:
        from detta_studio.detect import make_detector
        from detta_studio.track import make_tracker

        detector = make_detector(config.detector, recording, config.detection)
        tracker = make_tracker(config.tracker, config.tracking)
    from detta_studio.analyze import make_head_module, make_skeleton_module

    def module(make, name: str, options: dict) -> AnalysisModule | None:
        if name == NO_MODULE:
            return None
        options = module_options(name, options, workers)
        if workers is None or workers < 2:
            return make(name, options)
        from detta_studio.analyze.sharded import ShardedModule

        return ShardedModule([make(name, options) for _ in range(workers)])

    return Stages(detector, tracker, module(make_head_module, config.head, config.head_options),
                  module(make_skeleton_module, config.skeleton, config.skeleton_options))


def ground_truth_tracks(truth: GroundTruth | None) -> Tracks:
    """The scored (not ignored) ground-truth boxes of a frame as confirmed tracks."""
    if truth is None:
        return Tracks.empty()
    tracks = truth.tracks.take(~truth.ignore)
    return Tracks(tracks.ids, tracks.boxes, tracks.age, np.full(len(tracks), TrackState.CONFIRMED, np.int8),
                  tracks.ground_xy, tracks.ground_velocity)


def analysis_steps(config: PipelineConfig, stages: Stages, schedulers: SchedulerFactory | None = None) -> dict[str, AnalysisStep]:
    """The :class:`~detta_studio.filters.AnalysisStep` of each module that is on: the filters on one slot table
    and the schedulers on another (all per-track state of a run), so that frame t+1 can be scheduled before
    frame t is folded in (a pipelined run); ``schedulers``: default the free-flight scheduler of
    ``config.schedule``."""
    filter_slots, scheduler_slots = TrackSlots(), TrackSlots()
    return {attribute: AnalysisStep.build(attribute, config.filter, config.schedule, filter_slots, schedulers, scheduler_slots)
            for attribute in ATTRIBUTES if stages.module(attribute) is not None}


@dataclass
class _Tracked:
    """A frame after the source stage (read, detect, track): what the analysis stage needs. ``started``: clock
    when its reading began, s (for the latency)."""

    frame: Frame
    detections: Detections
    tracks: Tracks
    truth: GroundTruth | None
    timings: dict[str, float]
    started: float


@dataclass
class _Started:
    """A frame whose analysis has started: the source stage's item, per module the tracks chosen (N,) bool and the
    seconds the choice took, and per module with tracks due a function giving its records and their seconds."""

    item: _Tracked
    chosen: dict[str, tuple[np.ndarray, float]]
    records: dict[str, Callable[[], tuple[Any, float]]]


@dataclass
class _Analysed:
    """A frame after the analysis stage: its result, the analyses per module, when its reading began."""

    result: FrameResult
    analysed: dict[str, int]
    started: float


class _FrameStages:
    """The per-frame work of one run, cut into the stages that :mod:`detta_studio.overlap` runs serially or
    overlapped: :meth:`source` (read, detect, track; in frame order), :meth:`start` and :meth:`analysed` (schedule
    and start the modules; wait for them and fold their records into the filters; each in frame order) and
    :meth:`finish` (the sinks and the stats; in frame order). Each stage keeps its own state, so overlapping them
    changes no result. ``frames``: the recording's (start, stop) range, or the frames themselves (a live source;
    ``recording`` None or the finished recording behind it). ``module_pool``: the threads the modules' groups of
    tracks run on (None: serial, the modules in the calling thread); ``default_schedulers``: the steps' schedulers
    are the free-flight ones (not a caller's own)."""

    def __init__(self, recording, config: PipelineConfig, stages: Stages, sinks: list[Sink], steps: dict[str, AnalysisStep],
                 frames: tuple[int, int] | Iterable[Frame], module_pool: ThreadPoolExecutor | None, default_schedulers: bool,
                 progress_bar) -> None:
        self.recording = recording
        self.config = config
        self.stages = stages
        self.sinks = sinks
        self.steps = steps
        self.frames = frames
        self.module_pool = module_pool
        self.default_schedulers = default_schedulers
        self.progress_bar = progress_bar
        self.truth = recording.ground_truth() if recording is not None else {}  # sinks (metrics) get it with each result
        if config.tracker == GROUND_TRUTH_TRACKER and not self.truth:
            where = recording.path if recording is not None else "the live source"
            raise DettaError(f"{where}: tracker '{GROUND_TRUTH_TRACKER}' needs ground-truth tracks (/detta/gt/tracks)")
        detectors = [name.strip() for name in config.detector.split(",")]
        self.needs_depth = "depth" in detectors and config.tracker != GROUND_TRUTH_TRACKER
        self.stats = PipelineStats()

    def source(self, recording=None) -> Iterator[_Tracked]:
        """Read → detect → track, frame by frame, from ``recording`` (default the run's; the overlapped run reads
        through a handle of its own, decoding in this stage's thread: :data:`PIPELINED_READER_PREFETCH`) or from
        the live source's frames."""
        clock = time.perf_counter
        live = not isinstance(self.frames, tuple)
        if not live:
            ahead = {} if self.module_pool is None else {"prefetch": PIPELINED_READER_PREFETCH}
            read = (recording or self.recording).frames(*self.frames, depth=self.needs_depth, **ahead)
        else:
            read = iter(self.frames)
        with contextlib.closing(read) if hasattr(read, "close") else contextlib.nullcontext(read) as frames:
            while True:  # closing: an error in a stage also ends the reader's decoding threads
                started = clock()
                frame = next(frames, None)
                if frame is None:
                    return
                tick = clock()
                if live:  # its reader thread decodes and releases the frames at the source's clock: waiting is idle
                    started = tick
                timings = {"read": tick - started}
                truth = self.truth.get(frame.index)
                if self.config.tracker == GROUND_TRUTH_TRACKER:
                    detections = Detections.empty("gt")
                    tracks = ground_truth_tracks(truth)
                    timings["detect"], timings["track"] = 0.0, clock() - tick
                else:
                    detections = self.stages.detector.detect(frame)
                    timings["detect"] = clock() - tick
                    tick = clock()
                    tracks = self.stages.tracker.update(detections, frame.timestamp_ns, frame)
                    timings["track"] = clock() - tick
                yield _Tracked(frame, detections, tracks, truth, timings, started)

    @property
    def lookahead(self) -> int:
        """Frames the analysis stage may start before it has finished the oldest one it started (see :meth:`start`):
        :data:`FRAMES_AHEAD` where selecting frame t+1 does not depend on frame t's folding — the free-flight
        schedulers (on a slot table of their own: :func:`analysis_steps`) unless adaptive, which reads the
        filters' motion rates; 0 with other schedulers."""
        frames_overlap = self.default_schedulers and not any(step.scheduler.uses_motion for step in self.steps.values())
        return FRAMES_AHEAD if frames_overlap else 0

    def start(self, item: _Tracked) -> _Started:
        """Per module: the scheduler's choice of tracks and the module's work on them, handed to the run's module
        threads in a pipelined run (the costlier module's groups first); serially it runs in :meth:`analysed`."""
        clock = time.perf_counter
        frame, tracks = item.frame, item.tracks
        eligible = tracks.state == TrackState.CONFIRMED
        chosen = {}
        for name, step in self.steps.items():
            tick = clock()
            chosen[name] = (step.select(tracks.ids, tracks.boxes, eligible), clock() - tick)

        def expected_s(name: str) -> float:
            return self.stages.module(name).cost.per_crop_s * chosen[name][0].sum()

        records = {name: self._module_records(name, frame, tracks.take(chosen[name][0]))
                   for name in sorted(chosen, key=expected_s, reverse=True) if chosen[name][0].any()}
        return _Started(item, chosen, records)

    def _module_records(self, name: str, frame: Frame, tracks: Tracks) -> Callable[[], tuple[Any, float]]:
        """A function giving module ``name`` 's records of ``tracks`` and the seconds they took: started now on the
        module threads (pipelined: the call whole on one instance where frames overlap, else the tracks split among
        the instances; the seconds from its first group's start to its last one's end), or run when called
        (serial)."""
        module = self.stages.module(name)
        if self.module_pool is None:
            def analyse() -> tuple[Any, float]:
                tick = time.perf_counter()
                record = module.analyze(frame, tracks)
                return record, time.perf_counter() - tick
            return analyse
        records = module.start(frame, tracks, self.module_pool, groups=1 if self.lookahead else None)
        return lambda: (records(), module.cost.last_call_s)

    def analysed(self, started: _Started) -> _Analysed:
        """The modules' records of a started frame (waited for), then both filters: the frame's result."""
        clock = time.perf_counter
        item, chosen = started.item, started.chosen
        frame, tracks, timings = item.frame, item.tracks, item.timings
        outputs: dict[str, tuple[Any, Any]] = {}
        folding_s = 0.0
        for name, (due, selecting_s) in chosen.items():
            step = self.steps[name]
            raw, analysing_s = started.records[name]() if name in started.records else (step.filter.record.empty(), 0.0)
            timings[name] = selecting_s + analysing_s
            tick = clock()
            outputs[name] = (raw, step.fold(tracks.ids, tracks.boxes, frame.timestamp_ns, raw))
            folding_s += clock() - tick
        timings["filter"] = folding_s
        for name in ATTRIBUTES:
            timings.setdefault(name, 0.0)
        head_raw, head = outputs.get("head", (None, None))
        skeleton_raw, skeleton = outputs.get("skeleton", (None, None))
        result = FrameResult(frame, item.detections, tracks, head_raw, head, skeleton_raw, skeleton, item.truth,
                             dict(timings))  # the stages before the sinks
        return _Analysed(result, {name: int(due.sum()) for name, (due, _) in chosen.items()}, item.started)

    def finish(self, item: _Analysed) -> None:
        """The sinks, then the frame's figures into the stats."""
        clock = time.perf_counter
        result, stats = item.result, self.stats
        tick = clock()
        for sink in self.sinks:
            sink.write(result)
        done = clock()
        timings = dict(result.timings_s, sinks=done - tick)
        for name, seconds in timings.items():
            stats.seconds[name] += seconds
        for name, count in item.analysed.items():
            stats.analysed[name] += count
            stats.per_frame_s[name].append(timings[name])
            stats.per_frame_analyses[name].append(count)
        stats.latency_s.append(done - item.started)
        stats.frames += 1
        stats.track_frames += len(result.tracks)
        stats.track_ids.update(result.tracks.ids.tolist())
        self.progress_bar.update(1)


def run_pipeline(recording, config: PipelineConfig, sinks: Iterable[Sink] = (), progress: bool = True,
                 stages: Stages | None = None, frames: tuple[int, int | None] = (0, None),
                 schedulers: SchedulerFactory | None = None, workers: int | None = None,
                 source: Iterable[Frame] | None = None) -> PipelineStats:
    """Runs the pipeline over ``recording`` (a :class:`~detta_studio.recording.reader.Recording`) frames
    ``frames[0]`` … ``frames[1]`` (exclusive; None = to the end), feeding every sink. ``stages``: prebuilt stage
    instances (default: built from ``config``); ``schedulers``: which tracks each module analyses per frame
    (default: the free-flight scheduler of ``config.schedule``). ``source``: frames to run on instead of the
    recording's (a live source, run serially; ``recording`` may then be None: no ground truth).

    ``workers``: None runs everything in the calling thread, one frame after the other (serial). A number N >= 1
    runs the stages overlapped (:func:`detta_studio.overlap.run_overlapped`): one thread reads, detects and tracks
    frame t+1 while frame t is analysed, and another runs the sinks of frame t-1 meanwhile; the modules' work runs
    on N module threads, each module N instances side by side (:class:`~detta_studio.analyze.sharded.ShardedModule`;
    :func:`build_stages`, whose stages a pipelined run should be given, built with the same ``workers``; a module
    that is not sharded is one instance). With the free-flight schedulers (not adaptive) the next
    :data:`FRAMES_AHEAD` frames' module calls are handed to the module threads before frame t's are all done, each
    call whole on one instance, so the threads work on consecutive frames side by side and a thread done with one
    call takes up the next one at once (:meth:`_FrameStages.lookahead`); otherwise one frame at a time, each
    module's tracks cut into contiguous groups, one per instance. While a pipelined run runs, OpenCV's own thread
    pool is off (one thread; restored after): the stages and module instances already share the cores, and
    OpenCV's idle workers wait actively. Results are the same either way, frame by frame. Errors in any stage, and
    Ctrl-C, stop the whole run and are raised here.

    Returns the run's :class:`PipelineStats`.
    """
    from detta_studio.overlap import run_overlapped, run_serial
    from detta_studio.progress import progress as progress_bar

    if workers is not None and workers < 1:
        raise DettaError(f"workers: expected >= 1 (or serial), got {workers}")
    stages = stages or build_stages(config, recording, workers)
    if stages.tracker is not None:
        stages.tracker.reset()  # prebuilt stages may have run before: start from no tracks
    if source is not None and workers is not None:
        raise DettaError("a live source runs serially (no --workers)")
    if source is None:
        start, stop = frames
        stop = len(recording) if stop is None else min(stop, len(recording))
        frames, total = (start, stop), max(stop - start, 0)
    else:
        frames, total = source, None
    if workers is not None:
        stages = _sharded(stages)
    steps = analysis_steps(config, stages, schedulers)
    with contextlib.ExitStack() as cleanup:
        bar = cleanup.enter_context(progress_bar(desc="detta run", total=total, enabled=progress))
        pool = None if workers is None else cleanup.enter_context(
            ThreadPoolExecutor(max_workers=workers, thread_name_prefix="detta-module"))  # both modules' groups
        run = _FrameStages(recording, config, stages, list(sinks), steps, frames, pool, schedulers is None, bar)
        run_start = time.perf_counter()
        if workers is None:
            run_serial(run.source, run.start, run.analysed, run.finish)
        else:
            from detta_studio.recording.reader import Recording

            def own_source() -> Iterator[_Tracked]:
                with Recording(recording.path) as own:  # a file handle of its own: the sinks read the input too
                    yield from run.source(own)

            with _opencv_threads(1):  # the run's own threads keep the cores busy (see run_pipeline)
                run_overlapped(own_source, run.start, run.analysed, run.finish, lookahead=run.lookahead)
        stats = run.stats
        stats.wall_s = time.perf_counter() - run_start
    for name, module in (("head", stages.head), ("skeleton", stages.skeleton)):
        cost = getattr(module, "cost", None)
        if cost is not None and hasattr(cost, "to_json"):
            stats.module_cost[name] = cost.to_json()
    return stats


def _sharded(stages: Stages) -> Stages:
    """``stages`` with each analysis module that is not a :class:`~detta_studio.analyze.sharded.ShardedModule` made
    one (of one instance), as a pipelined run needs them."""
    from detta_studio.analyze.sharded import ShardedModule

    def sharded(module: AnalysisModule | None) -> AnalysisModule | None:
        return module if module is None or isinstance(module, ShardedModule) else ShardedModule([module])

    return replace(stages, head=sharded(stages.head), skeleton=sharded(stages.skeleton))


@contextlib.contextmanager
def _opencv_threads(count: int) -> Iterator[None]:
    """OpenCV's thread count (process-wide) set to ``count`` inside the block, restored after."""
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(count)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def format_stats(report: dict) -> str:
    """The stats JSON of a run as a short table: stage, ms/frame, Hz."""
    lines = [f"{report['frames']} frames in {report['seconds']:.2f} s: {report['hz'] or 0:.1f} Hz end to end",
             f"{'stage':<10} {'ms/frame':>9} {'Hz':>9}"]
    for name, stage in report["stages"].items():
        hz = "–" if stage["hz"] is None else f"{stage['hz']:.1f}"
        lines.append(f"{name:<10} {stage['ms_per_frame']:>9.2f} {hz:>9}")
    analysis = report["analysis_stage_hz"]
    lines.append(f"analysis stage (head + skeleton + filter): {'–' if analysis is None else f'{analysis:.1f}'} Hz")
    latency = report["latency_ms"]
    if latency["p50"] is not None:
        lines.append(f"latency per frame (read to sinks): p50 {latency['p50']:.1f} ms, p95 {latency['p95']:.1f} ms")
    for name, analysed in report["analysed"].items():
        if analysed["track_frames"]:
            lines.append(f"{name}: {analysed['track_frames']} analyses, {analysed['per_frame']:.2f} per frame, "
                         f"{100 * analysed['share']:.0f} % of track-frames")
    return "\n".join(lines)
