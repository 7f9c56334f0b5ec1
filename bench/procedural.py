"""Procedural generation cost: drawing a scene and an object of the procedural family (each checked and parsed by
the loaders of hand-written configs, retries included), against loading a shipped scene and object from their YAML
files (the baseline, in the same run).

Prints the median, mean, 95th percentile and worst time of each, the draws that needed a retry, and the ratio of
each median to its baseline's. The goal is at most 50 ms per scene and per object.

    nice -n 2 .venv/bin/python bench/procedural.py [--draws 300] [--seed 20261222]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

GOAL_MS = 50.0


def _times(fn, n: int) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        t = time.perf_counter()
        fn(i)
        out[i] = time.perf_counter() - t
    return out * 1e3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=300, help="scenes and objects drawn (default 300)")
    parser.add_argument("--seed", type=int, default=20261222)
    parser.add_argument("--scene", default="configs/scenes/training_a.yaml", help="the baseline's scene")
    parser.add_argument("--object", default="configs/objects/asymmetric_panel.yaml", help="the baseline's object")
    args = parser.parse_args()

    from cograsp.runtime.config.objects import load_object
    from cograsp.runtime.config.resolve import project_configs_dir
    from cograsp.runtime.config.scenes import load_scene
    from cograsp.runtime.procedural.objects import ObjectRanges, draw_object
    from cograsp.runtime.procedural.scenes import SceneRanges, draw_scene

    robots = str(project_configs_dir() / "robots" / "dingo_gen3lite.yaml")
    scene_path, object_path = ROOT / args.scene, ROOT / args.object
    load_scene(scene_path), load_object(object_path)  # warm imports and caches alike
    draw_scene([args.seed, 0, 10**6], SceneRanges(), robots, "warm")
    draw_object([args.seed, 1, 10**6], ObjectRanges(), "warm")

    retries = {"scene": 0, "object": 0}

    def scene(i):
        retries["scene"] += draw_scene([args.seed, 0, i], SceneRanges(), robots, f"s{i}").attempt > 0

    def obj(i):
        retries["object"] += draw_object([args.seed, 1, i, 0], ObjectRanges(), f"o{i}").attempt > 0

    rows = [("load a shipped scene (baseline)", _times(lambda i: load_scene(scene_path), args.draws)),
            ("draw a procedural scene", _times(scene, args.draws)),
            ("load a shipped object (baseline)", _times(lambda i: load_object(object_path), args.draws)),
            ("draw a procedural object", _times(obj, args.draws))]
    print(f"{args.draws} draws each (seed {args.seed}); baselines {args.scene}, {args.object}")
    print(f"{'':<34} {'median ms':>10} {'mean ms':>9} {'p95 ms':>8} {'max ms':>8}")
    for name, t in rows:
        print(f"{name:<34} {np.median(t):10.2f} {t.mean():9.2f} {np.percentile(t, 95):8.2f} {t.max():8.2f}")
    print(f"draws that needed a retry: scenes {retries['scene']}, objects {retries['object']} of {args.draws}")
    ok = True
    for (_, base), (name, t) in (rows[0:2], rows[2:4]):
        met = np.percentile(t, 95) <= GOAL_MS
        ok &= bool(met)
        print(f"{name}: {np.median(t) / np.median(base):.2f}x the baseline's median; p95 {np.percentile(t, 95):.1f}"
              f" ms against the goal of {GOAL_MS:g} ms: {'met' if met else 'missed'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
