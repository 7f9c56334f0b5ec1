"""Situation samples on disk: one ``.npz`` shard per situation, written atomically; a dataset id from content.

This is the adapter layer between dataset shards and :class:`~cograsp.runtime.ranking.sample.SituationSample`. A shard
holds the raster (occupied, origin, resolution), the object polygon at the start pose, the candidates, the goal,
every labelled unordered pair with 1 / 0 / -1 and a JSON ``meta``. Shards of the dataset generator are read by
:func:`read_sample` once their layout is fixed; only this module has to change.
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.errors import CograspError
from cograsp.runtime.geometry.raster import OccupancyRaster
from cograsp.runtime.ranking.sample import SituationSample, labels_from_pairs, sample_from_situation

SHARD_KEYS = ("raster_occupied", "raster_origin", "raster_resolution", "vertices", "configs", "goal", "pairs",
              "pair_labels", "meta")


def write_sample(path: str | Path, s: SituationSample) -> Path:
    i, j = np.triu_indices(s.m, k=1)
    values = s.labels[i, j] if s.labels is not None else np.full(len(i), -1, np.int8)
    buf = io.BytesIO()
    np.savez_compressed(buf, raster_occupied=np.asarray(s.raster.occupied), raster_origin=np.asarray(s.raster.origin),
                        raster_resolution=np.float64(s.raster.resolution), vertices=s.p_world_vertices,
                        configs=s.configs, goal=s.p_world_goal, pairs=np.stack([i, j], 1).astype(np.int32),
                        pair_labels=values.astype(np.int8), meta=np.array(json.dumps(s.meta)))
    return atomic_write_bytes(path, buf.getvalue())


def read_sample(path: str | Path) -> SituationSample:
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in SHARD_KEYS if k not in z.files]
        if missing:
            raise CograspError(f"{path}: not a situation shard (missing {', '.join(missing)})")
        raster = OccupancyRaster(z["raster_occupied"].astype(bool), z["raster_origin"].astype(float),
                                 float(z["raster_resolution"]))
        configs = z["configs"].astype(float)
        labels = labels_from_pairs(len(configs), z["pairs"], z["pair_labels"])
        meta = json.loads(str(z["meta"]))
        meta.setdefault("shard", Path(path).name)
        return SituationSample(raster, z["vertices"].astype(float), configs, z["goal"].astype(float), labels, meta)


def shard_paths(data_dir: str | Path) -> list[Path]:
    d = Path(data_dir)
    paths = sorted(d.glob("*.npz"))
    if not paths:
        raise CograspError(f"{d}: no situation shards (*.npz) found")
    return paths


def is_generated_dataset(data_dir: str | Path) -> bool:
    """A folder made by ``cograsp data generate``: ``generation.json`` and ``shards/``."""
    d = Path(data_dir)
    return (d / "generation.json").is_file() and (d / "shards").is_dir()


def is_mined_dataset(data_dir: str | Path) -> bool:
    """A folder made by ``cograsp data mine`` (``cograsp.learning.data.mine``): ``mined.json`` and ``shards/``."""
    d = Path(data_dir)
    return (d / "mined.json").is_file() and (d / "shards").is_dir()


def read_mined_samples(data_dir: str | Path) -> tuple[list[SituationSample], str]:
    """The base folder's samples with the mined labels of ``data_dir`` added (pairs the base left unlabelled),
    the mined infeasible pairs among ``meta["searched_infeasible"]`` (the planner searched them) and
    ``meta["mined"]`` (pairs, feasible); ``meta["folder"]`` stays the base (the verifier plans there). Dataset id:
    a hash of the base's id and the mined shards."""
    import dataclasses

    from cograsp.learning.data.folders import base_folder
    from cograsp.learning.data.shard import read_shard
    from cograsp.learning.data.shard import shard_paths as dataset_shard_paths

    d = Path(data_dir)
    base = base_folder(d)
    samples, base_id = load_samples(base)
    where = {s.meta["situation_hash"]: k for k, s in enumerate(samples)}
    h = hashlib.sha256(base_id.encode())
    for p in dataset_shard_paths(d):
        shard = read_shard(p)
        k = where.get(shard.meta["situation_hash"])
        if k is None:
            raise CograspError(f"{p}: its situation ({shard.meta.get('situation')}) is not among the intact shards of"
                               f" its base {base}")
        s = samples[k]
        if s.configs.shape != shard.arrays["candidates"].shape or not np.allclose(
                s.configs, shard.arrays["candidates"], atol=1e-9):
            raise CograspError(f"{p}: its candidates are not the base's for {shard.meta.get('situation')}")
        h.update(p.name.encode())
        h.update(hashlib.sha256(p.read_bytes()).digest())
        labels = s.labels.copy()
        i, j = shard.arrays["pairs"].astype(int).T
        free = labels[i, j] == -1
        labels[i[free], j[free]] = labels[j[free], i[free]] = shard.arrays["label"][free]
        bad = (shard.arrays["label"] == 0) & free
        s.meta["searched_infeasible"] = list(s.meta.get("searched_infeasible", [])) + np.stack(
            [i[bad], j[bad]], axis=1).tolist()
        s.meta["mined"] = {"pairs": int(free.sum()), "feasible": int((shard.arrays["label"][free] == 1).sum())}
        samples[k] = dataclasses.replace(s, labels=labels)
    for s in samples:
        s.meta["folder"] = str(base)
    return samples, h.hexdigest()[:16]


def load_samples(data_dir: str | Path) -> tuple[list[SituationSample], str]:
    """(samples in shard-name order, dataset id = sha256 over shard names and bytes, 16 hex digits). Reads a
    generated dataset folder (see :func:`read_dataset_samples`), a mined one (:func:`read_mined_samples`) or a
    folder of sample shards."""
    if is_generated_dataset(data_dir):
        return read_dataset_samples(data_dir)
    if is_mined_dataset(data_dir):
        return read_mined_samples(data_dir)
    h = hashlib.sha256()
    samples = []
    for p in shard_paths(data_dir):
        h.update(p.name.encode())
        h.update(hashlib.sha256(p.read_bytes()).digest())
        samples.append(read_sample(p))
    return samples, h.hexdigest()[:16]


def load_datasets(data_dirs: str | Path | Sequence[str | Path]) -> tuple[list[SituationSample], str]:
    """The samples of one or more folders (each as :func:`load_samples` reads it, in the order given), each
    sample's ``meta["folder"]`` the folder it came from. One folder keeps its own dataset id; several get a hash of
    their ids in order. A situation (content hash, else shard name) in two folders is an error: its labels would
    count twice and could fall in two splits."""
    dirs = [data_dirs] if isinstance(data_dirs, str | Path) else list(data_dirs)
    if not dirs:
        raise CograspError("no dataset folder given")
    samples, ids, seen = [], [], {}
    for d in dirs:
        part, dataset_id = load_samples(d)
        for sample in part:
            key = sample.meta.get("situation_hash") or sample.meta["shard"]
            if key in seen:
                raise CograspError(f"{d}: situation {sample.meta.get('situation', key)} is also in {seen[key]}:"
                                   " a situation may be in one folder only (generate the second with --exclude)")
            seen[key] = str(d)
            sample.meta.setdefault("folder", str(d))  # a mined folder's samples keep their base's
        samples += part
        ids.append(dataset_id)
    if len(ids) == 1:
        return samples, ids[0]
    return samples, hashlib.sha256("+".join(ids).encode()).hexdigest()[:16]


def searched_infeasible(shard) -> list[list[int]]:
    """[i, j] of the shard's infeasible pairs that the planner searched: those the start checks and prefilter let
    through (the mission counts these against its k; ``--sampling after-prefilter``: the second stratum; uniform
    sampling: a reason that is not one of the planner's proofs)."""
    from cograsp.runtime.planning.planner import PROOF_REASONS

    a = shard.arrays
    if shard.meta["sampling"]["mode"] == "after-prefilter":
        keep = (a["label"] == 0) & (a["stratum"] == 1)
    else:
        keep = (a["label"] == 0) & ~np.isin(np.array(shard.reasons(), dtype=object), PROOF_REASONS)
    return a["pairs"][keep].astype(int).tolist()


def proven_infeasible(shard, configs: np.ndarray) -> int:
    """How many of the shard's pairs on different grasp points are labelled infeasible by a proof: the start
    checks or a sound prefilter (``PROOF_REASONS``; the fine prefilter's ``no_corridor`` on a planned pair too),
    not a search that found nothing (``not_proved``, ``nlp_infeasible``, ...). ``configs`` (m, 4): the candidates,
    whose grasp points decide which pairs are pairs at all."""
    from cograsp.runtime.planning.planner import PROOF_REASONS
    from cograsp.runtime.ranking.features import grasp_ids

    a = shard.arrays
    proof_codes = [k for k, name in enumerate(shard.meta["reasons"]) if name in PROOF_REASONS]
    proved = (a["label"] == 0) & np.isin(a["reason"], proof_codes)
    p = a["pairs"][proved].astype(int)
    g = grasp_ids(configs)
    return int(np.count_nonzero(g[p[:, 0]] != g[p[:, 1]]))


def read_dataset_samples(data_dir: str | Path) -> tuple[list[SituationSample], str]:
    """The samples of a generated dataset: each situation rebuilt from the dataset config recorded in
    ``generation.json`` (its content hash must match the shard's), its sample made as the robots make it
    (``cograsp.runtime.ranking.sample.sample_from_situation``), the shard's labels on it (unlabelled pairs -1), the
    dataset index's split in ``meta["split"]``, the searched infeasible pairs in ``meta["searched_infeasible"]``
    (:func:`searched_infeasible`) and the number proved infeasible in ``meta["proven_infeasible"]``
    (:func:`proven_infeasible`). Damaged shards are reported by name and left out."""
    from cograsp.learning.data.folders import dataset_situations, situation_of
    from cograsp.learning.data.index import load_index
    from cograsp.learning.data.shard import read_shard
    from cograsp.learning.data.shard import shard_paths as dataset_shard_paths

    d = Path(data_dir)
    index = load_index(d)
    bad = {b["shard"] for b in index.get("bad_shards", [])}
    split = {row["shard"]: row["split"] for row in index["rows"]}
    on_disk = {p.name for p in dataset_shard_paths(d)}
    missing = sorted(name for name in split if name not in on_disk and name not in bad)
    if missing:
        shown = ", ".join(str(d / "shards" / name) for name in missing[:5])
        raise CograspError(f"{d / 'index.json'} lists {len(missing)} shard(s) that are not on disk: {shown}"
                           f"{' ...' if len(missing) > 5 else ''} (restore them, or rerun `cograsp data generate`"
                           f" on {d} to label them again and rewrite the index)")
    situations = dataset_situations(d)
    h = hashlib.sha256()
    samples = []
    for p in dataset_shard_paths(d):
        if p.name in bad or p.name not in split:
            continue
        h.update(p.name.encode())
        h.update(hashlib.sha256(p.read_bytes()).digest())
        shard = read_shard(p)
        situation = situation_of(situations, shard)
        labels = labels_from_pairs(shard.m, shard.arrays["pairs"], shard.arrays["label"])
        sample = sample_from_situation(situation, labels=labels)
        if sample.configs.shape != shard.arrays["candidates"].shape or not np.allclose(
                sample.configs, shard.arrays["candidates"], atol=1e-9):
            raise CograspError(f"{p.name}: the candidates sampled for its situation are not the labelled ones"
                               " (candidate sampling changed since the dataset was made)")
        sample.meta.update(shard=p.name, split=split[p.name], dataset_index=int(shard.meta["index"]),
                           situation_hash=shard.meta["situation_hash"], situation=shard.meta["situation"],
                           searched_infeasible=searched_infeasible(shard),
                           proven_infeasible=proven_infeasible(shard, sample.configs))
        samples.append(sample)
    if not samples:
        raise CograspError(f"{d}: no intact shards listed in its index.json")
    return samples, h.hexdigest()[:16]
