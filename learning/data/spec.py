"""What one generation run labels: the dataset config, the situations and pairs it samples, the planner settings.

Everything that can change a label is in :class:`GenerationSpec` and in its ``config_hash``; a rerun into the same
folder must have the same hash (finished shards are skipped, never mixed with labels made another way). Runs over
different situation ranges may fill one folder (that is how a cluster job is cut into pieces).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from runtime.config.datasets import DatasetConfig, load_dataset
from runtime.errors import CograspError
from runtime.planning.planner import PLANNER_VERSION, PlannerOptions
from runtime.scene.situation import Situation

SHARD_FORMAT = 1
SPLIT_MODES = ("train-val-test", "novel")
SPLIT_FRACTIONS = (0.7, 0.2, 0.1)
NO_LIMIT = 1e9  # [s] a wall-clock budget that never runs out


class SpecError(CograspError, ValueError):
    """Bad generation settings (a situation range out of bounds, a rerun with other settings, ...)."""


class GenerationSpec(NamedTuple):
    """Attributes:
        dataset: path of the dataset config (YAML).
        seed: seeds the situation subset, the pair sample and plan order of every situation, and the split.
        max_pairs: label at most this many unordered pairs per situation (seeded sample), None for all.
        situations: (start, stop) slice of the dataset's situation order, None for all.
        max_situations: then keep a seeded subset of at most this many, None for all.
        pair_time_limit, regions_time_limit, nlp_time_limit: [s] wall-clock budgets of the planner, None for none
            (the default): labels then depend only on the planner's count caps (regions grown per pair, NLP
            attempts and iterations), not on how loaded the machine is, so a rerun reproduces them exactly.
        split: ``train-val-test`` (70/20/10 by situation) or ``novel`` (every situation in the novel-object set).
    """

    dataset: str
    seed: int = 0
    max_pairs: int | None = None
    situations: tuple[int, int] | None = None
    max_situations: int | None = None
    pair_time_limit: float | None = None
    regions_time_limit: float | None = None
    nlp_time_limit: float | None = None
    split: str = "train-val-test"

    def label_settings(self) -> dict:
        """The settings that decide a situation's labels: what the config hash covers. Not the situation subset
        (runs over different ranges may fill one folder) nor the split (made when the index is written)."""
        d = {k: getattr(self, k) for k in ("seed", "max_pairs", "pair_time_limit", "regions_time_limit",
                                           "nlp_time_limit")}
        d["planner_version"] = PLANNER_VERSION
        d["shard_format"] = SHARD_FORMAT
        return d

    def config(self) -> DatasetConfig:
        return load_dataset(self.dataset)

    def planner_options(self, factor: float = 1.0) -> PlannerOptions:
        """The planner's options: regions in memory per situation (no shared disk cache), these budgets times
        ``factor``."""
        base = PlannerOptions()

        def limit(v):
            return NO_LIMIT if v is None else factor * v

        return base._replace(use_cache=False, pair_time_limit=limit(self.pair_time_limit),
                             regions_time_limit=limit(self.regions_time_limit),
                             nlp=base.nlp._replace(time_limit=limit(self.nlp_time_limit)))


def config_hash(spec: GenerationSpec, cfg: DatasetConfig) -> str:
    """A hash of the label settings and of every situation of the dataset (geometry, start, goal)."""
    payload = {"settings": spec.label_settings(), "dataset": cfg.name,
               "situations": [s.content_hash() for s in cfg.situations()]}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def parse_range(text: str, n: int) -> tuple[int, int]:
    """``a:b`` (either side may be empty) as a (start, stop) of ``range(n)``; an error that shows the valid range."""
    parts = text.split(":")
    if len(parts) != 2:
        raise SpecError(f"--situations {text!r}: expected START:STOP (e.g. 0:10; the dataset has {n}, 0..{n - 1})")
    try:
        a = int(parts[0]) if parts[0] else 0
        b = int(parts[1]) if parts[1] else n
    except ValueError:
        raise SpecError(f"--situations {text!r}: START and STOP must be integers (0..{n})") from None
    if not (0 <= a < b <= n):
        raise SpecError(f"--situations {text!r}: needs 0 <= START < STOP <= {n} (the dataset has {n} situations)")
    return a, b


def selected_indices(spec: GenerationSpec, n: int) -> list[int]:
    """Indices into the dataset's situation order that this run labels, ascending."""
    a, b = spec.situations if spec.situations else (0, n)
    if not (0 <= a < b <= n):
        raise SpecError(f"situations {a}:{b} out of range (the dataset has {n} situations)")
    idx = list(range(a, b))
    if spec.max_situations is not None and spec.max_situations < len(idx):
        rng = np.random.default_rng([spec.seed, 1])
        idx = sorted(int(k) for k in rng.choice(idx, spec.max_situations, replace=False))
    return idx


def selected_situations(spec: GenerationSpec, cfg: DatasetConfig) -> list[tuple[int, Situation]]:
    idx = set(selected_indices(spec, len(cfg)))
    return [(k, s) for k, s in enumerate(cfg.situations()) if k in idx]


def pair_sample(m: int, max_pairs: int | None, seed: int, situation_hash: str) -> np.ndarray:
    """(n, 2) unordered pairs (i < j) of ``m`` candidates to label, in plan order: a seeded permutation of all
    m (m - 1) / 2 pairs, cut to ``max_pairs``. Seeded by the situation's content hash too, so a situation gets the
    same sample whatever else is generated with it."""
    i, j = np.triu_indices(m, k=1)
    rng = np.random.default_rng([seed, int(situation_hash, 16) % (2**63)])
    order = rng.permutation(len(i))
    if max_pairs is not None:
        order = order[:max_pairs]
    return np.stack([i[order], j[order]], axis=1).astype(np.int32)


def split_counts(n: int) -> tuple[int, int, int]:
    """(train, val, test) situations for 70/20/10 of ``n``, rounded so they add up to ``n``."""
    n_train = int(math.floor(SPLIT_FRACTIONS[0] * n + 0.5))
    n_val = int(math.floor(SPLIT_FRACTIONS[1] * n + 0.5))
    n_val = min(n_val, n - n_train)
    return n_train, n_val, n - n_train - n_val


def spec_from_json(data: dict) -> GenerationSpec:
    d = dict(data)
    if d.get("situations") is not None:
        d["situations"] = tuple(d["situations"])
    return GenerationSpec(**{k: d[k] for k in GenerationSpec._fields if k in d})


def spec_to_json(spec: GenerationSpec) -> dict:
    d = spec._asdict()
    d["dataset"] = str(Path(spec.dataset).resolve())
    d["situations"] = list(spec.situations) if spec.situations else None
    return d
