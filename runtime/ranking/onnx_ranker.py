"""The onboard ranker: CE embeddings from an ONNX model (onnxruntime, no torch), pairs and N-robot tuples.

    ranker = OnnxGraspRanker("models/ce_synthetic.onnx")
    ranked = ranker.rank(situation, k=5)            # RankedPairs, indices into the situation's candidates
    diverse = ranker.rank(situation, k=5, per_grasp_pair=1)   # one pair per two grasp points first
    tuples = ranker.rank_tuples(situation, 3, k=5)  # Sec. III-D, bounded search
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cograsp.runtime.errors import ModelError
from cograsp.runtime.ranking.affinity import RankedPairs, RankedTuples, affinity_matrix, top_tuples
from cograsp.runtime.ranking.diverse import diverse_top_pairs
from cograsp.runtime.ranking.features import (
    CANDIDATE_FEATURES,
    CANVAS_RESOLUTION,
    CANVAS_SHAPE,
    VERTEX_FEATURES,
    ModelInputs,
    Normalisation,
    build_inputs,
    grasp_ids,
    map_canvas,
    map_window,
    same_grasp_mask,
)
from cograsp.runtime.ranking.model_digest import check_digest
from cograsp.runtime.ranking.sample import SituationSample, sample_from_situation

MODEL_FORMAT = "cograsp-ce-onnx/1"
INPUT_NAMES = ("map", "vertices", "candidates")
OUTPUT_NAMES = ("center", "context")
REQUIRED_METADATA = ("format", "embedding_size", "tau", "f1_threshold", "normalisation", "map_encoder",
                     "canvas_shape", "canvas_resolution", "vertex_features", "candidate_features", "dataset_id",
                     "checkpoint_sha256")


class ModelInfo(NamedTuple):
    embedding_size: int
    tau: float
    f1_threshold: float
    normalisation: Normalisation
    map_encoder: str
    dataset_id: str
    checkpoint_sha256: str
    labels: str
    metadata: dict


class Embeddings(NamedTuple):
    """E_center, E_context (m, d) in the caller's candidate order; affinity (m, m) when the graph computes it."""

    center: np.ndarray
    context: np.ndarray
    affinity: np.ndarray | None = None


def _check_metadata(path: Path, meta: dict) -> ModelInfo:
    missing = [k for k in REQUIRED_METADATA if k not in meta]
    if missing:
        raise ModelError(f"{path}: not a cograsp CE model: metadata lacks {', '.join(missing)} (needs"
                         f" {', '.join(REQUIRED_METADATA)})")
    if meta["format"] != MODEL_FORMAT:
        raise ModelError(f"{path}: model format {meta['format']!r} is not supported (supported: {MODEL_FORMAT})")
    if json.loads(meta["vertex_features"]) != list(VERTEX_FEATURES) or \
            json.loads(meta["candidate_features"]) != list(CANDIDATE_FEATURES):
        raise ModelError(f"{path}: model features {meta['vertex_features']} / {meta['candidate_features']} do not"
                         f" match this runtime's {list(VERTEX_FEATURES)} / {list(CANDIDATE_FEATURES)}")
    shape = tuple(json.loads(meta["canvas_shape"]))
    if shape != CANVAS_SHAPE or abs(float(meta["canvas_resolution"]) - CANVAS_RESOLUTION) > 1e-12:
        raise ModelError(f"{path}: model map canvas {shape} at {meta['canvas_resolution']} m does not match this"
                         f" runtime's {CANVAS_SHAPE} at {CANVAS_RESOLUTION} m")
    return ModelInfo(int(meta["embedding_size"]), float(meta["tau"]), float(meta["f1_threshold"]),
                     Normalisation.from_dict(json.loads(meta["normalisation"])), meta["map_encoder"],
                     meta["dataset_id"], meta["checkpoint_sha256"], meta.get("labels", ""), dict(meta))


class OnnxGraspRanker:
    """Ranks the grasp pairs of a situation with an exported CE model; one onnxruntime session, CPU."""

    def __init__(self, model_path: str | Path, threads: int = 1):
        import onnxruntime as ort

        self.path = Path(model_path)
        if not self.path.is_file():
            raise ModelError(f"{self.path}: model file not found")
        data = self.path.read_bytes()
        self.sha256 = check_digest(self.path, data)  # the session is built from these bytes: the ones checked
        opts = ort.SessionOptions()
        # one thread: the GRUs are sequential, and two threads ranked slower than one on a shared 2-core box
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(data, opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelError(f"{self.path}: onnxruntime cannot load it: {exc}") from None
        names = tuple(i.name for i in self.session.get_inputs())
        if names != INPUT_NAMES:
            raise ModelError(f"{self.path}: model inputs {list(names)} do not match {list(INPUT_NAMES)}")
        outs = tuple(o.name for o in self.session.get_outputs())
        if outs[:2] != OUTPUT_NAMES:
            raise ModelError(f"{self.path}: model outputs {list(outs)} do not start with {list(OUTPUT_NAMES)}")
        self.info = _check_metadata(self.path, dict(self.session.get_modelmeta().custom_metadata_map))
        # the m x m product inside the graph ranked faster than numpy's (bench/ranking.py): use it when present
        self._outputs = list(outs[:3]) if "affinity" in outs else list(OUTPUT_NAMES)
        self._canvas: dict[tuple, np.ndarray] = {}
        self._probe()

    def _probe(self) -> None:
        """One run on fixed inputs: weights that are NaN or infinite show as non-finite embeddings."""
        rng = np.random.default_rng(0)
        x = ModelInputs(np.zeros((1, 1, *CANVAS_SHAPE), np.float32),
                        rng.standard_normal((1, 4, len(VERTEX_FEATURES))).astype(np.float32),
                        rng.standard_normal((1, 3, len(CANDIDATE_FEATURES))).astype(np.float32), np.arange(3))
        try:
            self.run(x, canonical=True)
        except ModelError as exc:
            raise ModelError(f"{self.path}: {exc} on fixed inputs: its weights hold NaN or infinite values") from None

    # -- inputs ----------------------------------------------------------------------------------------------------
    def inputs(self, sample: SituationSample) -> ModelInputs:
        window = map_window(sample)
        key = (id(sample.raster), *window.origin.tolist())
        if key not in self._canvas:  # a scene's raster is shared by its situations: resample it once per window
            self._canvas = {key: map_canvas(sample.raster, origin=window.origin)}
        return build_inputs(sample, self.info.normalisation, self._canvas[key], window)

    def run(self, x: ModelInputs, canonical: bool = False) -> Embeddings:
        """Embeddings of model inputs, rows back in the caller's order (``canonical``: left in ``x.order``)."""
        if x.map.shape[2:] != CANVAS_SHAPE:
            raise ModelError(f"map input is {x.map.shape[2]} x {x.map.shape[3]} cells, the model takes"
                             f" {CANVAS_SHAPE[0]} x {CANVAS_SHAPE[1]}")
        for name, a in (("map", x.map), ("vertices", x.vertices), ("candidates", x.candidates)):
            if not np.all(np.isfinite(a)):
                raise ModelError(f"{name} input holds NaN or infinite values")
        out = self.session.run(self._outputs, {"map": x.map, "vertices": x.vertices, "candidates": x.candidates})
        for name, a in zip(self._outputs, out):
            if not np.all(np.isfinite(a)):
                raise ModelError(f"the model's {name} output holds {int(np.count_nonzero(~np.isfinite(a)))} NaN or"
                                 " infinite values")
        if canonical:
            return Embeddings(out[0], out[1], out[2] if len(out) > 2 else None)
        inv = np.empty(len(x.order), dtype=int)
        inv[x.order] = np.arange(len(x.order))
        A = out[2][np.ix_(inv, inv)] if len(out) > 2 else None
        return Embeddings(out[0][inv], out[1][inv], A)

    def embed(self, what) -> Embeddings:
        """Embeddings of a Situation or a SituationSample."""
        return self.run(self.inputs(self._sample(what)))

    # -- ranking ---------------------------------------------------------------------------------------------------
    def rank(self, what, k: int = 5, *, per_grasp_pair: int | None = None, with_affinity: bool = False
             ) -> RankedPairs:
        """The k best unordered pairs of a Situation (its App. A candidates) or a SituationSample.

        ``per_grasp_pair``: None (default) gives the plain score order, the k best by score; an int n gives the
        diverse list (``cograsp.runtime.ranking.diverse``): at most n pairs on the same two grasp points before
        every other two had theirs. The default stays plain because callers that filter the list first (the
        mission's start checks, hard-pair mining) must apply the rule after their filter, not before it; the lists
        read as they are (``cograsp rank``, the evaluation) ask for the diverse one."""
        sample = self._sample(what)
        x = self.inputs(sample)
        # stay in the model's canonical order: top_pairs maps the k pairs back, not the (m, m) matrix
        E = self.run(x, canonical=True)
        A = E.affinity if E.affinity is not None else affinity_matrix(E.center, E.context)
        pairs, scores = diverse_top_pairs(A, k, grasp_ids(sample.configs)[x.order], per_grasp_pair, order=x.order)
        prob = 1.0 / (1.0 + np.exp(-scores / self.info.tau))
        if not with_affinity:
            return RankedPairs(pairs, scores, prob, None)
        inv = np.empty(len(x.order), dtype=int)
        inv[x.order] = np.arange(len(x.order))
        return RankedPairs(pairs, scores, prob, A[np.ix_(inv, inv)])

    def rank_tuples(self, what, n_robots: int, k: int = 5, max_expansions: int = 200_000) -> RankedTuples:
        """The k best N-robot tuples (Sec. III-D) by a bounded best-first search."""
        sample = self._sample(what)
        x = self.inputs(sample)
        E = self.run(x, canonical=True)  # the search needs the embeddings only: no (m, m) permutation
        inv = np.empty(len(x.order), dtype=int)
        inv[x.order] = np.arange(len(x.order))
        return top_tuples(E.center[inv], E.context[inv], n_robots, k, same_grasp_mask(sample.configs),
                          max_expansions)

    @staticmethod
    def _sample(what) -> SituationSample:
        if isinstance(what, SituationSample):
            return what
        return sample_from_situation(what)
