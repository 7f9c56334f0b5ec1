"""Evaluate one checkpoint on its test split and on novel objects; write the report."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from cograsp.learning.evaluate import metrics as M
from cograsp.learning.evaluate.inference import embed_all
from cograsp.learning.evaluate.metrics_json import metrics_document, split_metrics, write_metrics
from cograsp.learning.evaluate.report import TopK, summarise, topk_table, write_report
from cograsp.learning.train.batching import prepare
from cograsp.learning.train.samples_io import load_datasets
from cograsp.learning.train.trainer import load_checkpoint, normalisation_of
from cograsp.runtime.errors import CograspError
from cograsp.runtime.ranking.diverse import DEFAULT_PER_GRASP_PAIR


def _verifier(folders):
    from cograsp.learning.evaluate.verify import PlannerVerifier

    return PlannerVerifier(*folders)


def _scored(model, state, samples):
    items = prepare(samples, normalisation_of(state))
    return embed_all(model, items)


def feasible_threshold(model, state, samples) -> float:
    """The checkpoint's threshold by the feasible class's F1 on its validation split (``samples``: the data it was
    trained on); chosen here for checkpoints made before the trainer recorded it."""
    if state.get("feasible_f1_threshold") is not None:
        return float(state["feasible_f1_threshold"])
    keys = set(state["split"]["validation"])
    val = [s for s in samples if str(s.meta.get("shard")) in keys]
    table = M.pair_table(_scored(model, state, val), val, state["config"]["train"]["tau"])
    return M.choose_threshold(table.labels, table.probabilities, "feasible")


class SplitEvaluation(NamedTuple):
    """One split's figures. rows: one dict per situation (``report.topk_table``); t_all, t_solv: ``TopK`` over all
    and over solvable situations; classification: Table III at the weighted-F1 threshold; searched:
    ``SearchedRanking``; feasible: the feasible class's figures, or None; calibration: ``Calibration`` of the
    split's labelled pairs; unknown: ranked pairs without a label in the model's top-5 (diverse) lists."""

    rows: list
    t_all: TopK
    t_solv: TopK
    classification: M.Classification
    searched: M.SearchedRanking
    feasible: M.Classification | None
    calibration: M.Calibration
    unknown: int


def evaluate_embeddings(embeddings, samples, *, alpha: float, tau: float, f1_threshold: float, verify=None,
                        feasible_at: float | None = None,
                        per_grasp_pair: int | None = DEFAULT_PER_GRASP_PAIR) -> SplitEvaluation:
    """The figures of samples from their embeddings [(E_center (m, d), E_context (m, d))]; ``verify(sample, i, j)``
    decides ranked pairs without a label (``cograsp.learning.evaluate.verify.PlannerVerifier``), else they count
    as infeasible. ``feasible_at``: the threshold of the feasible-class figures (none without it);
    ``per_grasp_pair``: the diversity rule of the model's list (None: plain score order)."""
    t_all, rows = topk_table(embeddings, samples, alpha, verify=verify, per_grasp_pair=per_grasp_pair)
    t_solv = summarise([r for r in rows if r["solvable"]], t_all.unknown)
    table = M.pair_table(embeddings, samples, tau)
    feasible = None if feasible_at is None else M.classification(table.labels, table.probabilities, feasible_at,
                                                                 "feasible")
    return SplitEvaluation(rows, t_all, t_solv, M.classification(table.labels, table.probabilities, f1_threshold),
                           M.searched_ranking(embeddings, samples), feasible,
                           M.calibration(table.labels, table.probabilities), t_all.unknown)


def evaluate_samples(model, state, samples, verify=None, feasible_at: float | None = None,
                     per_grasp_pair: int | None = DEFAULT_PER_GRASP_PAIR) -> SplitEvaluation:
    """:func:`evaluate_embeddings` of samples scored by the checkpoint's model. The samples must be held out (its
    test split, or novel objects): calibration and every other figure here are measured on them."""
    held_out(state, samples)
    return evaluate_embeddings(_scored(model, state, samples), samples, alpha=state["config"]["train"]["alpha"],
                               tau=state["config"]["train"]["tau"], f1_threshold=state["f1_threshold"],
                               verify=verify, feasible_at=feasible_at, per_grasp_pair=per_grasp_pair)


def held_out(state: dict, samples) -> None:
    """Raise unless no sample is in the checkpoint's training or validation split (by shard name, as the split is
    recorded): figures measured on what the model was fitted or selected on would flatter it."""
    seen = set(state["split"].get("train", [])) | set(state["split"].get("validation", []))
    inside = [str(s.meta.get("shard")) for s in samples if str(s.meta.get("shard")) in seen]
    if inside:
        raise CograspError(f"{len(inside)} evaluated situation(s) are in the checkpoint's training or validation"
                           f" split (dataset {state.get('dataset_id')}): {', '.join(inside[:5])}"
                           f"{' ...' if len(inside) > 5 else ''}; evaluate on held-out data only")


def test_samples(state: dict, samples) -> list:
    keys = set(state["split"]["test"])
    chosen = [s for s in samples if str(s.meta.get("shard")) in keys]
    if len(chosen) != len(keys):
        raise CograspError(f"--data holds {len(chosen)} of the {len(keys)} test situations recorded in the"
                           f" checkpoint (dataset {state['dataset_id']}): pass the shards it was trained on")
    return chosen


def evaluate_run(checkpoint: Path, data, novel: str | Path | None, out: Path, *, command: str,
                 verify: bool = True, per_grasp_pair: int | None = DEFAULT_PER_GRASP_PAIR):
    """``data``: the folder (or folders, in the training order) the checkpoint was trained on. ``verify``: plan
    (and replay) the ranked pairs the labels leave open, as strict top-k asks. ``per_grasp_pair``: the diversity
    rule of the model's list (None: plain score order; the plain list is reported beside it either way). Writes
    OUT/report.md, OUT/metrics.json and the figures; returns (report path, one-line summary)."""
    model, state = load_checkpoint(checkpoint)
    data = [data] if isinstance(data, str | Path) else list(data)
    samples, dataset_id = load_datasets(data)
    if dataset_id != state["dataset_id"]:
        raise CograspError(f"{' '.join(map(str, data))}: dataset {dataset_id} is not the one the checkpoint was"
                           f" trained on ({state['dataset_id']}): pass the same folders in the same order")
    verifier = _verifier(data) if verify else None
    at = feasible_threshold(model, state, samples)
    test = evaluate_samples(model, state, test_samples(state, samples), verifier, at, per_grasp_pair)
    nov = None
    novel_verifier = None
    if novel is not None:
        n_samples, _ = load_datasets([novel])
        novel_verifier = _verifier([novel]) if verify else None
        nov = evaluate_samples(model, state, n_samples, novel_verifier, at, per_grasp_pair)
    verified = [v for v in (verifier, novel_verifier) if v is not None]
    verification = None if not verify else {
        "calls": sum(v.calls for v in verified), "feasible": sum(v.feasible for v in verified),
        "seconds": sum(v.seconds for v in verified)}
    # a run folder's checkpoint.pt is named by its folder, a checkpoint file (models/ce_planner.pt) by its stem
    run_name = checkpoint.parent.name if checkpoint.name == "checkpoint.pt" else checkpoint.stem
    path = write_report(out, run_name=run_name, state=state, command=command,
                        test=(test.rows, test.t_all, test.t_solv),
                        novel=None if nov is None else (nov.rows, nov.t_all, nov.t_solv),
                        classification=test.classification,
                        novel_classification=None if nov is None else nov.classification,
                        verification=verification,
                        feasible=(test.feasible, None if nov is None else nov.feasible),
                        searched=(test.searched, None if nov is None else nov.searched),
                        calibration=(test.calibration, None if nov is None else nov.calibration),
                        per_grasp_pair=per_grasp_pair)
    splits = {name: split_metrics(e.rows, e.unknown, e.classification, e.calibration)
              for name, e in (("test", test), ("novel", nov)) if e is not None}
    write_metrics(out, metrics_document(splits, run_name=run_name, state=state, command=command,
                                        per_grasp_pair=per_grasp_pair, verification=verification))
    summary = (f"test ({test.t_all.n}, solvable {test.t_solv.n}): strict top-1/3/5 solvable "
               + "/".join(f"{test.t_solv.model[k]:.1f}" for k in (1, 3, 5))
               + " % (plain " + "/".join(f"{test.t_solv.plain[k]:.1f}" for k in (1, 3, 5))
               + f" %), AUC {100 * test.classification.auc:.2f} % (searched pairs {100 * test.searched.auc:.2f} %),"
               + f" ECE {test.calibration.ece:.4f}")
    if nov is not None:
        summary += ("; novel: top-1/3/5 solvable " + "/".join(f"{nov.t_solv.model[k]:.1f}" for k in (1, 3, 5))
                    + f" %, AUC {100 * nov.classification.auc:.2f} %, ECE {nov.calibration.ece:.4f}")
    return path, summary
