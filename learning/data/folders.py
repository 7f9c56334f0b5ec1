"""Dataset folders: a generated folder (``generation.json``) or a mined overlay of one (``mined.json``), and the
situations their shards label."""

from __future__ import annotations

import json
from pathlib import Path

from cograsp.learning.data.generate import GENERATION_NAME
from cograsp.learning.data.shard import Shard
from cograsp.learning.data.spec import SpecError, spec_from_json
from cograsp.runtime.scene.datasets import load_dataset
from cograsp.runtime.scene.situation import Situation

MINED_NAME = "mined.json"


def base_folder(mined: str | Path) -> Path:
    """The base dataset folder a mined folder overlays (where it was named relative to it, else its absolute
    path)."""
    d = Path(mined)
    doc = json.loads((d / MINED_NAME).read_text())
    for cand in ((d / doc["base"]).resolve(), Path(doc.get("base_abs", ""))):
        if (cand / GENERATION_NAME).is_file():
            return cand
    raise SpecError(f"{d}: its base folder {doc['base']} (or {doc.get('base_abs')}) is not a dataset folder")


def generation_folder(folder: str | Path) -> Path:
    """The folder whose ``generation.json`` describes ``folder``'s situations and label settings: the folder
    itself, or a mined folder's base."""
    folder = Path(folder)
    if (folder / MINED_NAME).is_file():
        folder = base_folder(folder)
    if not (folder / GENERATION_NAME).is_file():
        raise SpecError(f"{folder}: neither {GENERATION_NAME} nor {MINED_NAME} (not a dataset folder made by"
                        " `cograsp data generate` or `cograsp data mine`)")
    return folder


def dataset_situations(folder: Path) -> list[Situation]:
    """Every situation of the dataset config named in ``folder/generation.json`` (a mined folder: its base's), in
    the dataset's order."""
    folder = generation_folder(folder)
    doc = json.loads((folder / GENERATION_NAME).read_text())
    return list(load_dataset(spec_from_json(doc["spec"], folder).dataset).situations())


def situation_of(situations: list[Situation], shard: Shard) -> Situation:
    """A shard's situation among the dataset's; its content hash must match the shard's."""
    k = int(shard.meta["index"])
    if k >= len(situations) or situations[k].content_hash() != shard.meta["situation_hash"]:
        raise SpecError(f"{shard.path.name}: situation {k} of the dataset config is not the one labelled (hash"
                        f" {shard.meta['situation_hash']}): the config changed since")
    return situations[k]
