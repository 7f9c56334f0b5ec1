"""The diverse ranked list: exactly the brute-force definition on random inputs (ties included), and its edges."""

from __future__ import annotations

import numpy as np
import pytest

from cograsp.runtime.ranking.affinity import top_pairs
from cograsp.runtime.ranking.diverse import diverse_order, diverse_top_pairs, first_pass


def brute_force(A, k, groups, order, cap):
    """Every pair on different grasp points in the caller's indices, sorted by (-score, i, j); then, walking that
    list, a pair goes to the first pass while its two grasp points have had fewer than ``cap`` pairs before it,
    else behind; the first k of first pass + rest."""
    m = len(A)
    inv = np.empty(m, dtype=int)
    inv[order] = np.arange(m)
    g = {c: groups[inv[c]] for c in range(m)}      # grasp point of the caller's candidate c
    rows = []
    for i in range(m):
        for j in range(i + 1, m):
            if g[i] != g[j]:
                a, b = inv[i], inv[j]
                rows.append((-max(A[a, b], A[b, a]), i, j))
    rows.sort()
    seen: dict = {}
    head, rest = [], []
    for s, i, j in rows:
        key = frozenset((g[i], g[j]))
        seen[key] = seen.get(key, 0) + 1
        (head if seen[key] <= cap else rest).append((s, i, j))
    best = (head + rest)[:k]
    return np.array([[i, j] for _, i, j in best], dtype=int).reshape(-1, 2), np.array([-s for s, _, _ in best])


@pytest.mark.parametrize("seed", range(16))
def test_diverse_top_pairs_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 36))
    if seed % 3 == 0:
        A = rng.integers(-2, 3, size=(m, m)).astype(np.float32)   # few values: ties everywhere
    else:
        A = rng.standard_normal((m, m)).astype(np.float32)
    groups = rng.integers(0, int(rng.integers(1, max(2, m // 2) + 1)), size=m)
    if seed % 2:
        groups = np.sort(groups)   # adjacent rows, as the canonical order has them
    order = rng.permutation(m)
    n_pairs = int(np.sum(groups[:, None] != groups[None, :])) // 2
    for cap in (1, 2, 3):
        for k in (1, 2, 5, 17, n_pairs, n_pairs + 3):
            ref_pairs, ref_scores = brute_force(A, k, groups, order, cap)
            pairs, scores = diverse_top_pairs(A, k, groups, cap, order=order)
            np.testing.assert_array_equal(pairs, ref_pairs)
            np.testing.assert_array_equal(scores, ref_scores)


def test_one_dominant_grasp_pair_forces_the_prefix_to_grow():
    """Two grasp points whose 20 x 20 pairs all outscore every other pair: the diverse top-5 must look past 400
    pairs of the plain list, and still equal the definition."""
    rng = np.random.default_rng(3)
    groups = np.repeat(np.arange(8), 20)                     # 8 grasp points x 20 samples, m = 160
    A = rng.standard_normal((160, 160)).astype(np.float32)
    A[np.ix_(groups == 0, groups == 1)] += 10.0
    order = np.arange(160)
    pairs, _ = diverse_top_pairs(A, 5, groups, 1)
    ref, _ = brute_force(A, 5, groups, order, 1)
    np.testing.assert_array_equal(pairs, ref)
    keys = {frozenset((groups[i], groups[j])) for i, j in pairs}
    assert len(keys) == 5 and frozenset((0, 1)) in keys
    plain, _ = top_pairs(A, 5, groups=groups)
    assert {frozenset((groups[i], groups[j])) for i, j in plain} == {frozenset((0, 1))}


def test_k_beyond_the_grasp_point_pairs_keeps_every_pair():
    """3 grasp points = 3 grasp-point pairs: the first 3 are one per grasp-point pair, the rest follow in score
    order, and k = all gives a permutation of every pair (nothing dropped)."""
    rng = np.random.default_rng(5)
    groups = np.array([0, 0, 1, 1, 2, 2])
    A = rng.standard_normal((6, 6)).astype(np.float32)
    pairs, scores = diverse_top_pairs(A, 100, groups, 1)
    assert len(pairs) == 12   # 15 pairs less the 3 within a grasp point
    head = {frozenset((groups[i], groups[j])) for i, j in pairs[:3]}
    assert len(head) == 3
    assert np.all(np.diff(scores[:3]) <= 0) and np.all(np.diff(scores[3:]) <= 0)
    plain, _ = top_pairs(A, 100, groups=groups)
    assert {tuple(p) for p in pairs} == {tuple(p) for p in plain}


def test_edges_m_below_two_k_zero_one_grasp_point_and_plain():
    A = np.ones((1, 1), np.float32)
    assert diverse_top_pairs(A, 5, np.array([0]), 1)[0].shape == (0, 2)
    A = np.ones((4, 4), np.float32)
    assert diverse_top_pairs(A, 0, np.arange(4), 1)[0].shape == (0, 2)
    assert diverse_top_pairs(A, 5, np.zeros(4, int), 1)[0].shape == (0, 2)   # one grasp point: no pair
    rng = np.random.default_rng(0)
    A = rng.standard_normal((12, 12)).astype(np.float32)
    groups = rng.integers(0, 4, 12)
    for got, ref in zip(diverse_top_pairs(A, 7, groups, None), top_pairs(A, 7, groups=groups)):
        np.testing.assert_array_equal(got, ref)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="per_grasp_pair"):
            diverse_top_pairs(A, 3, groups, bad)


def test_diverse_order_by_hand():
    """Pairs in preference order on grasp points (0,1) (0,1) (1,2) (0,1) (2,3) (1,0): cap 1 takes rows 0, 2, 4
    first; cap 2 rows 0, 1, 2, 4 (row 5 is (0, 1) again, either way round)."""
    groups = np.array([0, 0, 1, 1, 2, 3])
    pairs = np.array([[0, 2], [1, 3], [2, 4], [0, 3], [4, 5], [3, 1]])
    np.testing.assert_array_equal(diverse_order(pairs, groups, 1), [0, 2, 4, 1, 3, 5])
    np.testing.assert_array_equal(diverse_order(pairs, groups, 2), [0, 1, 2, 4, 3, 5])
    np.testing.assert_array_equal(diverse_order(pairs, groups, None), np.arange(6))
    assert diverse_order(np.zeros((0, 2), int), groups, 1).shape == (0,)
    # a prefix's first-pass flags are the whole list's
    keys = np.array([3, 1, 3, 3, 2, 1, 2])
    full = first_pass(keys, 2)
    for n in range(len(keys) + 1):
        np.testing.assert_array_equal(first_pass(keys[:n], 2), full[:n])
