"""The DetTA pipeline: frames → detect → track → analyse (scheduled, free-flight) → filter → sinks.

:func:`run_pipeline` is a function of (recording, config): it builds its stages from the registries
(:func:`detta_studio.detect.make_detector`, :func:`detta_studio.track.make_tracker`,
:func:`detta_studio.analyze.make_head_module` / ``make_skeleton_module``), keeps no global state, and hands one
:class:`~detta_studio.types.FrameResult` per frame to each sink (the results MCAP, a viewer, metric
accumulators); stages never call a viewer or write files. It returns :class:`PipelineStats`: seconds and Hz per
stage and end to end, and how many tracks each module analysed.

The clock is the recording's: Δt for trackers and filters comes from frame timestamps. Per frame:

1. ``detect`` the people, ``track`` them (or take the recording's ground-truth tracks: ``tracker="gt"``);
2. per analysis module, the :class:`~detta_studio.filters.FreeFlightScheduler` picks the confirmed tracks to
   analyse now (every ``stride``-th frame per track, staggered; new tracks at once; adaptive if asked), the module
   runs on those crops only;
3. the filters fold the new observations in and predict every other live track (``predicted`` in the result).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from detta_studio.analyze import DEFAULT_SKELETON_MODULE
from detta_studio.errors import DettaError
from detta_studio.filters import FilterConfig, FreeFlightScheduler, HeadFilter, SkeletonFilter
from detta_studio.filters.slots import TrackSlots
from detta_studio.types import Detections, Frame, FrameResult, GroundTruth, HeadOrientation, Skeleton, Tracks, TrackState

GROUND_TRUTH_TRACKER = "gt"
"""Tracker name that takes the recording's ground-truth tracks instead of detecting and tracking."""

NO_MODULE = "none"
"""Module name that turns an analysis module off."""

STAGES = ("read", "detect", "track", "head", "skeleton", "filter", "sinks")
"""Timed stages, in order. ``head`` / ``skeleton``: scheduling and the module; ``filter``: both filters."""


@dataclass(frozen=True)
class ScheduleConfig:
    """When each module runs on a track (free-flight). Strides in frames; reference rates for ``adaptive``:
    the head turning rate (rad/s) and the joint speed (box heights/s) that keep the nominal stride."""

    head_stride: int = field(default=1, metadata={"help": "analyse each track's head every N-th frame"})
    skeleton_stride: int = field(default=1, metadata={"help": "analyse each track's skeleton every N-th frame"})
    stagger: bool = field(default=True, metadata={"help": "spread tracks over the stride's phases (flat cost per frame)"})
    adaptive: bool = field(default=False, metadata={"help": "re-analyse moving tracks sooner, still ones later"})
    head_reference_rate: float = field(default=0.5, metadata={"help": "adaptive: head turning rate of the nominal stride, rad/s"})
    skeleton_reference_rate: float = field(default=0.2, metadata={"help": "adaptive: joint speed of the nominal stride, box heights/s"})

    def __post_init__(self) -> None:
        if self.head_stride < 1 or self.skeleton_stride < 1:
            raise ValueError("strides must be >= 1")
        if self.head_reference_rate <= 0 or self.skeleton_reference_rate <= 0:
            raise ValueError("adaptive reference rates must be > 0")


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
        """The configuration as plain JSON types (nested dataclasses as dicts)."""
        return json.loads(json.dumps(asdict(self), default=str))


class Sink(Protocol):
    """Consumes the pipeline's results; the results MCAP (:class:`~detta_studio.recording.results.McapResultsSink`),
    viewers and metric accumulators are sinks."""

    def write(self, result: FrameResult) -> None: ...


@dataclass
class Stages:
    """The stage instances of one run (each owns its ids, counters and state)."""

    detector: Any
    tracker: Any
    head: Any
    skeleton: Any


@dataclass
class PipelineStats:
    """What a run measured. ``seconds``: wall time per stage summed over frames; ``analysed``: (track, frame)
    analyses per module; ``per_frame_s`` / ``per_frame_analyses``: each module's time and number of analyses per
    frame; ``module_cost``: the modules' own cost records."""

    frames: int = 0
    wall_s: float = 0.0
    seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(STAGES, 0.0))
    analysed: dict[str, int] = field(default_factory=lambda: {"head": 0, "skeleton": 0})
    track_frames: int = 0
    track_ids: set = field(default_factory=set)
    per_frame_s: dict[str, list[float]] = field(default_factory=lambda: {"head": [], "skeleton": []})
    per_frame_analyses: dict[str, list[int]] = field(default_factory=lambda: {"head": [], "skeleton": []})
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
            "module_cost": self.module_cost,
            "per_frame_cost_cv": {name: _coefficient_of_variation(times) for name, times in self.per_frame_s.items() if times},
            "per_frame_analyses_cv": {name: _coefficient_of_variation(counts) for name, counts in self.per_frame_analyses.items() if counts},
        }
        if config is not None:
            report["config"] = config.to_json()
        return report


def _coefficient_of_variation(values: list[float]) -> float | None:
    """std / mean of per-frame costs (0 = the same cost every frame)."""
    array = np.asarray(values, dtype=np.float64)
    return float(array.std() / array.mean()) if len(array) and array.mean() > 0 else None


def build_stages(config: PipelineConfig, recording) -> Stages:
    """Builds the detector, tracker and analysis modules named in ``config`` (None where switched off)."""
    detector = tracker = head = skeleton = None
    if config.tracker != GROUND_TRUTH_TRACKER:
        from detta_studio.detect import make_detector
        from detta_studio.track import make_tracker

        detector = make_detector(config.detector, recording, config.detection)
        tracker = make_tracker(config.tracker, config.tracking)
    if config.head != NO_MODULE:
        from detta_studio.analyze import make_head_module

        head = make_head_module(config.head, config.head_options)
    if config.skeleton != NO_MODULE:
        from detta_studio.analyze import make_skeleton_module

        skeleton = make_skeleton_module(config.skeleton, config.skeleton_options)
    return Stages(detector, tracker, head, skeleton)


def tracks_subset(tracks: Tracks, rows: np.ndarray) -> Tracks:
    """The tracks at ``rows`` (bool mask or indices), as a Tracks record."""
    return Tracks(tracks.ids[rows], tracks.boxes[rows], tracks.age[rows], tracks.state[rows],
                  None if tracks.ground_xy is None else tracks.ground_xy[rows],
                  None if tracks.ground_velocity is None else tracks.ground_velocity[rows])


def ground_truth_tracks(truth: GroundTruth | None) -> Tracks:
    """The scored (not ignored) ground-truth boxes of a frame as confirmed tracks."""
    if truth is None:
        return Tracks.empty()
    keep = ~truth.ignore
    tracks = tracks_subset(truth.tracks, keep)
    return Tracks(tracks.ids, tracks.boxes, tracks.age, np.full(len(tracks), TrackState.CONFIRMED, np.int8),
                  tracks.ground_xy, tracks.ground_velocity)


class _AnalysisStage:
    """One module with its scheduler and filter: which tracks to analyse, the module call, the filtering."""

    def __init__(self, module, scheduler: FreeFlightScheduler, filtered: HeadFilter | SkeletonFilter, empty) -> None:
        self.module = module
        self.scheduler = scheduler
        self.filtered = filtered
        self.empty = empty

    def filter(self, tracks: Tracks, timestamp_ns: int, raw):
        """Filtered estimates for every track after this frame's observations."""
        if isinstance(self.filtered, SkeletonFilter):
            return self.filtered.step(tracks.ids, timestamp_ns, raw, tracks.boxes)
        return self.filtered.step(tracks.ids, timestamp_ns, raw)

    def observe(self, frame: Frame, tracks: Tracks, motion_scale: np.ndarray | None) -> tuple[Any, int]:
        """(observations of the tracks due now, how many were due)."""
        rate = None
        if self.scheduler.adaptive:
            rate = self.filtered.motion_rate(tracks.ids)
            if motion_scale is not None:
                rate = rate / np.maximum(motion_scale, 1.0)
        eligible = tracks.state == TrackState.CONFIRMED
        due = self.scheduler.select(tracks.ids, rate, eligible)
        if not due.any():
            return self.empty(), 0
        return self.module.analyze(frame, tracks_subset(tracks, due)), int(due.sum())


def run_pipeline(recording, config: PipelineConfig, sinks: Iterable[Sink] = (), progress: bool = True,
                 stages: Stages | None = None, frames: tuple[int, int | None] = (0, None),
                 source: Iterable[Frame] | None = None, schedulers: dict[str, Any] | None = None) -> PipelineStats:
    """Runs the pipeline over ``recording`` (a :class:`~detta_studio.recording.reader.Recording`) frames
    ``frames[0]`` … ``frames[1]`` (exclusive; None = to the end), feeding every sink. ``stages``: prebuilt stage
    instances (default: built from ``config``). ``source``: frames to run on instead of the recording's (a live
    source; ``recording`` may then be None: no ground truth). ``schedulers``: per module (``"head"``,
    ``"skeleton"``) a scheduler with :class:`~detta_studio.filters.FreeFlightScheduler`'s ``select`` instead of the
    configured stride (e.g. :class:`detta_studio.live.deadline.DeadlineScheduler`). Returns the run's
    :class:`PipelineStats`."""
    from detta_studio.progress import progress as progress_bar

    stages = stages or build_stages(config, recording)
    if stages.tracker is not None:
        stages.tracker.reset()  # prebuilt stages may have run before: start from no tracks
    sinks = list(sinks)
    schedule = config.schedule
    slots = TrackSlots()  # one slot table for all per-track state of this run
    schedulers = schedulers or {}
    adaptive = schedule.adaptive or any(getattr(scheduler, "adaptive", False) for scheduler in schedulers.values())
    head = skeleton = None
    if stages.head is not None:
        head = _AnalysisStage(stages.head, schedulers.get("head") or FreeFlightScheduler(schedule.head_stride, schedule.stagger, adaptive,
                                                                                          schedule.head_reference_rate, slots),
                              HeadFilter(config.filter, adaptive, slots), HeadOrientation.empty)
    if stages.skeleton is not None:
        skeleton = _AnalysisStage(stages.skeleton, schedulers.get("skeleton") or FreeFlightScheduler(schedule.skeleton_stride, schedule.stagger,
                                                                                                      adaptive, schedule.skeleton_reference_rate, slots),
                                  SkeletonFilter(config.filter, adaptive, slots), Skeleton.empty)
    truth = recording.ground_truth() if recording is not None else {}  # {} without ground truth; sinks (metrics) get it with each result
    if config.tracker == GROUND_TRUTH_TRACKER and not truth:
        where = recording.path if recording is not None else "the live source"
        raise DettaError(f"{where}: tracker '{GROUND_TRUTH_TRACKER}' needs ground-truth tracks (/detta/gt/tracks)")
    needs_depth = "depth" in [name.strip() for name in config.detector.split(",")] and config.tracker != GROUND_TRUTH_TRACKER
    if source is None:
        start, stop = frames
        stop = len(recording) if stop is None else min(stop, len(recording))
        source, total = recording.frames(start, stop, depth=needs_depth), max(stop - start, 0)
    else:
        total = None
    stats = PipelineStats()
    clock = time.perf_counter
    run_start = clock()
    tick = clock()
    for frame in progress_bar(source, desc="detta run", total=total, enabled=progress):
        timings = {"read": clock() - tick}
        tick = clock()
        frame_truth = truth.get(frame.index)
        if config.tracker == GROUND_TRUTH_TRACKER:
            detections = Detections.empty("gt")
            tracks = ground_truth_tracks(frame_truth)
            timings["detect"], timings["track"] = 0.0, clock() - tick
        else:
            detections = stages.detector.detect(frame)
            timings["detect"] = clock() - tick
            tick = clock()
            tracks = stages.tracker.update(detections, frame.timestamp_ns, frame)
            timings["track"] = clock() - tick
        results: dict[str, Any] = {}
        filter_s = 0.0
        for name, stage, scale in (("head", head, None), ("skeleton", skeleton, tracks.boxes[:, 3])):
            if stage is None:
                timings[name] = 0.0
                continue
            tick = clock()
            raw, count = stage.observe(frame, tracks, scale)
            timings[name] = clock() - tick
            stats.analysed[name] += count
            stats.per_frame_s[name].append(timings[name])
            stats.per_frame_analyses[name].append(count)
            tick = clock()
            results[name] = (raw, stage.filter(tracks, frame.timestamp_ns, raw))
            filter_s += clock() - tick
        timings["filter"] = filter_s
        head_raw, head_filtered = results.get("head", (None, None))
        skeleton_raw, skeleton_filtered = results.get("skeleton", (None, None))
        tick = clock()
        result = FrameResult(frame, detections, tracks, head_raw, head_filtered, skeleton_raw, skeleton_filtered, frame_truth,
                             dict(timings))  # the stages before the sinks
        for sink in sinks:
            sink.write(result)
        timings["sinks"] = clock() - tick
        for name, seconds in timings.items():
            stats.seconds[name] += seconds
        stats.frames += 1
        stats.track_frames += len(tracks)
        stats.track_ids.update(tracks.ids.tolist())
        tick = clock()
    stats.wall_s = clock() - run_start
    for name, module in (("head", stages.head), ("skeleton", stages.skeleton)):
        cost = getattr(module, "cost", None)
        if cost is not None and hasattr(cost, "to_json"):
            stats.module_cost[name] = cost.to_json()
    return stats


def format_stats(report: dict) -> str:
    """The stats JSON of a run as a short table: stage, ms/frame, Hz."""
    lines = [f"{report['frames']} frames in {report['seconds']:.2f} s: {report['hz'] or 0:.1f} Hz end to end",
             f"{'stage':<10} {'ms/frame':>9} {'Hz':>9}"]
    for name, stage in report["stages"].items():
        hz = "–" if stage["hz"] is None else f"{stage['hz']:.1f}"
        lines.append(f"{name:<10} {stage['ms_per_frame']:>9.2f} {hz:>9}")
    analysis = report["analysis_stage_hz"]
    lines.append(f"analysis stage (head + skeleton + filter): {'–' if analysis is None else f'{analysis:.1f}'} Hz")
    for name, analysed in report["analysed"].items():
        if analysed["track_frames"]:
            lines.append(f"{name}: {analysed['track_frames']} analyses, {analysed['per_frame']:.2f} per frame, "
                         f"{100 * analysed['share']:.0f} % of track-frames")
    return "\n".join(lines)
