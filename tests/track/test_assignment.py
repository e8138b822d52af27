"""The gated assignment (groups + Hungarian) against scipy's linear_sum_assignment on the whole matrix."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from detta_studio.track.base import assign, hungarian


def best_total(similarity: np.ndarray, minimum: float) -> float:
    gated = np.where(similarity >= minimum, similarity, 0.0)
    rows, cols = linear_sum_assignment(gated, maximize=True)
    return float(gated[rows, cols].sum())


def test_matches_scipy_on_random_sparse_problems():
    rng = np.random.default_rng(4)
    for _ in range(200):
        n, m = rng.integers(0, 12, 2)
        similarity = rng.random((n, m)) * (rng.random((n, m)) < 0.3)
        rows, cols = assign(similarity, 0.05)
        assert len(set(rows.tolist())) == len(rows) and len(set(cols.tolist())) == len(cols)  # a matching
        assert (similarity[rows, cols] >= 0.05).all()  # only allowed pairs
        assert np.isclose(similarity[rows, cols].sum(), best_total(similarity, 0.05))  # and optimal


def test_hungarian_on_a_rectangular_problem_with_a_known_optimum():
    cost = np.array([[4.0, 1.0, 3.0, 9.0], [2.0, 0.0, 5.0, 9.0], [3.0, 2.0, 2.0, 9.0]])
    assignment = hungarian(cost)
    assert assignment.tolist() == [1, 0, 2]  # 1 + 2 + 2 = 5 is the minimum
