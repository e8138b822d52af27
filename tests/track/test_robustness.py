"""What makes the trackers hold up on other detectors and frame rates: score ranks (any monotone remap of the
scores gives the same tracks) and gates that widen with Δt (a walker at half the frame rate is still one track)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from detta_studio.track import TRACKERS, TrackingConfig, make_tracker
from detta_studio.track.base import RANK_REFRESH, MotionConfig, ScoreRanks
from detta_studio.types import Detections

FPS = 15.0


def stamp(index: int, fps: float = FPS) -> int:
    return int(round(index * 1e9 / fps))


def crowd(frames: int, seed: int = 0) -> list[Detections]:
    """Five people crossing at different speeds, with missed detections, false ones, and scores spread over
    [0.05, 1] (so thresholds on the score scale would matter)."""
    rng = np.random.default_rng(seed)
    starts = rng.uniform([0, 50], [500, 200], (5, 2))
    speeds = rng.uniform(-8, 8, 5)
    result = []
    for t in range(frames):
        boxes = [np.r_[start[0] + speed * t, start[1], 50.0, 120.0] + rng.normal(0, 1.5, 4) * [1, 1, 0.3, 0.3]
                 for start, speed in zip(starts, speeds) if rng.random() > 0.15]
        boxes += [np.r_[rng.uniform(0, 600, 2), 40.0, 100.0] for _ in range(rng.poisson(0.5))]
        result.append(Detections(np.array(boxes).reshape(-1, 4), rng.uniform(0.05, 1.0, len(boxes)), "test"))
    return result


def run(name: str, detections: list[Detections], config: TrackingConfig | None = None, step: int = 1) -> list[tuple]:
    tracker = make_tracker(name, config)
    outputs = []
    for t in range(0, len(detections), step):
        tracks = tracker.update(detections[t], stamp(t))
        outputs.append((tracks.ids.tolist(), tracks.boxes.round(9).tolist(), tracks.state.tolist()))
    return outputs


def test_score_ranks_follow_the_recent_score_distribution():
    ranks = ScoreRanks(memory=400)
    rng = np.random.default_rng(1)
    first = np.array([0.2, 0.9, 0.5, 0.5])
    np.testing.assert_allclose(ranks(first), [0.25, 1.0, 0.75, 0.75])  # the first frame ranks among itself; ties share
    seen = first.tolist()
    for _ in range(300):
        scores = rng.integers(0, 20, rng.integers(0, 7)).astype(float)  # many ties
        seen += scores.tolist()
        memory = np.array(seen[-400:])
        exact = np.array([(memory <= s).mean() for s in scores])
        # The sorted reference is refreshed once 5 % of the memory is new: ranks are off by at most that much.
        np.testing.assert_allclose(ranks(scores), exact, atol=RANK_REFRESH + 1e-9)


@pytest.mark.parametrize("name", list(TRACKERS))
@pytest.mark.parametrize("remap", [np.square, np.sqrt, lambda s: 0.5 * s], ids=["square", "sqrt", "half"])
def test_a_monotone_score_remap_gives_the_same_tracks(name, remap):
    detections = crowd(60)
    remapped = [Detections(d.boxes, remap(d.scores), d.source) for d in detections]
    original = run(name, detections)
    assert sum(len(ids) for ids, _, _ in original) > 100  # the crowd is tracked, not dropped
    assert run(name, remapped) == original


@pytest.mark.parametrize("name", list(TRACKERS))
def test_a_walker_at_half_the_frame_rate_keeps_one_id(name):
    # 20 px per frame at 15 frames/s for a 50 px wide person: every 2nd frame, consecutive boxes overlap by an IoU
    # of 0.11, below the 0.3 gate, until the velocity is known. The gate grows with the prediction's uncertainty.
    detections = [Detections([[40.0 + 20.0 * t, 100.0, 50.0, 120.0]], [0.9], "test") for t in range(40)]
    for step in (1, 2):
        ids = {i for frame_ids, _, _ in run(name, detections, step=step) for i in frame_ids}
        assert ids == {1}, (step, ids)
    # Without the uncertainty buffer (plain IoU) the same input is not one track (several, or none reported by
    # ``mdl``, whose hypotheses then never hold two detections): the test has teeth.
    fixed = MotionConfig(gate_sigmas=0.0)
    config = TrackingConfig(online=dataclasses.replace(TrackingConfig().online, motion=fixed),
                            mdl=dataclasses.replace(TrackingConfig().mdl, motion=fixed))
    ids = {i for frame_ids, _, _ in run(name, detections, config, step=2) for i in frame_ids}
    assert ids != {1}


@pytest.mark.parametrize("fps", [15.0, 5.0])
def test_tentative_tracks_are_confirmed_after_seconds_not_frames(fps):
    # Every track starts tentative (no rank reaches 1.01) and is confirmed by a match 0.2 s or more after birth.
    online = dataclasses.replace(TrackingConfig().online, start_rank=0.0, confirmed_start_rank=1.01, confirm_s=0.2)
    tracker = make_tracker("online", TrackingConfig(online=online))
    speed_px_s = 30.0
    first_reported_s = None
    for t in range(20):
        time_s = t / fps
        box = [[100.0 + speed_px_s * time_s, 100.0, 50.0, 120.0]]
        tracks = tracker.update(Detections(box, [0.9], "test"), stamp(t, fps))
        if len(tracks) and first_reported_s is None:
            first_reported_s = time_s
    assert first_reported_s is not None and 0.2 - 1e-9 <= first_reported_s < 0.2 + 1.0 / fps


def test_weak_detections_must_fit_as_well_as_strong_ones():
    # A walker detected strongly for 4 s (boxes within about 1 px of a straight line), then only weakly (the lowest
    # score seen), with boxes 12 % too tall: a fit (IoU about 0.9) worse than nearly every strong match, yet above
    # the fixed weak gate of 0.5.
    def walker_frames_reported_after_4s(online) -> int:
        rng = np.random.default_rng(3)
        tracker = make_tracker("online", TrackingConfig(online=online))
        reported = 0
        for t in range(75):
            box = np.r_[100.0 + 2.0 * t, 100.0, 50.0, 120.0] + rng.normal(0, 0.3, 4)
            if t >= 60:
                box[3] *= 1.12
            tracks = tracker.update(Detections([box], [0.9 if t < 60 else 0.2], "test"), stamp(t))
            reported += t >= 62 and tracks.ids.tolist() == [1]
        return reported

    fixed = walker_frames_reported_after_4s(dataclasses.replace(TrackingConfig().online, weak_fit_quantile=0.0))
    assert fixed == 13  # the fixed gate lets the badly fitting weak boxes continue the track
    assert walker_frames_reported_after_4s(TrackingConfig().online) == 0


def test_the_compiled_quantile_is_numpys():
    from detta_studio.track.online import quantile

    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 50, 500):
        for q in (0.0, 0.05, 0.5, 0.97, 1.0):
            values = rng.random(n)
            assert quantile(values, q) == np.quantile(values, q), (n, q)
