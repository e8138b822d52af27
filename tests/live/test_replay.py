"""The equal-cost replay: the deadline scheduler and a fixed stride over the same observations and modelled costs."""

from __future__ import annotations

import numpy as np
import pytest

from detta_studio.evaluate.freeflight import ObservationSet
from detta_studio.filters import FreeFlightScheduler
from detta_studio.live.deadline import CostModel, DeadlinePlanner
from detta_studio.live.replay import deadline_at_cost, equal_cost_comparison, replay_deadline, replay_fixed, replay_module

HEAD = CostModel(per_call_s=0.002, per_crop_s=0.001)
FPS = 15.0


def turning_heads(frames: int = 150, still: int = 4, turning: int = 4, noise_rad: float = 0.1, seed: int = 0) -> ObservationSet:
    """``still`` people looking one way and ``turning`` people turning their heads to and fro (±1.5 rad at 0.5 Hz),
    all present throughout; the head module sees the truth + Gaussian noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / FPS
    people = still + turning
    truth = np.tile(rng.uniform(-np.pi, np.pi, people), (frames, 1))
    phases = rng.uniform(0, 2 * np.pi, turning)
    truth[:, still:] += 1.5 * np.sin(2 * np.pi * 0.5 * t[:, None] + phases)
    truth = np.angle(np.exp(1j * truth))
    raw = truth + rng.normal(0.0, noise_rad, truth.shape)
    return ObservationSet(timestamps_s=t, alive=np.ones((frames, people), bool), description={"source": "test"},
                          truth_yaw=truth, raw_yaw=raw, raw_kappa=np.full(truth.shape, 10.0))


@pytest.mark.parametrize("stride", [2, 3, 4, 5])
def test_at_the_fixed_strides_cost_frame_by_frame_the_deadline_scheduler_makes_its_choices(stride) -> None:
    observations = turning_heads()
    eligible = observations.alive
    fixed_choices, deadline_choices = [], []
    fixed = replay_fixed(observations, eligible, "head", stride, HEAD)
    replay_module(observations, eligible, "head", Recording(FreeFlightScheduler(stride), fixed_choices), HEAD)
    planner = DeadlinePlanner(["head"], {"head": CostModel(HEAD.per_call_s, HEAD.per_crop_s)})
    budgets = iter(fixed.frame_costs_s)
    deadline = replay_module(observations, eligible, "head", Recording(planner.scheduler("head"), deadline_choices), HEAD,
                             begin_frame=lambda: planner.begin_frame(budget_s=next(budgets)), slots=planner.slots)
    # Phase-locked onto the staggered stride whose time it is given: the same tracks in every frame, so the same
    # quality. Also where one frame's budget cannot tell the stride: 8 tracks born in frame 0 leave 2 due in frame 1
    # at stride 3 and at stride 4; the planner takes 3 there, but both strides' frame-1 group is the last 2 tracks.
    assert [f for f, (d, c) in enumerate(zip(deadline_choices, fixed_choices)) if d.tolist() != c.tolist()] == []
    assert deadline.analyses == fixed.analyses
    assert deadline.quality == fixed.quality
    assert planner.report()["head"]["locked_share"] == 1.0
    # An ordering that bunched the same number of analyses on the lowest ids would lose.
    bunched = replay_module(observations, eligible, "head", LowestIdsFirst(fixed), HEAD)
    assert bunched.analyses == fixed.analyses and bunched.quality < fixed.quality - 5


class Recording:
    """A scheduler that notes the track ids each ``select`` chose."""

    def __init__(self, scheduler, choices: list) -> None:
        self.scheduler, self.choices = scheduler, choices

    def select(self, ids, motion_rate, eligible):
        due = self.scheduler.select(ids, motion_rate, eligible)
        self.choices.append(ids[due])
        return due


class LowestIdsFirst:
    """A bad ordering for comparison: in each frame as many analyses as ``fixed`` made, on the lowest track ids."""

    def __init__(self, fixed) -> None:
        self.counts = iter([round((cost - HEAD.per_call_s) / HEAD.per_crop_s) if cost else 0 for cost in fixed.frame_costs_s])

    def select(self, ids, motion_rate, eligible):
        due = np.zeros(len(ids), bool)
        due[:next(self.counts)] = True
        return due


def test_a_constant_budget_costs_no_more_than_the_fixed_stride() -> None:
    observations = turning_heads(frames=90)
    fixed = replay_fixed(observations, observations.alive, "head", 3, HEAD)
    budget_s, deadline = deadline_at_cost(observations, observations.alive, "head", fixed.cost_s, HEAD)
    assert deadline.cost_s <= fixed.cost_s + 1e-12
    # The largest such budget: one crop more a frame would cost more than the fixed stride.
    assert replay_deadline(observations, observations.alive, "head", budget_s + HEAD.per_crop_s, HEAD).cost_s > fixed.cost_s
    assert HEAD.predict(2) <= budget_s < HEAD.predict(3)  # 8 heads at stride 3: between 2 and 3 a frame


def test_ineligible_tracks_are_never_analysed_by_either() -> None:
    observations = turning_heads(frames=60)
    eligible = observations.alive.copy()
    eligible[:, :2] = False  # e.g. tentative tracks
    rows = equal_cost_comparison(observations, eligible, {"head": HEAD}, strides=(2,), constant=False)
    (row,) = rows
    assert row["fixed"]["analyses"] == row["deadline"]["analyses"] <= 6 * 60
    assert row["fixed"]["effective_stride"] == pytest.approx(2.0, abs=0.1)
