"""The fused inference graph: the training model's function in fewer ops, in torch and in onnxruntime."""

from __future__ import annotations

import numpy as np
import onnx
import pytest

from tests.model_helpers import lab_samples, tiny_model


@pytest.mark.parametrize(("n", "m"), [(3, 2), (5, 17), (9, 80)])
def test_fused_graph_equals_training_graph_in_torch(n, m):
    import torch

    from cograsp.export.fused_graph import FusedEmbeddingGraph
    from cograsp.export.onnx_export import EmbeddingGraph, random_inputs
    from cograsp.learning.train.trainer import load_checkpoint

    model, _ = load_checkpoint(tiny_model()[0])
    x = [torch.from_numpy(a) for a in random_inputs(np.random.default_rng(m), 64, 128, n, m)]
    with torch.no_grad():
        ref = EmbeddingGraph(model, affinity_in_graph=True).eval()(*x)
        got = FusedEmbeddingGraph(model, affinity_in_graph=True).eval()(*x)
    for a, b in zip(ref, got):
        assert a.shape == b.shape
        np.testing.assert_allclose(b.numpy(), a.numpy(), atol=2e-6)


def test_fused_onnx_has_bidirectional_grus_and_no_sequence_gathers(tmp_path):
    from cograsp.export.onnx_export import export_checkpoint

    ckpt, fused_path = tiny_model()  # the default export is fused
    training_path = export_checkpoint(ckpt, tmp_path / "t.onnx", fused=False).path
    fused, training = onnx.load(str(fused_path)), onnx.load(str(training_path))
    grus = [n for n in fused.graph.node if n.op_type == "GRU"]
    assert len(grus) == 5  # vertex and candidate sets of both networks, and the context sequence
    assert all(a.s == b"bidirectional" for g in grus for a in g.attribute if a.name == "direction")
    assert not [n for n in fused.graph.node if n.op_type in ("GatherElements", "Where")]
    assert len(fused.graph.node) < len(training.graph.node) / 2
    assert {p.key: p.value for p in fused.metadata_props}["graph"] == "fused"
    assert {p.key: p.value for p in training.metadata_props}["graph"] == "training"


def test_fused_and_training_exports_rank_alike(tmp_path):
    from cograsp.export.onnx_export import export_checkpoint
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker

    ckpt, fused_path = tiny_model()
    training_path = export_checkpoint(ckpt, tmp_path / "t.onnx", fused=False).path
    for s in lab_samples(10)[:3]:
        a = OnnxGraspRanker(fused_path).rank(s, 10, with_affinity=True)
        b = OnnxGraspRanker(training_path).rank(s, 10, with_affinity=True)
        np.testing.assert_allclose(a.affinity, b.affinity, atol=1e-5)
        np.testing.assert_array_equal(a.pairs, b.pairs)
