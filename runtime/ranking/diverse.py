"""A ranked list that does not spend its k on near-copies: at most ``per_grasp_pair`` pairs on the same two grasp
points in a first pass, then every other pair in score order.

Neighbouring base samples on the same two grasp points score alike and mostly fail alike (a wall between the two
grasp points blocks all of them), so a plain top-5 of five such pairs is one guess, not five. The rule reorders and
never drops: the first pass takes, in score order, each pair whose two grasp points have had fewer than
``per_grasp_pair`` pairs before it; the pairs it passes over follow in their own order. With ``per_grasp_pair = 1``
the head of the list holds one pair per unordered pair of grasp points, the best one.

The base order is the plain one (``cograsp.runtime.ranking.affinity.top_pairs``): score descending, ties by (i, j).
numpy only.
"""

from __future__ import annotations

import numpy as np

from cograsp.runtime.ranking.affinity import top_pairs

#: the rule of the lists that are read as a list (``cograsp rank``, the evaluation's strict top-k): one pair per
#: unordered pair of grasp points before any second one
DEFAULT_PER_GRASP_PAIR = 1


def check_per_grasp_pair(per_grasp_pair: int | None, where: str = "per_grasp_pair") -> None:
    """Raise ValueError naming ``where`` unless ``per_grasp_pair`` is None (no rule) or an int >= 1."""
    if per_grasp_pair is None:
        return
    if isinstance(per_grasp_pair, bool) or not isinstance(per_grasp_pair, int | np.integer) or per_grasp_pair < 1:
        raise ValueError(f"{where}: {per_grasp_pair!r} is not allowed (an integer >= 1, or None for the plain"
                         " score order)")


def grasp_pair_keys(pairs: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """(P,) int64 key of each pair's unordered pair of grasp points: ``pairs`` (P, 2) candidate indices,
    ``groups`` (m,) non-negative grasp point ids (``grasp_index``, or ``features.grasp_ids``)."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    g = np.asarray(groups, dtype=np.int64)
    a, b = g[pairs[:, 0]], g[pairs[:, 1]]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return lo * (int(g.max(initial=0)) + 1) + hi


def first_pass(keys: np.ndarray, per_grasp_pair: int) -> np.ndarray:
    """(P,) bool: whether each item of a list (its grasp-pair ``keys`` (P,) in list order) is among the first
    ``per_grasp_pair`` of its key. A prefix of the list gets the same flags as the whole list's prefix."""
    keys = np.asarray(keys)
    if len(keys) == 0:
        return np.zeros(0, dtype=bool)
    by_key = np.argsort(keys, kind="stable")            # list order kept within each key
    sorted_keys = keys[by_key]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    run_start = np.repeat(starts, np.diff(np.r_[starts, len(keys)]))
    occurrence = np.empty(len(keys), dtype=np.int64)
    occurrence[by_key] = np.arange(len(keys)) - run_start   # 0 for the first of its key, 1 for the second, ...
    return occurrence < per_grasp_pair


def diverse_order(pairs: np.ndarray, groups: np.ndarray, per_grasp_pair: int | None) -> np.ndarray:
    """(P,) indices into ``pairs`` (P, 2), a list already in preference order (best first): the list reordered by
    the rule of the module docstring; the identity when ``per_grasp_pair`` is None. ``groups`` (m,): grasp point id
    of each candidate."""
    check_per_grasp_pair(per_grasp_pair)
    n = len(np.asarray(pairs).reshape(-1, 2))
    if per_grasp_pair is None:
        return np.arange(n)
    head = first_pass(grasp_pair_keys(pairs, groups), per_grasp_pair)
    return np.r_[np.flatnonzero(head), np.flatnonzero(~head)].astype(int)


def diverse_top_pairs(A: np.ndarray, k: int, groups: np.ndarray, per_grasp_pair: int | None = DEFAULT_PER_GRASP_PAIR,
                      order: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The first k pairs of the diverse list of the pairs on different grasp points, scored ``max(A_ij, A_ji)``.

    ``A`` (m, m) affinities [dot products of unit vectors]; ``groups`` (m,) grasp point ids of A's rows; ``order``
    (m,): row r of ``A`` and ``groups`` is the caller's candidate ``order[r]`` (as ``top_pairs``). Returns (pairs
    (k', 2) i < j in the caller's indices, scores (k',)), k' = min(k, number of pairs); ``per_grasp_pair`` None
    gives ``top_pairs``' plain list.

    Exact without sorting every pair unless it must: the first-pass flags of a prefix of the plain list are those
    of the whole list (:func:`first_pass`), so once a prefix holds k first-pass pairs they are the answer; the
    prefix grows 4x at a time, and only when the first pass is shorter than k is the whole list needed.
    """
    check_per_grasp_pair(per_grasp_pair)
    groups = np.asarray(groups)
    if per_grasp_pair is None:
        return top_pairs(A, k, order=order, groups=groups)
    k = int(k)
    m = len(np.asarray(A))
    if k <= 0 or m < 2:
        return np.zeros((0, 2), dtype=int), np.zeros(0, dtype=np.asarray(A).dtype)
    caller_groups = groups if order is None else np.empty_like(groups)
    if order is not None:
        caller_groups[np.asarray(order)] = groups    # pairs come back in the caller's indices
    n_all = m * (m - 1) // 2
    size = max(4 * k, 64)
    while True:
        pairs, scores = top_pairs(A, size, order=order, groups=groups)
        complete = len(pairs) < size or size >= n_all
        head = first_pass(grasp_pair_keys(pairs, caller_groups), per_grasp_pair)
        if complete:
            pick = np.r_[np.flatnonzero(head), np.flatnonzero(~head)][:k].astype(int)
            return pairs[pick], scores[pick]
        if np.count_nonzero(head) >= k:
            pick = np.flatnonzero(head)[:k]
            return pairs[pick], scores[pick]
        size *= 4
