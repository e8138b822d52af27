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


def _solve_exact(Q: np.ndarray) -> np.ndarray:
    subsets = _all_subsets(len(Q))
    values = np.einsum("si,ij,sj->s", subsets, Q, subsets)
    return subsets[int(np.argmax(values))].astype(bool)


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
    Q = csr_matrix(Q, dtype=np.float64)
    n = Q.shape[0]
    if n == 0:
        return Selection(np.zeros(0, bool), 0.0, 0.0, True)
    diagonal = Q.diagonal()
    entries = Q.tocoo()
    between = (entries.row != entries.col) & (entries.data != 0)
    rows, cols, values = entries.row[between], entries.col[between], entries.data[between]
    _, labels = connected_components(csr_matrix((values, (rows, cols)), shape=(n, n)), directed=False)
    sizes = np.bincount(labels)
    alone = sizes[labels] == 1  # hypotheses without interactions: chosen iff their merit is positive
    chosen = alone & (diagonal > 0)
    bound = float(np.clip(diagonal[alone], 0, None).sum())
    exact = True
    grouped = np.flatnonzero(~alone)
    order = grouped[np.argsort(labels[grouped], kind="stable")]
    local = np.zeros(n, np.int64)  # each hypothesis' index within its component
    component_starts = np.flatnonzero(np.diff(labels[order], prepend=-1))
    local[order] = np.arange(len(order)) - np.repeat(component_starts, np.diff(np.append(component_starts, len(order))))
    by_component = np.argsort(labels[rows], kind="stable")
    entry_labels = labels[rows][by_component]
    for members in np.split(order, component_starts[1:]) if len(order) else []:
        label = labels[members[0]]
        first, last = np.searchsorted(entry_labels, [label, label + 1])
        inside = by_component[first:last]
        sub = np.diag(diagonal[members])
        sub[local[rows[inside]], local[cols[inside]]] = values[inside]
        if len(members) <= exact_limit:
            picked = _solve_exact(sub)
            chosen[members] = picked
            bound += float(picked @ sub @ picked)
        else:
            chosen[members] = _solve_greedy(sub)
            bound += float(np.clip(np.diag(sub), 0, None).sum())
            exact = False
    m = chosen.astype(np.float64)
    value = float(m @ (Q @ m))
    return Selection(chosen, value, value if exact else bound, exact)
