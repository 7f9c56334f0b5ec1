"""Export: parity with torch, metadata, dynamic m, and no file when the check fails."""

from __future__ import annotations

import hashlib

import numpy as np
import onnx
import pytest

from tests.model_helpers import lab_samples, tiny_model


def test_export_metadata_and_dynamic_m():
    ckpt, path = tiny_model()
    proto = onnx.load(str(path))
    assert proto.opset_import[0].version >= 17
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["embedding_size"] == "8"
    assert meta["checkpoint_sha256"] == hashlib.sha256(ckpt.read_bytes()).hexdigest()
    assert meta["dataset_id"] == "tiny-test" and meta["map_encoder"] == "small_cnn"
    assert meta["labels"] == "synthetic"
    for key in ("tau", "f1_threshold", "normalisation", "canvas_shape", "code_version"):
        assert key in meta
    dims = [d.dim_param for d in proto.graph.input[2].type.tensor_type.shape.dim]
    assert dims[1] == "m"


def test_onnx_matches_torch_on_real_situations():
    import onnxruntime as ort
    import torch

    from cograsp.export.onnx_export import EmbeddingGraph
    from cograsp.learning.train.trainer import load_checkpoint, normalisation_of
    from cograsp.runtime.ranking.features import build_inputs

    ckpt, path = tiny_model()
    model, state = load_checkpoint(ckpt)
    graph = EmbeddingGraph(model).eval()
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for s in lab_samples(10)[5:8]:
        x = build_inputs(s, normalisation_of(state))
        E_c, E_x = sess.run(["center", "context"], {"map": x.map, "vertices": x.vertices, "candidates": x.candidates})
        with torch.no_grad():
            T_c, T_x = graph(*(torch.from_numpy(a) for a in x[:3]))
        assert np.max(np.abs(E_c @ E_x.T - (T_c @ T_x.T).numpy())) <= 1e-5


def test_failed_parity_writes_nothing(tmp_path, monkeypatch):
    import cograsp.export.onnx_export as ex

    ckpt, _ = tiny_model()
    monkeypatch.setattr(ex, "TOLERANCE", -1.0)  # no graph can pass: the export must refuse to write
    out = tmp_path / "m.onnx"
    with pytest.raises(ex.ExportError, match="nothing written"):
        ex.export_checkpoint(ckpt, out)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_affinity_in_graph_equals_numpy_product(tmp_path):
    import onnxruntime as ort

    from cograsp.export.onnx_export import export_checkpoint, random_inputs
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker

    ckpt, in_graph = tiny_model()  # the default export computes the affinity in the graph
    sess = ort.InferenceSession(str(in_graph), providers=["CPUExecutionProvider"])
    assert [o.name for o in sess.get_outputs()] == ["center", "context", "affinity"]
    x = random_inputs(np.random.default_rng(0), 64, 128, 5, 33)
    E_c, E_x, A = sess.run(None, dict(zip(("map", "vertices", "candidates"), x)))
    np.testing.assert_allclose(A, E_c @ E_x.T, atol=1e-6)
    numpy_variant = export_checkpoint(ckpt, tmp_path / "e.onnx", affinity_in_graph=False).path
    s = lab_samples(10)[2]
    a = OnnxGraspRanker(in_graph).rank(s, 8, with_affinity=True)
    b = OnnxGraspRanker(numpy_variant).rank(s, 8, with_affinity=True)
    np.testing.assert_array_equal(a.pairs, b.pairs)
    np.testing.assert_allclose(a.affinity, b.affinity, atol=1e-6)
