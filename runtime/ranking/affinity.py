"""Affinities from CE embeddings (paper Sec. III-C, III-D) and the searches that rank pairs and N-robot tuples.

The robots are identical, so an unordered pair {i, j} scores ``max(A_ij, A_ji)`` with ``A = E_center E_context^T``:
the better of the two ways to assign it. Two candidates on the same grasp point never form a pair.
"""

from __future__ import annotations

import heapq
from typing import NamedTuple

import numpy as np


class RankedPairs(NamedTuple):
    """Attributes:
        pairs: (k, 2) candidate indices (i < j), best first, in the caller's candidate order.
        scores: (k,) affinities max(A_ij, A_ji) (dot products of unit vectors, in [-1, 1]).
        probabilities: (k,) P(feasible) = sigmoid(score / tau) (paper eq. 3).
        affinity: (m, m) A_ij = e_center_i . e_context_j, or None when not asked for.
    """

    pairs: np.ndarray
    scores: np.ndarray
    probabilities: np.ndarray
    affinity: np.ndarray | None


class RankedTuples(NamedTuple):
    """Attributes:
        tuples: (k, N) candidate indices, the center first, then its N - 1 partners in ascending order.
        scores: (k,) affinities e_center . mean(e_context of the partners) (Sec. III-D).
        complete: True when the search proved these are the k best (it did not run out of expansions).
        expansions: search states popped.
    """

    tuples: np.ndarray
    scores: np.ndarray
    complete: bool
    expansions: int


def affinity_matrix(E_center: np.ndarray, E_context: np.ndarray) -> np.ndarray:
    """(m, m) A = E_center E_context^T from embeddings (m, d)."""
    return np.asarray(E_center, dtype=np.float32) @ np.asarray(E_context, dtype=np.float32).T


def pair_scores(A: np.ndarray) -> np.ndarray:
    """(m, m) symmetric unordered-pair scores max(A_ij, A_ji)."""
    return np.maximum(A, A.T)


def top_pairs(A: np.ndarray, k: int, forbidden: np.ndarray | None = None, order: np.ndarray | None = None,
              groups: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The k best unordered pairs (i < j) by ``max(A_ij, A_ji)``, skipping ``forbidden`` (m, m) bool pairs (either
    way round) and pairs within one of ``groups`` (m,) (ids, e.g. the grasp point; rows of a group need not be
    adjacent).

    ``order`` (m,): row r of ``A`` (and of ``forbidden``, ``groups``) is candidate ``order[r]`` of the caller, who
    gets pairs in its own indices (identity when None): the model's canonical-order matrix needs no m x m
    permutation. Returns (pairs (k', 2), scores (k',)) with k' = min(k, number of allowed pairs); ties by (i, j)
    in the caller's indices.

    Exact, without sorting the m (m - 1) / 2 pairs: the score matrix is symmetric, so a pair is the best of at most
    two rows and the 2k rows with the best row maxima hold k pairs at least as good as the worst of those maxima;
    every pair that good has its lower row among them, so only those rows are searched.
    """
    A = np.asarray(A)
    m = len(A)
    k = int(k)
    if k <= 0 or m < 2:
        return np.zeros((0, 2), dtype=int), np.zeros(0, dtype=A.dtype)
    M = np.array(A, copy=True)  # A with -inf at every pair not allowed, both ways round
    np.fill_diagonal(M, -np.inf)  # a candidate never pairs with itself
    if groups is not None:
        _forbid_within_groups(M, np.asarray(groups))
    if forbidden is not None:
        forbidden = np.asarray(forbidden, dtype=bool)
        np.copyto(M, -np.inf, where=forbidden | forbidden.T)
    # each row's best pair, max(A_ij, A_ji) over j, without forming max(A, A^T): row and column maxima of M
    row_best = np.maximum(M.max(axis=1), M.max(axis=0))
    r = min(2 * k, m)
    floor = np.partition(row_best, m - r)[m - r]
    rows = np.flatnonzero(row_best >= floor)
    sub = np.maximum(M[rows], M[:, rows].T)  # (rows, m) pair scores of those rows
    sub[np.arange(m)[None, :] <= rows[:, None]] = -np.inf  # each pair once, in the row of its lower index
    flat = sub.ravel()
    kk = min(k, len(flat))
    kth = np.partition(flat, len(flat) - kk)[len(flat) - kk]
    hit = np.flatnonzero((flat >= kth) & (flat > -np.inf))
    a, b = rows[hit // m], hit % m
    if order is not None:
        order = np.asarray(order)
        a, b = order[a], order[b]
    i, j, s = np.minimum(a, b), np.maximum(a, b), flat[hit]
    best = np.lexsort((j, i, -s))[:k]
    return np.stack([i[best], j[best]], axis=1).astype(int), s[best]


def _forbid_within_groups(S: np.ndarray, groups: np.ndarray) -> None:
    """Set S (m, m) to -inf where row and column share a group: diagonal blocks when each group's rows are adjacent (the
    canonical order sorts candidates by their grasp point's angle), else an (m, m) comparison."""
    starts = np.flatnonzero(np.r_[True, groups[1:] != groups[:-1]])
    if len(starts) != len(np.unique(groups)):
        np.copyto(S, -np.inf, where=groups[:, None] == groups[None, :])
        return
    ends = np.r_[starts[1:], len(groups)]
    for a, b in zip(starts.tolist(), ends.tolist()):
        if b - a > 1:
            S[a:b, a:b] = -np.inf


def tuple_affinity(E_center: np.ndarray, E_context: np.ndarray, center: int, partners) -> float:
    """A(G_center, P_N) = e_center . (1 / (N - 1)) sum of the partners' context embeddings (Sec. III-D)."""
    partners = list(partners)
    return float(E_center[center] @ E_context[partners].mean(axis=0))


def top_tuples(E_center: np.ndarray, E_context: np.ndarray, n_robots: int, k: int,
               same_grasp: np.ndarray | None = None, max_expansions: int = 200_000) -> RankedTuples:
    """The k best N-robot grasp tuples by :func:`tuple_affinity`, by a bounded best-first search.

    A tuple's score is a sum over its partners of one row of A / (N - 1), so each center's partner sets can be
    enumerated in descending score from that row sorted (the successors of a set of sorted positions move one
    position down by one). One heap over every center pops tuples in descending score; a tuple whose members
    repeat a candidate or share a grasp point (``same_grasp``, (m, m) bool) is skipped, and a set of members
    already found with another center is kept once (its best assignment). The search stops after k tuples or
    ``max_expansions`` pops (then ``complete`` is False).
    """
    if n_robots < 2:
        raise ValueError(f"n_robots must be at least 2, got {n_robots}")
    E_center = np.asarray(E_center, dtype=np.float64)
    E_context = np.asarray(E_context, dtype=np.float64)
    m = len(E_center)
    r = n_robots - 1
    rows = (E_center @ E_context.T) / r
    if same_grasp is None:
        same_grasp = np.eye(m, dtype=bool)
    order, values = [], []
    heap: list[tuple[float, int, tuple[int, ...]]] = []
    seen: list[set] = []
    for c in range(m):
        allowed = np.flatnonzero(~same_grasp[c] & (np.arange(m) != c))
        idx = allowed[np.lexsort((allowed, -rows[c, allowed]))]
        order.append(idx)
        values.append(rows[c, idx])
        seen.append(set())
        if len(idx) >= r:
            state = tuple(range(r))
            seen[c].add(state)
            heapq.heappush(heap, (-float(values[c][:r].sum()), c, state))
    found: list[tuple[int, ...]] = []
    scores: list[float] = []
    members_found: set[tuple[int, ...]] = set()
    pops = 0
    while heap and len(found) < k and pops < max_expansions:
        neg, c, state = heapq.heappop(heap)
        pops += 1
        partners = order[c][list(state)]
        key = tuple(sorted((c, *partners.tolist())))
        if key not in members_found and not same_grasp[np.ix_(partners, partners)][~np.eye(r, dtype=bool)].any():
            members_found.add(key)
            found.append((c, *sorted(partners.tolist())))
            scores.append(-neg)
        n = len(order[c])
        for t in range(r):
            nxt = state[t] + 1
            if nxt < (state[t + 1] if t + 1 < r else n):
                succ = state[:t] + (nxt,) + state[t + 1:]
                if succ not in seen[c]:
                    seen[c].add(succ)
                    heapq.heappush(heap, (neg + values[c][state[t]] - values[c][nxt], c, succ))
    complete = len(found) >= k or not heap
    return RankedTuples(np.array(found, dtype=int).reshape(-1, n_robots), np.array(scores), complete, pops)
