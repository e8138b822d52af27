"""The deadline scheduler against fixed strides at equal modelled cost, replayed over cached observations.

A real-time run's quality depends on the machine's load (a busy frame leaves less time to analyse). This replay
does not: the analysis modules' stride-1 observations of a recording are cached
(:func:`~detta_studio.evaluate.observations.recording_observations`), each module's cost is a fixed
:class:`~detta_studio.live.deadline.CostModel` (seconds per call + per crop), and a scheduler chooses per frame
which tracks a module analyses — only those observations reach the filter, the others are predicted, exactly as in
:func:`~detta_studio.evaluate.freeflight.replay`. Only tracks the tracker has confirmed may be analysed (the
pipeline's rule); every live track with ground truth is scored, in every frame.

:func:`equal_cost_comparison`: per module and fixed stride s, the fixed (staggered) schedule's quality and modelled
cost, and the deadline scheduler's at the largest per-frame budget whose total modelled cost is no more than the
fixed schedule's (found by bisection over the budget). Each module is planned on its own budget, so the head's PCO
and the skeleton's PCKh are each compared at that module's equal cost. Deterministic.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from detta_studio.evaluate.freeflight import ObservationSet
from detta_studio.metrics import OrientationAccumulator, SkeletonAccumulator
from detta_studio.filters import FilterConfig, FreeFlightScheduler, HeadFilter, SkeletonFilter
from detta_studio.filters.slots import TrackSlots
from detta_studio.live.deadline import CostModel, DeadlinePlanner
from detta_studio.types import HeadOrientation, Skeleton, TrackState

MODULES = ("head", "skeleton")

BUDGET_STEPS = 14
"""Bisection steps of the per-frame budget (the budget is then known to 2^-14 of its bracket)."""


def confirmed_mask(results_path, observations: ObservationSet) -> np.ndarray:
    """(F, P) bool: the track of column p is confirmed in frame f, read from the results MCAP's ``/detta/tracks``
    that ``observations`` came from (columns are the file's distinct track ids, sorted, as there)."""
    from detta_studio.recording import channels
    from detta_studio.recording.reader import Recording

    with Recording(results_path) as recording:
        tracks = {int(m["frame"]): channels.decode_tracks(m) for m in recording.json_messages(channels.TRACKS)}
    ids = np.unique(np.concatenate([t.ids for t in tracks.values()] or [np.zeros(0, np.int64)]))
    if len(ids) != observations.tracks:
        raise ValueError(f"{results_path}: {len(ids)} track ids, the observation set has {observations.tracks}")
    confirmed = np.zeros(observations.alive.shape, bool)
    for frame, frame_tracks in tracks.items():
        if frame < observations.frames and len(frame_tracks):
            confirmed[frame, np.searchsorted(ids, frame_tracks.ids)] = frame_tracks.state == TrackState.CONFIRMED
    return confirmed


@dataclass
class ReplayResult:
    """One module's replay: ``quality`` (PCO % for the head, mean PCKh % for the skeleton), ``analyses``
    (track-frames analysed), ``cost_s`` (modelled seconds, summed over frames), ``track_frames`` eligible."""

    quality: float | None
    analyses: int
    cost_s: float
    track_frames: int
    frame_costs_s: list[float]

    def to_json(self) -> dict:
        share = self.analyses / self.track_frames if self.track_frames else None
        return {"quality": self.quality, "analyses": self.analyses, "cost_ms": 1e3 * self.cost_s,
                "effective_stride": (1.0 / share) if share else None}


def replay_module(observations: ObservationSet, eligible: np.ndarray, module: str, scheduler, cost: CostModel,
                  filter_config: FilterConfig = FilterConfig(), begin_frame: Callable[[], None] | None = None,
                  slots: TrackSlots | None = None, observe: Callable[[object, object], None] | None = None) -> ReplayResult:
    """Replays one module (``"head"`` or ``"skeleton"``) with ``scheduler`` (``select(ids, None, eligible)``: one
    that reads no motion rates) over ``observations``;
    ``eligible`` (F, P) bool: tracks that may be analysed; ``cost``: the modelled cost of each frame's call;
    ``begin_frame``: called before each frame's ``select`` (a deadline planner's frame start); ``slots``: the
    slot table the scheduler uses (default: a new one); ``observe``: given each frame's observations of the
    chosen tracks and the filter's estimates after them (a deadline scheduler's
    :meth:`~detta_studio.live.deadline.DeadlineScheduler.observe`)."""
    slots = TrackSlots() if slots is None else slots
    filtered = (HeadFilter if module == "head" else SkeletonFilter)(filter_config, False, slots)
    score = OrientationAccumulator() if module == "head" else SkeletonAccumulator()
    analyses, track_frames, frame_costs = 0, 0, []
    for frame in range(observations.frames):
        ids = np.flatnonzero(observations.alive[frame])
        t_ns = int(round(observations.timestamps_s[frame] * 1e9))
        boxes = None if observations.boxes_px is None else observations.boxes_px[frame, ids]
        if begin_frame is not None:
            begin_frame()
        frame_eligible = eligible[frame, ids]
        due = ids[scheduler.select(ids, None, frame_eligible)]
        analyses += len(due)
        frame_costs.append(cost.predict(len(due)))
        track_frames += int(frame_eligible.sum())
        if module == "head":
            seen = due[np.isfinite(observations.raw_yaw[frame, due])]  # the module found no head elsewhere
            observed = HeadOrientation(seen, observations.raw_yaw[frame, seen], observations.raw_kappa[frame, seen])
            estimate = filtered.step(ids, t_ns, observed)
            if observe is not None:
                observe(observed, estimate)
            yaw = np.full(observations.tracks, np.nan)
            yaw[estimate.track_ids] = estimate.yaw_rad
            scored = ids[np.isfinite(observations.truth_yaw[frame, ids])]
            score.add(yaw[scored], observations.truth_yaw[frame, scored])
        else:
            observed = Skeleton(due, observations.raw_joints[frame, due], observations.raw_confidence[frame, due],
                                observations.raw_visible[frame, due])
            estimate = filtered.step(ids, t_ns, observed, boxes)
            if observe is not None:
                observe(observed, estimate)
            joints = np.full((observations.tracks, *observations.raw_joints.shape[2:]), np.nan)
            valid = np.zeros(observations.raw_visible.shape[1:], bool)
            joints[estimate.track_ids], valid[estimate.track_ids] = estimate.joints_px, estimate.visible
            score.add(joints[ids], valid[ids], observations.truth_joints[frame, ids], observations.truth_visible[frame, ids],
                      observations.head_size_px[frame, ids])
    result = score.result()
    quality = (result["pco"] if module == "head" else result["pckh"]["mean"]) if result else None
    return ReplayResult(quality, analyses, float(sum(frame_costs)), track_frames, frame_costs)


def replay_fixed(observations: ObservationSet, eligible: np.ndarray, module: str, stride: int, cost: CostModel,
                 filter_config: FilterConfig = FilterConfig()) -> ReplayResult:
    """The fixed, staggered stride-``stride`` schedule (the pipeline's :class:`FreeFlightScheduler`)."""
    slots = TrackSlots()
    return replay_module(observations, eligible, module, FreeFlightScheduler(stride, slots=slots), cost, filter_config, slots=slots)


def replay_deadline(observations: ObservationSet, eligible: np.ndarray, module: str, budget_s: float | Sequence[float],
                    cost: CostModel, filter_config: FilterConfig = FilterConfig()) -> ReplayResult:
    """The deadline scheduler with the fixed cost model ``cost`` and ``budget_s`` seconds of analysis per frame:
    one value for every frame, or one per frame."""
    planner = DeadlinePlanner([module], {module: CostModel(cost.per_call_s, cost.per_crop_s)})
    budgets = iter(np.broadcast_to(np.asarray(budget_s, np.float64), (observations.frames,)).tolist())
    scheduler = planner.scheduler(module)
    return replay_module(observations, eligible, module, scheduler, cost, filter_config,
                         begin_frame=lambda: planner.begin_frame(budget_s=next(budgets)), slots=planner.slots,
                         observe=scheduler.observe)


def deadline_at_cost(observations: ObservationSet, eligible: np.ndarray, module: str, target_cost_s: float, cost: CostModel,
                     filter_config: FilterConfig = FilterConfig()) -> tuple[float, ReplayResult]:
    """(budget s per frame, result): the deadline scheduler at the largest per-frame budget (to
    :data:`BUDGET_STEPS` bisection steps) whose total modelled cost is at most ``target_cost_s``."""
    frames = max(observations.frames, 1)
    low, high = 0.0, 2.0 * target_cost_s / frames + cost.predict(1)
    best = (low, replay_deadline(observations, eligible, module, low, cost, filter_config))
    for _ in range(BUDGET_STEPS):
        middle = 0.5 * (low + high)
        result = replay_deadline(observations, eligible, module, middle, cost, filter_config)
        if result.cost_s <= target_cost_s:
            low, best = middle, (middle, result)
        else:
            high = middle
    return best


def equal_cost_comparison(observations: ObservationSet, eligible: np.ndarray, costs: dict[str, CostModel],
                          strides: Sequence[int] = (2, 3, 5), filter_config: FilterConfig = FilterConfig(),
                          constant: bool = True) -> list[dict]:
    """Per fixed stride, per module present in ``observations``: ``{"stride", "module", "fixed": ReplayResult
    JSON, "deadline": ..., "deadline_constant": ... + "budget_ms"}``. ``deadline``: the deadline scheduler given, in
    each frame, the modelled time the fixed schedule spent in that frame (the same cost frame by frame: only the
    choice of tracks differs); ``deadline_constant``: one budget for every frame, the largest whose total is no
    more than the fixed schedule's (as a real-time run has: the frame's time, not the fixed schedule's)."""
    present = {"head": observations.has_head, "skeleton": observations.has_skeleton}
    rows = []
    for stride in strides:
        for module in MODULES:
            if not present[module]:
                continue
            fixed = replay_fixed(observations, eligible, module, stride, costs[module], filter_config)
            matched = replay_deadline(observations, eligible, module, fixed.frame_costs_s, costs[module], filter_config)
            row = {"stride": stride, "module": module, "fixed": fixed.to_json(), "deadline": matched.to_json()}
            if constant:
                budget_s, deadline = deadline_at_cost(observations, eligible, module, fixed.cost_s, costs[module], filter_config)
                row["deadline_constant"] = {**deadline.to_json(), "budget_ms": 1e3 * budget_s}
            rows.append(row)
    return rows
