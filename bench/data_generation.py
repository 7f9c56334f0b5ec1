"""Dataset generation throughput: the same tiny dataset labelled serially (the baseline) and through a Dask
LocalCluster of N worker processes on 127.0.0.1, in the same run; the labels must be identical.

The tiny dataset is the tests' one: the lab scene, the lab bar on table_1, ``--yaws`` start yaws, ``--max-pairs``
pairs each (seed 21). Prints labels per second of each, CPU seconds per label, the longest situation (which bounds
the parallel wall time) and the speed-up of Dask over serial.

    nice -n 15 .venv/bin/python bench/data_generation.py [--workers 2] [--yaws 4] [--max-pairs 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--yaws", type=int, default=4)
    parser.add_argument("--max-pairs", type=int, default=3)
    parser.add_argument("--seed", type=int, default=21)
    args = parser.parse_args()

    from cograsp.learning.data.generate import generate
    from cograsp.learning.data.shard import read_shard, shard_paths
    from cograsp.learning.data.spec import GenerationSpec

    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "datasets" / "tiny.yaml"
        cfg.parent.mkdir()
        cfg.write_text(f"name: tiny\nscenes: [lab]\nobjects: [lab_bar]\ntables: [table_1]\nyaws: {args.yaws}\n"
                       "goal: nearest_room_across\n")
        spec = GenerationSpec(str(cfg), seed=args.seed, max_pairs=args.max_pairs)
        rows = []
        for name, workers in (("serial (baseline)", 0), (f"Dask LocalCluster, {args.workers} workers", args.workers)):
            out = Path(tmp) / f"out{workers}"
            t = time.perf_counter()
            report = generate(spec, out, workers=workers, progress=False)
            wall = time.perf_counter() - t
            digests = {p.name: read_shard(p).labels_digest for p in shard_paths(out)}
            runs = [read_shard(p).meta["run"] for p in shard_paths(out)]
            core_s = sum(r.get("cpu_seconds", r["seconds"]) for r in runs)
            rows.append((name, wall, report.pairs, core_s, digests, max(r["seconds"] for r in runs)))
        same = rows[0][4] == rows[1][4]
        print(f"{len(rows[0][4])} situations x {args.max_pairs} pairs (lab bar, seed {args.seed})")
        print(f"{'run':<34} {'wall s':>8} {'labels/s':>9} {'CPU s/label':>12} {'longest situation s':>20}")
        for name, wall, pairs, core_s, _, longest in rows:
            print(f"{name:<34} {wall:8.1f} {pairs / wall:9.3f} {core_s / pairs:12.2f} {longest:20.1f}")
        print(f"speed-up of Dask over serial: {rows[0][1] / rows[1][1]:.2f}x; identical labels: {same}")
        return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
