"""A CE checkpoint -> ONNX (opset 17) with a dynamic number of candidates m and of object vertices n.

Graph inputs (batch of one, from :func:`cograsp.runtime.ranking.features.build_inputs`): ``map`` (1, 1, H, W),
``vertices`` (1, n, 6), ``candidates`` (1, m, 10) in canonical order. Outputs: ``center`` (m, d) and ``context`` (m, d)
unit embeddings; with ``affinity_in_graph`` (the default: it ranked faster than the product in numpy, whose
multithreaded BLAS call was slow on a loaded machine, bench/ranking.py) also ``affinity`` (m, m). By default the
graph is the inference rewrite of :mod:`cograsp.export.fused_graph` (same weights, same function, a quarter of the ops).
The metadata carries everything the ranker needs.

The export checks itself before it writes: onnxruntime against torch on random inputs and real situations, max
abs difference <= ``TOLERANCE`` on the affinities and the same top-k pairs in the same order, else ExportError.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from cograsp.export.fused_graph import FusedEmbeddingGraph
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.errors import CograspError
from cograsp.runtime.ranking.affinity import affinity_matrix, top_pairs
from cograsp.runtime.ranking.features import CANDIDATE_FEATURES, VERTEX_FEATURES, build_inputs, same_grasp_mask
from cograsp.runtime.ranking.model_digest import write_digest
from cograsp.runtime.ranking.onnx_ranker import INPUT_NAMES, MODEL_FORMAT

OPSET = 17
TOLERANCE = 1e-5
TOPK = 10


class ExportError(CograspError):
    """The exported graph disagrees with torch (nothing was written)."""


class EmbeddingGraph(nn.Module):
    """The CE model for one situation without padding (masks of ones)."""

    def __init__(self, model: nn.Module, affinity_in_graph: bool = False):
        super().__init__()
        self.model = model
        self.affinity_in_graph = affinity_in_graph

    def forward(self, grid: torch.Tensor, vertices: torch.Tensor, candidates: torch.Tensor):
        vmask = torch.ones_like(vertices[:, :, 0])
        cmask = torch.ones_like(candidates[:, :, 0])
        E_c, E_x = self.model(grid, vertices, vmask, candidates, cmask)
        E_c, E_x = E_c[0], E_x[0]
        if self.affinity_in_graph:
            return E_c, E_x, E_c @ E_x.T
        return E_c, E_x


class ExportResult(NamedTuple):
    path: Path
    max_abs_diff: float
    checks: int
    bytes: int


def to_onnx_bytes(model: nn.Module, H: int, W: int, affinity_in_graph: bool = False, fused: bool = True) -> bytes:
    """ONNX of the model for one situation; ``fused``: the inference rewrite of :mod:`cograsp.export.fused_graph` (the
    same function in fewer ops), else the training model's ops as they are."""
    graph = (FusedEmbeddingGraph if fused else EmbeddingGraph)(model, affinity_in_graph).eval()
    example = (torch.zeros(1, 1, H, W), torch.randn(1, 5, len(VERTEX_FEATURES)),
               torch.randn(1, 7, len(CANDIDATE_FEATURES)))
    outputs = ["center", "context"] + (["affinity"] if affinity_in_graph else [])
    dyn = {"vertices": {1: "n"}, "candidates": {1: "m"}, "center": {0: "m"}, "context": {0: "m"}}
    if affinity_in_graph:
        dyn["affinity"] = {0: "m", 1: "m"}
    buf = io.BytesIO()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter warns about GRUs with batch size != 1; ours is always 1
        torch.onnx.export(graph, example, buf, input_names=list(INPUT_NAMES), output_names=outputs,
                          dynamic_axes=dyn, opset_version=OPSET, dynamo=False)
    return buf.getvalue()


def with_metadata(onnx_bytes: bytes, meta: dict[str, str]) -> bytes:
    import onnx

    proto = onnx.load_from_string(onnx_bytes)
    del proto.metadata_props[:]
    for k, v in sorted(meta.items()):
        entry = proto.metadata_props.add()
        entry.key, entry.value = k, v
    proto.doc_string = "cograsp CE model: center and context embeddings of grasp configurations"
    return proto.SerializeToString()


def metadata_of(state: dict, checkpoint_sha: str, affinity_in_graph: bool, fused: bool = True) -> dict[str, str]:
    cfg = state["config"]
    return {
        "format": MODEL_FORMAT,
        "embedding_size": str(cfg["model"]["embedding_size"]),
        "tau": repr(float(cfg["train"]["tau"])),
        "f1_threshold": repr(float(state["f1_threshold"])),
        "normalisation": json.dumps(state["normalisation"]),
        "map_encoder": cfg["model"]["map_encoder"],
        "canvas_shape": json.dumps(state["canvas"]["shape"]),
        "canvas_resolution": repr(float(state["canvas"]["resolution"])),
        "vertex_features": json.dumps(list(VERTEX_FEATURES)),
        "candidate_features": json.dumps(list(CANDIDATE_FEATURES)),
        "dataset_id": state["dataset_id"],
        "labels": ",".join(state.get("labels", [])),
        "checkpoint_sha256": checkpoint_sha,
        "code_version": state["code_version"],
        "config_name": cfg["name"],
        "affinity_in_graph": "1" if affinity_in_graph else "0",
        "graph": "fused" if fused else "training",
    }


def compare(session, graph: EmbeddingGraph, inputs, same_grasp: np.ndarray | None = None) -> float:
    """Max abs affinity difference between onnxruntime and torch; raises ExportError on a top-k order change."""
    feeds = dict(zip(INPUT_NAMES, inputs))
    outs = session.run(None, feeds)
    E_c, E_x = outs[0], outs[1]
    with torch.no_grad():
        T_c, T_x = graph(*(torch.from_numpy(a) for a in inputs))[:2]
    A_onnx = outs[2] if len(outs) > 2 else affinity_matrix(E_c, E_x)
    A_torch = affinity_matrix(T_c.numpy(), T_x.numpy())
    diff = float(np.max(np.abs(A_onnx - A_torch)))
    p_onnx, _ = top_pairs(A_onnx, TOPK, same_grasp)
    p_torch, _ = top_pairs(A_torch, TOPK, same_grasp)
    if not np.array_equal(p_onnx, p_torch):
        raise ExportError(f"top-{TOPK} pairs differ between onnxruntime and torch (m = {len(A_onnx)}):"
                          f" {p_onnx.tolist()} vs {p_torch.tolist()}")
    return diff


def random_inputs(rng: np.random.Generator, H: int, W: int, n: int, m: int):
    grid = (rng.random((1, 1, H, W)) < 0.2).astype(np.float32)
    return (grid, rng.standard_normal((1, n, len(VERTEX_FEATURES))).astype(np.float32),
            rng.standard_normal((1, m, len(CANDIDATE_FEATURES))).astype(np.float32))


def export_checkpoint(checkpoint: str | Path, out: str | Path, samples=(), *, affinity_in_graph: bool = True,
                      fused: bool = True, seed: int = 0) -> ExportResult:
    """Export, verify on random inputs (m = 2 ... 400) and on ``samples`` (SituationSample), then write ``out`` and
    its digest file ``out.sha256`` (:mod:`cograsp.runtime.ranking.model_digest`).

    ``fused``: the inference rewrite (:mod:`cograsp.export.fused_graph`, the default), else the training model's ops."""
    import onnxruntime as ort

    from cograsp.learning.train.trainer import load_checkpoint, normalisation_of

    checkpoint = Path(checkpoint)
    sha = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    model, state = load_checkpoint(checkpoint)
    H, W = state["canvas"]["shape"]
    data = with_metadata(to_onnx_bytes(model, H, W, affinity_in_graph, fused),
                         metadata_of(state, sha, affinity_in_graph, fused))
    session = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    graph = EmbeddingGraph(model, affinity_in_graph).eval()
    rng = np.random.default_rng(seed)
    worst, checks = 0.0, 0
    for n, m in ((3, 2), (4, 9), (6, 57), (12, 150), (8, 400)):
        worst = max(worst, compare(session, graph, random_inputs(rng, H, W, n, m)))
        checks += 1
    norm = normalisation_of(state)
    for s in samples:
        x = build_inputs(s, norm)
        same = same_grasp_mask(np.asarray(s.configs)[x.order])
        worst = max(worst, compare(session, graph, (x.map, x.vertices, x.candidates), same))
        checks += 1
    if not worst <= TOLERANCE:
        raise ExportError(f"onnxruntime and torch affinities differ by up to {worst:.3g} (allowed {TOLERANCE:g});"
                          f" nothing written")
    path = atomic_write_bytes(out, data)
    write_digest(path)  # MODEL.onnx.sha256: the ranker refuses a model whose bytes differ from it
    return ExportResult(path, worst, checks, len(data))
