"""The deadline-driven free-flight scheduler: per frame, which tracks each module analyses so that the frame fits
its time budget.

:class:`FreeFlightScheduler` analyses every track every s-th frame whatever that costs. Here the stride is not
given: a :class:`DeadlinePlanner` knows each module's cost (a :class:`CostModel`: seconds per call + seconds per
crop, exponentially averaged from the module's own measurements) and, each frame, the time left until the frame's
deadline, and chooses the stride per module and frame: under load the strides rise, with room they fall back.

**Phase-locked onto the staggered fixed strides.** For every stride s in 1..:data:`MAX_STRIDE` the planner deals
each new track the phase a staggered ``FreeFlightScheduler(s)`` would deal it (the same function,
:func:`~detta_studio.filters.scheduler.deal_phases`). A module phase-locked at stride s analyses, each frame, its
**due set** under s: the tracks whose phase is due (frame ≡ phase mod s) and the tracks it never analysed (new, as
the fixed stride takes them), eligible ones only. Each frame:

1. a stride **falls** to the smallest s' whose due set has fitted in each of the last :data:`FALL_PERIODS` · s
   frames (four periods of the current stride). At a constant set of N ≥ s' tracks dealt evenly, in any s
   frames the due sets of s' hold more analyses than those of s, so some frame of every period fails and a
   budget that is a fixed stride's never makes it fall; one period (1 · s) did make it fall on the replays below;
2. while the due sets do not fit, a stride **rises** at once, one step at a time for the module with the fewest
   frames per crop-second (stride / cost per crop: the balance between the modules that the priority order below
   strikes), until the due sets fit; a stride reached so must also have held (its due set fitted in each of the
   last s − 1 frames: a whole cycle), else the module rises on. Past :data:`MAX_STRIDE` a module is not
   phase-locked (:data:`FREE`);
3. the due sets are analysed, and the time left goes to the other tracks in **priority order**: a track new to
   the module first, then the largest **weighted staleness** per second of compute, ``frames since the track's
   last analysis × weight / cost per crop`` (ties to the earlier module, then the lower track id). For the
   skeleton the weight is 1 (round robin); for the head (:data:`RESIDUAL_WEIGHTED`) it is
   ``(1 + r / mean r) / 2`` (:func:`residual_weight`), r being the angle the filter's estimate was still off the
   head's last observation after folding it in (:func:`analysis_residual`): a head the filter keeps missing comes
   back sooner. When some module is not phase-locked (a burst of new tracks that no stride's due set fits, or a
   crop dearer than any frame's room), the whole frame is planned in that priority order, every module's tracks
   competing (so that no module's tracks starve).

Given in every frame exactly the time a fixed staggered stride s spends there (the equal-cost replay of ``detta
bench realtime``, :func:`~detta_studio.live.replay.equal_cost_comparison`), the due set under s fits exactly and the
planner makes the fixed stride's choices in every frame. Where one frame's budget cannot tell s from a smaller
stride (after tracks born together, the group due next frame can be as small at s − 1: 11 tracks leave 2 at stride
4 and at stride 5) the planner takes the smaller, and it chooses the same tracks all the same, because
:func:`~detta_studio.filters.scheduler.deal_phases` deals tracks born together in runs (equal groups of two strides
are the same tracks); the next frame tells the strides apart. What :data:`FALL_PERIODS` and the head's residual
weighting were chosen on, and the per-cell figures: BENCHMARKS.md, "Real time: the deadline scheduler phase-locked
onto the staggered fixed strides" and "Tracks born together dealt in runs".

Analyses are taken while the predicted cost (per call, once per module that analyses anything, plus per crop)
fits the budget. A module that has analysed nothing for :data:`STALE_FRAMES` frames (e.g. priced out by a load
spike) has its cost estimate decayed until it fits again, and is then measured afresh: a stale estimate costs one
over-budget frame now and then instead of switching the module off for good. The plan is made for all modules
together at the first module's :meth:`DeadlineScheduler.select` of a frame. Given the costs, the budgets and the
observations the choices are deterministic.

Use: one planner per run, one :meth:`DeadlinePlanner.scheduler` per module (the call shape of
:class:`~detta_studio.filters.FreeFlightScheduler`), and per frame :meth:`DeadlinePlanner.begin_frame` with the
frame's deadline (or an explicit analysis budget) before the modules' ``select`` calls,
:meth:`DeadlinePlanner.observe` with what each module observed and its filter's estimates, and
:meth:`DeadlinePlanner.end_frame` when the frame's results have left (to learn the time the rest of the frame
takes after the analysis is planned).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from detta_studio.filters.scheduler import deal_phases, on_phase
from detta_studio.filters.slots import SlotChange, TrackSlots, reindex_rows

RESIDUAL_WEIGHTED = ("head",)
"""The modules whose tracks' staleness is weighted by the filter's residual after their last analysis (see the
module docstring: the skeleton's filter keeps too little of an innovation for its residual to be more than noise)."""

SMOOTHING = 0.2
"""Weight of the newest sample in every exponential average of this module (costs, the frame's reserve)."""

RESERVE_DEVIATIONS = 3.0
"""The reserve kept for the rest of the frame: mean + this many mean absolute deviations of the measured rest."""

OVER_BUDGET_SHARE = 0.025
"""The share of frames that may miss their deadline: half of what a 95th-percentile latency within the budget
allows. Each late frame adds (1 − this) × :data:`MARGIN_STEP_S` to the reserve, each frame on time takes this ×
the step off (down to 0): the reserve settles where this share of frames are late, whatever makes them late (a
load spike, the detector, the sinks), which a mean + deviations of the measured rest alone does not ensure."""

MARGIN_STEP_S = 0.002
"""Step of that margin, s: a late frame makes room for about 2 ms more from the next frame on."""

MAX_STRIDE = 30
"""The longest stride a module is phase-locked at (2 s at 15 fps); beyond it, the module's analyses are taken in
priority order (see the module docstring)."""

FREE = MAX_STRIDE + 1
"""The stride value of a module not phase-locked: its analyses are taken in priority order."""

FALL_PERIODS = 4
"""A module's stride falls from s to a smaller s' once the due set of s' has fitted in each of the last
``FALL_PERIODS · s`` frames (four periods of the current stride; from priority order, of s'; see the module
docstring)."""

ROUNDING_S = 1e-12
"""Slack on the budget comparison: a plan costing the budget exactly, summed in another order, still fits."""

STALE_FRAMES = 15
"""A module that has analysed nothing for this many frames has a stale cost estimate: it decays from then on."""

STALE_DECAY = 0.97
"""Per frame, a stale estimate is multiplied by this: a module that a load spike priced out of the budget is tried
again (about 40 frames later at a 3.4× overestimate) and measured afresh."""


def analysis_residual(observation, estimate) -> tuple[np.ndarray, np.ndarray]:
    """(track ids (M,), residual (M,) rad, NaN where unknown) of the heads in ``observation`` (a
    :class:`~detta_studio.types.HeadOrientation` of raw yaws): the angle between each observed yaw and the filter's
    estimate after folding it in (``estimate``, a HeadOrientation holding those tracks)."""
    order = np.argsort(estimate.track_ids)
    rows = order[np.minimum(np.searchsorted(estimate.track_ids, observation.track_ids, sorter=order), len(order) - 1)]
    found = estimate.track_ids[rows] == observation.track_ids
    residual = np.abs(np.angle(np.exp(1j * (observation.yaw_rad - estimate.yaw_rad[rows]))))
    return observation.track_ids, np.where(found & np.isfinite(residual), residual, np.nan)


def residual_weight(residual: np.ndarray) -> np.ndarray:
    """(N,) weight of each of N tracks' staleness from its residual: ``(1 + residual / mean residual) / 2``, 1
    where unknown (the weights' mean is 1, so a weighted module competes with the others as before). Scale-free: no
    constant is fitted."""
    known = np.isfinite(residual)
    mean = residual[known].mean() if known.any() else 0.0
    if mean <= 0:
        return np.ones(len(residual))
    return 0.5 + 0.5 * np.where(known, residual, mean) / mean


@dataclass
class CostModel:
    """Predicted seconds of one module call on ``n`` crops: ``per_call_s + n · per_crop_s`` (0 for n = 0).

    :meth:`observe` folds in one measured call: exponentially averaged sums of crops, seconds and their products
    give a least-squares line; while the crop counts barely vary the per-call part is kept and the rest is
    charged to the crops. Both parts stay >= 0. :meth:`decay` lowers an estimate that has not been measured for
    long (see :data:`STALE_FRAMES`)."""

    per_call_s: float = 0.0
    per_crop_s: float = 0.0
    smoothing: float = SMOOTHING
    _moments: np.ndarray | None = field(default=None, repr=False)  # EWMA of (n, t, n², n·t)
    _stale: bool = field(default=False, repr=False)

    def predict(self, crops: int) -> float:
        return 0.0 if crops <= 0 else self.per_call_s + crops * self.per_crop_s

    def decay(self, factor: float) -> None:
        """Lowers a stale estimate; the next :meth:`observe` starts the averages afresh."""
        self.per_call_s *= factor
        self.per_crop_s *= factor
        self._stale = True

    def observe(self, seconds: float, crops: int) -> None:
        if crops <= 0 or not np.isfinite(seconds):
            return
        sample = np.array([crops, seconds, crops * crops, crops * seconds], np.float64)
        if self._moments is None or self._stale:
            self._stale = False
            self._moments = sample
        else:
            self._moments += self.smoothing * (sample - self._moments)
        n, t, nn, nt = self._moments
        variance = nn - n * n
        if variance > 0.25:  # the crop counts vary enough to separate the two parts
            slope = (nt - n * t) / variance
            self.per_crop_s = max(slope, 0.0)
            self.per_call_s = max(t - self.per_crop_s * n, 0.0)
        if variance <= 0.25 or self.per_call_s + self.per_crop_s * n > t * 1.5:
            self.per_call_s = min(self.per_call_s, t)
            self.per_crop_s = max((t - self.per_call_s) / n, 0.0)

    def to_json(self) -> dict:
        return {"per_call_ms": 1e3 * self.per_call_s, "per_crop_ms": 1e3 * self.per_crop_s}


class _Average:
    """Exponential average of a value and of its absolute deviation."""

    def __init__(self, smoothing: float = SMOOTHING) -> None:
        self.smoothing = smoothing
        self.mean: float | None = None
        self.deviation = 0.0

    def add(self, value: float) -> None:
        if self.mean is None:
            self.mean = value
            return
        self.deviation += self.smoothing * (abs(value - self.mean) - self.deviation)
        self.mean += self.smoothing * (value - self.mean)


@dataclass
class _ModuleState:
    name: str
    cost: CostModel
    source: object | None = None  # the module's AnalysisCost record, polled each frame
    seen_calls: int = 0
    last_analysed: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (S,) frame, -1 = never
    residual: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float64))  # (S,) after the last analysis, NaN = unknown
    due_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # this frame's analysed track ids
    plan: np.ndarray | None = None  # (N,) bool: this frame's choice for the frame's track ids
    stride: int = 1  # the stride it is phase-locked at, FREE = none (priority order)
    fit_runs: np.ndarray = field(default_factory=lambda: np.zeros(MAX_STRIDE, np.int64))  # (K,) frames in a row each stride's due set fitted
    locked_frames: int = 0  # frames phase-locked (stride <= MAX_STRIDE), summed over the run
    frames: int = 0  # frames planned
    planned_cost_s: float = 0.0
    idle_frames: int = 0  # frames in a row in which the module analysed nothing
    analysed: int = 0  # track-frames analysed, summed over the run
    eligible: int = 0  # track-frames that could have been analysed


class DeadlinePlanner:
    """Plans all modules' analyses per frame within a time budget. ``modules``: module names in the order the
    pipeline calls them; ``costs``: initial cost models (default: unknown = 0, so the first frames analyse
    everything and measure); ``clock``: seconds, the same clock the deadlines use."""

    def __init__(self, modules: Sequence[str], costs: dict[str, CostModel] | None = None,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        costs = costs or {}
        self.modules = {name: _ModuleState(name, costs.get(name) or CostModel()) for name in modules}
        self.clock = clock
        self.phase = np.zeros((0, MAX_STRIDE), np.int64)  # (S, K) phase of each slot's track under strides 1..K, -1 free, -2 to deal
        self.slots = TrackSlots()
        self.slots.subscribe(self._apply)
        self.frame = -1
        self._deadline_s: float | None = None
        self._budget_s: float | None = None
        self._planned = False
        self._plan_started_s: float | None = None
        self._planned_total_s = 0.0
        self.reserve = _Average()  # seconds the frame takes beyond the planned analyses, after planning
        self.margin_s = 0.0  # more reserve while frames are late more often than OVER_BUDGET_SHARE
        self.budgets_s: list[float] = []  # per frame: the analysis budget the plan had

    def scheduler(self, module: str) -> DeadlineScheduler:
        """The scheduler of one module (what the pipeline calls ``select`` on)."""
        if module not in self.modules:
            raise ValueError(f"module {module!r} is not planned (planned: {', '.join(self.modules)})")
        return DeadlineScheduler(self, module)

    def bind_cost(self, module: str, cost_record) -> None:
        """Learn ``module``'s costs from its :class:`~detta_studio.analyze.AnalysisCost` record (read each frame)."""
        state = self.modules[module]
        state.source, state.seen_calls = cost_record, cost_record.calls

    def record_cost(self, module: str, seconds: float, crops: int) -> None:
        """Folds one measured call (``seconds`` for ``crops`` crops) into ``module``'s cost model."""
        self.modules[module].cost.observe(seconds, crops)

    def begin_frame(self, deadline_s: float | None = None, budget_s: float | None = None) -> None:
        """Starts a frame whose results must leave by ``deadline_s`` (on :attr:`clock`); or, with ``budget_s``,
        gives the seconds the analyses of this frame may take (no clock involved: deterministic)."""
        if (deadline_s is None) == (budget_s is None):
            raise ValueError("give exactly one of deadline_s and budget_s")
        for state in self.modules.values():
            source = state.source
            if source is not None and source.calls > state.seen_calls:
                state.cost.observe(source.last_call_s, source.last_crops)
                state.seen_calls = source.calls
            if state.idle_frames >= STALE_FRAMES:
                state.cost.decay(STALE_DECAY)
            state.plan = None
        self.frame += 1
        self._deadline_s, self._budget_s = deadline_s, budget_s
        self._planned = False

    def end_frame(self, now_s: float | None = None) -> None:
        """The frame's results have left: learns how long the frame took beyond its planned analyses and, with a
        deadline, whether it was met (the :data:`OVER_BUDGET_SHARE` margin)."""
        if self._plan_started_s is None:
            return
        now_s = self.clock() if now_s is None else now_s
        self.reserve.add(max(now_s - self._plan_started_s - self._planned_total_s, 0.0))
        if self._deadline_s is not None:
            over = 1.0 if now_s > self._deadline_s else 0.0
            self.margin_s = max(self.margin_s + MARGIN_STEP_S * (over - OVER_BUDGET_SHARE), 0.0)
        self._plan_started_s = None

    @property
    def reserve_s(self) -> float:
        """Seconds kept free for the rest of the frame after the analyses (the filters, sinks and misprediction):
        mean + :data:`RESERVE_DEVIATIONS` mean deviations of what that took, + the margin that keeps late frames
        to :data:`OVER_BUDGET_SHARE`."""
        if self.reserve.mean is None:
            return self.margin_s
        return self.reserve.mean + RESERVE_DEVIATIONS * self.reserve.deviation + self.margin_s

    def report(self) -> dict:
        """Per module: ``share`` of eligible track-frames analysed, ``effective_stride`` (1 / share),
        ``analysed`` / ``eligible`` counts and the learnt cost model."""
        report = {}
        for name, state in self.modules.items():
            share = state.analysed / state.eligible if state.eligible else None
            report[name] = {"share": share, "effective_stride": (1.0 / share) if share else None,
                            "analysed": state.analysed, "eligible": state.eligible,
                            "locked_share": state.locked_frames / state.frames if state.frames else None,
                            "cost": state.cost.to_json()}
        return report

    def observe(self, module: str, observation, estimate) -> None:
        """What ``module`` observed of this frame's analysed tracks (its raw observations) and the filter's
        estimates after folding them in (None = none): for a module of :data:`RESIDUAL_WEIGHTED` (the head: both
        :class:`~detta_studio.types.HeadOrientation`), each analysed track's residual (:func:`analysis_residual`)
        weighs its staleness from now on; for the others this does nothing."""
        state = self.modules[module]
        if module not in RESIDUAL_WEIGHTED or observation is None or estimate is None or not len(observation) or not len(state.due_ids):
            return
        ids, residual = analysis_residual(observation, estimate)
        analysed = np.isin(ids, state.due_ids)
        state.residual[self.slots.slots_of(ids[analysed])] = residual[analysed]

    # -- planning ---------------------------------------------------------------------------------------------------
    def _select(self, module: str, track_ids: np.ndarray, eligible: np.ndarray | None) -> np.ndarray:
        state = self.modules[module]
        track_ids = np.asarray(track_ids, np.int64).reshape(-1)
        eligible = np.ones(len(track_ids), bool) if eligible is None else np.asarray(eligible, bool)
        self.slots.sync(track_ids)
        self._deal_phases()
        slots = self.slots.slots
        if not self._planned:
            self._plan(track_ids, eligible)  # the other modules are taken to have the same tracks eligible
        elif state.plan is None or len(state.plan) != len(track_ids):
            self._plan(track_ids, eligible, only=module)  # ids changed since the frame's plan
        due = state.plan & eligible
        state.last_analysed[slots[due]] = self.frame
        state.residual[slots[due]] = np.nan  # until the module's observation says otherwise (see observe)
        state.due_ids = track_ids[due]
        state.idle_frames = 0 if due.any() else state.idle_frames + 1
        state.analysed += int(due.sum())
        state.eligible += int(eligible.sum())
        return due

    def _deal_phases(self) -> None:
        """Phases under every stride 1..:data:`MAX_STRIDE` for the tracks born this frame, dealt as a staggered
        :class:`~detta_studio.filters.FreeFlightScheduler` of that stride deals them."""
        born = np.flatnonzero(self.phase[:, 0] == -2)
        if not len(born):
            return
        for column in range(MAX_STRIDE):
            live = self.phase[:, column]
            self.phase[born, column] = deal_phases(live[live >= 0], len(born), self.frame, column + 1)

    def _available_s(self) -> float:
        if self._budget_s is not None:
            return self._budget_s
        return self._deadline_s - self.clock() - self.reserve_s

    def _plan(self, track_ids: np.ndarray, eligible: np.ndarray, only: str | None = None) -> None:
        """Chooses this frame's analyses of every module (or of ``only``, with what is left of the budget): each
        module's stride (:meth:`_choose_strides`) and the due set of its phases under it, then with the time left
        the other tracks in priority order."""
        if only is None:
            self._plan_started_s = self.clock()
            available = self._available_s()
            self.budgets_s.append(available)
            spent = 0.0
        else:
            available = self.budgets_s[-1] if self.budgets_s else self._available_s()
            spent = self._planned_total_s - self.modules[only].planned_cost_s
        names = [only] if only is not None else list(self.modules)
        rows = np.flatnonzero(eligible)
        slots = self.slots.slots[rows]
        due, costs = {}, {}
        for name in names:
            state = self.modules[name]
            due[name] = on_phase(self.frame, self.phase[slots], state.last_analysed[slots], np.arange(1, MAX_STRIDE + 1))
            counts = due[name].sum(axis=0)  # (K,) analyses of each stride's due set
            costs[name] = np.append(np.where(counts > 0, state.cost.per_call_s + counts * state.cost.per_crop_s, 0.0), 0.0)
        locked = self._choose_strides(names, costs, available - spent)
        for name in names:
            state = self.modules[name]
            state.plan = np.zeros(len(track_ids), bool)
            state.planned_cost_s = 0.0
            if only is None:
                state.frames += 1
                state.locked_frames += int(locked)
            if locked:
                state.plan[rows[due[name][:, state.stride - 1]]] = True
                state.planned_cost_s = float(costs[name][state.stride - 1])
                spent += state.planned_cost_s
        self._planned_total_s = self._spend_the_rest(names, track_ids, rows, spent, available)
        self._planned = True

    def _choose_strides(self, names: list[str], costs: dict[str, np.ndarray], available: float) -> bool:
        """Each module's stride this frame, from ``costs`` (per module (K + 1,): the modelled seconds of its due
        set under strides 1..K, then 0 for :data:`FREE`). A stride falls to the smallest s' whose due set has
        fitted in each of the last :data:`FALL_PERIODS` · s frames. While the due sets do not fit, the module with
        the fewest frames per second of crop cost (stride / cost per crop: the priority order's balance) rises by
        one, past :data:`MAX_STRIDE` to :data:`FREE`; a module that rose rises on until its stride has held, its
        due set fitting now and in each of the last s − 1 frames (a whole cycle; fewer at the start). Then counts,
        per module, which strides' due sets fitted beside the others' chosen ones. True when every module is
        phase-locked."""
        states = [self.modules[name] for name in names]
        for state in states:
            periods = np.arange(1, MAX_STRIDE + 1) if state.stride == FREE else state.stride  # FREE: the target's
            settled = np.flatnonzero(state.fit_runs[: state.stride - 1] >= FALL_PERIODS * periods)
            if len(settled):
                state.stride = int(settled[0]) + 1
        cost = lambda state: float(costs[state.name][state.stride - 1])  # noqa: E731
        total = sum(cost(state) for state in states)
        rose = []
        while total > available + ROUNDING_S and (rising := [state for state in states if state.stride < FREE]):
            state = min(rising, key=lambda state: state.stride / max(state.cost.per_crop_s, 1e-6))
            total -= cost(state)
            state.stride += 1
            total += cost(state)
            rose += [state] if state not in rose else []
        for state in rose:  # on until it has held: it fits now and fitted in the cycle's other frames
            while state.stride < FREE and not (total <= available + ROUNDING_S
                                               and state.fit_runs[state.stride - 1] >= min(state.stride - 1, state.frames)):
                total -= cost(state)
                state.stride += 1
                total += cost(state)
        for state in states:
            others = total - float(costs[state.name][state.stride - 1])
            fits = others + costs[state.name][:MAX_STRIDE] <= available + ROUNDING_S
            state.fit_runs = np.where(fits, state.fit_runs + 1, 0)
        return all(state.stride < FREE for state in states)

    def _spend_the_rest(self, names: list[str], track_ids: np.ndarray, rows: np.ndarray, spent: float, available: float) -> float:
        """Adds to the modules' plans, while the predicted cost fits ``available``, the eligible tracks (``rows``)
        not planned yet, in priority order: new to the module first, then the largest weighted staleness per
        second of crop cost, ties to the earlier module, then the lower track id. Returns the seconds planned."""
        slots = self.slots.slots
        keys, candidates = [], []
        for order, name in enumerate(names):
            state = self.modules[name]
            free = rows[~state.plan[rows]]
            last = state.last_analysed[slots[free]]
            staleness = (self.frame - last) * residual_weight(state.residual[slots[free]]) / max(state.cost.per_crop_s, 1e-6)
            for row, is_new, value in zip(free.tolist(), (last < 0).tolist(), staleness.tolist()):
                keys.append((0 if is_new else 1, -value if not is_new else 0.0, order, int(track_ids[row])))
                candidates.append((name, row))
        for index in sorted(range(len(keys)), key=keys.__getitem__):
            name, row = candidates[index]
            state = self.modules[name]
            cost = state.cost.per_crop_s + (0.0 if state.plan.any() else state.cost.per_call_s)
            if spent + cost <= available + ROUNDING_S:
                state.plan[row] = True
                state.planned_cost_s += cost
                spent += cost
        return spent

    def _apply(self, change: SlotChange) -> None:
        if change.source is not None:
            self.phase = reindex_rows(self.phase, change.source, fill=-1)
        self.phase[change.ended] = -1
        self.phase[change.started] = -2  # dealt at the track's first select (_deal_phases)
        for state in self.modules.values():
            if change.source is not None:
                state.last_analysed = reindex_rows(state.last_analysed, change.source, fill=-1)
                state.residual = reindex_rows(state.residual, change.source, fill=np.nan)
            reset = np.concatenate([change.started, change.ended])
            state.last_analysed[reset] = -1
            state.residual[reset] = np.nan


class DeadlineScheduler:
    """One module's view of a :class:`DeadlinePlanner`, with the call shape of
    :class:`~detta_studio.filters.FreeFlightScheduler` (one :meth:`select` per frame, after the planner's
    :meth:`~DeadlinePlanner.begin_frame`). ``uses_motion`` is False: it reads no motion rates."""

    uses_motion = False

    def __init__(self, planner: DeadlinePlanner, module: str) -> None:
        self.planner = planner
        self.module = module

    def select(self, track_ids: np.ndarray, motion_rate: np.ndarray | None = None, eligible: np.ndarray | None = None) -> np.ndarray:
        """(N,) bool: analyse this track now. ``track_ids`` (N,) live tracks, ``motion_rate``: not read (the call
        shape of :class:`~detta_studio.filters.FreeFlightScheduler`), ``eligible`` (N,) bool tracks that may be analysed now (None = all)."""
        return self.planner._select(self.module, track_ids, eligible)

    def observe(self, observation, estimate) -> None:
        """What the module observed of the tracks this frame's :meth:`select` chose and the filter's estimates
        after it (see :meth:`DeadlinePlanner.observe`)."""
        self.planner.observe(self.module, observation, estimate)
