"""The robustness bench's input variants: what each changes, and what it leaves alone."""

from __future__ import annotations

import numpy as np

from detta_studio.bench.tracking_variants import BenchSequence, jittered, rank_uniform, remapped, subsampled, thinned
from detta_studio.types import Detections, GroundTruth, Tracks, TrackState


def sequence(frames: int = 12) -> BenchSequence:
    rng = np.random.default_rng(0)
    detections = [Detections(rng.uniform(10, 100, (5, 4)), rng.uniform(0.1, 1.0, 5), "test") for _ in range(frames)]
    truth = {t: GroundTruth(Tracks(np.array([t]), np.array([[t, 0.0, 10.0, 20.0]]), np.zeros(1, np.int64),
                                   np.full(1, TrackState.CONFIRMED, np.int8)), np.ones(1), np.zeros(1, bool))
             for t in range(frames)}
    return BenchSequence("test", 10.0, np.arange(frames) * 100_000_000, detections, truth)


def test_subsampling_keeps_timestamps_and_renumbers_the_ground_truth_alike():
    base = sequence()
    quarter = subsampled(base, 4)
    assert quarter.fps == 2.5 and len(quarter.detections) == 3
    np.testing.assert_array_equal(quarter.timestamps_ns, [0, 400_000_000, 800_000_000])  # Δt is 4 frames' worth
    assert [int(quarter.ground_truth[i].tracks.ids[0]) for i in range(3)] == [0, 4, 8]
    assert quarter.detections[2] is base.detections[8]


def test_rank_uniform_is_monotone_and_ties_share_a_rank():
    scores = np.array([0.3, 0.9, 0.3, 0.1])
    np.testing.assert_allclose(rank_uniform(scores), [0.75, 1.0, 0.75, 0.25])
    remapped_sequence = remapped(sequence(), rank_uniform)
    before = np.concatenate([d.scores for d in sequence().detections])
    after = np.concatenate([d.scores for d in remapped_sequence.detections])
    assert np.all(np.diff(after[np.argsort(before)]) >= 0)  # order kept
    assert after.max() == 1.0


def test_thinning_and_jitter_are_seeded_and_bounded():
    base = sequence(200)
    a, b = thinned(base, np.random.default_rng(1)), thinned(base, np.random.default_rng(1))
    kept = sum(len(d) for d in a.detections) / sum(len(d) for d in base.detections)
    assert 0.85 < kept < 0.95 and all(np.array_equal(x.boxes, y.boxes) for x, y in zip(a.detections, b.detections))
    moved = jittered(base, np.random.default_rng(1))
    for original, shifted in zip(base.detections, moved.detections):
        limit = 0.05 * original.boxes[:, [2, 3, 2, 3]]
        assert np.all(np.abs(shifted.boxes - original.boxes) <= limit + 1e-12)
        np.testing.assert_array_equal(shifted.scores, original.scores)
