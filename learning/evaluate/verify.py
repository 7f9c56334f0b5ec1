"""Strict top-k needs a verdict for every ranked pair: the dataset's label where there is one, otherwise B's planner
and C's twin replay, exactly as a label is made (``learning.data.label.label_pair``).

``PlannerVerifier(folder)`` is the ``verify(sample, i, j) -> bool`` of ``learning.evaluate.report.topk_table``: it
rebuilds each situation from the dataset config recorded in ``folder/generation.json`` (its content hash must match
the shard's), keeps one planner per situation (regions in memory, as generation does) and caches verdicts.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from learning.data.audit import dataset_situations, situation_of
from learning.data.label import label_pair, quiet_drake
from learning.data.shard import read_shard
from learning.data.spec import spec_from_json


class PlannerVerifier:
    """Plans (and replays) pairs the labels leave open; ``calls``, ``feasible`` and ``seconds`` say what it did."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        doc = json.loads((self.folder / "generation.json").read_text())
        self.spec = spec_from_json(doc["spec"], self.folder)
        self._situations = None
        self._planners: dict[str, object] = {}
        self._verdicts: dict[tuple[str, int, int], bool] = {}
        self.calls = self.feasible = 0
        self.seconds = 0.0

    def _planner(self, shard_name: str):
        if shard_name not in self._planners:
            from runtime.planning.planner import CooperativePlanner

            quiet_drake()
            if self._situations is None:
                self._situations = dataset_situations(self.folder)
            shard = read_shard(self.folder / "shards" / shard_name)
            situation = situation_of(self._situations, shard)
            self._planners[shard_name] = CooperativePlanner(situation, options=self.spec.planner_options())
        return self._planners[shard_name]

    def __call__(self, sample, i: int, j: int) -> bool:
        shard_name = str(sample.meta["shard"])
        i, j = min(i, j), max(i, j)
        key = (shard_name, i, j)
        if key not in self._verdicts:
            t = time.perf_counter()
            verdict = label_pair(self._planner(shard_name), i, j).feasible
            self.seconds += time.perf_counter() - t
            self.calls += 1
            self.feasible += verdict
            self._verdicts[key] = verdict
        return self._verdicts[key]
