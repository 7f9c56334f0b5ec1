"""Evaluate one checkpoint on its test split and on novel objects; write the report."""

from __future__ import annotations

from pathlib import Path

from cograsp.learning.evaluate import metrics as M
from cograsp.learning.evaluate.inference import embed_all
from cograsp.learning.evaluate.report import topk_table, write_report
from cograsp.learning.train.batching import prepare
from cograsp.learning.train.samples_io import load_datasets
from cograsp.learning.train.trainer import load_checkpoint, normalisation_of
from cograsp.runtime.errors import CograspError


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


def evaluate_samples(model, state, samples, verify=None, feasible_at: float | None = None):
    """(rows, TopK all, TopK solvable, Classification, SearchedRanking, Classification of the feasible class or
    None) of samples; ``verify(sample, i, j)`` decides ranked pairs without a label
    (``cograsp.learning.evaluate.verify.PlannerVerifier``), else they count as infeasible. ``feasible_at``: the
    threshold of the feasible-class figures (none without it)."""
    alpha, tau = state["config"]["train"]["alpha"], state["config"]["train"]["tau"]
    emb = _scored(model, state, samples)
    t_all, rows = topk_table(emb, samples, alpha, verify=verify)
    # a situation is solvable when some label says so or the verifier found a feasible pair in a top-k list
    solv = [k for k, (s, r) in enumerate(zip(samples, rows)) if s.solvable or r["model5"] or r["heur5"]]
    t_solv, _ = topk_table([emb[k] for k in solv], [samples[k] for k in solv], alpha, verify=verify)
    table = M.pair_table(emb, samples, tau)
    feasible = None if feasible_at is None else M.classification(table.labels, table.probabilities, feasible_at,
                                                                 "feasible")
    return (rows, t_all, t_solv, M.classification(table.labels, table.probabilities, state["f1_threshold"]),
            M.searched_ranking(emb, samples), feasible)


def test_samples(state: dict, samples) -> list:
    keys = set(state["split"]["test"])
    chosen = [s for s in samples if str(s.meta.get("shard")) in keys]
    if len(chosen) != len(keys):
        raise CograspError(f"--data holds {len(chosen)} of the {len(keys)} test situations recorded in the"
                           f" checkpoint (dataset {state['dataset_id']}): pass the shards it was trained on")
    return chosen


def evaluate_run(checkpoint: Path, data, novel: str | Path | None, out: Path, *, command: str,
                 verify: bool = True):
    """``data``: the folder (or folders, in the training order) the checkpoint was trained on. ``verify``: plan
    (and replay) the ranked pairs the labels leave open, as strict top-k asks."""
    model, state = load_checkpoint(checkpoint)
    data = [data] if isinstance(data, str | Path) else list(data)
    samples, dataset_id = load_datasets(data)
    if dataset_id != state["dataset_id"]:
        raise CograspError(f"{' '.join(map(str, data))}: dataset {dataset_id} is not the one the checkpoint was"
                           f" trained on ({state['dataset_id']}): pass the same folders in the same order")
    verifier = _verifier(data) if verify else None
    at = feasible_threshold(model, state, samples)
    rows, t_all, t_solv, cls, searched, cls_feasible = evaluate_samples(model, state, test_samples(state, samples),
                                                                        verifier, at)
    novel_result = novel_cls = novel_searched = novel_feasible = None
    novel_verifier = None
    if novel is not None:
        n_samples, _ = load_datasets([novel])
        novel_verifier = _verifier([novel]) if verify else None
        n_rows, n_all, n_solv, novel_cls, novel_searched, novel_feasible = evaluate_samples(
            model, state, n_samples, novel_verifier, at)
        novel_result = (n_rows, n_all, n_solv)
    verified = [v for v in (verifier, novel_verifier) if v is not None]
    verification = None if not verify else {
        "calls": sum(v.calls for v in verified), "feasible": sum(v.feasible for v in verified),
        "seconds": sum(v.seconds for v in verified)}
    # a run folder's checkpoint.pt is named by its folder, a checkpoint file (models/ce_planner.pt) by its stem
    run_name = checkpoint.parent.name if checkpoint.name == "checkpoint.pt" else checkpoint.stem
    path = write_report(out, run_name=run_name, state=state, command=command,
                        test=(rows, t_all, t_solv), novel=novel_result, classification=cls,
                        novel_classification=novel_cls, verification=verification,
                        feasible=(cls_feasible, novel_feasible),
                        searched=(searched, novel_searched))
    summary = (f"test ({t_all.n}, solvable {t_solv.n}): strict top-1/3/5 solvable "
               + "/".join(f"{t_solv.model[k]:.1f}" for k in (1, 3, 5))
               + f" %, AUC {100 * cls.auc:.2f} % (searched pairs {100 * searched.auc:.2f} %)")
    if novel_result is not None:
        summary += ("; novel: top-1/3/5 solvable " + "/".join(f"{novel_result[2].model[k]:.1f}" for k in (1, 3, 5))
                    + f" %, AUC {100 * novel_cls.auc:.2f} %")
    return path, summary
