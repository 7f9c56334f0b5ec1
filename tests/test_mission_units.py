"""Mission parts without the twin: programs, arm and transport motions, the supervisor's reasons, the streamer's
stop / resume, the pair order. Fakes of the live system stand in for the bus where the bus is not the point."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from cograsp.runtime.arm import poses as arm_poses
from cograsp.runtime.mission import motions
from cograsp.runtime.mission.config import MissionConfig, SupervisorLimits
from cograsp.runtime.mission.errors import MissionError
from cograsp.runtime.mission.live import BodyPose
from cograsp.runtime.mission.program import ArmTrack, BaseTrack, Program, hold_base, index_at
from cograsp.runtime.mission.supervisor import Supervisor
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.scene.tasks import load_task
from cograsp.runtime.timing.limits import limit_usage

TASK = "configs/tasks/default.yaml"
CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def situation():
    return load_task(TASK).situation


# -- programs ---------------------------------------------------------------------------------------------------------
def test_program_check_names_the_track_that_is_wrong():
    good = hold_base((1.0, 2.0), 5)
    with pytest.raises(MissionError, match="program p: robot2 base p has 3 samples, the program 5"):
        Program("p", 50.0, {"robot1": good, "robot2": hold_base((0, 0), 3)}, {}).check()
    bad = BaseTrack(good.p.copy(), good.v.copy())
    bad.p[2, 0] = math.nan
    with pytest.raises(MissionError, match="robot1 base p holds non-finite values"):
        Program("p", 50.0, {"robot1": bad}, {}).check()


def test_index_at_interpolates_and_clamps():
    p = Program("p", 10.0, {"r": hold_base((0, 0), 11)}, {})
    assert p.duration == pytest.approx(1.0)
    assert index_at(p, 0.25) == (2, 3, pytest.approx(0.5))
    assert index_at(p, 5.0)[:2] == (9, 10) and index_at(p, 5.0)[2] == pytest.approx(1.0)
    assert index_at(p, -1.0) == (0, 1, 0.0)


# -- arm motions ------------------------------------------------------------------------------------------------------
def test_reach_swings_about_the_arm_axis_within_the_limits():
    cfg = MissionConfig()
    start = {"robot1": np.array(arm_poses.HOME_TOOL)}
    goal = {"robot1": np.array([-0.40, 0.25, 0.35])}  # behind the base: a straight line would cross the column
    prog = motions.arm_program("reach", start, goal, cfg, gripper=0.0, cylindrical=True)
    p = prog.arms["robot1"].p
    np.testing.assert_allclose(p[0], start["robot1"], atol=1e-9)
    np.testing.assert_allclose(p[-1], goal["robot1"], atol=1e-6)
    r = np.hypot(p[:, 0], p[:, 1])
    assert r.min() >= min(np.hypot(*start["robot1"][:2]), np.hypot(*goal["robot1"][:2])) - 1e-6
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) * cfg.rate
    assert speed.max() <= cfg.arm.max_speed * 1.05  # the bearing axis is limited at the smallest radius
    q = prog.arms["robot1"].quat
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    assert np.all(prog.arms["robot1"].gripper == 0.0)


def test_straight_arm_move_is_timed_within_usage():
    cfg = MissionConfig()
    prog = motions.arm_program("lift", {"a": np.array([0.5, 0.0, 0.30])}, {"a": np.array([0.5, 0.0, 0.33])}, cfg)
    p = prog.arms["a"].p
    from cograsp.runtime.timing.limits import axis_limits

    lim = axis_limits(cfg.arm.max_speed, cfg.arm.max_accel, cfg.arm.max_jerk, 3, allow_unlimited=False)
    u = limit_usage(p, 1.0 / cfg.rate, lim)
    assert u.velocity <= cfg.usage + 0.02 and u.acceleration <= cfg.usage + 0.05
    assert np.all(np.isnan(prog.arms["a"].gripper))  # a move leaves the gripper alone


def test_tool_target_is_the_grasp_point_in_the_arm_frame():
    # a base at (1, 2) turned by 90 deg: a point 0.5 m along world +y is 0.5 m along the arm's +x
    t = arm_poses.tool_target((1.0, 2.0), math.pi / 2, (1.0, 2.5, 0.45))
    np.testing.assert_allclose(t.p_arm_tool, [0.5, 0.0, 0.45 - arm_poses.ARM_BASE_HEIGHT], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(t.quat_arm_tool), 1.0)


def test_transport_moves_the_tools_with_their_grasp_points(situation):
    """A formation translating rigidly (constant yaw): each tool target stays fixed in its arm frame, and the
    bases follow the chain within the transport limits."""
    cfg = MissionConfig()
    T = situation.T_world_object_start
    g = situation.object.grasp_points[[0, 2]]
    p_grasp = T.apply(g)
    bases = p_grasp + np.array([[0.0, -0.55], [0.0, -0.55]])
    q0 = np.concatenate([bases.reshape(-1), [T.x, T.y, T.yaw]])
    shift = np.array([1.0, 0.5, 1.0, 0.5, 1.0, 0.5, 0.0])
    cps = np.stack([q0 + shift * f for f in (0.0, 1 / 3, 2 / 3, 1.0)])[None]
    who = motions.Assignment(("robot1", "robot2"), bases, (0, 2), 0.0)
    prog, timed = motions.transport_program(situation, Chain(cps, 4.0), who, cfg)
    for k, r in enumerate(who.robots):
        arm = prog.arms[r].p
        assert np.ptp(arm, axis=0).max() < 1e-9
        np.testing.assert_allclose(arm[0, :2], p_grasp[k] - bases[k], atol=1e-9)
        np.testing.assert_allclose(prog.bases[r].p[-1], bases[k] + shift[:2], atol=1e-6)
    assert timed.figures.usage.velocity <= cfg.usage + 1e-6
    assert np.abs(timed.dq[:, :4]).max() <= cfg.transport.max_speed * cfg.usage * 1.01
    np.testing.assert_allclose(prog.object_xy[-1], [T.x + 1.0, T.y + 0.5], atol=1e-6)


def test_approach_and_retreat_programs_drive_one_base_and_hold_the_other(situation):
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.approach import parking_places

    cfg = MissionConfig()
    cands = sample_grasp_candidates(situation)
    park = parking_places(situation, 2)
    goal = cands.p_world_base[0]
    prog, plan = motions.approach_program(situation, "robot1", park[0], goal, cfg, other=("robot2", park[1]))
    np.testing.assert_allclose(prog.bases["robot1"].p[[0, -1]], [park[0], goal], atol=1e-6)
    assert np.ptp(prog.bases["robot2"].p, axis=0).max() == 0.0 and np.all(prog.bases["robot2"].v == 0)
    assert np.abs(prog.bases["robot1"].v).max() <= cfg.approach.max_speed * cfg.usage * 1.01
    assert plan.check.collisions == 0
    back, _ = motions.retreat_program(situation, "robot1", goal, situation.T_world_object_start, cfg,
                                      ("robot2", park[1]))
    p_end = back.bases["robot1"].p[-1]
    T = situation.T_world_object_start
    assert np.linalg.norm(p_end - [T.x, T.y]) > np.linalg.norm(goal - [T.x, T.y])


# -- the supervisor ---------------------------------------------------------------------------------------------------
class FakeDeploy:
    class R:
        def __init__(self, name, body):
            self.name = name
            self.base = type("B", (), {"mocap_body": body})()

    def __init__(self):
        self.robots = (self.R("robot1", "dingo1"), self.R("robot2", "dingo2"))
        self.status_rate = 10.0


class FakeLive:
    """The live system's reading side, set by the test."""

    def __init__(self, now: float):
        self.deploy = FakeDeploy()
        self.estop = False
        self.driver_names = ["mocap", "robot1/base", "robot1/arm", "robot2/base", "robot2/arm"]
        self.alive_set = set(self.driver_names)
        self.poses = {b: BodyPose(np.array([x, 1.0, 0.1]), 0.0, now, True)
                      for b, x in (("dingo1", 1.0), ("dingo2", 2.0), ("object", 1.5))}

        self.status_t = dict.fromkeys(self.driver_names, now)  # when each driver's newest status arrived

    def alive(self, name):
        return name in self.alive_set

    def pose(self, body):
        return self.poses.get(body)

    def status_since(self, name):
        return self.status_t[name]


class FakeStreamer:
    def __init__(self, planned=None):
        self.program = None
        self._planned = planned

    def setpoint_positions(self):
        return {"robot1": np.array([1.0, 1.0]), "robot2": np.array([2.0, 1.0])}

    def planned_object(self):
        return self._planned


def test_supervisor_names_each_reason_to_stop():
    now = time.monotonic()
    live = FakeLive(now)
    sup = Supervisor(live, SupervisorLimits())
    assert sup.check(FakeStreamer(), now)[0] is None
    live.poses["object"] = live.poses["object"]._replace(t_rx=now - 0.15)
    assert sup.check(FakeStreamer(), now)[0] == "mocap of object is 150 ms old (limit 100 ms)"
    live.poses["object"] = live.poses["object"]._replace(t_rx=now, valid=False)
    assert sup.check(FakeStreamer(), now)[0] == "mocap of object invalid: the body is not tracked"
    live.poses["object"] = live.poses["object"]._replace(valid=True)
    live.poses["dingo2"] = live.poses["dingo2"]._replace(position=np.array([2.2, 1.0, 0.1]))
    assert sup.check(FakeStreamer(), now)[0] == "robot2 tracking error 20.0 cm (limit 15.0 cm)"
    live.poses["dingo2"] = live.poses["dingo2"]._replace(position=np.array([2.0, 1.0, 0.1]))
    assert sup.check(FakeStreamer(planned=np.array([1.5, 1.3])), now)[0] == \
        "object tracking error 30.0 cm (limit 20.0 cm)"
    live.alive_set.discard("robot2/arm")
    assert sup.check(FakeStreamer(), now)[0] == "driver robot2/arm lost (liveliness token gone)"
    live.estop = True
    assert sup.check(FakeStreamer(), now)[0] == "e-stop engaged on the bus"


def test_supervisor_stops_on_non_finite_poses_and_on_a_silent_driver():
    now = time.monotonic()
    live = FakeLive(now)
    sup = Supervisor(live, SupervisorLimits())
    good = dict(live.poses)
    for body, bad in (("dingo1", [math.nan, 1.0, 0.1]), ("dingo2", [2.0, math.inf, 0.1]), ("object", [math.nan] * 3)):
        live.poses = dict(good)
        live.poses[body] = good[body]._replace(position=np.array(bad))  # marked valid, fresh
        reason, sample = sup.check(FakeStreamer(planned=np.array([1.5, 1.0])), now)
        assert reason is not None and reason.startswith(f"mocap of {body}") and reason.endswith("not finite")
    live.poses = dict(good)
    live.poses["object"] = good["object"]._replace(yaw=math.nan)
    assert sup.check(FakeStreamer(), now)[0] == "mocap of object not finite"
    # a stopped driver (SIGSTOP) keeps its token: its status stops coming
    live.poses = dict(good)
    live.status_t["robot2/arm"] = now - 0.3
    assert sup.check(FakeStreamer(), now)[0] is None  # three status periods: still within five
    live.status_t["robot2/arm"] = now - 0.6
    assert sup.check(FakeStreamer(), now)[0] == "driver robot2/arm silent: no status for 600 ms (limit 500 ms)"


def test_supervisor_counts_mocap_age_in_its_own_running_time():
    t0 = time.monotonic()
    live = FakeLive(t0)
    sup = Supervisor(live, SupervisorLimits())  # looks at 100 Hz, mocap limit 100 ms
    assert sup.check(FakeStreamer(), t0)[0] is None
    # the next look comes 150 ms late: this process was not running for 140 ms, nothing could arrive meanwhile
    assert sup.check(FakeStreamer(), t0 + 0.15)[0] is None and sup.late_looks == 1
    assert sup.running_age(t0, t0 + 0.15) == pytest.approx(0.01)
    # the sender stays silent: the stop comes once 100 ms of running time have passed since the last pose
    reasons = {k: sup.check(FakeStreamer(), t0 + 0.15 + 0.01 * k)[0] for k in range(1, 12)}
    assert all(reasons[k] is None for k in range(1, 9))
    assert reasons[11] == ("mocap of dingo1 (robot1) is 120 ms old (limit 100 ms, 260 ms with this process's "
                           "pauses)")
    # looks on time see the age as it is and stop as soon as it passes the limit
    live = FakeLive(t0)
    sup = Supervisor(live, SupervisorLimits())
    reasons = [sup.check(FakeStreamer(), t0 + 0.01 * k)[0] for k in range(12)]
    assert reasons[:10] == [None] * 10 and reasons[11] == "mocap of dingo1 (robot1) is 110 ms old (limit 100 ms)"
    assert sup.late_looks == 0


def test_supervisor_reports_tracking_and_positions_every_tick():
    now = time.monotonic()
    live = FakeLive(now)
    live.poses["dingo1"] = live.poses["dingo1"]._replace(position=np.array([1.03, 1.04, 0.1]))
    reason, sample = Supervisor(live, SupervisorLimits()).check(FakeStreamer(planned=np.array([1.5, 1.0])), now)
    assert reason is None
    assert sample.base[0] == pytest.approx(0.05) and sample.base[1] == pytest.approx(0.0)
    assert sample.object == pytest.approx(0.0)
    assert sample.base_xy[0] == pytest.approx((1.03, 1.04)) and sample.object_pose[:2] == pytest.approx((1.5, 1.0))


# -- the pair order ---------------------------------------------------------------------------------------------------
def test_random_order_is_seeded_and_unordered(situation):
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.decide import pair_order

    cands = sample_grasp_candidates(situation)
    a, _ = pair_order(situation, cands, 15, "random", seed=3)
    b, _ = pair_order(situation, cands, 15, "random", seed=3)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (15, 2) and np.all(a[:, 0] < a[:, 1]) and len({tuple(p) for p in a}) == 15
    with pytest.raises(MissionError, match=r"order: 'best' is not allowed \(allowed: ranked, random\)"):
        pair_order(situation, cands, 5, "best")


def test_ranked_order_is_the_rankers(situation):
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.config import load_mission
    from cograsp.runtime.mission.decide import pair_order
    from cograsp.runtime.planning.formation import check_start
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
    from cograsp.runtime.ranking.sample import sample_from_situation

    cands = sample_grasp_candidates(situation)
    ranker = OnnxGraspRanker(load_mission().model)
    pairs, _ = pair_order(situation, cands, 7, "ranked", ranker)
    # the ranker's order with the pairs the start checks reject passed over
    full = ranker.rank(sample_from_situation(situation, cands), cands.m * (cands.m - 1) // 2).pairs
    admissible = [tuple(int(v) for v in p) for p in full if check_start(situation, cands, int(p[0]), int(p[1])).ok]
    assert len(admissible) < len(full)  # some top pairs are rejected at once: the test means something
    assert [tuple(p) for p in pairs] == admissible[:7]


def test_start_ok_agrees_with_check_start_on_every_pair(situation):
    """The vectorised start checks the pair order runs, against the scalar ones the planner runs, on every pair of
    the lab task and of a novel triangle; every rejection reason occurs, so each part of the mask is exercised."""
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.planning.formation import check_start, start_ok
    from cograsp.runtime.scene.datasets import load_dataset

    triangle = next(s for s in load_dataset(CONFIGS / "datasets/generalisation.yaml").situations()
                    if s.name == "generalisation/triangle/table_6/yaw+0.000")
    for sit in (situation, triangle):
        cands = sample_grasp_candidates(sit)
        iu, ju = np.triu_indices(cands.m, 1)
        slow = [check_start(sit, cands, int(i), int(j)) for i, j in zip(iu, ju)]
        np.testing.assert_array_equal(start_ok(sit, cands, iu, ju), [c.ok for c in slow])
        np.testing.assert_array_equal(start_ok(sit, cands, ju, iu), [c.ok for c in slow])   # either robot first
        assert {c.reason for c in slow} == {"", "same_grasp_point", "bases_overlap", "bases_too_close"}


def test_both_orders_pass_over_pairs_the_start_checks_reject(situation):
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.decide import pair_order
    from cograsp.runtime.planning.formation import check_start

    cands = sample_grasp_candidates(situation)
    pairs, _ = pair_order(situation, cands, 40, "random", seed=1)
    assert len(pairs) == 40
    assert all(check_start(situation, cands, int(i), int(j)).ok for i, j in pairs)


def test_per_grasp_pair_defers_crowded_grasp_points_and_keeps_every_pair(situation):
    """By hand on the random order: with a cap of 1, the first pairs cover distinct grasp-point pairs, and the
    pairs held back follow in their own order; nothing is dropped or repeated."""
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.decide import pair_order

    cands = sample_grasp_candidates(situation)
    plain, _ = pair_order(situation, cands, cands.m * (cands.m - 1) // 2, "random", seed=2)
    capped, _ = pair_order(situation, cands, 300, "random", seed=2, per_grasp_pair=1)
    g = cands.grasp_index

    def key(p):
        return tuple(sorted((int(g[p[0]]), int(g[p[1]]))))

    firsts, rest, seen = [], [], set()
    for p in map(tuple, plain):
        (rest if key(p) in seen else firsts).append(p)
        seen.add(key(p))
    assert [tuple(p) for p in capped] == (firsts + rest)[:300]
    n = min(len(firsts), 300)
    assert len({key(p) for p in capped[:n]}) == n and n < 300 < len(plain)


class _ScriptedPlanner:
    """Stands in for CooperativePlanner: the verdict of each pair given (``fast``: the fast judge's, where it
    differs), every call recorded (a fast judge's call as ``("fast", i, j)``)."""

    def __init__(self, verdicts: dict[tuple[int, int], str], fast: dict[tuple[int, int], str] | None = None):
        from cograsp.runtime.planning.planner import PlannerOptions

        self.verdicts, self.fast, self.calls = verdicts, fast or {}, []
        self.options = PlannerOptions()

    def plan_pair(self, i: int, j: int, options=None):
        from cograsp.runtime.planning.planner import PlanResult

        if options is not None and not options.regions:
            self.calls.append(("fast", i, j))
            reason = self.fast.get((i, j), self.verdicts[(i, j)])
        else:
            self.calls.append((i, j))
            reason = self.verdicts[(i, j)]
        return PlanResult(i, j, reason == "", reason, "", None, None, {"total": 0.01}, 1)


def test_verify_in_order_plans_on_past_a_feasible_pair_its_accept_turns_down(situation):
    """A pair the planner verified but whose transport cannot be timed (the mission's accept) is not the
    decision: it counts as searched and the next ranked pair is planned."""
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.decide import UNTIMED, accept_seconds, pair_order, planned_count, verify_in_order

    cands = sample_grasp_candidates(situation)
    pairs, _ = pair_order(situation, cands, 4, "random", seed=5)
    a, b, c, d = (tuple(int(v) for v in p) for p in pairs)
    planner = _ScriptedPlanner({a: "nlp_infeasible", b: "", c: "", d: ""})
    turned_down = []

    def accept(res):
        if (res.i, res.j) == b:
            turned_down.append(b)
            return "path: the timed setpoints stray 1.20 mm"
        return None

    res, rank, tried, _ = verify_in_order(situation, cands, pairs, planner, accept=accept)
    assert (res.i, res.j, rank) == (*c, 3) and turned_down == [b] and planner.calls == [a, b, c]
    assert [t["verdict"] for t in tried] == ["nlp_infeasible", UNTIMED, "feasible"]
    assert tried[1]["why"] == "path: the timed setpoints stray 1.20 mm" and "why" not in tried[2]
    assert planned_count(tried) == 3 and all("accept_s" in t for t in tried[1:]) and "accept_s" not in tried[0]
    assert accept_seconds(tried) >= 0.0
    # the turned-down pair uses up the search budget like an infeasible one
    res, rank, tried, _ = verify_in_order(situation, cands, pairs, _ScriptedPlanner(planner.verdicts),
                                          max_planned=2, accept=accept)
    assert res is None and rank == 0 and [t["verdict"] for t in tried] == ["nlp_infeasible", UNTIMED]
    # without an accept the planner's verdict decides
    res, rank, _, _ = verify_in_order(situation, cands, pairs, _ScriptedPlanner(planner.verdicts))
    assert (res.i, res.j, rank) == (*b, 2)


def test_fast_first_verifies_the_top_pairs_by_the_fast_judge_and_the_full_planner_only_where_it_cannot_tell(
        situation):
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.mission.decide import pair_order, planned_count, verify_in_order

    cands = sample_grasp_candidates(situation)
    pairs, _ = pair_order(situation, cands, 4, "random", seed=5)
    a, b, c, d = (tuple(int(v) for v in p) for p in pairs)
    full = {a: "", b: "bases_blocked", c: "", d: ""}
    fast = {a: "not_proved", c: "not_proved"}
    # the fast judge verifies d, the 4th: taken before the full planner grows regions for a
    planner = _ScriptedPlanner(full, fast)
    res, rank, tried, _ = verify_in_order(situation, cands, pairs, planner, fast_first=True)
    assert (res.i, res.j, rank) == (*d, 4)
    assert planner.calls == [("fast", *a), ("fast", *b), ("fast", *c), ("fast", *d)]
    assert [t["judge"] for t in tried] == ["fast"] * 4
    # k = 3 searched: the same three pairs as without fast_first; the full planner then on the two left unproved
    planner = _ScriptedPlanner(full, fast)
    res, rank, tried, _ = verify_in_order(situation, cands, pairs, planner, max_planned=3, fast_first=True)
    assert (res.i, res.j, rank) == (*a, 1)
    assert planner.calls == [("fast", *a), ("fast", *b), ("fast", *c), a]
    assert planned_count(tried) == 3 and [t["judge"] for t in tried] == ["fast"] * 3 + ["full"]
    # nothing feasible: every unproved pair goes to the full planner, in rank order
    none = {p: "no_region_chain" for p in (a, b, c, d)}
    planner = _ScriptedPlanner(none, {a: "not_proved", b: "bases_blocked", c: "not_proved", d: "not_proved"})
    res, rank, tried, _ = verify_in_order(situation, cands, pairs, planner, fast_first=True)
    assert res is None and rank == 0 and planner.calls[4:] == [a, c, d] and planned_count(tried) == 4


def test_executive_rejects_bad_arguments_before_touching_the_bus(situation):
    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.mission.executive import MissionExecutive

    dep = load_deploy("loopback")
    with pytest.raises(MissionError, match=r"on_stop: 'later' is not allowed \(allowed: wait, abort, resume-stale\)"):
        MissionExecutive(situation, dep, MissionConfig(), on_stop="later")
    with pytest.raises(MissionError, match=r"object body 'crate' is not a mocap body .*bodies: dingo1, dingo2, object"):
        MissionExecutive(situation, dep, MissionConfig(), object_body="crate")


def test_run_cli_offers_the_executives_on_stop_modes():
    """run_cmd spells the modes out (importing the executive would slow every CLI call): they must stay the same."""
    from cograsp.runtime.cli.main import build_parser
    from cograsp.runtime.mission.executive import ON_STOP

    run = build_parser()._subparsers._group_actions[0].choices["run"]
    (on_stop,) = [a for a in run._actions if a.dest == "on_stop"]
    assert tuple(on_stop.choices) == ON_STOP


def test_arm_track_fields_line_up():
    assert ArmTrack._fields == ("p", "quat", "gripper") and BaseTrack._fields == ("p", "v")


def test_grasp_fails_on_the_grippers_own_feedback(monkeypatch):
    from types import SimpleNamespace

    from cograsp.runtime.bus import messages as m
    from cograsp.runtime.clock import WALL
    from cograsp.runtime.mission import executive
    from cograsp.runtime.mission.live import DriverReport

    t0 = time.monotonic()

    def report(grasp, detail="", t=t0 + 0.1):
        return DriverReport(m.DriverState.ACTIVE, m.StopReason.NONE, grasp, detail, (), t)

    holding = report(m.GraspState.HOLDING, "holding object.grasp_2")
    assert executive.grasp_failure({"robot1": holding, "robot2": holding}) is None
    # the verdict is the typed field, whatever the text says: a real Kinova's detail says nothing about grasps
    assert executive.grasp_failure({"robot1": holding, "robot2": report(m.GraspState.EMPTY)}) == \
        "robot2: grasp failed: the gripper closed on nothing ()"
    assert executive.grasp_failure({"robot1": report(m.GraspState.HOLDING, "gripper closed on nothing"),
                                    "robot2": holding}) is None
    for grasp in (m.GraspState.UNKNOWN, m.GraspState.CLOSING, m.GraspState.OPEN, 9):
        why = executive.grasp_failure({"robot1": report(grasp), "robot2": holding})
        assert why.startswith("robot1: grasp failed: no gripper feedback of a grasp"), why
    assert executive.grasp_failure({"robot1": None, "robot2": holding}).endswith("(grasp unknown)")
    # the wait takes only statuses that arrived after the close; with no time left it returns what there is
    monkeypatch.setattr(executive, "GRASP_FEEDBACK_WAIT", 0.0)
    old = report(m.GraspState.HOLDING, t=t0 - 0.1)
    fake = SimpleNamespace(live=SimpleNamespace(status={"robot1/arm": holding, "robot2/arm": old}.get),
                           who=SimpleNamespace(robots=("robot1", "robot2")), clock=WALL)
    assert executive.MissionExecutive._grasp_feedback(fake, t0) == {"robot1": holding, "robot2": old}
