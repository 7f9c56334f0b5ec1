"""What one generation run labels: the dataset config, the situations and pairs it samples, the planner settings.

Everything that can change a label is in :class:`GenerationSpec` and in its ``config_hash``; a rerun into the same
folder must have the same hash (finished shards are skipped, never mixed with labels made another way). Runs over
different situation ranges may fill one folder (that is how a cluster job is cut into pieces).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cograsp.runtime.errors import CograspError
from cograsp.runtime.planning.planner import PLANNER_VERSION, PlannerOptions
from cograsp.runtime.scene.datasets import DatasetConfig, load_dataset

#: how a label's twin replay is run (learning/data/label.py: carry height, re-timing); bump when verdicts can change
REPLAY_VERSION = ("replay-5: carried at the mission's lift (8 cm), slowed to 0.9 of the base speed limit;"
                  " the arms follow the planner's numpy IK from its arm-check start posture (PyBullet's IK where"
                  " that misses); foam-board object (30 kg/m^3), contacts confirmed by a closest-point query")
from cograsp.runtime.scene.situation import Situation

SHARD_FORMAT = 2
SPLIT_MODES = ("train-val-test", "novel")
SAMPLING_MODES = ("uniform", "after-prefilter")
#: ``full``: the planner with regions and the NLP, then the twin's replay (what the mission and the audits trust);
#: ``fast``: the start checks, the prefilters, the direct routes and the arm check, no regions, NLP or replay (a
#: pair it cannot verify is labelled ``not_proved``)
JUDGES = ("fast", "full")
SPLIT_FRACTIONS = (0.7, 0.2, 0.1)
NO_LIMIT = 1e9  # [s] a wall-clock budget that never runs out
PROJECT_DATASETS = Path(__file__).resolve().parents[2] / "configs" / "datasets"


class SpecError(CograspError, ValueError):
    """Bad generation settings (a situation range out of bounds, a rerun with other settings, ...)."""


class GenerationSpec(NamedTuple):
    """Attributes:
        dataset: path of the dataset config (YAML).
        seed: seeds the situation subset, the pair sample and plan order of every situation, and the split.
        max_pairs: plan at most this many unordered pairs per situation (seeded sample), None for all.
        sampling: ``uniform``: the pairs planned are a seeded sample of all pairs, the rest unlabelled.
            ``after-prefilter``: every pair gets the start checks and the prefilter (sound, milliseconds); those
            they prove infeasible are labelled so, and the pairs planned are a seeded sample of the others.
        situations: (start, stop) slice of the dataset's situation order, None for all.
        max_situations: then keep a seeded subset of at most this many, None for all.
        pair_time_limit, regions_time_limit, nlp_time_limit: [s] wall-clock budgets of the planner, None for none
            (the default): labels then depend only on the planner's count caps (regions grown per pair, NLP
            attempts and iterations), not on how loaded the machine is, so a rerun reproduces them exactly.
        split: ``train-val-test`` (70/20/10 by situation) or ``novel`` (every situation in the novel-object set).
        exclude: dataset folders whose situations (matched by content hash) this run leaves out, before the
            seeded subset is drawn: a second folder then holds none of the first one's situations.
        judge: ``full`` or ``fast`` (see ``JUDGES``).
    """

    dataset: str
    seed: int = 0
    max_pairs: int | None = None
    sampling: str = "uniform"
    situations: tuple[int, int] | None = None
    max_situations: int | None = None
    pair_time_limit: float | None = None
    regions_time_limit: float | None = None
    nlp_time_limit: float | None = None
    split: str = "train-val-test"
    exclude: tuple[str, ...] = ()
    judge: str = "full"

    def label_settings(self) -> dict:
        """The settings that decide a situation's labels: what the config hash covers. Not the situation subset
        (runs over different ranges may fill one folder) nor the split (made when the index is written)."""
        if self.judge not in JUDGES:
            raise SpecError(f"judge {self.judge!r}: expected one of {', '.join(JUDGES)}")
        d = {k: getattr(self, k) for k in ("seed", "max_pairs", "sampling", "pair_time_limit", "regions_time_limit",
                                           "nlp_time_limit", "judge")}
        d["planner_version"] = PLANNER_VERSION
        if self.judge == "full":  # the fast judge never replays: the twin's version does not decide its labels
            d["replay_version"] = REPLAY_VERSION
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

        return base._replace(use_cache=False, regions=self.judge == "full", pair_time_limit=limit(self.pair_time_limit),
                             regions_time_limit=limit(self.regions_time_limit),
                             nlp=base.nlp._replace(time_limit=limit(self.nlp_time_limit)))


def config_hash(spec: GenerationSpec, cfg: DatasetConfig, situations: list[Situation] | None = None) -> str:
    """A hash of the label settings and of every situation of the dataset (geometry, start, goal); pass
    ``situations`` (all of them, in order) when you have them (building them costs ~40 ms each)."""
    situations = list(cfg.situations()) if situations is None else situations
    payload = {"settings": spec.label_settings(), "dataset": cfg.name,
               "situations": [s.content_hash() for s in situations]}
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


def selected_indices(spec: GenerationSpec, n: int, excluded: frozenset[int] = frozenset()) -> list[int]:
    """Indices into the dataset's situation order that this run labels, ascending; ``excluded`` indices are left
    out before the seeded subset is drawn."""
    a, b = spec.situations if spec.situations else (0, n)
    if not (0 <= a < b <= n):
        raise SpecError(f"situations {a}:{b} out of range (the dataset has {n} situations)")
    idx = [k for k in range(a, b) if k not in excluded]
    if spec.max_situations is not None and spec.max_situations < len(idx):
        rng = np.random.default_rng([spec.seed, 1])
        idx = sorted(int(k) for k in rng.choice(idx, spec.max_situations, replace=False))
    return idx


def selected_situations(spec: GenerationSpec, situations: list[Situation]) -> list[tuple[int, Situation]]:
    """(index, situation) of the selected ones among all of the dataset's ``situations``."""
    hashes = excluded_hashes(spec.exclude)
    excluded = frozenset(k for k, s in enumerate(situations) if hashes and s.content_hash() in hashes)
    return [(k, situations[k]) for k in selected_indices(spec, len(situations), excluded)]


def excluded_hashes(folders: tuple[str, ...]) -> frozenset[str]:
    """Content hashes of the situations labelled in each dataset folder (from its ``index.json``)."""
    hashes: set[str] = set()
    for folder in folders:
        path = Path(folder) / "index.json"
        if not path.is_file():
            raise SpecError(f"exclude {folder}: not a generated dataset folder (no index.json)")
        hashes.update(row["situation_hash"] for row in json.loads(path.read_text())["rows"])
    return frozenset(hashes)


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


def spec_from_json(data: dict, base: str | Path | None = None) -> GenerationSpec:
    """The spec stored in ``generation.json``; a relative ``dataset`` path is relative to ``base`` (the folder)."""
    d = dict(data)
    if d.get("situations") is not None:
        d["situations"] = tuple(d["situations"])
    if d.get("exclude") is not None:
        d["exclude"] = tuple(d["exclude"])
    if base is not None and d.get("dataset") and not Path(d["dataset"]).is_absolute():
        near = (Path(base) / d["dataset"]).resolve()
        # a folder copied away from its configs still finds them where it was made; one made from another checkout
        # (a worktree since removed) finds the config of that name in this project (the situations' content
        # hashes, checked against every shard, say whether it is the same)
        here = PROJECT_DATASETS / Path(d["dataset"]).name
        found = [p for p in (near, Path(d.get("dataset_abs") or near), here) if p.is_file()]
        d["dataset"] = str(found[0] if found else near)
    return GenerationSpec(**{k: d[k] for k in GenerationSpec._fields if k in d})


def spec_to_json(spec: GenerationSpec, base: str | Path) -> dict:
    """The spec for ``generation.json`` in folder ``base``: the dataset path relative to it (the folder and the
    configs may move together, e.g. in the repository) and, as a fallback, absolute."""
    d = spec._asdict()
    d["dataset"] = os.path.relpath(Path(spec.dataset).resolve(), Path(base).resolve())
    d["dataset_abs"] = str(Path(spec.dataset).resolve())
    d["situations"] = list(spec.situations) if spec.situations else None
    return d
