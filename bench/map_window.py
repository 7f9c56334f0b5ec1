"""How the ranker ranks on maps larger than its canvas: the window crop against a resampled map, same model, same
labels, same run.

Each solvable situation of a labelled folder (maps that fit the canvas) is set into a larger map whose added cells
are occupied, so the free space, and with it every label, is exactly the original one. The map is then ranked

- as it is (the reference: the whole map on the canvas);
- larger, cropped: the default input, a canvas-sized window at full resolution (``map_window``);
- larger, resampled: the whole larger map squeezed onto the canvas, coordinates scaled by the same factor (what
  a fixed canvas with no crop would see; the model was not trained with a scale input).

Each larger size is tried at several seeded placements of the original map inside it. Printed: strict top-1/3/5
(the diverse list, one pair per two grasp points) over the solvable situations, and how often the crop's top-5 is
the reference's.

    .venv/bin/python bench/map_window.py data/novel_complete --model models/ce_planner.onnx
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SIZES = ((10.0, 7.0), (20.0, 15.0))  # [m] the larger maps
KS = (1, 3, 5)


def embedded(s, size: tuple[float, float], rng: np.random.Generator):
    """``s`` with its map set at a random place (whole raster cells) in an occupied map of ``size`` [m]."""
    from cograsp.runtime.geometry.raster import OccupancyRaster

    r = s.raster
    ny, nx = r.shape
    NX, NY = round(size[0] / r.resolution), round(size[1] / r.resolution)
    if NX < nx or NY < ny:
        raise SystemExit(f"{s.meta.get('situation')}: map of {nx} x {ny} cells does not fit {size} m")
    cx, cy = int(rng.integers(0, NX - nx + 1)), int(rng.integers(0, NY - ny + 1))
    occ = np.ones((NY, NX), bool)
    occ[cy:cy + ny, cx:cx + nx] = r.occupied
    origin = np.asarray(r.origin, float) - np.array([cx, cy]) * r.resolution
    return dataclasses.replace(s, raster=OccupancyRaster(occ, origin, r.resolution))


def resampled(s):
    """``s`` scaled about its map's corner so that the whole map fits the canvas."""
    from cograsp.runtime.geometry.raster import OccupancyRaster
    from cograsp.runtime.ranking.features import canvas_extent

    r = s.raster
    ny, nx = r.shape
    cap = canvas_extent()
    f = max(nx * r.resolution / cap[0], ny * r.resolution / cap[1], 1.0) * (1 + 1e-9)
    o = np.asarray(r.origin, float)

    def scale(p):
        return o + (np.asarray(p, float) - o) / f

    G = np.asarray(s.configs, float)
    configs = np.concatenate([scale(G[:, :2]), scale(G[:, 2:])], axis=1)
    return dataclasses.replace(s, raster=OccupancyRaster(r.occupied, o, r.resolution / f),
                               p_world_vertices=scale(s.p_world_vertices), configs=configs,
                               p_world_goal=scale(s.p_world_goal))


def main() -> int:
    sys.path.insert(0, str(ROOT))
    from cograsp.learning.evaluate.metrics import topk_success
    from cograsp.learning.train.samples_io import load_samples
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", nargs="+", help="labelled dataset folders")
    p.add_argument("--model", default=str(ROOT / "models/ce_planner.onnx"))
    p.add_argument("--placements", type=int, default=3, help="seeded placements per larger size")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    ranker = OnnxGraspRanker(args.model, threads=1)
    samples = []
    for folder in args.folder:
        samples += [s for s in load_samples(folder)[0] if s.solvable]
    if not samples:
        raise SystemExit("no solvable situations in " + ", ".join(args.folder))
    rng = np.random.default_rng(args.seed)
    variants: dict[str, list] = {"reference": []}
    same: dict[str, list] = {}
    for s in samples:
        ref = ranker.rank(s, max(KS), per_grasp_pair=1).pairs
        variants["reference"].append([topk_success(ref[:k], s)[0] for k in KS])
        for size in SIZES:
            name = f"{size[0]:g} x {size[1]:g} m"
            for _ in range(args.placements):
                big = embedded(s, size, rng)
                crop = ranker.rank(big, max(KS), per_grasp_pair=1).pairs
                res = ranker.rank(resampled(big), max(KS), per_grasp_pair=1).pairs
                variants.setdefault(f"{name}, cropped", []).append([topk_success(crop[:k], s)[0] for k in KS])
                variants.setdefault(f"{name}, resampled", []).append([topk_success(res[:k], s)[0] for k in KS])
                same.setdefault(name, []).append(np.array_equal(np.sort(crop, 1), np.sort(ref, 1)))
    print(f"{len(samples)} solvable situations of {', '.join(args.folder)}; model {Path(args.model).name};"
          f" {args.placements} placements per larger size (seed {args.seed})")
    print(f"{'map input':<26}" + "".join(f"{'top-' + str(k):>8}" for k in KS) + f"{'rankings':>10}")
    for name, rows in variants.items():
        a = np.asarray(rows, float).mean(axis=0)
        print(f"{name:<26}" + "".join(f"{100 * x:7.1f}%" for x in a) + f"{len(rows):>10}")
    for name, flags in same.items():
        print(f"{name}, cropped: top-5 identical to the reference in {sum(flags)} of {len(flags)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
