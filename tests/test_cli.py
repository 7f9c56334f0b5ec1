"""The cograsp command: subcommands write what they say, and bad input exits with a clear message."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cograsp.runtime.cli.main import main
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.scene.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_TASK = ROOT / "configs/tasks/default.yaml"


def test_candidates_npz_matches_library(tmp_path: Path, capsys):
    out = tmp_path / "sub/cands.npz"
    assert main(["candidates", str(DEFAULT_TASK), "--out", str(out)]) == 0
    with np.load(out) as z:
        expected = sample_grasp_candidates(load_task(DEFAULT_TASK).situation)
        np.testing.assert_array_equal(z["configs"], expected.configs)
        np.testing.assert_array_equal(z["grasp_index"], expected.grasp_index)
        meta = json.loads(str(z["meta"]))
    assert meta["situation"] == "lab/lab_bar/table_1/yaw+0.500"
    assert f"m = {expected.m}" in capsys.readouterr().out
    assert not list(out.parent.glob(".*.tmp")), "no temporary file left behind"


def test_scene_show_writes_png(tmp_path: Path):
    out = tmp_path / "scene.png"
    assert main(["scene", "show", str(DEFAULT_TASK), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    scene_out = tmp_path / "lab.png"
    assert main(["scene", "show", str(ROOT / "configs/scenes/lab.yaml"), "--objects", "lab_bar", "--out",
                 str(scene_out)]) == 0
    assert scene_out.stat().st_size > 10_000


def test_dataset_summary(capsys):
    assert main(["candidates", str(ROOT / "configs/datasets/lab.yaml")]) == 0
    out = capsys.readouterr().out
    assert "dataset lab: 96 situations" in out and "lab_l_panel" in out


def test_bad_input_exits_2_with_message(tmp_path: Path, capsys):
    task = tmp_path / "tasks/t.yaml"
    task.parent.mkdir()
    task.write_text("scene: lab\nobject: sofa\nstart: {table: table_1, yaw: 0}\ngoal: {room: room_a}\n")
    assert main(["candidates", str(task)]) == 2
    err = capsys.readouterr().err
    assert f"cograsp candidates: error: {task}: object: unknown object 'sofa' (available: " in err


def test_console_script_help():
    exe = Path(sys.executable).parent / "cograsp"
    if not exe.exists():
        pytest.skip("console script not installed (run through make test)")
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, check=True).stdout
    assert "scene" in out and "candidates" in out


def test_runtime_imports_without_torch(tmp_path: Path):
    """runtime/ must never import torch: import every runtime module with torch made unimportable."""
    code = """
import importlib, pkgutil, sys
class NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ImportError("torch is forbidden in runtime/")
sys.meta_path.insert(0, NoTorch())
import cograsp.runtime
for m in pkgutil.walk_packages(cograsp.runtime.__path__, "cograsp.runtime."):
    importlib.import_module(m.name)
from cograsp.runtime.scene.tasks import load_task
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
print(sample_grasp_candidates(load_task(sys.argv[1]).situation).m)
"""
    out = subprocess.run([sys.executable, "-c", code, str(DEFAULT_TASK)], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip()) > 0


def test_plan_first_feasible_writes_picture(tmp_path: Path, capsys):
    out = tmp_path / "plan.png"
    code = main(["plan", str(ROOT / "configs/tasks/lab_bar_straight.yaml"), "--first-feasible", "5", "--out",
                 str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "feasible" in text and out.read_bytes()[:4] == b"\x89PNG"


def test_plan_bad_pair_index(capsys):
    code = main(["plan", str(DEFAULT_TASK), "--pair", "0", "100000"])
    assert code == 2
    assert "pair index j=100000 is out of range" in capsys.readouterr().err


def test_plan_all_pairs_with_the_fast_judge_writes_the_labels_and_the_cpu_time(tmp_path: Path, capsys):
    out = tmp_path / "labels.json"
    assert main(["plan", str(DEFAULT_TASK), "--all-pairs", "--judge", "fast", "--max-pairs", "25", "--out",
                 str(out)]) == 0
    printed = capsys.readouterr().out
    assert "CPU-s" in printed and "judge fast" in printed
    doc = json.loads(out.read_text())
    assert doc["judge"] == "fast" and doc["m"] > 0 and len(doc["pairs"]) == 25
    for row in doc["pairs"]:
        assert {"i", "j", "feasible", "reason"} <= set(row) and row["i"] < row["j"]
        assert row["reason"] not in ("no_region_chain", "nlp_infeasible", "recheck_failed")
