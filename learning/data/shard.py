"""One shard per situation: a compressed ``.npz`` written atomically, checked by a digest when read.

Arrays (m candidates, n labelled pairs in plan order, or sorted by (i, j) in a fast-judge shard, see
``Shard.plan_order``; F feasible-or-replayed trajectories' segments in all):

- ``candidates`` (m, 4) G = (x_r, y_r, x_g, y_g) [m] at the start pose; ``grasp_index``, ``sample_index`` (m,)
- ``raster`` (ny, nx) bool occupancy (row 0 = lowest y), ``raster_origin`` (2,) [m] (resolution in the metadata)
- ``pairs`` (n, 2) candidate rows (i < j); every other unordered pair is unlabelled. A complete shard (every pair
  labelled) has n = m (m - 1) / 2 and ``meta["sampling"]["pairs_unlabelled"] == 0``
- ``stratum`` (n,) int8 index into ``meta["sampling"]["strata"]``: the part of the pairs the label was drawn from
- ``label`` (n,) int8: 1 feasible (planner + dense re-check + clean twin replay), 0 infeasible
- ``reason`` (n,) int8 index into ``meta["reasons"]`` (-1 when feasible); ``attempts`` (n,) NLP attempts
- ``traj_offsets`` (n + 1,) and ``traj_control`` (F, 4, 7): the chain the planner returned for pair k is
  ``traj_control[traj_offsets[k]:traj_offsets[k + 1]]`` (empty when none), ``traj_h`` (n,) segment duration [s]
- ``replay_time`` (n,) [s] time of the twin's first report (NaN when clean or not replayed)
- ``timings`` (n, len(meta["timing_names"])) [s] per stage (wall clock: differs between runs); float32, float16
  in a fast-judge shard
- ``meta``: JSON (situation, config hash, planner version, sampling, ``run``: what differs between runs)
- ``digest``: sha256 of everything above; a shard whose digest does not match is reported, never read as data.

``labels_digest`` covers only what a rerun on the same seed must reproduce: everything but ``timings`` and
``meta["run"]``.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
import zlib
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cograsp.learning.data.spec import SHARD_FORMAT
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.errors import CograspError
from cograsp.runtime.planning.bezier import Chain

ARRAYS = ("candidates", "grasp_index", "sample_index", "raster", "raster_origin", "pairs", "stratum", "label", "reason",
          "attempts", "traj_offsets", "traj_control", "traj_h", "replay_time", "timings")
RUN_DEPENDENT = ("timings",)
SUFFIX = ".npz"


class ShardError(CograspError):
    """A shard that cannot be used: unreadable, truncated, corrupted or of another format; names the file."""

    def __init__(self, path: str | Path, why: str):
        self.path = Path(path)
        self.why = why
        super().__init__(f"{self.path}: {why}")


class Shard(NamedTuple):
    """A verified shard: ``meta`` (dict) and ``arrays`` (name -> array, see the module docstring)."""

    meta: dict
    arrays: dict[str, np.ndarray]
    path: Path | None = None

    @property
    def m(self) -> int:
        return int(self.meta["m"])

    @property
    def n_labelled(self) -> int:
        return len(self.arrays["label"])

    @property
    def n_feasible(self) -> int:
        return int(np.count_nonzero(self.arrays["label"] == 1))

    def reasons(self) -> list[str]:
        """Reason of every labelled pair ("" when feasible)."""
        names = self.meta["reasons"]
        return ["" if r < 0 else names[r] for r in self.arrays["reason"]]

    def label_matrix(self) -> np.ndarray:
        """(m, m) int8: 1 feasible, 0 infeasible, -1 unlabelled (and the diagonal); symmetric."""
        out = np.full((self.m, self.m), -1, dtype=np.int8)
        i, j = self.arrays["pairs"].T
        out[i, j] = out[j, i] = self.arrays["label"]
        return out

    def chain(self, k: int) -> Chain | None:
        """The trajectory the planner returned for labelled pair ``k``, or None."""
        a, b = self.arrays["traj_offsets"][k], self.arrays["traj_offsets"][k + 1]
        if b <= a:
            return None
        return Chain(self.arrays["traj_control"][a:b].copy(), float(self.arrays["traj_h"][k]))

    @property
    def labels_digest(self) -> str:
        return labels_digest(self.meta, self.arrays)

    def plan_order(self) -> np.ndarray:
        """(n,) row numbers in the order the labeller planned the pairs: the situation's seeded pair order
        (``cograsp.learning.data.spec.pair_sample``). The planner borrows from pairs planned before, so re-planning a
        pair as it was labelled means planning the pairs before it in this order first."""
        from cograsp.learning.data.spec import pair_sample

        m = self.m
        order = pair_sample(m, None, int(self.meta["settings"]["seed"]), self.meta["situation_hash"])
        i, j = order[:, 0].astype(np.int64), order[:, 1].astype(np.int64)
        rank = np.empty(len(order), dtype=np.int64)
        rank[i * m - i * (i + 1) // 2 + (j - i - 1)] = np.arange(len(order))
        pi, pj = self.arrays["pairs"][:, 0].astype(np.int64), self.arrays["pairs"][:, 1].astype(np.int64)
        return np.argsort(rank[pi * m - pi * (pi + 1) // 2 + (pj - pi - 1)], kind="stable")


def _hash_arrays(h, arrays: dict[str, np.ndarray], names) -> None:
    for name in names:
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())


def labels_digest(meta: dict, arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    fixed = {k: v for k, v in meta.items() if k != "run"}
    h.update(json.dumps(fixed, sort_keys=True).encode())
    _hash_arrays(h, arrays, [n for n in ARRAYS if n not in RUN_DEPENDENT])
    return h.hexdigest()


def _file_digest(meta_bytes: bytes, arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256(meta_bytes)
    _hash_arrays(h, arrays, ARRAYS)
    return h.hexdigest()


def shard_name(index: int, situation_hash: str) -> str:
    """``s00042-<situation hash>.npz``: the situation's place in the dataset order and its content hash."""
    return f"s{index:05d}-{situation_hash}{SUFFIX}"


def encode_shard(meta: dict, arrays: dict[str, np.ndarray]) -> bytes:
    missing = [n for n in ARRAYS if n not in arrays]
    if missing:
        raise ValueError(f"shard arrays missing: {', '.join(missing)}")
    meta = dict(meta, format=SHARD_FORMAT, labels_digest=labels_digest(meta, arrays))
    meta_bytes = json.dumps(meta, sort_keys=True).encode()
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.frombuffer(meta_bytes, dtype=np.uint8),
                        digest=np.frombuffer(_file_digest(meta_bytes, arrays).encode(), dtype=np.uint8),
                        **{n: arrays[n] for n in ARRAYS})
    return buf.getvalue()


def write_shard(path: str | Path, meta: dict, arrays: dict[str, np.ndarray]) -> Path:
    """Write atomically (temporary file, fsync, rename): a killed writer leaves the old state or the new one."""
    return atomic_write_bytes(path, encode_shard(meta, arrays))


def read_shard(path: str | Path) -> Shard:
    """Read and verify a shard; raises :class:`ShardError` naming the file if it is not intact."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            keys = set(z.files)
            missing = [n for n in ("meta", "digest", *ARRAYS) if n not in keys]
            if missing:
                raise ShardError(path, f"not a complete shard: missing {', '.join(missing)}")
            meta_bytes = z["meta"].tobytes()
            digest = z["digest"].tobytes().decode("ascii", "replace")
            arrays = {n: z[n] for n in ARRAYS}
    except ShardError:
        raise
    except FileNotFoundError:
        raise ShardError(path, "no such shard") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, OSError, KeyError) as exc:
        raise ShardError(path, f"unreadable (truncated or corrupted): {type(exc).__name__}: {exc}") from None
    if _file_digest(meta_bytes, arrays) != digest:
        raise ShardError(path, "corrupted: the digest does not match the content")
    try:
        meta = json.loads(meta_bytes)
    except ValueError as exc:
        raise ShardError(path, f"corrupted metadata: {exc}") from None
    if meta.get("format") != SHARD_FORMAT:
        raise ShardError(path, f"shard format {meta.get('format')!r}, this version reads {SHARD_FORMAT}")
    return Shard(meta, arrays, path)


def shard_paths(folder: str | Path) -> list[Path]:
    """Every shard file of a dataset folder (``shards/*.npz``), sorted by name."""
    return sorted((Path(folder) / "shards").glob(f"s*{SUFFIX}"))
