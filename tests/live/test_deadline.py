"""The deadline scheduler with fixed costs: its choices, the budget, priorities, strides under load and with room."""

from __future__ import annotations

import numpy as np
import pytest

from detta_studio.filters import FreeFlightScheduler
from detta_studio.live.deadline import CostModel, DeadlinePlanner

HEAD = CostModel(per_call_s=0.002, per_crop_s=0.001)
SKELETON = CostModel(per_call_s=0.0, per_crop_s=0.020)


def planner() -> DeadlinePlanner:
    return DeadlinePlanner(["head", "skeleton"],
                           {"head": CostModel(HEAD.per_call_s, HEAD.per_crop_s), "skeleton": CostModel(SKELETON.per_call_s, SKELETON.per_crop_s)})


def run_frames(plan: DeadlinePlanner, ids: np.ndarray, budgets: list[float], rates=None, eligible=None) -> list[dict]:
    head, skeleton = plan.scheduler("head"), plan.scheduler("skeleton")
    choices = []
    for budget in budgets:
        plan.begin_frame(budget_s=budget)
        head_rate = skeleton_rate = None if rates is None else rates
        choice = {"head": head.select(ids, head_rate, eligible), "skeleton": skeleton.select(ids, skeleton_rate, eligible)}
        choices.append(choice)
    return choices


def cost_of(choice: dict) -> float:
    return HEAD.predict(int(choice["head"].sum())) + SKELETON.predict(int(choice["skeleton"].sum()))


def test_first_frames_take_new_tracks_first_within_the_budget() -> None:
    ids = np.arange(10, 20)
    first, second = run_frames(planner(), ids, [0.060, 0.060])
    # Frame 0: every track is new to both modules; the head's ten (2 + 10 × 1 ms) then two skeletons (40 ms) fit.
    assert first["head"].all()
    assert first["skeleton"].tolist() == [True, True] + [False] * 8
    # Frame 1: the eight tracks the skeleton has never seen come first: three fit (60 ms), nothing else does.
    assert second["skeleton"].tolist() == [False, False, True, True, True] + [False] * 5
    assert not second["head"].any()
    assert cost_of(first) <= 0.060 + 1e-12 and cost_of(second) <= 0.060 + 1e-12


def test_budget_is_respected_and_strides_follow_the_load() -> None:
    ids = np.arange(10)
    plan = planner()
    choices = run_frames(plan, ids, [0.060] * 200)
    assert all(cost_of(choice) <= 0.060 + 1e-12 for choice in choices)
    steady = choices[20:]
    # 60 ms a frame: the head on all 10 tracks (12 ms) and two skeletons (40 ms): skeleton stride 5, head stride 1.
    assert all(choice["head"].all() for choice in steady)
    assert all(choice["skeleton"].sum() == 2 for choice in steady)
    report = plan.report()
    assert report["head"]["effective_stride"] == pytest.approx(1.0, abs=0.02)
    assert report["skeleton"]["effective_stride"] == pytest.approx(5.0, abs=0.1)
    # The first frame's ten new skeletons fit no stride: priority order (new first, then the stalest), then
    # phase-locked onto the staggered stride 5 once its due sets have fitted for long enough: from then on the
    # choices are FreeFlightScheduler(5)'s, every skeleton every 5th frame.
    fixed = FreeFlightScheduler(5)
    fixed_choices = np.array([fixed.select(ids) for _ in choices])
    analysed = np.array([choice["skeleton"] for choice in choices])
    assert np.array_equal(analysed[100:], fixed_choices[100:])
    assert not np.array_equal(analysed[:60], fixed_choices[:60])  # the priority order's rotation differs

    # Under more load (20 ms budget) strides rise; with room (300 ms) they fall back to 1.
    tight = run_frames(plan, ids, [0.020] * 50)
    assert all(cost_of(choice) <= 0.020 + 1e-12 for choice in tight)
    head_per_frame = np.mean([choice["head"].sum() for choice in tight])
    skeleton_per_frame = np.mean([choice["skeleton"].sum() for choice in tight])
    assert head_per_frame < 10 and 0 < skeleton_per_frame < 1  # both strides up; stale skeletons still come back
    roomy = run_frames(plan, ids, [0.300] * 5)
    assert all(choice["head"].all() and choice["skeleton"].all() for choice in roomy)


def test_choices_are_deterministic_given_the_costs() -> None:
    ids = np.array([3, 7, 11, 12, 40, 41])
    rates = np.array([0.1, 0.9, 0.2, 0.5, 0.05, 0.3])
    budgets = [0.030, 0.045, 0.025, 0.060] * 10
    a = run_frames(planner(), ids, budgets, rates)
    b = run_frames(planner(), ids, budgets, rates)
    assert all(np.array_equal(x[m], y[m]) for x, y in zip(a, b) for m in ("head", "skeleton"))


def single(module: str, cost: CostModel) -> DeadlinePlanner:
    return DeadlinePlanner([module], {module: CostModel(cost.per_call_s, cost.per_crop_s)})


def counts_of(plan: DeadlinePlanner, module: str, ids: np.ndarray, budget: float, rates: np.ndarray, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(per-track analyses after a 10-frame start, the (frames - 10, N) choices) of one module's planner."""
    scheduler = plan.scheduler(module)
    choices = []
    for _ in range(frames):
        plan.begin_frame(budget_s=budget)
        choices.append(scheduler.select(ids, rates))
    steady = np.array(choices[10:])
    return steady.sum(axis=0), steady


def test_round_robin_whatever_the_motion_rates() -> None:
    ids = np.arange(6)
    rates = np.array([0.4, 0.4, 0.4, 0.05, 0.05, 0.05])  # read by no rule: the choices are those without rates
    for module, cost in (("head", HEAD), ("skeleton", SKELETON)):
        counts, steady = counts_of(single(module, cost), module, ids, cost.predict(3), rates, 130)
        _, without = counts_of(single(module, cost), module, ids, cost.predict(3), None, 130)
        assert np.array_equal(steady, without)
        for track in range(6):  # evenly spread: every track every other frame, none bunched
            assert np.diff(np.flatnonzero(steady[:, track])).tolist() == [2] * (counts[track] - 1)


@pytest.mark.parametrize("module, cost", [("head", HEAD), ("skeleton", SKELETON)])
@pytest.mark.parametrize("tracks, stride", [(12, 3), (11, 3), (11, 5), (7, 2)])
def test_with_constant_costs_and_a_fixed_set_of_tracks_the_plan_is_a_staggered_stride(module, cost, tracks, stride) -> None:
    """Given in each frame the time a staggered fixed stride spends there, the planner analyses every track every
    ``stride`` frames, in groups of the fixed stride's sizes that repeat with its period: the fixed schedule up to
    which track is in which group (no residual is known, so the head's weights are all 1)."""
    ids = np.arange(tracks)
    fixed = FreeFlightScheduler(stride)
    fixed_choices = [fixed.select(ids) for _ in range(60)]
    plan = single(module, cost)
    scheduler = plan.scheduler(module)
    choices = []
    for fixed_choice in fixed_choices:
        plan.begin_frame(budget_s=cost.predict(int(fixed_choice.sum())))
        choices.append(scheduler.select(ids))
    choices, fixed_choices = np.array(choices), np.array(fixed_choices)
    assert np.array_equal(choices.sum(axis=1), fixed_choices.sum(axis=1))  # the same cost, frame by frame
    assert choices[0].all()  # all new in the first frame
    for track in range(tracks):
        assert np.diff(np.flatnonzero(choices[stride:, track])).tolist() == [stride] * (60 // stride - 2)
    groups = sorted(int(choices[frame].sum()) for frame in range(stride, 2 * stride))
    assert groups == sorted(int(fixed_choices[frame].sum()) for frame in range(stride, 2 * stride))
    assert np.array_equal(choices[stride:-stride], choices[2 * stride:])  # the groups repeat with the period


def test_a_burst_of_new_tracks_is_taken_first_then_spread_evenly() -> None:
    plan = single("skeleton", SKELETON)
    scheduler = plan.scheduler("skeleton")
    old, chosen = np.arange(4), []
    for frame in range(64):
        ids = old if frame < 20 else np.arange(12)  # eight tracks are born at frame 20
        plan.begin_frame(budget_s=SKELETON.predict(3))
        due = scheduler.select(ids)
        chosen.append(np.isin(np.arange(12), ids[due]))
    chosen = np.array(chosen)
    # The eight new tracks first (three a frame: frames 20, 21 and two in 22), before any old one comes back.
    assert chosen[20, 4:7].all() and chosen[21, 7:10].all() and chosen[22, 10:12].all()
    assert not chosen[20:22, :4].any()
    # The burst fits no stride (every stride's due set holds the new tracks): priority order, then phase-locked
    # onto stride 4 once its due sets have fitted for four of its periods: every track every 4th frame (12 tracks,
    # 3 a frame), no bunching after the burst.
    for track in range(12):
        gaps = np.diff(np.flatnonzero(chosen[44:, track]))
        assert gaps.tolist() == [4] * len(gaps)


def test_ineligible_tracks_are_never_analysed_and_new_tracks_jump_the_queue() -> None:
    plan = planner()
    ids = np.arange(8)
    eligible = np.array([True] * 6 + [False] * 2)
    choices = run_frames(plan, ids, [0.050] * 30, eligible=eligible)
    assert not any(choice["head"][6:].any() or choice["skeleton"][6:].any() for choice in choices)
    grown = np.arange(9)  # track 8 is born
    (choice,) = run_frames(plan, grown, [0.050], eligible=np.append(eligible, True))
    assert choice["skeleton"][8] and choice["head"][8]


def test_cost_model_learns_per_call_and_per_crop_costs() -> None:
    model = CostModel()
    for crops in [1, 5, 2, 8, 3, 6, 4, 7] * 10:
        model.observe(0.004 + 0.0015 * crops, crops)
    assert model.per_call_s == pytest.approx(0.004, rel=0.02)
    assert model.per_crop_s == pytest.approx(0.0015, rel=0.02)
    constant = CostModel()
    for _ in range(20):
        constant.observe(0.025, 1)  # one crop at a time: all of it is the crop's
    assert constant.predict(3) == pytest.approx(0.075, rel=0.01)


def test_deadline_mode_reads_the_clock_and_keeps_a_reserve() -> None:
    now = [100.0]
    plan = DeadlinePlanner(["skeleton"], costs={"skeleton": CostModel(0.0, 0.010)}, clock=lambda: now[0])
    scheduler = plan.scheduler("skeleton")
    ids = np.arange(10)
    plan.begin_frame(deadline_s=100.035)
    assert scheduler.select(ids).sum() == 3  # 35 ms left, nothing known about the rest of the frame
    now[0] += 0.040  # the frame took 30 ms of analyses + 10 ms more: 5 ms late
    plan.end_frame()
    margin = 0.002 * (1 - 0.025)  # a late frame widens the margin by one step
    assert plan.reserve_s == pytest.approx(0.010 + margin)
    plan.begin_frame(deadline_s=now[0] + 0.035)
    assert scheduler.select(ids).sum() == 2  # 35 ms − 12 ms reserve
    assert plan.budgets_s == pytest.approx([0.035, 0.025 - margin])


def late_share(frames: int = 3000) -> float:
    """The share of late frames after the first 1000 of a noisy run: 50 heads at 1 ms each, a 60 ms deadline, and
    beyond the analyses 10 ms, with 30 ms more in one frame of five."""
    now = [0.0]
    plan = DeadlinePlanner(["head"], costs={"head": CostModel(0.0, 0.001)}, clock=lambda: now[0])
    scheduler = plan.scheduler("head")
    ids, late = np.arange(50), []
    rng = np.random.default_rng(0)
    for _ in range(frames):
        deadline = now[0] + 0.060
        plan.begin_frame(deadline_s=deadline)
        now[0] += 0.001 * scheduler.select(ids).sum() + 0.010 + (0.030 if rng.random() < 0.2 else 0.0)
        late.append(now[0] > deadline)
        plan.end_frame()
        now[0] += 0.010
    return float(np.mean(late[1000:]))


def test_the_margin_settles_where_the_allowed_share_of_frames_is_late(monkeypatch: pytest.MonkeyPatch) -> None:
    from detta_studio.live import deadline

    assert 0.01 < late_share() < 0.04  # about OVER_BUDGET_SHARE
    monkeypatch.setattr(deadline, "MARGIN_STEP_S", 0.0)
    assert late_share() > 0.05  # the mean + deviations of the rest alone: more than a p95 within the budget allows


def test_a_module_priced_out_by_a_load_spike_is_tried_again_and_measured_afresh() -> None:
    plan = DeadlinePlanner(["skeleton"], costs={"skeleton": CostModel(0.0, 0.200)})  # a spike: 200 ms per crop
    scheduler = plan.scheduler("skeleton")
    ids = np.arange(4)
    chosen = []
    for frame in range(200):
        plan.begin_frame(budget_s=0.065)
        due = scheduler.select(ids)
        chosen.append(int(due.sum()))
        if due.any():  # the spike is over by frame 40, while the module is idle
            plan.record_cost("skeleton", (0.020 if frame > 40 else 0.200) * due.sum(), int(due.sum()))
    first = chosen.index(1)
    # Idle for 15 frames, then decayed by 0.97 at each frame's start until 1 crop fits (0.2 · 0.97^k <= 0.065 from
    # k = 37): the 37th decay is at frame 15 + 36.
    assert first == 51 and sum(chosen[:first]) == 0
    # Measured afresh at 20 ms: from then on 3 crops a frame fit.
    assert chosen[first + 1:first + 10] == [3] * 9



def test_the_head_residual_is_the_angle_the_filter_left_between_observation_and_estimate() -> None:
    from detta_studio.live.deadline import analysis_residual, residual_weight
    from detta_studio.types import HeadOrientation

    observed = HeadOrientation(np.array([7, 3]), np.array([3.0, 0.5]), np.ones(2))
    estimate = HeadOrientation(np.array([3, 5, 7]), np.array([0.25, 1.0, -3.0]), np.ones(3))
    ids, residual = analysis_residual(observed, estimate)
    assert ids.tolist() == [7, 3]
    assert residual == pytest.approx([2 * np.pi - 6.0, 0.25])  # across ±π: the short way round
    weights = residual_weight(np.array([0.1, 0.3, np.nan, 0.2]))
    assert weights == pytest.approx([0.75, 1.25, 1.0, 1.0])  # (1 + r / mean) / 2, unknown = 1
    assert residual_weight(np.array([np.nan, np.nan])).tolist() == [1.0, 1.0]


def test_heads_the_filter_is_far_from_come_back_sooner_and_none_is_starved() -> None:
    """Six heads, time for four a frame: phase-locked at stride 2 (three a frame), the fourth analysis each
    frame goes by residual-weighted staleness, so the three heads the filter keeps missing take it."""
    from detta_studio.types import HeadOrientation

    plan = single("head", HEAD)
    scheduler = plan.scheduler("head")
    ids = np.arange(6)
    # Dealt in runs: heads 0-2 on one phase, 3-5 on the other. Heads 2, 4 and 5 keep surprising the filter.
    surprising, calm = np.array([2, 4, 5]), np.array([0, 1, 3])
    residual = np.where(np.isin(ids, surprising), 0.6, 0.05)
    chosen = []
    for _ in range(150):
        plan.begin_frame(budget_s=HEAD.predict(4))
        due = scheduler.select(ids)
        observed = HeadOrientation(ids[due], residual[due], np.ones(int(due.sum())))
        scheduler.observe(observed, HeadOrientation(ids, np.zeros(6), np.ones(6)))
        chosen.append(due)
    steady = np.array(chosen[20:])
    counts = steady.sum(axis=0)
    assert counts.sum() == 4 * len(steady)  # the budget is spent
    assert plan.report()["head"]["locked_share"] > 0.85
    assert counts[surprising].sum() > 1.5 * counts[calm].sum() and counts[surprising].min() >= counts[calm].max()
    assert all(np.diff(np.flatnonzero(steady[:, t])).tolist() == [2] * (counts[t] - 1) for t in calm)  # every 2nd frame
    # The same observations with the same costs: the same choices.
    again = single("head", HEAD)
    repeat = again.scheduler("head")
    for due in chosen:
        again.begin_frame(budget_s=HEAD.predict(4))
        assert np.array_equal(repeat.select(ids), due)
        repeat.observe(HeadOrientation(ids[due], residual[due], np.ones(int(due.sum()))), HeadOrientation(ids, np.zeros(6), np.ones(6)))


def test_the_skeletons_stay_round_robin_whatever_was_observed() -> None:
    from detta_studio.types import Skeleton

    ids = np.arange(6)
    plan, plain = single("skeleton", SKELETON), single("skeleton", SKELETON)
    observing, not_observing = plan.scheduler("skeleton"), plain.scheduler("skeleton")
    for frame in range(40):
        plan.begin_frame(budget_s=SKELETON.predict(2))
        plain.begin_frame(budget_s=SKELETON.predict(2))
        due = observing.select(ids)
        assert np.array_equal(due, not_observing.select(ids))
        joints = np.full((int(due.sum()), 8, 2), float(frame))
        observing.observe(Skeleton(ids[due], joints, np.ones((len(joints), 8)), np.ones((len(joints), 8), bool)), None)


@pytest.mark.parametrize("stride", [2, 3, 5])
def test_given_a_fixed_strides_time_with_tracks_coming_and_going_it_makes_the_fixed_strides_choices(stride) -> None:
    """Phase-locked: the phases are dealt as FreeFlightScheduler(s) deals them, births and deaths included, so given
    that stride's time frame by frame the planner analyses the same tracks (tracks born one by one: no frame's
    budget fits a smaller stride by chance)."""
    rng = np.random.default_rng(stride)
    alive = {0}
    fixed, plan = FreeFlightScheduler(stride), single("skeleton", SKELETON)
    scheduler = plan.scheduler("skeleton")
    for frame in range(200):
        if rng.random() < 0.3:
            alive.add(frame + 1)  # a birth
        if len(alive) > 3 and rng.random() < 0.1:
            alive.discard(min(alive, key=lambda track: (track * 7919) % 13))  # a death
        ids = np.array(sorted(alive))
        eligible = rng.random(len(ids)) > 0.05  # now and then a track the tracker lost this frame
        expected = fixed.select(ids, None, eligible)
        plan.begin_frame(budget_s=SKELETON.predict(int(expected.sum())))
        assert np.array_equal(scheduler.select(ids, None, eligible), expected), frame
    assert plan.report()["skeleton"]["locked_share"] == 1.0
