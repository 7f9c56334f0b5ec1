"""Strict top-k needs a verdict for every ranked pair: the dataset's label where there is one, otherwise B's planner
and C's twin replay, exactly as a label is made (``cograsp.learning.data.label.label_pair``).

``PlannerVerifier(folder, ...)`` is the ``verify(sample, i, j) -> bool`` of
``cograsp.learning.evaluate.report.topk_table``: it rebuilds each situation from the dataset config recorded in its
folder's ``generation.json`` (the sample's ``meta["folder"]``, else the first folder; for a mined folder, its base's;
its content hash must match the shard's), keeps one planner per situation (regions in memory, as generation does) and
caches verdicts.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from cograsp.learning.data.folders import dataset_situations, situation_of
from cograsp.learning.data.label import label_pair
from cograsp.learning.data.shard import read_shard
from cograsp.learning.data.spec import spec_from_json
from cograsp.runtime.drake_log import quiet_drake


class PlannerVerifier:
    """Plans (and replays) pairs the labels leave open; ``calls``, ``feasible`` and ``seconds`` say what it did."""

    def __init__(self, *folders: str | Path):
        if not folders:
            raise ValueError("PlannerVerifier needs at least one dataset folder")
        from cograsp.learning.data.folders import base_folder
        from cograsp.learning.train.samples_io import is_mined_dataset

        # a mined folder's situations are its base's (its samples carry the base as their folder)
        self.folders = [base_folder(f) if is_mined_dataset(f) else Path(f) for f in folders]
        self._specs = {str(f): spec_from_json(json.loads((f / "generation.json").read_text())["spec"], f)
                       for f in self.folders}
        self._situations: dict[str, list] = {}
        self._planners: dict[tuple[str, str], object] = {}
        self._verdicts: dict[tuple[str, str, int, int], bool] = {}
        self.calls = self.feasible = 0
        self.seconds = 0.0

    def _planner(self, folder: Path, shard_name: str):
        key = (str(folder), shard_name)
        if key not in self._planners:
            from cograsp.runtime.planning.planner import CooperativePlanner

            quiet_drake()
            if key[0] not in self._situations:
                self._situations[key[0]] = dataset_situations(folder)
            shard = read_shard(folder / "shards" / shard_name)
            situation = situation_of(self._situations[key[0]], shard)
            self._planners[key] = CooperativePlanner(situation, options=self._specs[key[0]].planner_options())
        return self._planners[key]

    def __call__(self, sample, i: int, j: int) -> bool:
        shard_name = str(sample.meta["shard"])
        folder = Path(sample.meta.get("folder", self.folders[0]))
        if str(folder) not in self._specs:
            raise ValueError(f"{shard_name}: its folder {folder} is not one of the verifier's"
                             f" ({', '.join(map(str, self.folders))})")
        i, j = min(i, j), max(i, j)
        key = (str(folder), shard_name, i, j)
        if key not in self._verdicts:
            t = time.perf_counter()
            verdict = label_pair(self._planner(folder, shard_name), i, j).feasible
            self.seconds += time.perf_counter() - t
            self.calls += 1
            self.feasible += verdict
            self._verdicts[key] = verdict
        return self._verdicts[key]
