"""Every bounded stage fails with a typed reason when it spends its budget, and the demo writes its report however
it ends. Budgets here are counted in work, or on a clock the test drives: nothing depends on the host's speed."""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path

import numpy as np
import pytest
from bus_helpers import deploy_file

from cograsp.runtime.mission.approach import (
    ApproachBudget,
    StartPlacesError,
    parking_places,
    plan_approach,
)
from cograsp.runtime.mission.budget import PROGRESS_S, Budget
from cograsp.runtime.mission.errors import BudgetExceeded, Stage, StageError
from cograsp.runtime.scene.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
TASK = "configs/tasks/default.yaml"


class Hand:
    """A clock the test sets."""

    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture(scope="module")
def lab():
    return load_task(ROOT / TASK).situation


def test_a_budget_counts_work_and_names_its_stage():
    b = Budget(Stage.APPROACH_PLANNING, "approach robot1", {"solves": 2})
    b.spend("solves")
    b.spend("solves")
    with pytest.raises(BudgetExceeded) as exc:
        b.spend("solves", note="GCS over 3 regions")
    e = exc.value
    assert isinstance(e, StageError) and e.stage is Stage.APPROACH_PLANNING
    assert (e.unit, e.used, e.limit) == ("solves", 3, 2)
    assert "approach_planning: approach robot1: over its budget of 2 solves" in str(e)


def test_a_budget_time_limit_and_progress_on_a_given_clock(caplog):
    clock = Hand()
    b = Budget(Stage.START_PLACES, "2 start places", {"approaches": 100}, time_limit=10.0, clock=clock)
    with caplog.at_level(logging.INFO, logger="cograsp.runtime.mission.budget"):
        b.spend("approaches")      # t = 0: too soon for a progress line
        assert not caplog.records
        clock.t = PROGRESS_S
        b.spend("approaches")      # a progress line
        clock.t = 10.5
        with pytest.raises(BudgetExceeded) as exc:
            b.spend("approaches")
    assert exc.value.stage is Stage.START_PLACES and exc.value.unit == "s"
    assert "over its time limit of 10 s" in str(exc.value)
    assert any("start_places: 2 start places:" in r.getMessage() for r in caplog.records)


def test_an_approach_over_its_grid_budget_fails_with_its_stage(lab):
    # the table lies between start and goal: no straight move, the grid path is needed
    with pytest.raises(BudgetExceeded) as exc:
        plan_approach(lab, [0.5, 0.5], [2.6, 1.2], budget=ApproachBudget(grid_cells=1000), robot="robot1")
    assert exc.value.stage is Stage.APPROACH_PLANNING and exc.value.unit == "grid_cells"
    assert "approach robot1: over its budget of 1000 grid_cells" in str(exc.value)


def test_an_approach_on_a_procedural_scene_ends_within_its_budget():
    """Scene 1 of the procedural family: GCS's graph search over all 138 regions the cover cuts into ran for
    minutes there; the few regions along the grid path need one convex solve."""
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.scene.datasets import load_dataset

    situation = load_dataset(ROOT / "configs/datasets/procedural.yaml").situation(12)
    parked = parking_places(situation)
    bases = sample_grasp_candidates(situation).p_world_base
    goal = bases[int(np.argmin(np.linalg.norm(bases - [2.605, 1.776], axis=1)))]
    budget = ApproachBudget(solves=4, regions_grown=10, graph_regions=16, time_limit=math.inf)
    plan = plan_approach(situation, parked[0], goal, other_base=parked[1], budget=budget)
    assert plan.method != "straight" and plan.check.collisions == 0
    assert plan.work["solves"] <= budget.solves and plan.work["regions_grown"] <= budget.regions_grown
    assert plan.work["grid_cells"] <= budget.grid_cells and plan.regions <= budget.graph_regions
    np.testing.assert_allclose(plan.p[[0, -1]], [parked[0], goal])


def test_start_places_over_their_budget_fail_with_their_stage(lab):
    with pytest.raises(BudgetExceeded) as exc:
        parking_places(lab, approaches=0)
    assert exc.value.stage is Stage.START_PLACES and exc.value.unit == "approaches"
    with pytest.raises(StartPlacesError) as exc2:
        parking_places(lab, clearance=50.0)  # no place keeps 50 m from the table
    assert exc2.value.stage is Stage.START_PLACES


def test_a_demo_that_times_out_before_the_twin_still_writes_its_report(tmp_path):
    from cograsp.sim_twin.demo import run_demo

    r = run_demo(TASK, tmp_path / "demo", deploy=str(deploy_file(tmp_path)), timeout=0.0)
    assert (r.ok, r.outcome, r.stage) == (False, "timeout", "start_places")
    rep = json.loads((tmp_path / "demo/report.json").read_text())
    assert rep["outcome"] == "timeout" and rep["stage"] == "start_places" and "within 0 s" in rep["reason"]
    assert (tmp_path / "demo/paths.png").is_file()


def test_a_demo_that_times_out_in_the_mission_still_writes_its_report_and_logs(tmp_path):
    """The demo's clock jumps past its timeout once the runtime has been started (its log exists): wherever the
    mission is then, the demo stops both processes and writes its report."""
    from cograsp.sim_twin.demo import run_demo

    out = tmp_path / "demo"

    def clock() -> float:
        return 1e9 if (out / "runtime.log").exists() else time.monotonic()

    r = run_demo(TASK, out, deploy=str(deploy_file(tmp_path)), timeout=600.0, sim_time=True, clock=clock)
    assert (r.ok, r.outcome) == (False, "timeout")
    rep = json.loads((out / "report.json").read_text())
    assert rep["outcome"] == "timeout" and rep["stage"] in {"wait_for_system", "decision", "mission"}
    assert "did not end within 600 s" in rep["reason"]
    assert (out / "twin.log").is_file() and (out / "runtime.log").is_file() and (out / "paths.png").is_file()


def test_no_start_place_cuts_another_off_from_the_table():
    """Procedural situation 36: the second place once lay at the mouth of the only passage, so the first robot,
    parked across the wall, had no approach left to the table with it parked there."""
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.scene.datasets import load_dataset
    from cograsp.runtime.timing.limits import base_limits

    situation = load_dataset(ROOT / "configs/datasets/procedural.yaml").situation(36)
    parked = parking_places(situation)
    bases = sample_grasp_candidates(situation).p_world_base
    for k, other in ((0, 1), (1, 0)):
        goal = bases[int(np.argmin(np.linalg.norm(bases - parked[k], axis=1)))]
        plan = plan_approach(situation, parked[k], goal, other_base=parked[other],
                             limits=base_limits(situation.robots), budget=ApproachBudget())
        assert np.linalg.norm(plan.p[-1] - goal) < 1e-3, (k, plan.p[-1], goal)


def test_start_places_keep_the_waiting_arm_off_the_walls():
    """Procedural situation 0: the second place once left robot 2's home-posture gripper 29 mm inside the east
    wall (the twin refused to start). The arm's spheres at home (as the twin solves its start) now clear every wall
    and table by the arm check's margin; the place that was taken does not."""
    from cograsp.runtime.arm.poses import HOME_TOOL, home_posture
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.planning.arm_check import ArmCheck
    from cograsp.runtime.scene.datasets import load_dataset
    from cograsp.sim_twin.arm_ik import ArmIk

    twin_home = ArmIk().solve_grasp(np.array(HOME_TOOL))
    assert twin_home.ok and np.abs(np.asarray(twin_home.q) - home_posture()).max() < 1e-3
    situation = load_dataset(ROOT / "configs/datasets/procedural.yaml").situation(0)
    arm = ArmCheck(situation, sample_grasp_candidates(situation))
    parked = parking_places(situation)
    assert np.all(arm.posture_gaps(parked, home_posture()) >= arm.clearance)
    assert arm.posture_gaps(np.array([[8.423, 2.1885]]), home_posture())[0] < 0.0


def test_posture_gaps_of_no_bases_or_no_postures_are_empty():
    from cograsp.runtime.arm.poses import home_posture
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.planning.arm_check import ArmCheck
    from cograsp.runtime.scene.datasets import load_dataset

    situation = load_dataset(ROOT / "configs/datasets/procedural.yaml").situation(0)
    arm = ArmCheck(situation, sample_grasp_candidates(situation))
    assert arm.posture_gaps(np.zeros((0, 2)), home_posture()).shape == (0,)
    assert arm.posture_gaps(np.zeros(2), np.zeros((0, 6))).shape == (0,)
    two = arm.posture_gaps(np.array([[8.423, 2.1885], [5.773, 3.9885]]), home_posture())
    assert two.shape == (2,) and two[0] < 0.0 <= arm.clearance <= two[1]
