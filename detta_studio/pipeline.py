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
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.filters import ATTRIBUTES, AnalysisStep, FilterConfig, SchedulerFactory
from detta_studio.filters import ScheduleConfig as ScheduleConfig  # part of PipelineConfig: importable from here
from detta_studio.filters.slots import TrackSlots
from detta_studio.types import Detections, FrameResult, GroundTruth, Tracks, TrackState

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
    skeleton: str = field(default="mediapipe", metadata={"help": f"skeleton module, or '{NO_MODULE}'"})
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


def ground_truth_tracks(truth: GroundTruth | None) -> Tracks:
    """The scored (not ignored) ground-truth boxes of a frame as confirmed tracks."""
    if truth is None:
        return Tracks.empty()
    tracks = truth.tracks.take(~truth.ignore)
    return Tracks(tracks.ids, tracks.boxes, tracks.age, np.full(len(tracks), TrackState.CONFIRMED, np.int8),
                  tracks.ground_xy, tracks.ground_velocity)


def analysis_steps(config: PipelineConfig, stages: Stages, schedulers: SchedulerFactory | None = None) -> dict[str, AnalysisStep]:
    """The :class:`~detta_studio.filters.AnalysisStep` of each module that is on, on one slot table (all per-track
    state of a run); ``schedulers``: default the free-flight scheduler of ``config.schedule``."""
    slots = TrackSlots()
    return {attribute: AnalysisStep.build(attribute, config.filter, config.schedule, slots, schedulers)
            for attribute in ATTRIBUTES if stages.module(attribute) is not None}


def run_pipeline(recording, config: PipelineConfig, sinks: Iterable[Sink] = (), progress: bool = True,
                 stages: Stages | None = None, frames: tuple[int, int | None] = (0, None),
                 schedulers: SchedulerFactory | None = None) -> PipelineStats:
    """Runs the pipeline over ``recording`` (a :class:`~detta_studio.recording.reader.Recording`) frames
    ``frames[0]`` … ``frames[1]`` (exclusive; None = to the end), feeding every sink. ``stages``: prebuilt stage
    instances (default: built from ``config``); ``schedulers``: which tracks each module analyses per frame
    (default: the free-flight scheduler of ``config.schedule``). Returns the run's :class:`PipelineStats`."""
    from detta_studio.progress import progress as progress_bar

    stages = stages or build_stages(config, recording)
    if stages.tracker is not None:
        stages.tracker.reset()  # prebuilt stages may have run before: start from no tracks
    sinks = list(sinks)
    steps = analysis_steps(config, stages, schedulers)
    truth = recording.ground_truth()  # {} without ground truth; sinks (metrics) get it with each result
    if config.tracker == GROUND_TRUTH_TRACKER and not truth:
        raise DettaError(f"{recording.path}: tracker '{GROUND_TRUTH_TRACKER}' needs ground-truth tracks (/detta/gt/tracks)")
    needs_depth = "depth" in [name.strip() for name in config.detector.split(",")] and config.tracker != GROUND_TRUTH_TRACKER
    start, stop = frames
    stop = len(recording) if stop is None else min(stop, len(recording))
    stats = PipelineStats()
    clock = time.perf_counter
    run_start = clock()
    tick = clock()
    for frame in progress_bar(recording.frames(start, stop, depth=needs_depth), desc="detta run", total=max(stop - start, 0), enabled=progress):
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
        eligible = tracks.state == TrackState.CONFIRMED
        for name in ATTRIBUTES:
            step = steps.get(name)
            if step is None:
                timings[name] = 0.0
                continue
            module = stages.module(name)
            tick = clock()
            due = step.select(tracks.ids, tracks.boxes, eligible)
            raw = step.observe(due, lambda rows: module.analyze(frame, tracks.take(rows)))
            timings[name] = clock() - tick
            count = int(due.sum())
            stats.analysed[name] += count
            stats.per_frame_s[name].append(timings[name])
            stats.per_frame_analyses[name].append(count)
            tick = clock()
            results[name] = (raw, step.fold(tracks.ids, tracks.boxes, frame.timestamp_ns, raw))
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
