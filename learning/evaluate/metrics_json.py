"""``metrics.json``: the evaluation's figures, machine-readable, beside ``report.md``.

Every rate is a fraction in [0, 1] (``report.md`` prints percent); a figure that is undefined (no situation, no
pair of one class) is null. Per split (``test``: the checkpoint's test split; ``novel``: every situation of
``--novel``)::

    situations, solvable                      counts (solvable: a pair labelled feasible, or a ranked pair verified so)
    strict_top_k_solvable, strict_top_k_all   {"1", "3", "5"}: the model's diverse list (``per_grasp_pair``)
    plain_top_k_solvable, plain_top_k_all     the same for its plain score order
    baselines: random, random_possible, heuristic   each {"solvable": {...}, "all": {...}}
    hit_in_list_solvable                      the authors' in-list Hit@k (sampled negatives)
    roc_auc, calibration                      over the split's labelled pairs
    labels                                    pair counts: pairs, labelled, feasible, proven_infeasible, unlabelled,
                                              complete_situations
    unlabelled_ranked_pairs                   pairs of the model's top-5 (diverse) lists without a label

Strict top-k: of the k first pairs of a situation's list, at least one labelled (or verified) feasible; over the
solvable situations (``*_solvable``) or over all. Random baselines are exact expectations, not samples.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from cograsp.learning.evaluate import metrics as M
from cograsp.runtime.config.reader import atomic_write_bytes

FORMAT = "cograsp-evaluation-metrics/1"
KS = (1, 3, 5)

DEFINITIONS = {
    "strict_top_k": "of the model's first k pairs of a situation, at least one is labelled feasible (a ranked pair"
                    " without a label is planned and replayed as a label is made, or counted infeasible with"
                    " --labels-only); the mean over situations",
    "solvable": "a situation with at least one pair labelled feasible, or a ranked pair verified feasible",
    "model_list": "the diverse list: at most per_grasp_pair pairs on the same two grasp points before every other"
                  " two had theirs, then the rest in score order (cograsp.runtime.ranking.diverse); plain_*: the"
                  " plain score order max(A_ij, A_ji)",
    "random": "k pairs drawn uniformly without replacement from every pair on different grasp points: the exact"
              " probability that one is feasible",
    "random_possible": "the same over the pairs the start checks and prefilter leave possible (all pairs less those"
                       " labelled infeasible by one of the planner's proofs)",
    "heuristic": "widest grasp-point separation first, then bases farther apart",
    "partial_labels": "exact on complete labels; on partial ones the random baselines count unlabelled pairs"
                      " infeasible (lower bounds) and roc_auc and calibration cover the labelled pairs only",
    "calibration": "P(feasible) = sigmoid(score / tau) against the feasible fraction of labelled held-out pairs, in"
                   " equal-width bins; ece = sum over bins of (pairs in bin / pairs) |mean P - feasible fraction|",
}


def _num(x) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def _fractions(rows: list[dict], key: str) -> dict | None:
    """{"1": f, "3": f, "5": f}: the mean of ``row[key + str(k)]`` (a bool or a probability); None without rows or
    where a row has no value."""
    if not rows:
        return None
    out = {}
    for k in KS:
        values = [r[f"{key}{k}"] for r in rows]
        out[str(k)] = None if any(v is None for v in values) else float(sum(float(v) for v in values) / len(rows))
    return out


def _both(rows: list[dict], solvable: list[dict], key: str) -> dict:
    return {"solvable": _fractions(solvable, key), "all": _fractions(rows, key)}


def label_summary(rows: list[dict]) -> dict:
    """Pair counts over a split's situations (``metrics.label_counts`` per row)."""
    proven = [r["proven"] for r in rows]
    return {"pairs": sum(r["pairs"] for r in rows), "labelled": sum(r["labelled"] for r in rows),
            "feasible": sum(r["feasible"] for r in rows),
            "proven_infeasible": None if any(p is None for p in proven) else sum(proven),
            "unlabelled": sum(r["pairs"] - r["labelled"] for r in rows),
            "complete_situations": sum(bool(r["complete"]) for r in rows)}


def split_metrics(rows: list[dict], unknown: int, classification: M.Classification,
                  calibration: M.Calibration | None) -> dict:
    """One split's entry from its per-situation rows (``report.topk_table``), its pair classification (ROC-AUC) and
    calibration."""
    solvable = [r for r in rows if r["solvable"]]
    hits = {str(k): [r[f"hit{k}"] for r in solvable if r[f"hit{k}"] is not None] for k in KS}
    return {
        "situations": len(rows), "solvable": len(solvable),
        "strict_top_k_solvable": _fractions(solvable, "model"), "strict_top_k_all": _fractions(rows, "model"),
        "plain_top_k_solvable": _fractions(solvable, "plain"), "plain_top_k_all": _fractions(rows, "plain"),
        "baselines": {"random": _both(rows, solvable, "rand"), "random_possible": _both(rows, solvable, "poss"),
                      "heuristic": _both(rows, solvable, "heur")},
        "hit_in_list_solvable": {k: (sum(v) / len(v) if v else None) for k, v in hits.items()},
        "roc_auc": _num(classification.auc),
        "calibration": None if calibration is None else calibration.to_dict(),
        "labels": label_summary(rows),
        "unlabelled_ranked_pairs": int(unknown),
    }


def metrics_document(splits: dict[str, dict], *, run_name: str, state: dict, command: str,
                     per_grasp_pair: int | None, verification: dict | None) -> dict:
    """The whole file: what was evaluated and how, the definitions, and ``splits`` (name -> :func:`split_metrics`)."""
    return {"format": FORMAT, "run": run_name, "command": command, "dataset_id": state.get("dataset_id"),
            "code_version": state.get("code_version"), "labels": list(state.get("labels", [])),
            "ks": list(KS), "per_grasp_pair": per_grasp_pair,
            "unlabelled_ranked_pairs": "counted infeasible" if verification is None else "planned and replayed",
            "verification": verification, "definitions": DEFINITIONS, "splits": splits}


def write_metrics(out_dir: str | Path, document: dict) -> Path:
    """``OUT/metrics.json`` (strict JSON: a NaN that slipped through is an error, not a silent ``NaN``)."""
    text = json.dumps(document, indent=1, allow_nan=False)
    return atomic_write_bytes(Path(out_dir) / "metrics.json", (text + "\n").encode())
