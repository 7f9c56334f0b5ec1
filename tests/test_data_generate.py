"""Dataset generation end to end on a tiny dataset (the lab scene, the lab bar on table_1, 3 yaws, 3 pairs each,
seed 9: a sample in which every stage runs, with feasible pairs that replay clean, in about a minute):
a `cograsp data generate` process killed by SIGKILL part-way resumes to shards identical to an uninterrupted run;
a Dask LocalCluster on 127.0.0.1 with 2 worker processes gives the serial labels; the card reports a damaged
shard by name and counts only intact ones; the audit re-checks what the labels claim."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("distributed")

from cograsp.learning.data.audit import PROOF_REASONS, audit  # noqa: E402
from cograsp.learning.data.card import write_card  # noqa: E402
from cograsp.learning.data.generate import generate, local_cluster  # noqa: E402
from cograsp.learning.data.label import LABEL_REASONS  # noqa: E402
from cograsp.learning.data.shard import read_shard, shard_paths  # noqa: E402
from cograsp.learning.data.spec import GenerationSpec  # noqa: E402

TINY = """name: tiny
scenes: [lab]
objects: [lab_bar]
tables: [table_1]
yaws: 3
goal: nearest_room_across
"""
MAX_PAIRS = 3
SEED = 9   # a sample with feasible labels, a non-proof verdict, proofs and start-check rejections (planner 3)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "datasets" / "tiny.yaml"
    path.parent.mkdir()
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def serial_run(tiny, tmp_path_factory) -> Path:
    """The uninterrupted, serial reference run."""
    out = tmp_path_factory.mktemp("serial")
    report = generate(GenerationSpec(str(tiny), seed=SEED, max_pairs=MAX_PAIRS), out, workers=0, progress=False)
    assert report.generated == 3 and not report.failed
    return out


def _digests(out: Path) -> dict[str, str]:
    return {p.name: read_shard(p).labels_digest for p in shard_paths(out)}


def _cograsp() -> list[str]:
    exe = Path(sys.executable).parent / "cograsp"
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "cograsp.runtime.cli.main"]


@pytest.mark.slow
def test_labels_are_real_and_complete(serial_run: Path):
    shards = [read_shard(p) for p in shard_paths(serial_run)]
    assert len(shards) == 3
    for sh in shards:
        a = sh.arrays
        assert sh.n_labelled == MAX_PAIRS and len({tuple(p) for p in a["pairs"]}) == MAX_PAIRS
        assert (a["pairs"][:, 0] < a["pairs"][:, 1]).all() and a["pairs"].max() < sh.m
        assert sh.meta["sampling"]["pairs_unlabelled"] == sh.m * (sh.m - 1) // 2 - MAX_PAIRS
        assert a["candidates"].shape == (sh.m, 4) and a["raster"].any()
        assert sh.meta["planner_version"].startswith("cograsp-planner")
        for k, r in enumerate(sh.reasons()):
            assert (r == "") == (a["label"][k] == 1)
            assert r == "" or r in LABEL_REASONS
            if a["label"][k] == 1:  # a feasible label carries its verified trajectory
                assert sh.chain(k) is not None
        assert (a["timings"][:, -1] >= 0).all()
    reasons = [r for sh in shards for r in sh.reasons()]
    assert "" in reasons, "the sample holds a feasible pair"
    assert {"no_corridor", "no_region_chain"} <= set(reasons)
    index = json.loads((serial_run / "index.json").read_text())
    assert index["situations"] == 3 and sum(index["split_counts"].values()) == 3
    gen = json.loads((serial_run / "generation.json").read_text())
    assert gen["runs"][-1]["generated"] == 3


@pytest.mark.slow
def test_a_killed_run_resumes_to_identical_shards(tiny: Path, serial_run: Path, tmp_path: Path):
    out = tmp_path / "killed"
    cmd = [*_cograsp(), "data", "generate", str(tiny), "--out", str(out), "--workers", "0",
           "--max-pairs", str(MAX_PAIRS), "--seed", str(SEED), "--quiet"]
    log = (tmp_path / "killed.log").open("wb")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 600
        while not shard_paths(out) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    at_kill = {p.name: p.read_bytes() for p in shard_paths(out)}
    assert 1 <= len(at_kill) < 3, "killed part-way"
    # what a kill during a write leaves behind: a temporary file, removed by the rerun
    (out / "shards" / ".s00002-0000000000000000.npz.dead.tmp").write_bytes(b"half a shard")

    rerun = subprocess.run([*cmd[:-1]], capture_output=True, text=True, timeout=900)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert f"{len(at_kill)} of 3 situations already labelled" in rerun.stderr
    names = [p.name for p in shard_paths(out)]
    assert names == sorted(_digests(serial_run)), "every shard present once"
    assert not list((out / "shards").glob(".*.tmp"))
    for name, data in at_kill.items():
        assert (out / "shards" / name).read_bytes() == data, f"{name} was skipped, not labelled again"
    assert _digests(out) == _digests(serial_run)
    for name in names:
        a, b = read_shard(out / "shards" / name), read_shard(serial_run / "shards" / name)
        for key in a.arrays:
            if key != "timings":
                np.testing.assert_array_equal(a.arrays[key], b.arrays[key], err_msg=f"{name}: {key}")
    runs = json.loads((out / "generation.json").read_text())["runs"]
    assert [r["generated"] for r in runs] == [3 - len(at_kill)]  # the killed run never got to record itself


@pytest.mark.slow
def test_dask_local_cluster_gives_the_serial_labels(tiny: Path, serial_run: Path, tmp_path: Path):
    out = tmp_path / "dask"
    report = generate(GenerationSpec(str(tiny), seed=SEED, max_pairs=MAX_PAIRS), out, workers=2, progress=False)
    assert report.generated == 3 and not report.failed
    assert _digests(out) == _digests(serial_run)
    pids = {read_shard(p).meta["run"]["pid"] for p in shard_paths(out)}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2, "labelled in the worker processes"


@pytest.mark.slow
def test_the_local_cluster_listens_on_loopback_only():
    psutil = pytest.importorskip("psutil")
    from distributed import Client

    with local_cluster(2) as cluster, Client(cluster) as client:
        info = client.scheduler_info()
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert len(info["workers"]) == 2 and all(a.startswith("tcp://127.0.0.1:") for a in info["workers"])
        me = psutil.Process()
        procs = [me, *me.children(recursive=True)]
        listening = [c.laddr for p in procs for c in p.net_connections(kind="inet")
                     if c.status == psutil.CONN_LISTEN]
        assert listening and all(addr.ip == "127.0.0.1" for addr in listening), listening


@pytest.mark.slow
def test_the_card_reports_a_damaged_shard_by_name(serial_run: Path, tmp_path: Path):
    folder = tmp_path / "copy"
    shutil.copytree(serial_run, folder)
    victim = shard_paths(folder)[1]
    victim.write_bytes(victim.read_bytes()[:-200])  # truncated
    card, bad = write_card(folder, cores=64)
    assert [e.path.name for e in bad] == [victim.name]
    text = card.read_text()
    assert "## Bad shards (not read as data)" in text and victim.name in text
    assert "situations in this folder: **2 of 3**" in text
    good = [read_shard(p) for p in shard_paths(folder) if p != victim]
    assert f"{sum(s.n_labelled for s in good)} labels" in text
    assert (card.parent / "card_img" / "distributions.png").read_bytes()[:4] == b"\x89PNG"
    index = json.loads((folder / "index.json").read_text())
    assert index["bad_shards"][0]["shard"] == victim.name and index["situations"] == 2


@pytest.mark.slow
def test_the_audit_rechecks_feasible_labels_and_replans_infeasible_ones(serial_run: Path, tmp_path: Path):
    folder = tmp_path / "audited"
    shutil.copytree(serial_run, folder)
    reasons = [r for p in shard_paths(folder) for r in read_shard(p).reasons()]
    n_feasible = reasons.count("")
    n_open = sum(r != "" and r not in PROOF_REASONS for r in reasons)
    assert n_feasible >= 1 and n_open >= 1
    result = audit(folder, n_feasible=5, n_infeasible=2, n_proofs=1, factor=1.0, seed=0)
    assert len(result.feasible) == min(5, n_feasible)  # all the feasible labels there are
    for row in result.feasible:
        assert row["candidates_match"] and row["recheck_ok"] and row["replay_clean"] and row["clean"]
    assert len(result.infeasible) == min(2, n_open) + 1
    assert sum(r["reason"] in PROOF_REASONS for r in result.infeasible) == 1
    for r in result.infeasible:
        if r["reason"] in PROOF_REASONS:  # proofs come back the same
            assert r["replanned"] == r["reason"] and not r["false_negative"]
    doc = json.loads((folder / "audit.json").read_text())
    k, n, lo, hi = doc["false_negative_rate"]["non_proof"]
    assert n == min(2, n_open) and 0.0 <= lo <= k / n <= hi <= 1.0
    assert 0.0 <= doc["false_negative_rate"]["all_estimated"] <= k / n
    card, _ = write_card(folder)
    assert f"feasible labels: **{min(5, n_feasible)} of {min(5, n_feasible)}**" in card.read_text()


@pytest.mark.slow
def test_after_prefilter_sampling_labels_every_proof_and_plans_a_sample_of_the_rest(tiny: Path, serial_run: Path,
                                                                                     tmp_path: Path):
    out = tmp_path / "prefilter"
    spec = GenerationSpec(str(tiny), seed=SEED, max_pairs=1, sampling="after-prefilter", situations=(2, 3))
    report = generate(spec, out, workers=0, progress=False)
    assert report.generated == 1
    (path,) = shard_paths(out)
    sh = read_shard(path)
    proofs, planned = sh.meta["sampling"]["strata"]
    assert proofs["total"] + planned["total"] == sh.meta["sampling"]["pairs_total"] == sh.m * (sh.m - 1) // 2
    assert proofs["labelled"] == proofs["total"] > 0 and planned["labelled"] == 1
    assert sh.n_labelled == proofs["total"] + 1 and (sh.arrays["stratum"] == 1).sum() == 1
    assert all(r in PROOF_REASONS for r, st in zip(sh.reasons(), sh.arrays["stratum"]) if st == 0)
    # the uniform run's labels of the same pairs with a proof reason agree
    uniform = read_shard(serial_run / "shards" / path.name)
    mine = {tuple(p): r for p, r in zip(sh.arrays["pairs"].tolist(), sh.reasons())}
    checked = 0
    for p, r in zip(uniform.arrays["pairs"].tolist(), uniform.reasons()):
        if r in PROOF_REASONS:
            assert mine[tuple(p)] == r
            checked += 1
    assert checked >= 1
    # training's searched negatives: the planned stratum's infeasible pairs here, the non-proofs of uniform sampling
    from cograsp.learning.train.samples_io import searched_infeasible

    planned_pair = sh.arrays["pairs"][sh.arrays["stratum"] == 1].tolist()
    assert searched_infeasible(sh) == ([] if sh.reasons()[-1] == "" else planned_pair)
    assert searched_infeasible(uniform) == [p for p, v, r in zip(uniform.arrays["pairs"].tolist(),
                                                                 uniform.arrays["label"], uniform.reasons())
                                            if v == 0 and r not in PROOF_REASONS]


@pytest.mark.slow
def test_ctrl_c_stops_a_dask_run_and_its_workers(tiny: Path, tmp_path: Path):
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "interrupted"
    cmd = [*_cograsp(), "data", "generate", str(tiny), "--out", str(out), "--workers", "2",
           "--max-pairs", str(MAX_PAIRS), "--seed", str(SEED), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        parent = psutil.Process(proc.pid)
        deadline = time.monotonic() + 120
        while len(parent.children(recursive=True)) < 2 and time.monotonic() < deadline:  # the workers are up
            time.sleep(0.2)
        time.sleep(3.0)
        children = parent.children(recursive=True)
        assert len(children) >= 2
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "the same command resumes" in err
    gone, alive = psutil.wait_procs(children, timeout=20)
    assert not alive, f"worker processes left running: {alive}"


@pytest.mark.slow
def test_the_evaluation_verifier_plans_and_replays_as_a_label_is_made(serial_run: Path):
    """Strict top-k verifies unlabelled pairs with ``PlannerVerifier``: on labelled pairs, planned in the labels'
    order, it must give the labels."""
    from cograsp.learning.evaluate.verify import PlannerVerifier
    from cograsp.learning.train.samples_io import load_samples

    samples, _ = load_samples(serial_run)
    verifier = PlannerVerifier(serial_run)
    checked = 0
    for s in samples:
        sh = read_shard(serial_run / "shards" / s.meta["shard"])
        for (i, j), r in zip(sh.arrays["pairs"].tolist(), sh.reasons()):
            if r in PROOF_REASONS:
                continue
            assert verifier(s, i, j) == (r == ""), (s.meta["shard"], i, j, r)
            checked += 1
    assert checked >= 2 and verifier.calls == checked and verifier.feasible >= 1
    i, j = sh.arrays["pairs"][-1].tolist()
    verifier(samples[-1], j, i)  # (j, i) is (i, j): cached, not planned again
    assert verifier.calls == checked + (sh.reasons()[-1] in PROOF_REASONS)


@pytest.mark.slow
def test_training_reads_a_generated_dataset_with_its_labels_and_split(serial_run: Path):
    from cograsp.learning.train.samples_io import load_samples
    from cograsp.learning.train.trainer import dataset_split

    samples, dataset_id = load_samples(serial_run)
    index = json.loads((serial_run / "index.json").read_text())
    assert len(samples) == index["situations"] == 3 and len(dataset_id) == 16
    for s in samples:
        sh = read_shard(serial_run / "shards" / s.meta["shard"])
        np.testing.assert_allclose(s.configs, sh.arrays["candidates"])
        (i, j), value = sh.arrays["pairs"][0], sh.arrays["label"][0]
        assert s.labels[i, j] == s.labels[j, i] == value
        assert (s.labels >= 0).sum() == 2 * sh.n_labelled           # every other pair unknown (-1)
        row = next(r for r in index["rows"] if r["shard"] == s.meta["shard"])
        assert s.meta["split"] == row["split"]
    split = dataset_split(samples)
    assert split is None or sorted(split.train + split.validation + split.test) == [0, 1, 2]


@pytest.mark.slow
def test_two_disjoint_folders_train_and_verify_as_one_dataset(serial_run: Path, tmp_path: Path):
    """``--data A B``: the samples of both, each knowing its folder (the verifier plans in the right one), one id
    for the pair of folders; a situation in both folders is refused."""
    from cograsp.learning.data.index import build_index
    from cograsp.learning.evaluate.verify import PlannerVerifier
    from cograsp.learning.train.samples_io import load_datasets, load_samples
    from cograsp.runtime.errors import CograspError

    a, b = tmp_path / "a", tmp_path / "b"
    for folder, keep in ((a, slice(0, 1)), (b, slice(1, None))):
        shutil.copytree(serial_run, folder)
        for p in shard_paths(folder)[:keep.start] + shard_paths(folder)[keep.stop or 99:]:
            p.unlink()
        build_index(folder, "train-val-test", SEED)
    samples, dataset_id = load_datasets([a, b])
    assert [s.meta["folder"] for s in samples] == [str(a)] + 2 * [str(b)]
    assert sorted(s.meta["shard"] for s in samples) == sorted(p.name for p in shard_paths(serial_run))
    ids = [load_samples(d)[1] for d in (a, b)]
    assert dataset_id not in ids and load_datasets([b])[1] == ids[1]
    assert load_datasets([b, a])[1] != dataset_id  # the order is part of the id
    with pytest.raises(CograspError, match=r"is also in .*a: a situation may be in one folder only"):
        load_datasets([a, serial_run])

    verifier = PlannerVerifier(a, b)
    s = samples[-1]
    sh = read_shard(b / "shards" / s.meta["shard"])
    k = next(k for k, r in enumerate(sh.reasons()) if r not in PROOF_REASONS)
    i, j = sh.arrays["pairs"][k].tolist()
    assert verifier(s, i, j) == (sh.reasons()[k] == "") and verifier.calls == 1
    stray = dataclasses.replace(s, meta={**s.meta, "folder": str(tmp_path / "elsewhere")})
    with pytest.raises(ValueError, match="is not one of the verifier's"):
        verifier(stray, i, j)


@pytest.mark.slow
def test_mining_plans_the_models_best_unlabelled_pairs_into_an_overlay_training_reads(serial_run: Path,
                                                                                        tmp_path: Path):
    """`cograsp data mine`: the model's best-ranked pairs the base left unlabelled (recomputed here from the ranking
    and the base's labels), planned and replayed as labels are made; the overlay reads as the base plus those
    labels, in the base's split and folder, under its own dataset id; a rerun resumes; other settings are refused."""
    from cograsp.learning.data.mine import mine
    from cograsp.learning.data.spec import SpecError
    from cograsp.learning.evaluate.verify import PlannerVerifier
    from cograsp.learning.train.samples_io import load_datasets, load_samples
    from cograsp.runtime.planning.formation import check_start
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker

    model = Path(__file__).resolve().parents[1] / "models/ce_planner.onnx"
    out = tmp_path / "mined"
    report = mine(model, serial_run, out, top=2, splits=("train", "val", "test"), max_situations=1, progress=False)
    assert (report.mined, report.pairs, report.skipped, report.failed) == (1, 2, 0, [])
    (path,) = shard_paths(out)
    mined = read_shard(path)
    base = read_shard(serial_run / "shards" / path.name)
    base_samples, base_id = load_samples(serial_run)
    sample = next(s for s in base_samples if s.meta["shard"] == path.name)

    # the pairs: by hand, from the full ranking
    from cograsp.learning.data.folders import dataset_situations, situation_of
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates

    situation = situation_of(dataset_situations(serial_run), base)
    cands = sample_grasp_candidates(situation)
    ranked = OnnxGraspRanker(model).rank(sample, sample.m * (sample.m - 1) // 2).pairs
    expect = []
    for i, j in (sorted(p) for p in ranked.tolist()):
        if sample.labels[i, j] == -1 and check_start(situation, cands, i, j).ok and (i, j) not in expect:
            expect.append((i, j))
        if len(expect) == 2:
            break
    assert [tuple(p) for p in mined.arrays["pairs"].tolist()] == expect
    assert len(mined.meta["mined"]["ranks"]) == 2 and mined.meta["mined"]["base_labelled"] == base.n_labelled
    # the labels: as the verifier (planner + replay, like generation) decides them
    verifier = PlannerVerifier(out)  # a mined folder verifies in its base
    assert [verifier(sample, i, j) for i, j in expect] == [bool(v) for v in mined.arrays["label"]]

    samples, dataset_id = load_datasets([out])
    assert dataset_id == load_samples(out)[1] != base_id and len(samples) == len(base_samples)
    got = next(s for s in samples if s.meta["shard"] == path.name)
    assert got.meta["folder"] == str(serial_run.resolve()) and got.meta["split"] == sample.meta["split"]
    for (i, j), v in zip(expect, mined.arrays["label"]):
        assert got.labels[i, j] == got.labels[j, i] == v
    assert (got.labels >= 0).sum() == (sample.labels >= 0).sum() + 4
    infeasible = [list(p) for p, v in zip(expect, mined.arrays["label"]) if v == 0]
    assert got.meta["searched_infeasible"] == sample.meta["searched_infeasible"] + infeasible
    others = [s for s in samples if s.meta["shard"] != path.name]
    assert all(np.array_equal(s.labels, b.labels) for s, b in zip(others, [b for b in base_samples
                                                                           if b.meta["shard"] != path.name]))

    again = mine(model, serial_run, out, top=2, splits=("train", "val", "test"), max_situations=1, progress=False)
    assert (again.skipped, again.mined) == (1, 0)
    with pytest.raises(SpecError, match="top: 2 there, 3 now"):
        mine(model, serial_run, out, top=3, max_situations=1, progress=False)

    # the audit re-checks the mined labels in the base's situations; the card is for generated folders only
    result = audit(out, n_feasible=2, n_infeasible=2, n_proofs=2, factor=1.0, seed=0)
    assert len(result.feasible) + len(result.infeasible) == 2
    assert all(r["clean"] for r in result.feasible) and not any(r["false_negative"] for r in result.infeasible)
    assert len(json.loads((out / "audit.json").read_text())["feasible"]) == len(result.feasible)
    with pytest.raises(SpecError, match="a mined overlay .*`cograsp data audit` re-checks its labels"):
        write_card(out)


END_BAR = """name: end_bar
polygon: [[-0.315, -0.03], [0.315, -0.03], [0.315, 0.03], [-0.315, 0.03]]
grasp_points: [[0.315, 0.0], [-0.315, 0.0]]
grasp_height: 0.45
thickness: 0.03
"""


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory) -> tuple[Path, Path]:
    """(dataset, folder): every pair of one situation of the lab bar held at its ends (few candidates, ~1000
    pairs), fast judge."""
    cfg = tmp_path_factory.mktemp("cfg_fast")
    (cfg / "objects").mkdir()
    (cfg / "objects" / "end_bar.yaml").write_text(END_BAR)
    dataset = cfg / "datasets" / "end_bar.yaml"
    dataset.parent.mkdir()
    dataset.write_text(TINY.replace("lab_bar", "../objects/end_bar.yaml"))
    out = tmp_path_factory.mktemp("fast")
    report = generate(GenerationSpec(str(dataset), seed=SEED, situations=(0, 1), judge="fast"), out, workers=0,
                      progress=False)
    assert report.generated == 1 and not report.failed
    return dataset, out


def test_a_fast_complete_run_labels_every_pair_without_trajectories_and_refuses_the_other_judge(
        fast_run: tuple[Path, Path], tmp_path: Path):
    import shutil

    from cograsp.learning.data.spec import SpecError

    dataset, folder = fast_run
    out = tmp_path / "fast"
    shutil.copytree(folder, out)
    spec = GenerationSpec(str(dataset), seed=SEED, situations=(0, 1), judge="fast")
    sh = read_shard(shard_paths(out)[0])
    m = sh.m
    assert sh.meta["judge"] == "fast" and sh.meta["sampling"]["pairs_unlabelled"] == 0
    # the compact layout: every pair once, sorted by (i, j); float16 timings; no per-pair text; no twin version
    assert sh.arrays["pairs"].tolist() == [[i, j] for i in range(m) for j in range(i + 1, m)]
    assert sh.arrays["timings"].dtype == np.float16 and "details" not in sh.meta["run"]
    assert "replay_version" not in sh.meta and "replay_version" not in sh.meta["settings"]
    # the rows in the order they were planned (what a re-plan of one pair must follow): the seeded pair order
    from cograsp.learning.data.spec import pair_sample
    seeded = pair_sample(m, None, SEED, sh.meta["situation_hash"]).tolist()
    assert sh.arrays["pairs"][sh.plan_order()].tolist() == seeded
    assert len(sh.arrays["traj_control"]) == 0 and np.isnan(sh.arrays["replay_time"]).all()
    assert sh.meta["timing_names"][-1] == "total" and "replay" not in sh.meta["timing_names"]
    reasons = set(sh.reasons())
    assert reasons <= {"", "same_grasp_point", "bases_overlap", "bases_too_close", "goal_yaw_outside_window",
                       "no_corridor", "bases_blocked", "not_proved"}
    with pytest.raises(SpecError, match="judge: 'fast' there, 'full' now"):
        generate(spec._replace(judge="full"), out, workers=0, progress=False)


def test_labelling_order_puts_the_test_and_validation_splits_first(tiny: Path):
    from cograsp.learning.data.generate import labelling_order
    from cograsp.learning.data.index import assign_splits
    from cograsp.learning.data.label import SituationJob

    spec = GenerationSpec(str(tiny), seed=SEED)
    jobs = [SituationJob(k, s, spec, "h", "tiny") for k, s in enumerate(spec.config().situations())]
    rows = [{"situation_hash": j.situation.content_hash()} for j in jobs]
    assign_splits(rows, "train-val-test", SEED)
    split = {j.index: r["split"] for j, r in zip(jobs, rows)}
    ordered = [split[j.index] for j in labelling_order(jobs, spec)]
    rank = {"test": 0, "val": 1, "train": 2}
    assert ordered == sorted(ordered, key=rank.__getitem__)


def test_the_fidelity_audit_replans_pairs_in_their_plan_order_and_writes_the_confusion(
        fast_run: tuple[Path, Path], tmp_path: Path):
    import shutil

    from cograsp.learning.data.card import write_card
    from cograsp.learning.data.fidelity import FIDELITY_NAME, fidelity_audit

    out = tmp_path / "fast"
    shutil.copytree(fast_run[1], out)
    result = fidelity_audit(out, sample=2, seed=1, progress=False)
    assert 1 <= len(result.rows) <= 2
    # the fast judge, re-run over the pairs planned before each sampled one, gives the stored label
    assert all(r["fast_reproduced"] for r in result.rows)
    assert all(r["label"] not in ("same_grasp_point", "bases_overlap", "no_corridor") for r in result.rows)
    c = result.confusion
    assert sum(v for row in c.values() for v in row.values()) == len(result.rows)
    doc = json.loads((out / FIDELITY_NAME).read_text())
    assert doc["pairs"] == len(result.rows) and doc["reproduced"] == len(result.rows)
    assert f"fidelity audit: {len(result.rows)} pairs of 1 situations" in result.summary()
    card, bad = write_card(out)
    assert not bad and "idelity" in card.read_text()


def test_a_fast_trajectory_that_replays_clean_witnesses_feasibility_in_the_fidelity_rates(tmp_path: Path):
    from cograsp.learning.data.fidelity import FidelityResult

    def row(fast, full, clean, weight=1.0):
        return {"situation": "s", "fast_feasible": fast, "full_feasible": full,
                "fast_replay_clean": clean if fast else None, "weight": weight}

    rows = [row(True, True, True), row(True, False, True), row(True, False, False, 2.0), row(False, True, None),
            row(False, False, None)]
    r = FidelityResult(rows, {}, 0.0, tmp_path / "f.json").rates()
    assert r["fast_feasible_full_infeasible"]["k"] == 2 and r["fast_feasible_full_infeasible"]["n"] == 3
    assert r["fast_feasible_full_infeasible"]["rate"] == pytest.approx(3 / 4)
    # only the pair whose own trajectory is not clean is unconfirmed
    assert r["fast_feasible_unwitnessed"]["k"] == 1 and r["fast_feasible_unwitnessed"]["rate"] == pytest.approx(2 / 4)
    assert r["fast_infeasible_full_feasible"]["k"] == 1 and r["fast_infeasible_full_feasible"]["n"] == 2
