"""Metrics against hand computations on small examples."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

from cograsp.learning.evaluate import metrics as M
from cograsp.runtime.geometry.raster import OccupancyRaster
from cograsp.runtime.ranking.sample import SituationSample, labels_from_pairs


def test_weighted_prf_and_accuracy_by_hand():
    y = np.array([1, 1, 1, 0, 0, 0, 0, 0])
    prob = np.array([0.9, 0.8, 0.3, 0.7, 0.2, 0.1, 0.4, 0.05])
    c = M.classification(y, prob, 0.5)
    # predictions 1 1 0 1 0 0 0 0: class 1 p = 2/3, r = 2/3; class 0 p = 4/5, r = 4/5; supports 3/8 and 5/8
    p1 = r1 = 2 / 3
    p0 = r0 = 4 / 5
    assert c.accuracy == pytest.approx(6 / 8)
    assert c.precision == pytest.approx(3 / 8 * p1 + 5 / 8 * p0)
    assert c.recall == pytest.approx(3 / 8 * r1 + 5 / 8 * r0)
    assert c.f1 == pytest.approx(3 / 8 * (2 * p1 * r1 / (p1 + r1)) + 5 / 8 * (2 * p0 * r0 / (p0 + r0)))
    # AUC: of 15 positive-negative pairs, the positive wins 13 (0.3 loses to 0.7 and 0.4)
    assert c.auc == pytest.approx(13 / 15)


def test_auc_counts_ties_as_half():
    assert M.roc_auc(np.array([1, 0, 1, 0]), np.array([0.5, 0.5, 0.9, 0.1])) == pytest.approx((1 + 0.5 + 1 + 1) / 4)


def test_threshold_maximises_weighted_f1():
    y = np.array([1, 1, 0, 0, 0])
    prob = np.array([0.9, 0.6, 0.65, 0.2, 0.1])
    t = M.choose_threshold(y, prob)
    best = max(M.weighted_prf(y, (prob >= s).astype(int))[2] for s in prob)
    assert M.weighted_prf(y, (prob >= t).astype(int))[2] == pytest.approx(best)
    assert t == pytest.approx(0.6)  # all right: 0.9, 0.6 feasible, 0.65 wrong; 0.9 alone is worse


def test_threshold_by_the_feasible_class_f1_and_its_figures_by_hand():
    # 2 feasible of 12: the weighted F1 is best predicting nothing feasible above 0.9; the feasible F1 at 0.5
    y = np.array([1, 1] + [0] * 10)
    prob = np.array([0.95, 0.5, 0.6, 0.3, 0.2, 0.1, 0.1, 0.1, 0.05, 0.05, 0.04, 0.03])
    for t, (p, r) in {0.95: (1.0, 0.5), 0.6: (0.5, 0.5), 0.5: (2 / 3, 1.0), 0.3: (0.5, 1.0)}.items():
        assert M.prf(y, (prob >= t).astype(int), "feasible") == pytest.approx((p, r, 2 * p * r / (p + r)))
    assert M.choose_threshold(y, prob, "feasible") == pytest.approx(0.5)
    c = M.classification(y, prob, 0.5, "feasible")
    assert (c.accuracy, c.precision, c.recall, c.f1) == pytest.approx((11 / 12, 2 / 3, 1.0, 0.8))
    with pytest.raises(ValueError, match=r"average: 'macro' is not allowed \(allowed: weighted, feasible\)"):
        M.choose_threshold(y, prob, "macro")


def _sample(m, feasible, configs=None):
    raster = OccupancyRaster(np.zeros((10, 10), bool), np.zeros(2), 0.1)
    if configs is None:  # every candidate on its own grasp point
        configs = np.array([[0.0, 0.0, 0.1 * k, 0.0] for k in range(m)])
    i, j = np.triu_indices(m, 1)
    values = np.array([1 if (a, b) in feasible else 0 for a, b in zip(i, j)])
    return SituationSample(raster, np.array([[0, 0], [1, 0], [0, 1.0]]), configs, np.zeros(2),
                           labels_from_pairs(m, np.stack([i, j], 1), values))


def test_strict_topk_random_and_heuristic_by_hand():
    s = _sample(5, {(1, 3)})
    assert M.topk_success(np.array([[0, 1], [1, 3]]), s) == (True, 0)
    assert M.topk_success(np.array([[0, 1], [2, 4]]), s) == (False, 0)
    # 10 pairs, 1 feasible: P(k = 3 draws hold it) = 1 - C(9, 3) / C(10, 3) = 0.3
    assert M.random_topk_probability(s, 3) == pytest.approx(1 - comb(9, 3) / comb(10, 3))
    assert M.random_topk_probability(s, 3) == pytest.approx(0.3)
    # heuristic: widest grasp separation first -> (0, 4) (0.4 m), then (0, 3) and (1, 4) (0.3 m, same bases)
    np.testing.assert_array_equal(M.heuristic_topk(s, 3), [[0, 4], [0, 3], [1, 4]])


def test_same_grasp_pairs_are_never_ranked():
    configs = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0.5, 0], [1, 1, 0.9, 0]], float)
    s = _sample(4, {(0, 1)}, configs)
    i, j = M.valid_pairs(s)
    assert (0, 1) not in set(zip(i.tolist(), j.tolist()))
    assert M.random_topk_probability(s, 5) == 0.0  # the only "feasible" pair shares a grasp point


def test_model_topk_and_in_list_hit():
    s = _sample(4, {(0, 2)})
    E = np.eye(4)
    E_x = E[[2, 3, 0, 1]]  # center i points at context 2 <-> 0 and 1 <-> 3
    pairs = M.model_topk(E, E_x, s, 2)
    assert {tuple(p) for p in pairs} == {(0, 2), (1, 3)}
    assert M.topk_success(pairs[:1], s)[0] == (tuple(pairs[0]) == (0, 2))
    hit = M.hit_at_k_in_list(E, E_x, s, 1, 1.1, np.random.default_rng(0))
    assert hit == 1.0  # centers 0 and 2 rank their one positive first


def test_searched_ranking_by_hand():
    """Two situations; scores are max(A_ij, A_ji) with A = E_c E_x^T. Situation 1: feasible (0, 1) scores 0.9,
    searched infeasible (2, 3) 0.95 and (0, 2) 0.2, unknown pairs ignored however high; situation 2: feasible (0, 2)
    0.5 above searched (1, 2) 0.4."""
    raster = OccupancyRaster(np.zeros((4, 4), bool), np.zeros(2), 0.1)

    def situation(scores: dict, feasible, searched):
        m = 4
        A = np.full((m, m), -1.0)
        for (i, j), v in scores.items():
            A[i, j] = v
        # E_c = A, E_x = identity: A = E_c E_x^T exactly
        labels = labels_from_pairs(m, np.array(feasible + searched, dtype=np.int32),
                                   np.array([1] * len(feasible) + [0] * len(searched), dtype=np.int8))
        s = SituationSample(raster, np.zeros((3, 2)), np.arange(16.0).reshape(4, 4), np.zeros(2), labels,
                            {"searched_infeasible": [list(p) for p in searched]})
        return (A, np.eye(m)), s

    e1, s1 = situation({(0, 1): 0.9, (3, 2): 0.95, (0, 2): 0.2, (1, 3): 5.0}, [(0, 1)], [(2, 3), (0, 2)])
    e2, s2 = situation({(2, 0): 0.5, (1, 2): 0.4}, [(0, 2)], [(1, 2)])
    r = M.searched_ranking([e1, e2], [s1, s2])
    # pooled: positives 0.9, 0.5; negatives 0.95, 0.2, 0.4: of 6 pairs the positive wins 0.9>0.2, 0.9>0.4,
    # 0.5>0.2, 0.5>0.4
    assert r.auc == pytest.approx(4 / 6)
    assert r.top1 == pytest.approx(1 / 2) and r.situations == 2 and r.pairs == 5
