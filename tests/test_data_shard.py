"""Dataset shards, index and sampling without the planner: a shard reads back exactly; a truncated, bit-flipped or
foreign file is reported by name and never read as data; splits are 70/20/10 by situation and stable; the pair
sample is seeded, unordered and independent of other situations; bad settings give clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cograsp.learning.data.index import assign_splits, build_index
from cograsp.learning.data.shard import ShardError, read_shard, shard_name, shard_paths, write_shard
from cograsp.learning.data.spec import (
    GenerationSpec,
    SpecError,
    pair_sample,
    parse_range,
    selected_indices,
    selected_situations,
    split_counts,
)

ROOT = Path(__file__).resolve().parents[1]


def _shard_content(index: int, m: int = 6, rng=None):
    """A small shard as label_situation writes one: 3 labelled pairs, one of them feasible with a 2-segment chain."""
    rng = rng or np.random.default_rng(index)
    pairs = pair_sample(m, 3, 0, f"{index:016x}")
    label = np.array([1, 0, 0], dtype=np.int8)
    meta = {"dataset": "unit", "index": index, "situation": f"lab/lab_bar/table_1/yaw{index}",
            "situation_hash": f"{index:016x}", "scene": "lab", "object": "lab_bar", "table": "table_1",
            "start": [1.5, 1.2, 0.1 * index], "goal": [6.5, 1.2], "goal_yaw": None, "goal_room": "room_a",
            "config_hash": "c0ffee", "planner_version": "test", "m": m, "reasons": ["no_corridor", "nlp_infeasible"],
            "timing_names": ["total"],
            "sampling": {"pairs_total": m * (m - 1) // 2, "pairs_labelled": 3, "pairs_planned": 3,
                         "strata": [{"name": "all pairs", "total": m * (m - 1) // 2, "labelled": 3}]},
            "settings": {}, "run": {"seconds": 1.0, "host": "here", "details": ["", "", ""]}}
    arrays = {"candidates": rng.normal(size=(m, 4)), "grasp_index": np.arange(m, dtype=np.int16),
              "sample_index": np.zeros(m, dtype=np.int16), "raster": rng.random((20, 30)) < 0.2,
              "raster_origin": np.zeros(2), "pairs": pairs, "stratum": np.zeros(3, dtype=np.int8), "label": label,
              "reason": np.array([-1, 0, 1], dtype=np.int8), "attempts": np.array([1, 0, 3], dtype=np.int8),
              "traj_offsets": np.array([0, 2, 2, 2], dtype=np.int32), "traj_control": rng.normal(size=(2, 4, 7)),
              "traj_h": np.array([1.0, np.nan, np.nan]), "replay_time": np.full(3, np.nan),
              "timings": rng.random((3, 1)).astype(np.float32)}
    return meta, arrays


def test_a_shard_reads_back_exactly(tmp_path: Path):
    meta, arrays = _shard_content(3)
    path = write_shard(tmp_path / "shards" / shard_name(3, meta["situation_hash"]), meta, arrays)
    assert path.name == "s00003-0000000000000003.npz"
    assert not list(path.parent.glob(".*.tmp")), "the temporary file was renamed"
    shard = read_shard(path)
    for name, a in arrays.items():
        np.testing.assert_array_equal(shard.arrays[name], a)
    assert shard.meta["situation"] == meta["situation"] and shard.m == 6
    assert shard.reasons() == ["", "no_corridor", "nlp_infeasible"]
    M = shard.label_matrix()
    assert (M == M.T).all() and (np.diag(M) == -1).all()
    assert np.count_nonzero(M >= 0) == 2 * 3 and np.count_nonzero(M == 1) == 2
    chain = shard.chain(0)
    np.testing.assert_array_equal(chain.control_points, arrays["traj_control"]) and chain.h == 1.0
    assert shard.chain(1) is None


def test_labels_digest_ignores_timings_only(tmp_path: Path):
    meta, arrays = _shard_content(1)
    a = read_shard(write_shard(tmp_path / "a.npz", meta, arrays))
    other = dict(arrays, timings=arrays["timings"] * 2)
    b = read_shard(write_shard(tmp_path / "b.npz", dict(meta, run={"seconds": 9.0}), other))
    assert a.labels_digest == b.labels_digest
    flipped = dict(arrays, label=np.array([0, 0, 0], dtype=np.int8))
    c = read_shard(write_shard(tmp_path / "c.npz", meta, flipped))
    assert c.labels_digest != a.labels_digest


@pytest.mark.parametrize("damage", ["truncate", "flip", "foreign", "empty"])
def test_a_damaged_shard_is_reported_by_name(tmp_path: Path, damage: str):
    meta, arrays = _shard_content(2)
    path = write_shard(tmp_path / "shards" / shard_name(2, meta["situation_hash"]), meta, arrays)
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "flip":  # one byte inside the compressed members: zip CRC or the digest catches it
        b = bytearray(data)
        b[len(b) // 3] ^= 0x55
        path.write_bytes(bytes(b))
    elif damage == "foreign":
        np.savez(path, label=np.ones(3))
    else:
        path.write_bytes(b"")
    with pytest.raises(ShardError) as exc:
        read_shard(path)
    assert exc.value.path == path and path.name in str(exc.value)
    # the index lists it as bad and keeps it out of the rows
    good_meta, good_arrays = _shard_content(5)
    write_shard(tmp_path / "shards" / shard_name(5, good_meta["situation_hash"]), good_meta, good_arrays)
    index = build_index(tmp_path, "train-val-test", 0)
    assert [r["index"] for r in index.rows] == [5]
    assert [e.path.name for e in index.bad] == [path.name]
    doc = json.loads(index.path.read_text())
    assert doc["bad_shards"][0]["shard"] == path.name and doc["situations"] == 1


def test_a_rewritten_digest_does_not_hide_changed_data(tmp_path: Path):
    """Data changed and re-zipped with valid CRCs (but the old digest) is still caught."""
    import zipfile

    meta, arrays = _shard_content(4)
    path = write_shard(tmp_path / "x.npz", meta, arrays)
    with np.load(path) as z:
        members = {k: z[k] for k in z.files}
    members["label"] = np.ones(3, dtype=np.int8)
    np.savez_compressed(path, **members)
    assert zipfile.is_zipfile(path)
    with pytest.raises(ShardError, match="digest does not match"):
        read_shard(path)


def test_splits_are_70_20_10_by_situation_and_independent_of_order():
    assert split_counts(576) == (403, 115, 58)
    assert split_counts(10) == (7, 2, 1) and sum(split_counts(7)) == 7
    rows = [{"situation_hash": f"{k * 7919:016x}", "index": k} for k in range(50)]
    assign_splits(rows, "train-val-test", 0)
    got = {r["index"]: r["split"] for r in rows}
    assert [list(got.values()).count(s) for s in ("train", "val", "test")] == [35, 10, 5]
    shuffled = [dict(r) for r in reversed(rows)]
    assign_splits(shuffled, "train-val-test", 0)
    assert {r["index"]: r["split"] for r in shuffled} == got
    assign_splits(shuffled, "train-val-test", 1)
    assert {r["index"]: r["split"] for r in shuffled} != got
    assign_splits(rows, "novel", 0)
    assert {r["split"] for r in rows} == {"novel"}
    with pytest.raises(SpecError, match="allowed: train-val-test, novel"):
        assign_splits(rows, "random", 0)


def test_pair_sample_is_seeded_unordered_and_per_situation():
    a = pair_sample(40, 50, 0, "00000000000000aa")
    assert a.shape == (50, 2) and (a[:, 0] < a[:, 1]).all()
    assert len({tuple(p) for p in a}) == 50
    np.testing.assert_array_equal(a, pair_sample(40, 50, 0, "00000000000000aa"))
    assert not np.array_equal(a, pair_sample(40, 50, 1, "00000000000000aa"))
    assert not np.array_equal(a, pair_sample(40, 50, 0, "00000000000000ab"))
    everything = pair_sample(40, None, 0, "00000000000000aa")
    assert len(everything) == 40 * 39 // 2
    np.testing.assert_array_equal(everything[:50], a)  # a bigger budget extends the same order


def test_situation_selection_and_errors():
    spec = GenerationSpec(str(ROOT / "configs/datasets/lab.yaml"), seed=0)
    assert selected_indices(spec, 96) == list(range(96))
    assert selected_indices(spec._replace(situations=(10, 20)), 96) == list(range(10, 20))
    sub = selected_indices(spec._replace(situations=(10, 60), max_situations=5), 96)
    assert len(sub) == 5 and sub == sorted(sub) and all(10 <= k < 60 for k in sub)
    assert parse_range("5:", 96) == (5, 96) and parse_range(":3", 96) == (0, 3)
    with pytest.raises(SpecError, match=r"0 <= START < STOP <= 96"):
        parse_range("90:100", 96)
    with pytest.raises(SpecError, match="expected START:STOP"):
        parse_range("7", 96)


def test_exclude_leaves_out_another_folders_situations_before_the_subset(tmp_path: Path):
    from cograsp.runtime.scene.datasets import load_dataset

    spec = GenerationSpec(str(ROOT / "configs/datasets/lab.yaml"), seed=0, situations=(0, 12))
    situations = list(load_dataset(spec.dataset).situations())
    first = tmp_path / "first"
    first.mkdir()
    taken = [3, 4, 7]
    (first / "index.json").write_text(json.dumps(
        {"rows": [{"situation_hash": situations[k].content_hash()} for k in taken]}))
    rest = [k for k, _ in selected_situations(spec._replace(exclude=(str(first),)), situations)]
    assert rest == [k for k in range(12) if k not in taken]
    sub = [k for k, _ in selected_situations(spec._replace(exclude=(str(first),), max_situations=4), situations)]
    assert len(sub) == 4 and not set(sub) & set(taken) and set(sub) <= set(rest)
    with pytest.raises(SpecError, match=r"exclude .*nowhere: not a generated dataset folder \(no index.json\)"):
        selected_situations(spec._replace(exclude=(str(tmp_path / "nowhere"),)), situations)


def test_shard_paths_ignore_temporary_files(tmp_path: Path):
    meta, arrays = _shard_content(0)
    write_shard(tmp_path / "shards" / shard_name(0, meta["situation_hash"]), meta, arrays)
    (tmp_path / "shards" / ".s00001-x.npz.abc.tmp").write_bytes(b"half")
    assert [p.name for p in shard_paths(tmp_path)] == [shard_name(0, meta["situation_hash"])]


def test_a_folder_made_from_a_removed_checkout_finds_its_dataset_config_by_name(tmp_path: Path):
    from cograsp.learning.data.spec import PROJECT_DATASETS, spec_from_json

    folder = tmp_path / "data" / "made_elsewhere"
    folder.mkdir(parents=True)
    stored = {"dataset": "../../../gone-worktree/configs/datasets/training.yaml",
              "dataset_abs": "/nonexistent/gone-worktree/configs/datasets/training.yaml", "seed": 0}
    assert spec_from_json(stored, folder).dataset == str(PROJECT_DATASETS / "training.yaml")
    near = tmp_path / "configs" / "datasets" / "training.yaml"   # a config beside the folder still comes first
    near.parent.mkdir(parents=True)
    near.write_text("name: x\n")
    assert spec_from_json(dict(stored, dataset="../../configs/datasets/training.yaml"), folder).dataset == str(near)
