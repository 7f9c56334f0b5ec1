"""`cograsp data`: bad settings exit with a message that names what is wrong and what is allowed, before any
labelling or mining; a rerun into a folder made with other label settings is refused; the card needs a dataset
folder; mining needs a model, a dataset of this planner and an out folder of its own."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cograsp.runtime.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
LAB = str(ROOT / "configs/datasets/lab.yaml")


@pytest.mark.parametrize("args, message", [
    (["--situations", "90:200"], "0 <= START < STOP <= 96"),
    (["--situations", "x:3"], "must be integers"),
    (["--max-pairs", "0"], "--max-pairs 0: must be at least 1"),
    (["--workers", "-1"], "must be 0 (serial) or more"),
])
def test_bad_generate_settings_are_refused(tmp_path: Path, capsys, args, message):
    assert main(["data", "generate", LAB, "--out", str(tmp_path / "d"), *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "d").exists(), "nothing was written"


def test_a_rerun_with_other_label_settings_is_refused(tmp_path: Path, capsys):
    out = tmp_path / "d"
    out.mkdir()
    (out / "generation.json").write_text(json.dumps({
        "dataset_name": "lab", "config_hash": "0123456789abcdef",
        "label_settings": {"seed": 0, "max_pairs": 50, "pair_time_limit": None, "regions_time_limit": None,
                           "nlp_time_limit": None, "planner_version": "cograsp-planner-1", "shard_format": 1},
        "runs": []}))
    assert main(["data", "generate", LAB, "--out", str(out), "--max-pairs", "10", "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert "holds a dataset made with other settings" in err and "max_pairs: 50 there, 10 now" in err
    assert not (out / "shards").exists()


def test_card_of_a_folder_that_is_no_dataset(tmp_path: Path, capsys):
    assert main(["data", "card", str(tmp_path)]) == 2
    assert "not a dataset folder made by `cograsp data generate`" in capsys.readouterr().err


def test_data_help_lists_the_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["data", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "generate" in out and "audit" in out and "card" in out and "mine" in out


MODEL = str(ROOT / "models/ce_planner.onnx")


def _base_folder(tmp_path: Path, planner_version: str) -> Path:
    base = tmp_path / "base"
    base.mkdir(parents=True)
    (base / "generation.json").write_text(json.dumps({
        "dataset_name": "lab", "config_hash": "0123456789abcdef", "runs": [],
        "label_settings": {"planner_version": planner_version, "replay_version": "replay-4"}}))
    return base


@pytest.mark.parametrize("args, message", [
    (["--top", "0"], "top: 0 pairs per situation; it must be >= 1"),
    (["--splits", "train", "tset"], "splits: ['tset'] not allowed (allowed: train, val, test, novel)"),
    (["--workers", "-1"], "--workers -1: must be 0 (in this process) or more"),
])
def test_bad_mine_settings_are_refused(tmp_path: Path, capsys, args, message):
    from cograsp.runtime.planning.planner import PLANNER_VERSION

    base = _base_folder(tmp_path, PLANNER_VERSION)
    assert main(["data", "mine", MODEL, "--data", str(base), "--out", str(tmp_path / "m"), *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "m").exists(), "nothing was written"


def test_mine_needs_a_model_a_dataset_of_this_planner_and_an_out_of_its_own(tmp_path: Path, capsys):
    from cograsp.runtime.planning.planner import PLANNER_VERSION

    out = str(tmp_path / "m")
    assert main(["data", "mine", str(tmp_path / "no.onnx"), "--data", str(tmp_path), "--out", out]) == 2
    assert "no.onnx is not a file (an exported CE model, .onnx)" in capsys.readouterr().err
    assert main(["data", "mine", MODEL, "--data", str(tmp_path), "--out", out]) == 2
    assert "no generation.json (mining needs a folder made by `cograsp data generate`)" in capsys.readouterr().err
    old = _base_folder(tmp_path / "old", "cograsp-planner-1")
    assert main(["data", "mine", MODEL, "--data", str(old), "--out", out]) == 2
    assert f"labelled by cograsp-planner-1, this code plans with {PLANNER_VERSION}" in capsys.readouterr().err
    base = _base_folder(tmp_path, PLANNER_VERSION)
    assert main(["data", "mine", MODEL, "--data", str(base), "--out", str(base)]) == 2
    assert "is the base folder: a mined folder is an overlay of its own" in capsys.readouterr().err
    assert not Path(out).exists() and not (base / "shards").exists()


def test_mining_chooses_the_best_ranked_pairs_the_base_left_unlabelled():
    """An independent count: walk the ranking by hand."""
    import numpy as np

    from cograsp.learning.data.mine import choose_pairs

    ranked = np.array([[3, 1], [0, 1], [1, 3], [2, 0], [2, 3], [0, 3], [1, 2]])
    labelled = np.array([[0, 1]])
    start_ok = lambda i, j: (i, j) != (0, 2)  # noqa: E731  (a start check that rejects one pair)
    got = choose_pairs(ranked, labelled, 4, 3, start_ok)
    # (3, 1) first as (1, 3); (0, 1) labelled; (1, 3) again; (2, 0) fails its start check; then (2, 3), (0, 3)
    assert got == [(1, 3, 1), (2, 3, 5), (0, 3, 6)]
    assert choose_pairs(ranked, labelled, 4, 10, start_ok)[-1] == (1, 2, 7)
    assert choose_pairs(ranked, np.zeros((0, 2), dtype=int), 4, 1, start_ok) == [(1, 3, 1)]
