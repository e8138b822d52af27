"""Hypothesis selection as a quadratic binary problem: maximise ``mᵀ Q m`` over ``m ∈ {0, 1}ᴺ``.

``Q`` (N, N) is symmetric: ``Q[i, i]`` is hypothesis i's own merit (its score minus its model cost), ``Q[i, j]``
(i ≠ j, <= 0) half the interaction cost of choosing both (shared detections, physical overlap), so that
``mᵀ Q m = Σ_i m_i Q_ii + Σ_{i<j} 2 m_i m_j Q_ij``.

The problem splits into connected components of the interaction graph (``Q[i, j] != 0``), found on the sparse
entries; only each component's own (k, k) matrix is made dense. A component of at
most ``exact_limit`` hypotheses is solved exactly by enumerating all its subsets (vectorised), larger ones by a
greedy ascent followed by single flips until no flip improves (Schindler et al.'s multi-branch idea reduced to one
branch). For the greedy components an upper bound ``Σ max(Q_ii, 0)`` is reported, so the gap to the optimum is
known.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix, sparray, spmatrix
from scipy.sparse.csgraph import connected_components


@dataclass(frozen=True)
class Selection:
    """``chosen``: (N,) bool; ``value``: ``mᵀ Q m`` of it; ``bound``: an upper bound on the optimum (equal to
    ``value`` when every component was solved exactly); ``exact``: whether it was."""

    chosen: np.ndarray
    value: float
    bound: float
    exact: bool


def _all_subsets(k: int) -> np.ndarray:
    """(2^k, k) float matrix of every 0/1 vector of length k."""
    codes = np.arange(2**k, dtype=np.int64)
    return ((codes[:, None] >> np.arange(k)) & 1).astype(np.float64)


EXACT_CHUNK = 1 << 22
"""Most subset × joint products held at once when scoring same-size components together (floats)."""


def _solve_exact(Qs: np.ndarray) -> np.ndarray:
    """The best subset of each of C problems of the same size k at once: (C, k, k) → (C, k) bool."""
    count, k = Qs.shape[:2]
    subsets = _all_subsets(k)
    best = np.zeros((count, k), bool)
    step = max(1, EXACT_CHUNK // (len(subsets) * k))
    for start in range(0, count, step):
        chunk = Qs[start:start + step]
        values = ((subsets @ chunk) * subsets).sum(axis=2)  # (c, 2^k): mᵀ Q m of every subset m
        best[start:start + step] = subsets[np.argmax(values, axis=1)].astype(bool)
    return best


def _solve_greedy(Q: np.ndarray) -> np.ndarray:
    """Greedy ascent (add the best positive gain) then single flips until none improves."""
    n = len(Q)
    chosen = np.zeros(n, bool)
    diagonal = np.diag(Q)
    while True:
        # Gain of flipping i: adding gives Q_ii + 2 Σ_j∈chosen Q_ij; removing the negative of that (without self).
        interaction = 2 * (Q @ chosen - diagonal * chosen)
        gain = np.where(chosen, -(diagonal + interaction), diagonal + interaction)
        best = int(np.argmax(gain))
        if gain[best] <= 1e-12:
            return chosen
        chosen[best] = not chosen[best]


def select(Q: np.ndarray | sparray | spmatrix, exact_limit: int = 12) -> Selection:
    """Solves the selection problem for a symmetric (N, N) ``Q``, dense or scipy sparse (only the interacting pairs
    stored: what the tracker passes, so nothing here is N × N); see the module docstring."""
    Q = csr_matrix(Q, dtype=np.float64, copy=True)
    Q.eliminate_zeros()  # a stored zero is no interaction
    n = Q.shape[0]
    if n == 0:
        return Selection(np.zeros(0, bool), 0.0, 0.0, True)
    diagonal = Q.diagonal()
    _, labels = connected_components(Q, directed=False)  # the diagonal's self-loops join nothing
    entries = Q.tocoo()
    between = entries.row != entries.col
    rows, cols, values = entries.row[between], entries.col[between], entries.data[between]
    sizes = np.bincount(labels)
    alone = sizes[labels] == 1  # hypotheses without interactions: chosen iff their merit is positive
    chosen = alone & (diagonal > 0)
    bound = float(np.clip(diagonal[alone], 0, None).sum())
    exact = True
    # Each hypothesis' slot within its component, then the components of each size k solved together.
    by_label = np.argsort(labels, kind="stable")
    local = np.empty(n, np.int64)
    local[by_label] = np.arange(n) - np.searchsorted(labels[by_label], labels[by_label])
    for k in np.unique(sizes[sizes > 1]):
        components = np.flatnonzero(sizes == k)
        slot = np.full(len(sizes), -1, np.int64)
        slot[components] = np.arange(len(components))
        members = np.flatnonzero(slot[labels] >= 0)
        inside = slot[labels[rows]] >= 0
        subs = np.zeros((len(components), k, k))
        subs[slot[labels[members]], local[members], local[members]] = diagonal[members]
        subs[slot[labels[rows[inside]]], local[rows[inside]], local[cols[inside]]] = values[inside]
        if k <= exact_limit:
            picked = _solve_exact(subs)
            m = picked.astype(np.float64)
            bound += float(np.einsum("ci,cij,cj->", m, subs, m))
        else:
            picked = np.array([_solve_greedy(sub) for sub in subs])
            bound += float(np.clip(diagonal[members], 0, None).sum())
            exact = False
        chosen[members] = picked[slot[labels[members]], local[members]]
    m = chosen.astype(np.float64)
    value = float(m @ (Q @ m))
    return Selection(chosen, value, value if exact else bound, exact)
