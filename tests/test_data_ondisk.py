"""A dataset's on-disk state is checked before training reads it: a damaged index or a shard that went missing is
an error naming the file, not a traceback or a silent "no feasible pair"."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from cograsp.learning.data.index import INDEX_NAME, load_index
from cograsp.learning.data.spec import SpecError
from cograsp.learning.train.samples_io import load_samples
from cograsp.runtime.errors import CograspError


def _dataset(tmp_path: Path, rows: list[dict]) -> Path:
    """A generated dataset folder as far as its index: generation.json, shards/ and index.json."""
    d = tmp_path / "data"
    (d / "shards").mkdir(parents=True)
    (d / "generation.json").write_text("{}\n")
    doc = {"split_mode": "train-val-test", "seed": 0, "situations": len(rows), "bad_shards": [], "rows": rows}
    (d / INDEX_NAME).write_text(json.dumps(doc, indent=1) + "\n")
    return d


def test_a_truncated_index_is_an_error_naming_it(tmp_path):
    d = _dataset(tmp_path, [{"shard": "s000000.npz", "split": "train"}])
    text = (d / INDEX_NAME).read_text()
    (d / INDEX_NAME).write_text(text[: len(text) // 2])
    with pytest.raises(SpecError, match=re.escape(f"{d / INDEX_NAME}: damaged dataset index, not JSON")):
        load_index(d)
    with pytest.raises(SpecError, match="rerun `cograsp data generate"):
        load_samples(d)


@pytest.mark.parametrize("doc", [[1, 2], {"rows": "all"}, {"rows": [{"shard": 3}]}])
def test_json_that_is_no_index_is_an_error_naming_it(tmp_path, doc):
    d = _dataset(tmp_path, [])
    (d / INDEX_NAME).write_text(json.dumps(doc))
    with pytest.raises(SpecError, match=re.escape(f"{d / INDEX_NAME}: not a dataset index")):
        load_index(d)


def test_a_missing_shard_is_named(tmp_path):
    d = _dataset(tmp_path, [{"shard": "s000000.npz", "split": "train"}, {"shard": "s000001.npz", "split": "val"}])
    shards = d / "shards"
    message = (f"{d / INDEX_NAME} lists 2 shard(s) that are not on disk: {shards / 's000000.npz'}, "
               f"{shards / 's000001.npz'}")
    with pytest.raises(CograspError, match=re.escape(message)):
        load_samples(d)
