"""Metrics (docs/architecture.md, "Decisions"): strict top-k success, the random and heuristic baselines, in-list Hit@k
(the authors' semantics), weighted accuracy / precision / recall / F1, ROC-AUC and calibration. numpy only.

Pair scores: an unordered pair {i, j} scores max(A_ij, A_ji); P(feasible) = sigmoid(score / tau). Pairs on the
same grasp point are never ranked.

On complete labels (every pair labelled) every figure here is exact. On partial labels (unlabelled pairs -1):
strict top-k asks a verifier for a ranked pair without a label or counts it infeasible; the random baselines count
unlabelled pairs infeasible, so they are lower bounds; ROC-AUC and calibration are over the labelled pairs only.
"""

from __future__ import annotations

from math import comb
from typing import NamedTuple

import numpy as np

from cograsp.runtime.ranking.affinity import affinity_matrix, pair_scores
from cograsp.runtime.ranking.diverse import diverse_top_pairs
from cograsp.runtime.ranking.features import grasp_ids, same_grasp_mask
from cograsp.runtime.ranking.sample import LABEL_FEASIBLE, LABEL_UNKNOWN, SituationSample


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


class PairTable(NamedTuple):
    """Every labelled unordered pair of a set of situations: labels (P,) 0/1, probabilities (P,), situation (P,)."""

    labels: np.ndarray
    probabilities: np.ndarray
    situation: np.ndarray


def pair_table(embeddings, samples: list[SituationSample], tau: float) -> PairTable:
    labels, probs, which = [], [], []
    for k, ((E_c, E_x), s) in enumerate(zip(embeddings, samples)):
        if s.labels is None:
            continue
        S = pair_scores(affinity_matrix(E_c, E_x))
        i, j = np.triu_indices(s.m, k=1)
        keep = (s.labels[i, j] != LABEL_UNKNOWN) & ~same_grasp_mask(s.configs)[i, j]
        labels.append(s.labels[i, j][keep].astype(int))
        probs.append(sigmoid(S[i, j][keep] / tau))
        which.append(np.full(int(keep.sum()), k))
    cat = (lambda xs, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt))
    return PairTable(cat(labels, int), cat(probs, float), cat(which, int))


# -- discriminative metrics (Table III) ---------------------------------------------------------------------------
class Classification(NamedTuple):
    accuracy: float
    precision: float
    recall: float
    f1: float
    auc: float
    threshold: float


def _class_prf(y: np.ndarray, pred: np.ndarray, c: int) -> tuple[float, float, float]:
    tp = np.sum((pred == c) & (y == c))
    fp = np.sum((pred == c) & (y != c))
    fn = np.sum((pred != c) & (y == c))
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    f = 2 * p * r / (p + r) if p + r else 0.0
    return float(p), float(r), float(f)


def weighted_prf(y: np.ndarray, pred: np.ndarray) -> tuple[float, float, float]:
    """Precision, recall, F1 per class averaged with the classes' support as weights (the paper's Table III)."""
    y, pred = np.asarray(y).astype(int), np.asarray(pred).astype(int)
    out = np.zeros(3)
    for c in (0, 1):
        out += np.mean(y == c) * np.array(_class_prf(y, pred, c))
    return float(out[0]), float(out[1]), float(out[2])


def roc_auc(y: np.ndarray, score: np.ndarray) -> float:
    """P(score of a random positive > score of a random negative), ties counting one half (Mann-Whitney)."""
    y = np.asarray(y).astype(bool)
    score = np.asarray(score, dtype=float)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(score, kind="mergesort")
    ranks = np.empty(len(score))
    s = score[order]
    k = 0
    while k < len(s):  # average ranks over ties
        e = k
        while e + 1 < len(s) and s[e + 1] == s[k]:
            e += 1
        ranks[order[k:e + 1]] = 0.5 * (k + e) + 1.0
        k = e + 1
    return float((ranks[y].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


#: how precision, recall and F1 are averaged: over both classes by support (the paper's Table III), or the feasible
#: class alone (with 0.2 % feasible pairs the weighted F1 is the infeasible class's, and its best threshold predicts
#: nothing feasible)
AVERAGES = ("weighted", "feasible")


def prf(y: np.ndarray, pred: np.ndarray, average: str = "weighted") -> tuple[float, float, float]:
    """Precision, recall, F1 averaged as ``average`` says (one of ``AVERAGES``)."""
    _check_average(average)
    if average == "weighted":
        return weighted_prf(y, pred)
    return _class_prf(np.asarray(y).astype(int), np.asarray(pred).astype(int), 1)


def _check_average(average: str) -> None:
    if average not in AVERAGES:
        raise ValueError(f"average: {average!r} is not allowed (allowed: {', '.join(AVERAGES)})")


def choose_threshold(y: np.ndarray, prob: np.ndarray, average: str = "weighted") -> float:
    """The probability threshold (predict feasible when prob >= t) with the best F1 averaged as ``average`` says
    (ties: lowest t)."""
    _check_average(average)  # whatever the data
    y = np.asarray(y).astype(int)
    if len(y) == 0:
        return 0.5
    candidates = np.unique(np.round(prob, 6))
    if len(candidates) > 400:
        candidates = np.unique(np.quantile(prob, np.linspace(0, 1, 401)))
    best_t, best_f = 0.5, -1.0
    for t in candidates:
        f = prf(y, (prob >= t).astype(int), average)[2]
        if f > best_f + 1e-12:
            best_t, best_f = float(t), f
    return best_t


def classification(y: np.ndarray, prob: np.ndarray, threshold: float, average: str = "weighted") -> Classification:
    pred = (np.asarray(prob) >= threshold).astype(int)
    p, r, f = prf(y, pred, average)
    return Classification(float(np.mean(pred == np.asarray(y))) if len(y) else float("nan"), p, r, f,
                          roc_auc(y, prob), threshold)


# -- ranking metrics (Tables II, IV) ------------------------------------------------------------------------------
def valid_pairs(s: SituationSample) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) of every unordered pair on different grasp points."""
    i, j = np.triu_indices(s.m, k=1)
    keep = ~same_grasp_mask(s.configs)[i, j]
    return i[keep], j[keep]


def topk_success(pairs: np.ndarray, s: SituationSample, verify=None) -> tuple[bool, int]:
    """(some pair of ``pairs`` is feasible, how many had no label). ``verify(i, j) -> bool`` (the planner)
    decides pairs without a label; without it they count as infeasible."""
    unknown = 0
    for i, j in pairs:
        v = int(s.labels[i, j]) if s.labels is not None else LABEL_UNKNOWN
        if v == LABEL_UNKNOWN:
            unknown += 1
            if verify is not None and verify(int(i), int(j)):
                return True, unknown
        elif v == LABEL_FEASIBLE:
            return True, unknown
    return False, unknown


def model_topk(E_c: np.ndarray, E_x: np.ndarray, s: SituationSample, k: int,
               per_grasp_pair: int | None = None) -> np.ndarray:
    """(k, 2) the model's first k pairs (i < j): the plain score order, or with ``per_grasp_pair`` the diverse list
    (``cograsp.runtime.ranking.diverse``); embeddings (m, d) in the sample's candidate order."""
    return diverse_top_pairs(affinity_matrix(E_c, E_x), k, grasp_ids(s.configs), per_grasp_pair)[0]


def _draw_probability(n: int, f: int, k: int) -> float:
    """P(k of n items drawn uniformly without replacement hold at least one of f marked ones)."""
    k = min(k, n)
    return 0.0 if n <= 0 else 1.0 - comb(n - f, k) / comb(n, k)


def feasible_count(s: SituationSample) -> int:
    """Pairs on different grasp points labelled feasible."""
    i, j = valid_pairs(s)
    return int(np.sum(s.labels[i, j] == LABEL_FEASIBLE)) if s.labels is not None else 0


def label_counts(s: SituationSample) -> dict:
    """A situation's pairs on different grasp points: ``pairs`` in all, ``labelled``, ``feasible``, ``proven``
    (labelled infeasible by a start check or prefilter; None when unknown) and ``complete`` (every pair labelled)."""
    i, j = valid_pairs(s)
    labelled = int(np.sum(s.labels[i, j] != LABEL_UNKNOWN)) if s.labels is not None else 0
    proven = s.meta.get("proven_infeasible")
    return {"pairs": len(i), "labelled": labelled, "feasible": feasible_count(s),
            "proven": None if proven is None else int(proven), "complete": labelled == len(i)}


def random_topk_probability(s: SituationSample, k: int) -> float:
    """Exact chance that k pairs drawn uniformly without replacement (different grasp points) hold a feasible one."""
    return _draw_probability(len(valid_pairs(s)[0]), feasible_count(s), k)


def possible_pairs(s: SituationSample) -> int | None:
    """Pairs on different grasp points that the start checks and prefilter leave possible: all of them less those
    labelled infeasible by a proof (``meta["proven_infeasible"]``, from the shard's reasons); None when the sample
    does not say (synthetic labels have no reasons)."""
    proven = s.meta.get("proven_infeasible")
    return None if proven is None else len(valid_pairs(s)[0]) - int(proven)


def random_possible_topk_probability(s: SituationSample, k: int) -> float | None:
    """Exact chance that k pairs drawn uniformly without replacement from the possible pairs (:func:`possible_pairs`)
    hold a feasible one: a search order that skips what the start checks and prefilter prove, and knows nothing
    else. None where the proofs are not known."""
    n = possible_pairs(s)
    return None if n is None else _draw_probability(n, feasible_count(s), k)


def heuristic_topk(s: SituationSample, k: int) -> np.ndarray:
    """The geometric baseline: widest grasp-point separation first, then bases farther apart (as
    cograsp.runtime.grasping.heuristics.pairs_by_grasp_separation, on the sample's configurations)."""
    i, j = valid_pairs(s)
    G = np.asarray(s.configs)
    grasp = np.linalg.norm(G[i, 2:] - G[j, 2:], axis=1)
    base = np.linalg.norm(G[i, :2] - G[j, :2], axis=1)
    order = np.lexsort((j, i, -np.round(base, 9), -np.round(grasp, 9)))[:k]
    return np.stack([i[order], j[order]], axis=1)


def hit_at_k_in_list(E_c: np.ndarray, E_x: np.ndarray, s: SituationSample, k: int, alpha: float,
                     rng: np.random.Generator) -> float | None:
    """The authors' in-list Hit@k: for each center with feasible partners, rank its K = ceil(alpha max |DC|)
    list (its positives plus sampled negatives) by affinity; the fraction of centers with a positive in the top k.
    None when the situation has no feasible pair."""
    from cograsp.learning.train.loss import pair_weights

    if s.labels is None:
        return None
    w_pos, w_neg = pair_weights(s.labels, alpha, rng)
    A = affinity_matrix(E_c, E_x)
    hits = []
    for c in np.flatnonzero(w_pos.sum(1) > 0):
        members = np.flatnonzero((w_pos[c] > 0) | (w_neg[c] > 0))
        best = members[np.argsort(-A[c, members], kind="stable")[:k]]
        hits.append(bool(np.any(w_pos[c, best] > 0)))
    return float(np.mean(hits)) if hits else None


def success_rate(flags) -> float:
    flags = list(flags)
    return 100.0 * float(np.mean(flags)) if flags else float("nan")


# -- ranking among the searched pairs (the mission's kind) ----------------------------------------------------------
class SearchedRanking(NamedTuple):
    """How the model orders the pairs the planner searched (feasible ones and ``meta["searched_infeasible"]``:
    those the start checks and prefilter let through, which the mission counts against its k).

    Attributes:
        auc: ROC-AUC of feasible against searched infeasible pairs, pooled (NaN without both kinds).
        top1: share of situations with a feasible searched pair whose best-scored searched pair is feasible.
        situations: situations counted in ``top1``.
        pairs: searched pairs pooled in ``auc``.
    """

    auc: float
    top1: float
    situations: int
    pairs: int


def searched_ranking(embeddings, samples: list[SituationSample]) -> SearchedRanking:
    ys, scores, hits = [], [], []
    for (E_c, E_x), s in zip(embeddings, samples):
        if s.labels is None:
            continue
        S = pair_scores(affinity_matrix(E_c, E_x))
        i, j = np.triu_indices(s.m, k=1)
        pos = s.labels[i, j] == 1
        neg = np.asarray(s.meta.get("searched_infeasible", []), dtype=int).reshape(-1, 2)
        pi, pj = i[pos], j[pos]
        ni, nj = np.minimum(neg[:, 0], neg[:, 1]), np.maximum(neg[:, 0], neg[:, 1])
        y = np.r_[np.ones(len(pi), int), np.zeros(len(ni), int)]
        sc = np.r_[S[pi, pj], S[ni, nj]]
        ys.append(y)
        scores.append(sc)
        if len(pi):
            hits.append(bool(y[int(np.argmax(sc))] == 1))
    y = np.concatenate(ys) if ys else np.zeros(0, int)
    sc = np.concatenate(scores) if scores else np.zeros(0)
    auc = roc_auc(y, sc) if 0 < y.sum() < len(y) else float("nan")
    return SearchedRanking(auc, float(np.mean(hits)) if hits else float("nan"), len(hits), len(y))


# -- calibration (held-out pairs only) ------------------------------------------------------------------------------
class Calibration(NamedTuple):
    """How well P(feasible) matches the feasible fraction, over labelled pairs in ``bins`` equal-width bins of [0, 1]
    (a probability of exactly 1 falls in the last bin).

    Attributes:
        ece: expected calibration error, sum over bins of (pairs in bin / pairs) |mean P - feasible fraction|, in
            [0, 1]; NaN without pairs.
        edges: (bins + 1,) bin edges.
        pairs: (bins,) labelled pairs per bin.
        mean_probability: (bins,) mean P(feasible) per bin (NaN where empty).
        feasible_fraction: (bins,) share of the bin's pairs labelled feasible (NaN where empty).
    """

    ece: float
    edges: np.ndarray
    pairs: np.ndarray
    mean_probability: np.ndarray
    feasible_fraction: np.ndarray

    def to_dict(self) -> dict:
        """JSON-ready: NaN as None."""
        def num(x):
            return None if not np.isfinite(x) else float(x)

        return {"ece": num(self.ece), "pairs_total": int(self.pairs.sum()), "bins": [
            {"lo": float(a), "hi": float(b), "pairs": int(n), "mean_probability": num(p), "feasible_fraction": num(f)}
            for a, b, n, p, f in zip(self.edges[:-1], self.edges[1:], self.pairs, self.mean_probability,
                                     self.feasible_fraction)]}


def calibration(y: np.ndarray, prob: np.ndarray, bins: int = 10) -> Calibration:
    """The reliability curve and ECE of labels ``y`` (P,) 0/1 against probabilities ``prob`` (P,) in [0, 1]."""
    y = np.asarray(y, dtype=float)
    prob = np.asarray(prob, dtype=float)
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip((prob * bins).astype(int), 0, bins - 1)
    n = np.bincount(which, minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.bincount(which, weights=prob, minlength=bins) / n
        frac = np.bincount(which, weights=y, minlength=bins) / n
    full = n > 0
    ece = float(np.sum(n[full] * np.abs(mean_p[full] - frac[full])) / n.sum()) if n.sum() else float("nan")
    return Calibration(ece, edges, n, mean_p, frac)
