"""Ranking latency and memory of the onboard ranker (onnxruntime) against torch eager, same inputs, same run.

For m = 50, 150, 450, 1000 candidates on the default task's map and object (candidates placed around its grasp
points; collisions are not filtered, this times the model), one thread each, the calls interleaved:

- rank() now: the whole onboard call (features, canvas cached, inference, top-5) with ``--model``;
- rank() before: the same call as it was before the fused export: the training graph's ops (``export
  --training-graph``), the (m, m) affinity permuted back to input order, a partition of all m (m - 1) / 2 pairs;
- the fused graph alone, inference + top-5, with the product in the graph (as shipped) or in numpy;
- torch eager: the training model on the same inputs, the product in torch, the same top-5.

Then the peak resident memory of a process that loaded the ONNX model and ranked, against one that imported torch
and loaded the checkpoint. ``--profile`` instead prints where onnxruntime's time goes (its profiler's per-node
kernel times, grouped by the part of the model) at m = 450 and 1000, for the training graph and the fused one.

    .venv/bin/python bench/ranking.py --model models/ce_synthetic.onnx --checkpoint models/ce_synthetic.pt
    .venv/bin/python bench/ranking.py --profile
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# one thread each, numpy's BLAS too: its idle worker threads spin after a product and slowed the next calls here
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

SIZES = (50, 150, 450, 1000)


def candidates_for(situation, m: int) -> np.ndarray:
    """(m, 4) configurations: bases on the candidate circle around each grasp point, angles spread evenly."""
    p = situation.p_world_grasp_points
    r = situation.robots.arm.sample_radius
    per = -(-m // len(p))
    rows = []
    for k in range(per):
        for g in p:
            a = 2 * np.pi * (k + 0.5 * (hash(tuple(g)) % 2)) / per
            rows.append([g[0] + r * np.cos(a), g[1] + r * np.sin(a), g[0], g[1]])
    return np.array(rows[:m])


def median_ms(fns: dict, repeats: int, seed: int = 0) -> dict[str, float]:
    """Median [ms] of each function. The calls are interleaved, so that load changes hit every column alike, in a
    new random order each round, so that no column always runs right after the one that evicted its caches."""
    rng = np.random.default_rng(seed)
    names = list(fns)
    times: dict[str, list[float]] = {name: [] for name in names}
    for fn in fns.values():
        fn()
    for _ in range(repeats):
        for name in rng.permutation(names):
            t0 = time.perf_counter()
            fns[name]()
            times[name].append(time.perf_counter() - t0)
    return {name: 1e3 * statistics.median(t) for name, t in times.items()}


def top_pairs_before(A: np.ndarray, k: int, forbidden: np.ndarray) -> np.ndarray:
    """The top-k as the ranker did it before: every upper-triangle pair gathered, then a partition of them all."""
    i, j = np.triu_indices(len(A), k=1)
    s = np.maximum(A, A.T)[i, j]
    keep = ~forbidden[i, j]
    i, j, s = i[keep], j[keep], s[keep]
    part = np.argpartition(-s, k - 1)[:k]
    part = part[np.lexsort((j[part], i[part], -s[part]))]
    return np.stack([i[part], j[part]], axis=1)


PARTS = (("/situation/map", "map encoder"), ("/situation/vertices", "vertex set encoder"),
         ("/situation/candidates", "candidate set encoder (Bi-GRU over m)"),
         ("/context/gru", "context Bi-GRU over m"), ("/center", "candidate heads, final MLPs"),
         ("/context", "candidate heads, final MLPs"))


def part_of(node: str) -> str:
    for key, part in PARTS:
        if key in node:
            return part
    return "affinity product, outputs"


def profile(model: bytes | str, feeds: dict, runs: int, prefix: str) -> tuple[float, dict, dict]:
    """(model_run [ms], kernel time by model part [ms], by op type [ms]), means over ``runs`` after a warm-up."""
    import json

    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.enable_profiling = True
    opts.profile_file_prefix = prefix
    sess = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
    for _ in range(3):
        sess.run(None, feeds)
    sess.end_profiling()
    sess = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
    for _ in range(runs):
        sess.run(None, feeds)
    events = json.loads(Path(sess.end_profiling()).read_text())
    n = sum(1 for e in events if e.get("cat") == "Session" and e["name"] == "model_run")
    run_ms = sum(e["dur"] for e in events if e.get("cat") == "Session" and e["name"] == "model_run") / n / 1e3
    parts: dict[str, float] = {}
    ops: dict[str, float] = {}
    for e in events:
        if e.get("cat") == "Node" and e["name"].endswith("_kernel_time"):
            part = part_of(e["name"])
            parts[part] = parts.get(part, 0.0) + e["dur"] / n / 1e3
            ops[e["args"]["op_name"]] = ops.get(e["args"]["op_name"], 0.0) + e["dur"] / n / 1e3
    return run_ms, parts, ops


def print_profiles(args) -> int:
    from cograsp.export.onnx_export import export_checkpoint
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
    from cograsp.runtime.ranking.sample import SituationSample, sample_from_situation
    from cograsp.runtime.scene.tasks import load_task

    situation = load_task(ROOT / "configs/tasks/default.yaml").situation
    base = sample_from_situation(situation)
    ranker = OnnxGraspRanker(args.model, threads=1)
    with tempfile.TemporaryDirectory() as tmp:
        training = export_checkpoint(args.checkpoint, Path(tmp) / "t.onnx", fused=False).path.read_bytes()
        for m in (450, 1000):
            s = SituationSample(base.raster, base.p_world_vertices, candidates_for(situation, m), base.p_world_goal)
            x = ranker.inputs(s)
            feeds = {"map": x.map, "vertices": x.vertices, "candidates": x.candidates}
            for name, model in (("training graph", training), ("fused graph", str(args.model))):
                run_ms, parts, ops = profile(model, feeds, args.repeats, str(Path(tmp) / "p"))
                total = sum(parts.values())
                print(f"m = {m}, {name}: model_run {run_ms:.2f} ms, kernels {total:.2f} ms")
                for part, ms in sorted(parts.items(), key=lambda kv: -kv[1]):
                    print(f"    {part:<40} {ms:6.2f} ms {100 * ms / total:5.1f} %")
                top = sorted(ops.items(), key=lambda kv: -kv[1])[:6]
                print("    ops: " + ", ".join(f"{op} {100 * ms / total:.0f} %" for op, ms in top))
    return 0


RSS_ONNX = """
import sys
from cograsp.runtime.scene.tasks import load_task
from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
r = OnnxGraspRanker(sys.argv[1]).rank(load_task('configs/tasks/default.yaml').situation, 5)
print('torch' in sys.modules, open('/proc/self/status').read().split('VmHWM:')[1].split()[0])
"""
RSS_TORCH = """
import sys
import torch
torch.set_num_threads(1)
from cograsp.learning.train.trainer import load_checkpoint, normalisation_of
from cograsp.export.onnx_export import EmbeddingGraph
from cograsp.runtime.scene.tasks import load_task
from cograsp.runtime.ranking.features import build_inputs
from cograsp.runtime.ranking.sample import sample_from_situation
model, state = load_checkpoint(sys.argv[1])
x = build_inputs(sample_from_situation(load_task('configs/tasks/default.yaml').situation), normalisation_of(state))
with torch.no_grad():
    EmbeddingGraph(model)(*(torch.from_numpy(a) for a in x[:3]))
print('torch' in sys.modules, open('/proc/self/status').read().split('VmHWM:')[1].split()[0])
"""


def peak_rss_mb(code: str, arg: str) -> float:
    """VmHWM of a fresh process (ru_maxrss would count the forked parent's pages)."""
    out = subprocess.run([sys.executable, "-c", code, arg], capture_output=True, text=True, cwd=ROOT, check=True)
    return int(out.stdout.split()[-1]) / 1024


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(ROOT / "models/ce_synthetic.onnx"))
    parser.add_argument("--checkpoint", default=str(ROOT / "models/ce_synthetic.pt"))
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--profile", action="store_true", help="per-node onnxruntime profile instead of latencies")
    args = parser.parse_args()
    if args.profile:
        return print_profiles(args)

    import onnxruntime as ort
    import torch

    from cograsp.export.onnx_export import EmbeddingGraph, export_checkpoint
    from cograsp.learning.train.trainer import load_checkpoint
    from cograsp.runtime.ranking.affinity import affinity_matrix, top_pairs
    from cograsp.runtime.ranking.features import build_inputs, same_grasp_mask
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
    from cograsp.runtime.ranking.sample import SituationSample, sample_from_situation
    from cograsp.runtime.scene.tasks import load_task

    torch.set_num_threads(1)
    situation = load_task(ROOT / "configs/tasks/default.yaml").situation
    base = sample_from_situation(situation)
    ranker = OnnxGraspRanker(args.model, threads=1)
    model, _ = load_checkpoint(args.checkpoint)
    graph = EmbeddingGraph(model).eval()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    with tempfile.TemporaryDirectory() as tmp:
        before = export_checkpoint(args.checkpoint, Path(tmp) / "t.onnx", fused=False).path
        no_a = export_checkpoint(args.checkpoint, Path(tmp) / "e.onnx", affinity_in_graph=False).path
        sess_before = ort.InferenceSession(str(before), opts, providers=["CPUExecutionProvider"])
        sess_e = ort.InferenceSession(str(no_a), opts, providers=["CPUExecutionProvider"])

    print(f"ranking latency, median of {args.repeats} [ms], one thread (onnxruntime {ort.__version__}, torch"
          f" {torch.__version__}), top-5")
    print(f"{'m':>5} {'rank() now':>11} {'rank() before':>14} {'fused, A in graph':>18} {'fused, A in numpy':>18}"
          f" {'torch eager':>12} {'before / now':>13} {'torch / now':>12}")
    for m in SIZES:
        s = SituationSample(base.raster, base.p_world_vertices, candidates_for(situation, m), base.p_world_goal)
        x = ranker.inputs(s)
        feeds = {"map": x.map, "vertices": x.vertices, "candidates": x.candidates}
        same = same_grasp_mask(s.configs[x.order])
        canvas = x.map[0, 0]

        def rank_before(s=s, canvas=canvas):
            xb = build_inputs(s, ranker.info.normalisation, canvas)
            A = sess_before.run(["affinity"], {"map": xb.map, "vertices": xb.vertices, "candidates": xb.candidates})[0]
            inv = np.empty(len(xb.order), dtype=int)
            inv[xb.order] = np.arange(len(xb.order))
            return top_pairs_before(A[np.ix_(inv, inv)], 5, same_grasp_mask(s.configs))

        def ort_graph(feeds=feeds, same=same):
            return top_pairs(ranker.session.run(["affinity"], feeds)[0], 5, same)

        def ort_numpy(feeds=feeds, same=same):
            E_c, E_x = sess_e.run(["center", "context"], feeds)
            return top_pairs(affinity_matrix(E_c, E_x), 5, same)

        tensors = tuple(torch.from_numpy(a) for a in x[:3])

        def torch_eager(tensors=tensors, same=same):
            with torch.no_grad():
                E_c, E_x = graph(*tensors)
                A = E_c @ E_x.T
            return top_pairs(A.numpy(), 5, same)

        assert np.array_equal(ranker.rank(s, 5).pairs, rank_before()), "the ranker now and before disagree"
        t = median_ms({"now": lambda s=s: ranker.rank(s, 5), "before": rank_before, "graph": ort_graph,
                       "numpy": ort_numpy, "torch": torch_eager}, args.repeats)
        print(f"{m:>5} {t['now']:>11.2f} {t['before']:>14.2f} {t['graph']:>18.2f} {t['numpy']:>18.2f}"
              f" {t['torch']:>12.2f}"
              f" {t['before'] / t['now']:>12.2f}x {t['torch'] / t['now']:>11.2f}x")

    rss_onnx = peak_rss_mb(RSS_ONNX, args.model)
    rss_torch = peak_rss_mb(RSS_TORCH, args.checkpoint)
    print(f"peak RSS: runtime + ONNX model, ranked the default task: {rss_onnx:.0f} MB; torch + checkpoint, same"
          f" inputs: {rss_torch:.0f} MB ({rss_torch / rss_onnx:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
