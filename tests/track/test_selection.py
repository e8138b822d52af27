"""Hypothesis selection: known optima, exhaustive checks, and the bound of the greedy fallback."""

from __future__ import annotations

import itertools

import numpy as np
from scipy.sparse import csr_matrix

from detta_studio.track.selection import select


def brute_force(Q):
    best, best_value = None, -np.inf
    for bits in itertools.product([0, 1], repeat=len(Q)):
        m = np.array(bits, float)
        value = m @ Q @ m
        if value > best_value:
            best, best_value = m.astype(bool), value
    return best, best_value


def test_small_case_with_a_known_optimum():
    # Hypotheses 0 and 1 explain the same detections (strong conflict); 2 is independent and good; 3 is bad.
    # Taking 0 alone gives 3; 0 and 1 together 3 + 2 − 2·2 = 1; so the optimum is {0, 2}: 3 + 1.5 = 4.5.
    Q = np.array([
        [3.0, -2.0, 0.0, 0.0],
        [-2.0, 2.0, 0.0, 0.0],
        [0.0, 0.0, 1.5, 0.0],
        [0.0, 0.0, 0.0, -0.5],
    ])
    result = select(Q)
    assert result.chosen.tolist() == [True, False, True, False]
    assert result.value == 4.5 and result.exact and result.bound == 4.5


def test_exact_solver_matches_brute_force_on_random_problems():
    rng = np.random.default_rng(0)
    for _ in range(30):
        n = int(rng.integers(1, 9))
        interactions = -np.abs(rng.normal(0, 1, (n, n))) * (rng.random((n, n)) < 0.5)
        Q = (interactions + interactions.T) / 2
        np.fill_diagonal(Q, rng.normal(0.5, 1.0, n))
        result = select(Q)
        _, optimum = brute_force(Q)
        assert result.exact
        assert np.isclose(result.value, optimum)


def test_greedy_fallback_is_feasible_and_bounded():
    rng = np.random.default_rng(1)
    n = 14
    interactions = -np.abs(rng.normal(0, 1, (n, n)))
    Q = (interactions + interactions.T) / 2  # one connected component of 14 > exact_limit
    np.fill_diagonal(Q, rng.uniform(0.5, 3.0, n))
    result = select(Q, exact_limit=8)
    _, optimum = brute_force(Q)
    m = result.chosen.astype(float)
    assert not result.exact
    assert np.isclose(result.value, m @ Q @ m)
    assert result.value <= optimum + 1e-9 <= result.bound + 1e-9
    assert result.value >= 0.8 * optimum  # the greedy ascent with flips gets close on this problem


def test_components_in_shuffled_order_are_each_solved_exactly_from_sparse_entries():
    # Four independent blocks of six hypotheses, their indices interleaved: the optimum is the sum of the blocks'.
    rng = np.random.default_rng(2)
    blocks, size = 4, 6
    permutation = rng.permutation(blocks * size)
    Q = np.zeros((blocks * size, blocks * size))
    optimum = 0.0
    for b in range(blocks):
        interactions = -np.abs(rng.normal(0, 1, (size, size))) * (rng.random((size, size)) < 0.6)
        block = (interactions + interactions.T) / 2
        np.fill_diagonal(block, rng.normal(0.5, 1.0, size))
        members = permutation[b * size:(b + 1) * size]
        Q[np.ix_(members, members)] = block
        optimum += brute_force(block)[1]
    result = select(csr_matrix(Q))
    m = result.chosen.astype(float)
    assert result.exact
    assert np.isclose(result.value, optimum) and np.isclose(m @ Q @ m, optimum)
