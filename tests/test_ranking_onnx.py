"""The onboard ranker: torch-free, agrees with torch, clear errors for wrong models and inputs."""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
import textwrap

import numpy as np
import onnx
import onnx.numpy_helper
import pytest

from cograsp.runtime.errors import ModelError
from cograsp.runtime.ranking.model_digest import check_digest, digest_path, write_digest
from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
from cograsp.runtime.ranking.sample import SituationSample
from tests.model_helpers import ROOT, lab_samples, tiny_model


def test_runtime_imports_and_ranks_without_torch(tmp_path):
    _, model = tiny_model()
    script = textwrap.dedent(f"""
        import importlib, importlib.abc, pkgutil, sys

        class NoTorch(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == "torch" or name.startswith("torch."):
                    raise ImportError("torch is not allowed on the robots")

        sys.meta_path.insert(0, NoTorch())
        import cograsp.runtime
        names = [m.name for m in pkgutil.walk_packages(cograsp.runtime.__path__, "cograsp.runtime.")]
        for name in names:
            importlib.import_module(name)
        from cograsp.runtime.scene.tasks import load_task
        from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
        situation = load_task({str(ROOT / "configs/tasks/default.yaml")!r}).situation
        r = OnnxGraspRanker({str(model)!r}).rank(situation, 5)
        assert "torch" not in sys.modules
        print(len(names), "modules;", r.pairs.tolist())
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "cograsp.runtime.ranking.onnx_ranker" in script and "modules;" in out.stdout
    assert len(json.loads(out.stdout.split(";")[1].strip())) == 5


def test_ranker_agrees_with_torch_model():
    import torch

    from cograsp.learning.evaluate.inference import embed_all
    from cograsp.learning.train.batching import prepare
    from cograsp.learning.train.trainer import load_checkpoint, normalisation_of
    from cograsp.runtime.ranking.affinity import affinity_matrix, top_pairs
    from cograsp.runtime.ranking.diverse import diverse_top_pairs
    from cograsp.runtime.ranking.features import grasp_ids, same_grasp_mask

    ckpt, path = tiny_model()
    model, state = load_checkpoint(ckpt)
    ranker = OnnxGraspRanker(path)
    s = lab_samples(10)[4]
    r = ranker.rank(s, 10, with_affinity=True)
    with torch.no_grad():
        (E_c, E_x), = embed_all(model, prepare([s], normalisation_of(state)))
    A = affinity_matrix(E_c, E_x)
    np.testing.assert_allclose(r.affinity, A, atol=1e-5)
    pairs, _ = top_pairs(A, 10, same_grasp_mask(s.configs))
    np.testing.assert_array_equal(r.pairs, pairs)
    assert np.all(np.diff(r.scores) <= 0) and np.all(r.pairs[:, 0] < r.pairs[:, 1])
    G = s.configs
    assert np.all(np.linalg.norm(G[r.pairs[:, 0], 2:] - G[r.pairs[:, 1], 2:], axis=1) > 0)  # never one grasp point
    # the diverse list: the same scores, reordered by grasp-point pairs (cograsp.runtime.ranking.diverse)
    d = ranker.rank(s, 10, per_grasp_pair=1)
    ref, _ = diverse_top_pairs(A, 10, grasp_ids(s.configs), 1)
    np.testing.assert_array_equal(d.pairs, ref)
    g = grasp_ids(s.configs)
    assert len({frozenset((g[i], g[j])) for i, j in d.pairs}) == 10
    t = ranker.rank_tuples(s, 3, 4)
    assert t.tuples.shape == (4, 3) and t.complete


def _rewrite(src, dst, edit, digest=True):
    """``src`` changed by ``edit``, saved at ``dst`` (with a fresh digest file: the edit is meant, not damage)."""
    proto = onnx.load(str(src))
    edit(proto)
    onnx.save(proto, str(dst))
    if digest:
        write_digest(dst)
    return dst


def test_a_flipped_bit_in_the_weights_is_refused_with_the_path(tmp_path):
    _, path = tiny_model()
    data = bytearray(path.read_bytes())
    proto = onnx.load_from_string(bytes(data))
    weights = max(proto.graph.initializer, key=lambda t: len(t.raw_data)).raw_data
    at = bytes(data).index(weights) + len(weights) // 2   # four bytes inside the largest weight tensor
    data[at:at + 4] = bytes(b ^ 0x10 for b in data[at:at + 4])
    flipped = tmp_path / "flipped.onnx"
    flipped.write_bytes(bytes(data))
    digest_path(flipped).write_text(digest_path(path).read_text().replace(path.name, flipped.name))
    OnnxGraspRanker(path)  # the original still loads (and onnxruntime would take the flipped one without a word)
    with pytest.raises(ModelError, match=re.escape(f"{flipped}: its bytes do not match its digest")):
        OnnxGraspRanker(flipped)


def test_a_model_without_its_digest_file_is_refused(tmp_path):
    _, path = tiny_model()
    copy = tmp_path / "copy.onnx"
    copy.write_bytes(path.read_bytes())
    with pytest.raises(ModelError, match=re.escape(f"{copy}: no digest file copy.onnx.sha256 beside it")):
        OnnxGraspRanker(copy)
    write_digest(copy)
    assert OnnxGraspRanker(copy).sha256 == hashlib.sha256(path.read_bytes()).hexdigest()


def test_nan_weights_are_refused_with_the_path(tmp_path):
    _, path = tiny_model()

    def poison(p):
        t = max(p.graph.initializer, key=lambda t: len(t.raw_data))
        a = onnx.numpy_helper.to_array(t).copy()
        a.flat[0] = np.nan
        t.CopyFrom(onnx.numpy_helper.from_array(a, t.name))

    bad = _rewrite(path, tmp_path / "nan.onnx", poison)
    with pytest.raises(ModelError, match=re.escape(f"{bad}: the model's center output holds")
                       + r".* NaN or infinite values on fixed inputs: its weights hold NaN"):
        OnnxGraspRanker(bad)


def test_shipped_models_pass_their_digest_check():
    for model in sorted((ROOT / "models").glob("*.onnx")):
        assert digest_path(model).is_file(), f"{model} has no digest file"
        assert check_digest(model, model.read_bytes()) == hashlib.sha256(model.read_bytes()).hexdigest()


def test_model_with_wrong_metadata_or_inputs(tmp_path):
    _, path = tiny_model()

    def drop_tau(p):
        keep = [(e.key, e.value) for e in p.metadata_props if e.key != "tau"]
        del p.metadata_props[:]
        for k, v in keep:
            e = p.metadata_props.add()
            e.key, e.value = k, v

    with pytest.raises(ModelError, match="metadata lacks tau"):
        OnnxGraspRanker(_rewrite(path, tmp_path / "a.onnx", drop_tau))

    def other_format(p):
        for e in p.metadata_props:
            if e.key == "format":
                e.value = "someone-else/2"

    with pytest.raises(ModelError, match=r"format 'someone-else/2' is not supported \(supported: cograsp-ce-onnx/1\)"):
        OnnxGraspRanker(_rewrite(path, tmp_path / "b.onnx", other_format))

    def rename_input(p):
        old = p.graph.input[0].name
        p.graph.input[0].name = "image"
        for node in p.graph.node:
            for k, name in enumerate(node.input):
                if name == old:
                    node.input[k] = "image"

    with pytest.raises(ModelError, match=r"model inputs \['image', 'vertices', 'candidates'\] do not match"):
        OnnxGraspRanker(_rewrite(path, tmp_path / "c.onnx", rename_input))
    with pytest.raises(ModelError, match="model file not found"):
        OnnxGraspRanker(tmp_path / "missing.onnx")


def test_bad_inputs_have_clear_errors():
    from cograsp.runtime.geometry.raster import OccupancyRaster

    _, path = tiny_model()
    ranker = OnnxGraspRanker(path)
    s = lab_samples(10)[0]
    one = SituationSample(s.raster, s.p_world_vertices, s.configs[:1], s.p_world_goal)
    with pytest.raises(ModelError, match="need at least 2 grasp candidates to rank pairs, got m = 1"):
        ranker.rank(one)
    bad = s.configs.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ModelError, match=r"candidate configurations hold 1 NaN or infinite values \(first at index"
                                         r" \(3, 1\)\)"):
        ranker.rank(SituationSample(s.raster, s.p_world_vertices, bad, s.p_world_goal))
    big = OccupancyRaster(np.zeros((80, 300), bool), np.zeros(2), 0.05)  # 15 m x 4 m: ranked through a window
    wide = s.configs.copy()
    wide[0, [0, 2]], wide[1, [0, 2]] = 0.5, 14.5
    with pytest.raises(ModelError, match=r"the object and its grasp candidates span 14.00 m along x"):
        ranker.rank(SituationSample(big, s.p_world_vertices, wide, s.p_world_goal))
    x = ranker.inputs(s)
    with pytest.raises(ModelError, match="map input is 32 x 64 cells, the model takes 64 x 128"):
        ranker.run(x._replace(map=x.map[:, :, :32, :64]))


def test_map_canvas_marks_beyond_the_map_occupied():
    from cograsp.runtime.geometry.raster import OccupancyRaster
    from cograsp.runtime.ranking.features import map_canvas

    occ = np.zeros((20, 40), bool)  # 2 m x 4 m at 0.1 m
    occ[:, :10] = True
    c = map_canvas(OccupancyRaster(occ, np.array([3.0, 1.0]), 0.1))
    assert c.shape == (64, 128)
    assert np.all(c[:20, :10] == 1) and np.all(c[:20, 10:40] == 0) and np.all(c[20:] == 1) and np.all(c[:, 40:] == 1)


def test_rank_cli_prints_pairs_and_draws(tmp_path, capsys):
    from cograsp.runtime.cli.main import main

    _, path = tiny_model()
    png = tmp_path / "rank.png"
    assert main(["rank", str(ROOT / "configs/tasks/default.yaml"), "--model", str(path), "-k", "3",
                 "--out", str(png)]) == 0
    out = capsys.readouterr().out
    assert "top 3 pairs" in out and "P(feasible)" in out
    assert png.stat().st_size > 10_000
    assert main(["rank", str(ROOT / "configs/tasks/default.yaml"), "--model", str(path), "--robots", "3",
                 "-k", "2"]) == 0
    assert "3-robot tuples" in capsys.readouterr().out
    assert main(["rank", str(ROOT / "configs/tasks/default.yaml"), "--model", str(tmp_path / "no.onnx")]) == 2


def test_rank_cli_lists_the_missions_search_order(capsys):
    """``cograsp rank --mission`` prints the pairs the mission would plan, in its order (``pair_order``: the start
    checks first, then the mission config's rule on grasp-point pairs)."""
    from cograsp.runtime.cli.main import main
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.config import load_mission
    from cograsp.runtime.mission.decide import pair_order
    from cograsp.runtime.scene.tasks import load_task

    model = ROOT / "models/ce_planner.onnx"
    task = ROOT / "configs/tasks/default.yaml"
    assert main(["rank", str(task), "--model", str(model), "-k", "8", "--mission"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()]
    listed = [(int(r[1]), int(r[2])) for r in rows if len(r) == 7 and r[0].isdigit()]
    situation = load_task(task).situation
    cands = sample_grasp_candidates(situation)
    expected, _ = pair_order(situation, cands, 8, "ranked", OnnxGraspRanker(model),
                             per_grasp_pair=load_mission("default").per_grasp_pair)
    assert listed == [tuple(map(int, p)) for p in expected]


def test_shipped_model_ranks_the_default_task():
    model = ROOT / "models" / "ce_synthetic.onnx"
    assert model.is_file(), "the shipped model is part of the repository"
    ranker = OnnxGraspRanker(model)
    assert "synthetic" in ranker.info.labels  # labelled as what it is until planner labels exist
    from cograsp.runtime.scene.tasks import load_task

    r = ranker.rank(load_task(ROOT / "configs/tasks/default.yaml").situation, 5)
    assert r.pairs.shape == (5, 2) and np.all(np.diff(r.scores) <= 0)
