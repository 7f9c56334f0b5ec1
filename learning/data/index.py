"""The dataset index: one row per intact shard, the split by situation, and every shard that could not be read.

Split ``train-val-test``: the situations, sorted by content hash, are permuted by ``default_rng([seed, 2])`` and
cut 70/20/10, so a situation's split does not depend on the order shards were written in. Split ``novel``: every
situation belongs to the novel-object set (the generalisation objects), kept apart from training.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cograsp.learning.data.shard import ShardError, read_shard, shard_paths
from cograsp.learning.data.spec import SPLIT_MODES, SpecError, split_counts
from cograsp.runtime.config.reader import atomic_write_bytes

INDEX_NAME = "index.json"


class IndexResult(NamedTuple):
    rows: list[dict]
    bad: list[ShardError]
    path: Path


def summarise(shard) -> dict:
    """One index row: the situation and its label counts."""
    meta, a = shard.meta, shard.arrays
    return {
        "shard": shard.path.name, "index": meta["index"], "situation": meta["situation"],
        "situation_hash": meta["situation_hash"], "scene": meta["scene"], "object": meta["object"],
        "table": meta["table"], "yaw": meta["start"][2], "m": meta["m"],
        "pairs_total": meta["sampling"]["pairs_total"], "labelled": int(len(a["label"])),
        "planned": meta["sampling"]["pairs_planned"],
        "feasible": int(np.count_nonzero(a["label"] == 1)), "labels_digest": meta["labels_digest"],
        "seconds": meta["run"]["seconds"],
    }


def assign_splits(rows: list[dict], mode: str, seed: int) -> None:
    """Set ``row["split"]`` for every row (see the module docstring)."""
    if mode not in SPLIT_MODES:
        raise SpecError(f"split {mode!r} is not allowed (allowed: {', '.join(SPLIT_MODES)})")
    if mode == "novel":
        for r in rows:
            r["split"] = "novel"
        return
    order = sorted(range(len(rows)), key=lambda k: rows[k]["situation_hash"])
    perm = np.random.default_rng([seed, 2]).permutation(len(order))
    n_train, n_val, _ = split_counts(len(rows))
    for rank, p in enumerate(perm):
        rows[order[p]]["split"] = "train" if rank < n_train else "val" if rank < n_train + n_val else "test"


def build_index(folder: str | Path, mode: str, seed: int) -> IndexResult:
    """Read every shard of ``folder`` (verifying each), write ``index.json`` and return it with the bad shards."""
    folder = Path(folder)
    rows, bad = [], []
    for path in shard_paths(folder):
        try:
            rows.append(summarise(read_shard(path)))
        except ShardError as exc:
            bad.append(exc)
    rows.sort(key=lambda r: r["index"])
    assign_splits(rows, mode, seed)
    splits = {name: [r["situation"] for r in rows if r["split"] == name]
              for name in ("train", "val", "test", "novel")}
    doc = {"split_mode": mode, "seed": seed, "situations": len(rows),
           "split_counts": {k: len(v) for k, v in splits.items()},
           "novel_objects": sorted({r["object"] for r in rows if r["split"] == "novel"}),
           "bad_shards": [{"shard": e.path.name, "why": e.why} for e in bad], "rows": rows}
    path = atomic_write_bytes(folder / INDEX_NAME, (json.dumps(doc, indent=1) + "\n").encode())
    return IndexResult(rows, bad, path)


def load_index(folder: str | Path) -> dict:
    """The index of a dataset folder; a SpecError naming the file if it is missing, truncated or not an index."""
    path = Path(folder) / INDEX_NAME
    if not path.is_file():
        raise SpecError(f"{path}: no dataset index (run `cograsp data generate ... --out {folder}` first)")
    rebuild = (f"rerun `cograsp data generate ... --out {folder}` with the folder's settings: it reads every shard"
               " again and rewrites the index")
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SpecError(f"{path}: damaged dataset index, not JSON ({exc}); {rebuild}") from None
    rows = doc.get("rows") if isinstance(doc, dict) else None
    if not isinstance(rows, list) or not all(isinstance(r, dict) and isinstance(r.get("shard"), str)
                                             and isinstance(r.get("split"), str) for r in rows):
        raise SpecError(f"{path}: not a dataset index (needs a list of rows, each with its shard and split);"
                        f" {rebuild}")
    return doc
