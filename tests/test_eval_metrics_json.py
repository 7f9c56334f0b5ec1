"""metrics.json against figures worked out by hand on three tiny situations; calibration on held-out data only."""

from __future__ import annotations

import json
import math
from math import comb

import numpy as np
import pytest

from cograsp.runtime.geometry.raster import OccupancyRaster
from cograsp.runtime.ranking.sample import SituationSample, labels_from_pairs

RASTER = OccupancyRaster(np.zeros((10, 10), bool), np.zeros(2), 0.1)


def _situation(grasp_x, scores: dict, labels: dict, proven: int, shard: str):
    """A sample whose candidates sit on grasp points ``grasp_x`` (one per candidate, bases all at the origin) and
    embeddings whose affinity is exactly ``scores`` at (i, j), i < j, and -1 elsewhere (E_center = A, E_context =
    I, so A = E_center E_context^T); ``labels`` {(i, j): 1 / 0}, every other pair unlabelled."""
    m = len(grasp_x)
    configs = np.array([[0.0, 0.0, x, 0.0] for x in grasp_x])
    A = np.full((m, m), -1.0)
    for (i, j), v in scores.items():
        A[i, j] = v
    pairs = np.array(list(labels), dtype=int).reshape(-1, 2)
    L = labels_from_pairs(m, pairs, np.array(list(labels.values()), dtype=np.int8))
    s = SituationSample(RASTER, np.array([[0, 0], [1, 0], [0, 1.0]]), configs, np.zeros(2), L,
                        {"proven_infeasible": proven, "shard": shard, "situation": shard})
    return (A.astype(np.float32), np.eye(m, dtype=np.float32)), s


def _hand_situations():
    # S1: four grasp points; (1, 3) the one feasible pair, third by score; 2 pairs proved infeasible
    s1 = _situation([0.0, 0.1, 0.2, 0.3],
                    {(0, 1): 0.9, (0, 2): 0.8, (1, 3): 0.7, (2, 3): 0.6, (0, 3): 0.5, (1, 2): 0.4},
                    {(0, 1): 0, (0, 2): 0, (0, 3): 0, (1, 2): 0, (1, 3): 1, (2, 3): 0}, 2, "s1.npz")
    # S2: candidates 0, 1 on grasp point a, 2, 3 on b, 4 on c; the four a-b pairs score highest; (2, 4) (b-c) is
    # the one feasible pair, sixth by score and third in the diverse list (0, 2), (0, 4), (2, 4), ...
    labels2 = {p: 0 for p in [(0, 2), (0, 3), (0, 4), (1, 2), (1, 3), (1, 4), (2, 4), (3, 4)]}
    labels2[(2, 4)] = 1
    s2 = _situation([0.0, 0.0, 1.0, 1.0, 2.0],
                    {(0, 2): 0.9, (0, 3): 0.85, (1, 2): 0.8, (1, 3): 0.75, (0, 4): 0.7, (2, 4): 0.6, (1, 4): 0.5,
                     (3, 4): 0.4}, labels2, 3, "s2.npz")
    # S3: three grasp points, (1, 2) unlabelled and ranked first, nothing feasible; 1 pair proved infeasible
    s3 = _situation([0.0, 0.1, 0.2], {(1, 2): 0.9, (0, 1): 0.5, (0, 2): 0.1}, {(0, 1): 0, (0, 2): 0}, 1, "s3.npz")
    return [s1, s2, s3]


def _hand_expected():
    def rand(n, f, k):
        return 1 - comb(n - f, min(k, n)) / comb(n, min(k, n))

    # random over all pairs: S1 6 pairs, S2 8, S3 3 (1 feasible, 1, 0); over the possible ones: 4, 5, 2
    r_all = {k: [rand(6, 1, k), rand(8, 1, k), 0.0] for k in (1, 3, 5)}
    r_pos = {k: [rand(4, 1, k), rand(5, 1, k), 0.0] for k in (1, 3, 5)}
    return {
        "situations": 3, "solvable": 2,
        # diverse list: S1 (0,1) (0,2) (1,3) ...: top-3; S2 (0,2) (0,4) (2,4): top-3; S3 never
        "strict_top_k_solvable": {"1": 0.0, "3": 1.0, "5": 1.0},
        "strict_top_k_all": {"1": 0.0, "3": 2 / 3, "5": 2 / 3},
        # plain order: S2's top-5 are the four a-b pairs and (0, 4)
        "plain_top_k_solvable": {"1": 0.0, "3": 0.5, "5": 0.5},
        "plain_top_k_all": {"1": 0.0, "3": 1 / 3, "5": 1 / 3},
        "random": {"solvable": {str(k): (v[0] + v[1]) / 2 for k, v in r_all.items()},
                   "all": {str(k): sum(v) / 3 for k, v in r_all.items()}},
        "random_possible": {"solvable": {str(k): (v[0] + v[1]) / 2 for k, v in r_pos.items()},
                            "all": {str(k): sum(v) / 3 for k, v in r_pos.items()}},
        # widest grasp separation: S1 (0,3), then (0,2), (1,3); S2 (0,4), (1,4), (0,2), (0,3), (1,2): never
        "heuristic": {"solvable": {"1": 0.0, "3": 0.5, "5": 0.5}, "all": {"1": 0.0, "3": 1 / 3, "5": 1 / 3}},
        # positives 0.7 and 0.6 against 14 labelled negatives: 7 + 1/2 tie and 6 + 1/2 tie below them
        "roc_auc": (7.5 + 6.5) / 28,
        "labels": {"pairs": 17, "labelled": 16, "feasible": 2, "proven_infeasible": 6, "unlabelled": 1,
                   "complete_situations": 2},
        "unlabelled_ranked_pairs": 1,
    }


def _hand_ece(tau):
    """ECE over every labelled pair, by a loop: (score, label) as listed in the situations above."""
    pairs = [(0.9, 0), (0.8, 0), (0.5, 0), (0.4, 0), (0.7, 1), (0.6, 0),                              # S1
             (0.9, 0), (0.85, 0), (0.7, 0), (0.8, 0), (0.75, 0), (0.5, 0), (0.6, 1), (0.4, 0),        # S2
             (0.5, 0), (0.1, 0)]                                                                       # S3
    bins: dict[int, list] = {}
    for score, y in pairs:
        p = 1 / (1 + math.exp(-score / tau))
        bins.setdefault(min(int(p * 10), 9), []).append((p, y))
    return sum(len(b) / len(pairs) * abs(sum(p for p, _ in b) / len(b) - sum(y for _, y in b) / len(b))
               for b in bins.values()), len(pairs)


def test_metrics_json_agrees_with_the_hand_computation(tmp_path):
    from cograsp.learning.evaluate.evaluator import evaluate_embeddings
    from cograsp.learning.evaluate.metrics_json import metrics_document, split_metrics, write_metrics

    situations = _hand_situations()
    emb, samples = [e for e, _ in situations], [s for _, s in situations]
    tau = 0.25
    e = evaluate_embeddings(emb, samples, alpha=1.1, tau=tau, f1_threshold=0.5, per_grasp_pair=1)
    doc = metrics_document({"test": split_metrics(e.rows, e.unknown, e.classification, e.calibration)},
                           run_name="hand", state={"dataset_id": "x", "code_version": "y"}, command="none",
                           per_grasp_pair=1, verification=None)
    got = json.loads(write_metrics(tmp_path, doc).read_text())["splits"]["test"]
    want = _hand_expected()
    for key in ("situations", "solvable", "labels", "unlabelled_ranked_pairs"):
        assert got[key] == want[key], key
    for key in ("strict_top_k_solvable", "strict_top_k_all", "plain_top_k_solvable", "plain_top_k_all"):
        assert got[key] == pytest.approx(want[key]), key
    for name in ("random", "random_possible", "heuristic"):
        for over in ("solvable", "all"):
            assert got["baselines"][name][over] == pytest.approx(want[name][over]), (name, over)
    assert got["roc_auc"] == pytest.approx(want["roc_auc"])
    ece, n = _hand_ece(tau)
    assert got["calibration"]["ece"] == pytest.approx(ece) and got["calibration"]["pairs_total"] == n
    assert sum(b["pairs"] for b in got["calibration"]["bins"]) == n and len(got["calibration"]["bins"]) == 10
    # every rate is a fraction
    for key in ("strict_top_k_solvable", "strict_top_k_all", "plain_top_k_solvable", "plain_top_k_all"):
        assert all(0.0 <= v <= 1.0 for v in got[key].values())


def test_plain_list_when_the_rule_is_off():
    from cograsp.learning.evaluate.evaluator import evaluate_embeddings

    situations = _hand_situations()
    e = evaluate_embeddings([x for x, _ in situations], [s for _, s in situations], alpha=1.1, tau=0.25,
                            f1_threshold=0.5, per_grasp_pair=None)
    assert [r["model3"] for r in e.rows] == [r["plain3"] for r in e.rows] == [True, False, False]


def test_random_possible_is_unknown_without_proofs():
    from cograsp.learning.evaluate import metrics as M

    (_, s), = _hand_situations()[:1]
    bare = SituationSample(s.raster, s.p_world_vertices, s.configs, s.p_world_goal, s.labels, {})
    assert M.random_possible_topk_probability(bare, 3) is None
    assert M.random_possible_topk_probability(s, 3) == pytest.approx(0.75)


def test_calibration_by_hand():
    from cograsp.learning.evaluate.metrics import calibration

    c = calibration(np.array([0, 1, 1, 0, 1]), np.array([0.05, 0.15, 0.95, 1.0, 0.92]), bins=10)
    # bins: [0, .1): 0.05 / 0; [.1, .2): 0.15 / 1; [.9, 1]: 0.95, 1.0, 0.92 / 1, 0, 1
    assert c.pairs.tolist() == [1, 1, 0, 0, 0, 0, 0, 0, 0, 3]
    last = abs((0.95 + 1.0 + 0.92) / 3 - 2 / 3)
    assert c.ece == pytest.approx((1 * 0.05 + 1 * 0.85 + 3 * last) / 5)
    assert np.isnan(calibration(np.zeros(0), np.zeros(0)).ece)


def test_calibration_and_the_other_figures_refuse_training_data():
    """The evaluation's samples must be held out: one of the checkpoint's training or validation situations is
    refused by name before anything is scored (the model is never touched)."""
    from cograsp.learning.evaluate.evaluator import evaluate_samples, held_out
    from cograsp.runtime.errors import CograspError

    state = {"dataset_id": "d", "split": {"train": ["s1.npz"], "validation": ["s2.npz"], "test": ["s3.npz"]}}
    samples = [s for _, s in _hand_situations()]
    held_out(state, samples[2:])
    for leaked in (samples[:1], samples[1:2]):
        with pytest.raises(CograspError, match=r"in the checkpoint's training or validation split .*s[12]\.npz"):
            evaluate_samples(None, state, leaked)


def test_proven_infeasible_counts_proofs_on_different_grasp_points():
    """From a shard's reasons: start checks and prefilter proofs count, a search that found nothing does not, nor
    a feasible pair, nor a pair on one grasp point."""
    from types import SimpleNamespace

    from cograsp.learning.train.samples_io import proven_infeasible

    reasons = ["same_grasp_point", "bases_overlap", "no_corridor", "nlp_infeasible", "not_proved"]
    pairs = np.array([[0, 1], [0, 2], [1, 2], [2, 3], [0, 3], [1, 3]])
    # (0, 1) share a grasp point; (0, 2) overlap, (1, 2) no corridor, (2, 3) NLP, (0, 3) not proved, (1, 3) feasible
    shard = SimpleNamespace(meta={"reasons": reasons}, arrays={
        "pairs": pairs, "label": np.array([0, 0, 0, 0, 0, 1]), "reason": np.array([0, 1, 2, 3, 4, -1])})
    configs = np.array([[0, 0, 0.0, 0], [0, 0, 0.0, 0], [0, 0, 1.0, 0], [0, 0, 2.0, 0]])
    assert proven_infeasible(shard, configs) == 2
