"""The evaluation report: Tables II-IV and Figs. 8-9 of the paper for one checkpoint, as markdown and PNGs."""

from __future__ import annotations

import io
from collections import defaultdict
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cograsp.learning.evaluate import metrics as M
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.ranking.diverse import DEFAULT_PER_GRASP_PAIR

KS = (1, 3, 5)


class TopK(NamedTuple):
    """Success rates [%] per k over a set of situations: the model's diverse list (``model``, the strict top-k the
    report leads with) and its plain score order (``plain``), the random baselines over all pairs and over the
    possible ones (NaN where a situation does not say which are proved infeasible), the heuristic, in-list Hit@k;
    ``unknown``: ranked pairs without a label in the model's top-k lists."""

    n: int
    model: dict
    random: dict
    heuristic: dict
    hit_in_list: dict
    unknown: int
    plain: dict
    random_possible: dict


def topk_table(embeddings, samples, alpha: float, seed: int = 0, verify=None,
               per_grasp_pair: int | None = DEFAULT_PER_GRASP_PAIR) -> tuple[TopK, list[dict]]:
    """Strict top-k of the model (its diverse list, ``per_grasp_pair``, and its plain score order), the exact random
    baselines, the heuristic, in-list Hit@k; and one row per situation (for the figures and metrics.json). A row's
    ``solvable``: a pair labelled feasible, or a ranked pair the verifier found feasible."""
    rng = np.random.default_rng([seed, 99])
    rows = []
    unknown = 0
    for (E_c, E_x), s in zip(embeddings, samples):
        row = {"m": s.m, "table": s.meta.get("table"), "object": s.meta.get("object"),
               "scene": s.meta.get("scene"), "situation": s.meta.get("situation"), **M.label_counts(s)}
        check = None if verify is None else (lambda i, j, s=s: verify(s, i, j))
        lists = {"model": M.model_topk(E_c, E_x, s, max(KS), per_grasp_pair),
                 "plain": M.model_topk(E_c, E_x, s, max(KS)), "heur": M.heuristic_topk(s, max(KS))}
        for k in KS:
            for name, pairs in lists.items():
                ok, unk = M.topk_success(pairs[:k], s, check)
                row[f"{name}{k}"] = ok
                if name == "model" and k == max(KS):
                    unknown += unk
            row[f"rand{k}"] = M.random_topk_probability(s, k)
            row[f"poss{k}"] = M.random_possible_topk_probability(s, k)
            row[f"hit{k}"] = M.hit_at_k_in_list(E_c, E_x, s, k, alpha, rng)
        row["solvable"] = s.solvable or any(row[f"{name}{max(KS)}"] for name in lists)
        rows.append(row)
    return summarise(rows, unknown), rows


def summarise(rows: list[dict], unknown: int = 0) -> TopK:
    def rate(key):
        return M.success_rate(r[key] for r in rows)

    def rate_known(key):  # NaN unless every row has it
        values = [r[key] for r in rows]
        return M.success_rate(values) if all(v is not None for v in values) else float("nan")

    hits = {k: [r[f"hit{k}"] for r in rows if r[f"hit{k}"] is not None] for k in KS}
    return TopK(len(rows), {k: rate(f"model{k}") for k in KS}, {k: rate(f"rand{k}") for k in KS},
                {k: rate(f"heur{k}") for k in KS},
                {k: 100.0 * float(np.mean(hits[k])) if hits[k] else float("nan") for k in KS}, unknown,
                {k: rate(f"plain{k}") for k in KS}, {k: rate_known(f"poss{k}") for k in KS})


def _topk_md(title: str, t_all: TopK, t_solv: TopK, per_grasp_pair: int | None = DEFAULT_PER_GRASP_PAIR) -> str:
    lines = [f"**{title}**", "", "| method | situations | top-1 % | top-3 % | top-5 % |", "|---|---|---|---|---|"]
    diverse = ("CE model (strict), plain score order" if per_grasp_pair is None else
               f"CE model (strict), at most {per_grasp_pair} per two grasp points first")
    for name, key in ((diverse, "model"), ("CE model (strict), plain score order", "plain"),
                      ("random over all pairs (exact expectation)", "random"),
                      ("random over the possible pairs (exact expectation)", "random_possible"),
                      ("heuristic: widest grasp separation", "heuristic")):
        if key == "plain" and per_grasp_pair is None:
            continue
        for label, t in (("all", t_all), ("solvable", t_solv)):
            v = getattr(t, key)
            lines.append(f"| {name} | {label} ({t.n}) | " + " | ".join(f"{v[k]:.2f}" for k in KS) + " |")
    v = t_solv.hit_in_list
    lines.append(f"| CE model, in-list Hit@k (authors' semantics) | solvable ({t_solv.n}) | "
                 + " | ".join(f"{v[k]:.2f}" for k in KS) + " |")
    return "\n".join(lines)


def _figure_png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def fig_by_table_object(rows: list[dict], title: str) -> bytes:
    """Fig. 8: top-5 success by start table and by object (solvable situations)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key in zip(axes, ("table", "object")):
        groups = defaultdict(list)
        for r in rows:
            if r["solvable"]:
                groups[str(r[key])].append(r["model5"])
        names = sorted(groups)
        ax.bar(names, [100 * np.mean(groups[n]) for n in names], color="#2a6fdb")
        for x, n in enumerate(names):
            ax.text(x, 2, f"n={len(groups[n])}", ha="center", fontsize=7, color="white")
        ax.set_ylim(0, 105)
        ax.set_ylabel("top-5 success [%]")
        ax.set_title(f"{title}: by {key}", fontsize=9)
        ax.tick_params(axis="x", labelrotation=30, labelsize=7)
    fig.tight_layout()
    return _figure_png(fig)


def fig_by_m(rows: list[dict], title: str) -> bytes:
    """Fig. 9: top-1/3/5 success against the number of candidates m (solvable situations, binned)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    solv = [r for r in rows if r["solvable"]]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    if solv:
        ms = np.array([r["m"] for r in solv])
        edges = np.unique(np.quantile(ms, np.linspace(0, 1, 6)).round())
        centers = []
        for k in KS:
            ys = []
            centers = []
            for a, b in zip(edges[:-1], edges[1:]):
                sel = [r for r in solv if a <= r["m"] <= b]
                if sel:
                    ys.append(100 * np.mean([r[f"model{k}"] for r in sel]))
                    centers.append(0.5 * (a + b))
            ax.plot(centers, ys, "o-", label=f"top-{k}")
    ax.set_xlabel("candidates m")
    ax.set_ylabel("success [%]")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    ax.set_title(f"{title}: success against m", fontsize=9)
    fig.tight_layout()
    return _figure_png(fig)


def _searched_md(r: M.SearchedRanking | None, where: str) -> list[str]:
    if r is None or not r.pairs:
        return []
    return [f"Ranking among the searched pairs, {where} (the feasible ones and those the planner searched and"
            " rejected; the mission counts these against its k, while the start checks and prefilter's proofs,"
            f" most of Table III's negatives, cost it nothing): ROC-AUC {100 * r.auc:.2f} % over {r.pairs} pairs;"
            f" the best-scored searched pair is feasible in {100 * r.top1:.1f} % of {r.situations} situations.",
            ""]


def fig_reliability(curves: list[tuple[str, M.Calibration]]) -> bytes:
    """Reliability curves (mean P(feasible) against the feasible fraction per bin, the diagonal is perfect
    calibration) and the labelled pairs per bin (log scale), one line per held-out split."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_n) = plt.subplots(1, 2, figsize=(10, 3.8))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="perfectly calibrated")
    for (name, c), colour in zip(curves, ("#2a6fdb", "#d9822b", "#3a9d5d")):
        full = c.pairs > 0
        ax.plot(c.mean_probability[full], c.feasible_fraction[full], "o-", color=colour,
                label=f"{name} (ECE {c.ece:.3f})")
        centres = 0.5 * (c.edges[:-1] + c.edges[1:])
        ax_n.plot(centres[full], c.pairs[full], "o-", color=colour, label=name)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("mean P(feasible) in bin")
    ax.set_ylabel("feasible fraction of labelled pairs")
    ax.set_title("reliability (held-out splits)", fontsize=9)
    ax.legend(fontsize=8)
    ax_n.set_yscale("log")
    ax_n.set_xlim(0, 1)
    ax_n.set_xlabel("P(feasible) bin")
    ax_n.set_ylabel("labelled pairs")
    ax_n.set_title("pairs per bin", fontsize=9)
    fig.tight_layout()
    return _figure_png(fig)


def _calibration_md(curves: list[tuple[str, M.Calibration]]) -> list[str]:
    lines = ["**Calibration** (held-out splits only; P(feasible) = sigmoid(score / tau) against the labelled pairs,"
             " 10 equal-width bins; ECE = sum over bins of (pairs in bin / pairs) |mean P - feasible fraction|)", "",
             "| split | labelled pairs | ECE |", "|---|---|---|"]
    lines += [f"| {name} | {int(c.pairs.sum())} | {c.ece:.4f} |" for name, c in curves]
    return lines + ["", "![reliability](calibration.png)", ""]


def _classification_row(name: str, c: M.Classification) -> str:
    return (f"| {name} | {100 * c.accuracy:.2f} | {100 * c.precision:.2f} | {100 * c.recall:.2f} | {100 * c.f1:.2f} |"
            f" {100 * c.auc:.2f} | {c.threshold:.3f} |")


def write_report(out_dir: str | Path, *, run_name: str, state: dict, command: str, test, novel=None,
                 classification: M.Classification, novel_classification: M.Classification | None = None,
                 verification: dict | None = None, searched=(None, None), feasible=(None, None),
                 calibration=(None, None), per_grasp_pair: int | None = DEFAULT_PER_GRASP_PAIR) -> Path:
    """``test`` and ``novel``: (rows, TopK all, TopK solvable) tuples; ``verification``: what the planner
    verifier did (calls, feasible, seconds), None when unlabelled pairs counted infeasible; ``searched``: the
    (test, novel) ``SearchedRanking``, or None; ``feasible``: the (test, novel) figures of the feasible class
    alone, or None; ``calibration``: the (test, novel) ``Calibration``, or None; ``per_grasp_pair``: the rule of
    the model's list. Writes report.md and the PNGs."""
    out = Path(out_dir)
    labels = ", ".join(state.get("labels", []))
    synthetic = "synthetic" in labels
    parts = [f"# CE model evaluation: {run_name}", ""]
    if synthetic:
        parts += ["> **Labels are synthetic** (a known geometric rule, learning/train/synthetic.py), not planner"
                  " labels: these figures measure the pipeline, not transport feasibility.", ""]
    parts += [f"Command: `{command}`", "",
              f"Checkpoint: dataset `{state['dataset_id']}`, code `{state['code_version']}`, epoch"
              f" {state['epoch']} of {state.get('epochs_run')}, training {state.get('train_seconds', 0):.0f} s,"
              f" weighted-F1 threshold {state['f1_threshold']:.3f} (chosen on validation), labels: {labels}.", ""]
    rows, t_all, t_solv = test
    parts += [_topk_md(f"Table II: top-k success, test split ({t_all.n} situations)", t_all, t_solv,
                       per_grasp_pair), ""]
    c = classification
    parts += ["**Table III: pair classification, test split** (first row weighted over both classes, as the paper)",
              "", "| averaged over | accuracy % | precision % | recall % | F1 % | ROC-AUC % | threshold |",
              "|---|---|---|---|---|---|---|", _classification_row("both classes, by support", c)]
    if feasible[0] is not None:
        parts += [_classification_row("the feasible class alone", feasible[0])]
    parts += ["", "Each threshold is the one whose F1, averaged the same way, was best on the validation split."
              " With few feasible pairs the weighted F1 is the infeasible class's: its threshold can sit where"
              " almost nothing is predicted feasible, so the second row is the one to read.", ""]
    parts += _searched_md(searched[0], "test split")
    atomic_write_bytes(out / "fig8_test.png", fig_by_table_object(rows, "test"))
    atomic_write_bytes(out / "fig9_test.png", fig_by_m(rows, "test"))
    parts += ["![Fig. 8 test](fig8_test.png)", "![Fig. 9 test](fig9_test.png)", ""]
    if novel is not None:
        rows_n, n_all, n_solv = novel
        parts += [_topk_md(f"Table IV: top-k success, novel objects ({n_all.n} situations)", n_all, n_solv,
                           per_grasp_pair), ""]
        if novel_classification is not None:
            c = novel_classification
            parts += ["Novel objects, pair classification: "
                      f"accuracy {100 * c.accuracy:.2f} %, precision {100 * c.precision:.2f} %, recall"
                      f" {100 * c.recall:.2f} %, F1 {100 * c.f1:.2f} %, ROC-AUC {100 * c.auc:.2f} %"
                      + ("." if feasible[1] is None else
                         f"; the feasible class alone: precision {100 * feasible[1].precision:.2f} %, recall"
                         f" {100 * feasible[1].recall:.2f} %, F1 {100 * feasible[1].f1:.2f} %"
                         f" (threshold {feasible[1].threshold:.3f})."), ""]
        parts += _searched_md(searched[1], "novel objects")
        atomic_write_bytes(out / "fig8_novel.png", fig_by_table_object(rows_n, "novel objects"))
        atomic_write_bytes(out / "fig9_novel.png", fig_by_m(rows_n, "novel objects"))
        parts += ["![Fig. 8 novel](fig8_novel.png)", "![Fig. 9 novel](fig9_novel.png)", ""]
    curves = [(name, c) for name, c in zip(("test", "novel objects"), calibration) if c is not None]
    if curves:
        atomic_write_bytes(out / "calibration.png", fig_reliability(curves))
        parts += _calibration_md(curves)
    parts += ["Strict top-k: of a situation's first k pairs, at least one labelled feasible; the CE model's list"
              + ("" if per_grasp_pair is None else
                 f" takes at most {per_grasp_pair} pair(s) on the same two grasp points before every other two had"
                 " theirs, then the rest in score order (the plain score order beside it)")
              + ". The random baselines are exact expectations: over every pair on different grasp points, and over"
              " the pairs the start checks and prefilter leave possible. Exact on complete labels; on partial ones"
              " the random baselines count unlabelled pairs infeasible (lower bounds), and ROC-AUC and calibration"
              " cover the labelled pairs only. `metrics.json` holds every figure as a fraction.", ""]
    if t_all.unknown or (novel is not None and novel[1].unknown):
        how = ("counted infeasible" if verification is None else
               f"each planned and replayed as a label is made: {verification['calls']} pairs,"
               f" {verification['feasible']} feasible, {verification['seconds']:.0f} s (the model's two lists and"
               " the heuristic's); the random baselines count unlabelled pairs infeasible, lower bounds")
        parts += [f"Pairs of the model's top-5 list without a label: {t_all.unknown} (test)"
                  + (f", {novel[1].unknown} (novel)" if novel is not None else "") + f"; {how}.", ""]
    return atomic_write_bytes(out / "report.md", "\n".join(parts).encode())
