"""Training: deterministic, resumable, self-describing checkpoints; a known rule is learned."""

from __future__ import annotations

import re
import time

import pytest
import torch

from cograsp.learning.train.trainer import load_checkpoint, split_indices, train
from cograsp.runtime.errors import CograspError
from tests.model_helpers import lab_samples, tiny_config


def _states_equal(a, b):
    return all(torch.equal(a[k], b[k]) for k in a)


def test_training_is_deterministic_and_resumes_exactly(tmp_path):
    samples = list(lab_samples(10))
    cfg = tiny_config(epochs=2)
    a = train(cfg, samples, "d", tmp_path / "a", quiet=True)
    b = train(cfg, samples, "d", tmp_path / "b", quiet=True)
    sa = torch.load(a.checkpoint, weights_only=True)
    sb = torch.load(b.checkpoint, weights_only=True)
    assert _states_equal(sa["state_dict"], sb["state_dict"])
    train(cfg, samples, "d", tmp_path / "c", quiet=True, epochs=1)
    c = train(cfg, samples, "d", tmp_path / "c", quiet=True, resume=True)
    sc = torch.load(tmp_path / "c" / "last.pt", weights_only=True)
    sa_last = torch.load(tmp_path / "a" / "last.pt", weights_only=True)
    assert sc["epoch"] == 2 and len(sc["history"]) == 2
    assert _states_equal(sa_last["state_dict"], sc["state_dict"])
    assert c.best_epoch == a.best_epoch
    for key in ("config", "normalisation", "dataset_id", "code_version", "split", "f1_threshold", "canvas"):
        assert key in sa
    assert sa["labels"] == ["synthetic"]
    model, state = load_checkpoint(a.checkpoint)
    assert not model.training and state["dataset_id"] == "d"


def test_resume_refuses_another_dataset(tmp_path):
    from cograsp.runtime.errors import CograspError

    samples = list(lab_samples(10))
    train(tiny_config(epochs=1), samples, "d1", tmp_path / "r", quiet=True)
    with pytest.raises(CograspError, match="cannot resume"):
        train(tiny_config(epochs=2), samples, "d2", tmp_path / "r", quiet=True, resume=True)


def test_split_is_by_situation_and_complete():
    s = split_indices(100, (0.7, 0.2, 0.1), 0)
    assert (len(s.train), len(s.validation), len(s.test)) == (70, 20, 10)
    assert sorted(s.train + s.validation + s.test) == list(range(100))


def _ahead_behind(s):
    """The known rule: one grasp point ahead of the object's centre towards the goal, the other behind it, each at
    least 0.1 m from the centre along that direction."""
    import numpy as np

    from cograsp.runtime.ranking.sample import SituationSample

    configs = s.configs[::3]  # a third of the candidates keeps the problem small
    c = s.p_world_vertices.mean(axis=0)
    u = (s.p_world_goal - c) / np.linalg.norm(s.p_world_goal - c)
    proj = (configs[:, 2:] - c) @ u
    ahead, behind = proj > 0.1, proj < -0.1
    labels = ((ahead[:, None] & behind[None, :]) | (behind[:, None] & ahead[None, :])).astype(np.int8)
    np.fill_diagonal(labels, -1)
    return SituationSample(s.raster, s.p_world_vertices, configs, s.p_world_goal, labels, s.meta)


@pytest.mark.slow
def test_known_feasibility_rule_is_learned_within_a_minute(tmp_path):
    """A rule of the grasp points and the goal direction on 40 lab situations: held-out AUC > 0.95 within a minute
    of this process's CPU time (one torch thread), which other jobs on a loaded machine do not stretch as they
    stretch the wall clock."""
    from cograsp.learning.evaluate.inference import embed_all
    from cograsp.learning.evaluate.metrics import pair_table, roc_auc
    from cograsp.learning.train.batching import prepare
    from cograsp.learning.train.trainer import normalisation_of

    samples = [_ahead_behind(s) for s in lab_samples(40)]
    fractions = (0.75, 0.125, 0.125)
    cfg = tiny_config(epochs=12, batch_size=2, learning_rate=3e-3, split_train=fractions[0],
                      split_validation=fractions[1], split_test=fractions[2])
    t0, cpu0 = time.perf_counter(), time.process_time()
    r = train(cfg, samples, "rule", tmp_path / "run", quiet=True)
    seconds, cpu_seconds = time.perf_counter() - t0, time.process_time() - cpu0
    model, state = load_checkpoint(r.checkpoint)
    test = [samples[i] for i in split_indices(len(samples), fractions, 0).test]
    table = pair_table(embed_all(model, prepare(test, normalisation_of(state))), test, cfg.train.tau)
    auc = roc_auc(table.labels, table.probabilities)
    print(f"AUC {auc:.4f} after {cpu_seconds:.1f} CPU s ({seconds:.1f} s wall)")
    assert auc > 0.95
    assert cpu_seconds < 60


@pytest.mark.slow
def test_evaluate_writes_a_report_on_a_generated_dataset(tmp_path):
    """`cograsp evaluate` end to end on the shipped demo set (12 situations, uniform sampling), labels only:
    Tables II and III, the searched-pair ranking, the figures; a folder given twice is refused."""
    from pathlib import Path

    from cograsp.learning.evaluate.evaluator import evaluate_run
    from cograsp.learning.train.samples_io import load_datasets
    from cograsp.runtime.errors import CograspError

    data = Path(__file__).resolve().parents[1] / "data" / "demo_training"
    samples, dataset_id = load_datasets([data])
    assert any(s.meta["searched_infeasible"] for s in samples)
    r = train(tiny_config(epochs=1), samples, dataset_id, tmp_path / "run", quiet=True)
    path, summary = evaluate_run(r.checkpoint, [data], None, tmp_path / "report", command="cograsp evaluate x",
                                 verify=False)
    text = path.read_text()
    for part in ("Table II", "Table III", "Ranking among the searched pairs, test split", "fig8_test.png",
                 "| both classes, by support |", "| the feasible class alone |"):
        assert part in text
    _, state = load_checkpoint(r.checkpoint)
    assert 0.0 <= state["feasible_f1_threshold"] <= 1.0 and f"{state['feasible_f1_threshold']:.3f} |" in text
    assert (tmp_path / "report" / "fig9_test.png").is_file() and "searched pairs" in summary
    assert text.startswith("# CE model evaluation: run\n")  # named by its run folder
    # metrics.json: the test split's figures as fractions, calibration over exactly its labelled pairs
    import json

    import numpy as np

    from cograsp.learning.evaluate.metrics import valid_pairs

    doc = json.loads((tmp_path / "report" / "metrics.json").read_text())
    got = doc["splits"]["test"]
    test = [s for s in samples if s.meta["shard"] in set(state["split"]["test"])]
    assert got["situations"] == len(test) and set(doc["splits"]) == {"test"} and doc["per_grasp_pair"] == 1
    labelled = sum(int(np.sum(s.labels[i, j] != -1)) for s in test for i, j in [valid_pairs(s)])
    assert got["calibration"]["pairs_total"] == got["labels"]["labelled"] == labelled
    assert all(0.0 <= v <= 1.0 for v in got["baselines"]["random_possible"]["all"].values())
    assert got["labels"]["proven_infeasible"] > 0 and "Calibration" in text
    assert (tmp_path / "report" / "calibration.png").is_file()
    shipped = tmp_path / "ce_demo.pt"  # a checkpoint file, as models/ce_planner.pt: named by its stem
    shipped.write_bytes(r.checkpoint.read_bytes())
    path, _ = evaluate_run(shipped, [data], None, tmp_path / "r1", command="x", verify=False)
    assert path.read_text().startswith("# CE model evaluation: ce_demo\n")
    with pytest.raises(CograspError, match="a situation may be in one folder only"):
        evaluate_run(r.checkpoint, [data, data], None, tmp_path / "r2", command="x", verify=False)


class _Payload:
    """An object a pickle would rebuild by calling code: what ``weights_only=True`` refuses to load."""

    def __reduce__(self):
        return (print, ("a checkpoint ran code on load",))


def test_checkpoints_load_weights_only(tmp_path):
    from cograsp.learning.train.trainer import CHECKPOINT_FORMAT

    path = tmp_path / "evil.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "payload": _Payload()}, path)
    with pytest.raises(CograspError, match=re.escape(f"{path}: not a readable checkpoint (UnpicklingError")):
        load_checkpoint(path)
    truncated = tmp_path / "cut.pt"
    good = tmp_path / "good.pt"
    torch.save({"format": CHECKPOINT_FORMAT}, good)
    truncated.write_bytes(good.read_bytes()[:100])
    with pytest.raises(CograspError, match=re.escape(f"{truncated}: not a readable checkpoint")):
        load_checkpoint(truncated)
