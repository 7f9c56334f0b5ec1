"""top_pairs: the exact k best unordered pairs, ties by (i, j), forbidden pairs skipped, rows in any order."""

from __future__ import annotations

import numpy as np
import pytest

from cograsp.runtime.ranking.affinity import top_pairs


def brute_force(A, k, forbidden, order):
    """Every allowed pair in the caller's indices, sorted by (-score, i, j): the definition."""
    m = len(A)
    inv = np.empty(m, dtype=int)
    inv[order] = np.arange(m)
    rows = []
    for i in range(m):
        for j in range(i + 1, m):
            a, b = inv[i], inv[j]
            if forbidden is None or not (forbidden[a, b] or forbidden[b, a]):
                rows.append((-max(A[a, b], A[b, a]), i, j))
    rows.sort()
    best = rows[:k]
    return np.array([[i, j] for _, i, j in best], dtype=int).reshape(-1, 2), np.array([-s for s, _, _ in best])


@pytest.mark.parametrize("seed", range(12))
def test_top_pairs_equals_brute_force_with_ties(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 40))
    A = rng.integers(-3, 4, size=(m, m)).astype(np.float32)  # few values: many ties at the k-th pair
    ids = rng.integers(0, max(1, m // 3), size=m)
    if seed % 2:
        ids = np.sort(ids)  # groups in adjacent rows (diagonal blocks), as in the canonical order
    forbidden = ids[:, None] == ids[None, :]
    order = rng.permutation(m)
    for k in (1, 3, 7, m * m):
        ref_pairs, ref_scores = brute_force(A, k, forbidden, order)
        for kw in ({"forbidden": forbidden}, {"groups": ids}):
            pairs, scores = top_pairs(A, k, order=order, **kw)
            np.testing.assert_array_equal(pairs, ref_pairs)
            np.testing.assert_array_equal(scores, ref_scores)


def test_top_pairs_forbidden_either_way_round():
    rng = np.random.default_rng(7)
    A = rng.integers(-2, 3, size=(25, 25)).astype(np.float32)
    forbidden = rng.random((25, 25)) < 0.3  # not symmetric: a pair is forbidden when either entry says so
    order = rng.permutation(25)
    for k in (1, 4, 50):
        pairs, scores = top_pairs(A, k, forbidden, order=order)
        ref_pairs, ref_scores = brute_force(A, k, forbidden, order)
        np.testing.assert_array_equal(pairs, ref_pairs)
        np.testing.assert_array_equal(scores, ref_scores)


def test_top_pairs_identity_order_and_no_forbidden():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((30, 30)).astype(np.float32)
    pairs, scores = top_pairs(A, 6)
    ref_pairs, ref_scores = brute_force(A, 6, None, np.arange(30))
    np.testing.assert_array_equal(pairs, ref_pairs)
    np.testing.assert_allclose(scores, ref_scores)
    assert np.all(pairs[:, 0] < pairs[:, 1])


def test_top_pairs_fewer_allowed_than_k_and_none_allowed():
    A = np.arange(16, dtype=np.float32).reshape(4, 4)
    ids = np.array([0, 0, 1, 1])
    pairs, scores = top_pairs(A, 10, ids[:, None] == ids[None, :])
    assert sorted(map(tuple, pairs.tolist())) == [(0, 2), (0, 3), (1, 2), (1, 3)]
    assert np.all(np.diff(scores) <= 0)
    pairs, scores = top_pairs(A, 5, np.ones((4, 4), dtype=bool))
    assert pairs.shape == (0, 2) and scores.shape == (0,)
    assert top_pairs(A, 0)[0].shape == (0, 2)
    pairs, _ = top_pairs(A, 10, groups=np.array([0, 1, 0, 1]))  # groups in rows that are not adjacent
    assert sorted(map(tuple, pairs.tolist())) == [(0, 1), (0, 3), (1, 2), (2, 3)]


def test_grasp_ids_match_rounded_grasp_points():
    from cograsp.runtime.ranking.features import grasp_ids, same_grasp_mask

    rng = np.random.default_rng(3)
    points = np.round(rng.uniform(-5.0, 9.0, size=(7, 2)), 3)  # on the 1e-6 grid: +4e-7 rounds back
    G = np.concatenate([rng.uniform(-5.0, 9.0, size=(40, 2)), points[rng.integers(0, 7, 40)]], axis=1)
    G[3, 2:] += 4e-7  # within the tolerance after rounding: the same grasp point
    ids = grasp_ids(G)
    same = np.all(np.abs(G[:, None, 2:] - G[None, :, 2:]) < 1e-6, axis=2)
    np.testing.assert_array_equal(ids[:, None] == ids[None, :], same)
    np.testing.assert_array_equal(same_grasp_mask(G), same)
