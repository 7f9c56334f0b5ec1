"""The mission end to end against the twin, over Zenoh on 127.0.0.1, with the twin and the runtime as separate
processes: the demo, and the fault tests (mocap of the object lost mid-transport, a driver killed, no
feasible pair among the top k).

Both run on the twin's simulated clock in lockstep (``--sim-time``, ``cograsp.runtime.bus.sim_clock``): the twin steps
only once the runtime has consumed the step before, so the 100 ms safety rules and the bounds below are measured in
simulated time and a loaded host only makes a run slower. This process observes the clock without holding it; its
timing assertions use the stamps of what it hears (simulated time), its wall-clock timeouts are only there so that
a hang fails instead of waiting forever.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import declare_owner
from cograsp.runtime.bus.pubsub import ESTOP, Publisher, Subscriber
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.sim_clock import ClockFollower
from cograsp.runtime.clock import NS, SimClock
from cograsp.runtime.mission.supervisor import STALE_MOCAP
from tests.bus_helpers import ROOT, Proc, deploy_file

TASK = "configs/tasks/default.yaml"
BLOCKED_TASK = str(ROOT / "tests/configs/tasks/lab_blocked.yaml")
STOP_WITHIN = 0.150  # [s] of simulated time: both robots stop within 150 ms
WALL_LIMIT = 900.0   # [s] of wall time before a hang fails (a loaded 2-core host runs the simulation slower)
KILLED = re.compile(r"twin fault: (\S+) killed at ([\d.]+) s")


def cograsp(*args: str) -> list[str]:
    return [str(Path(sys.executable).parent / "cograsp"), *args]


def stamp(msg) -> float:
    return m.stamp_ns(msg.header) / NS


class Watch:
    """The test's side of the bus, on the twin's simulated clock (observing, not holding it): mission states,
    setpoints to both bases, object mocap samples, twin truth, each with its simulated time."""

    def __init__(self, deploy_path: Path):
        self.deploy = load_deploy(deploy_path)
        self.keys = k = Keys(self.deploy.fleet)
        self.session = s = open_session(self.deploy)
        self.clock = SimClock()
        self.observer = ClockFollower(s, k, self.clock, take_part=False)
        self.states: list[tuple[float, dict]] = []
        self.setpoints: dict[str, list] = {r.name: [] for r in self.deploy.robots}
        self.arm_setpoints = 0
        self.object_rx: list[float] = []  # stamps of the object's mocap samples [s]
        self.truth: dict[str, list] = {}
        c = self.clock
        self.subs = [Subscriber(s, k.mission_state, m.STRING,
                                lambda msg, _k, t: self.states.append((t, json.loads(msg.data))), clock=c),
                     Subscriber(s, k.mocap_body("object"), m.MOCAP_BODY,
                                lambda msg, _k, t: self.object_rx.append(stamp(msg.pose)), clock=c),
                     Subscriber(s, k.prefix + "/twin/truth/*", m.MOCAP_BODY, self._truth, clock=c),
                     Subscriber(s, k.prefix + "/*/arm/setpoint", m.ARM_SETPOINT, self._arm, clock=c)]
        for r in self.setpoints:
            self.subs.append(Subscriber(s, k.base_setpoint(r), m.BASE_SETPOINT, self._base(r), clock=c))
        self.fault_pub = Publisher(s, k.twin_fault, m.STRING, ESTOP)
        self.owner = declare_owner(s, k, "command")  # the runtime takes resume and abort from their owners only
        self.command_pub = Publisher(s, k.mission_command, m.STRING, ESTOP)

    def _base(self, robot):
        return lambda msg, _k, _t: self.setpoints[robot].append((stamp(msg), msg.vx, msg.vy, msg.x, msg.y))

    def _arm(self, _msg, _k, _t):
        self.arm_setpoints += 1

    def _truth(self, msg, key, _t):
        p = msg.pose.pose.position
        self.truth.setdefault(key.rsplit("/", 1)[1], []).append((stamp(msg.pose), p.x, p.y))

    def state_names(self) -> list[str]:
        return [s.get("state") for _, s in self.states]

    def wait_state(self, name: str, runtime: Proc, timeout: float = WALL_LIMIT) -> float:
        """Simulated time [s] at which the mission entered ``name``."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for t, s in self.states:
                if s.get("state") == name:
                    return t
            if runtime.p.poll() is not None:
                break
            time.sleep(0.02)
        raise AssertionError(f"mission never reached {name!r} (states: {self.state_names()}); runtime output:\n"
                             + runtime.output()[-3000:])

    def wait_sim(self, t: float, timeout: float = WALL_LIMIT) -> None:
        """Until the twin's clock has reached ``t`` [s]."""
        t_end = time.monotonic() + timeout
        while self.clock.now() < t:
            if time.monotonic() > t_end:
                raise AssertionError(f"simulated time still {self.clock.now():.3f} s, waiting for {t:.3f} s")
            time.sleep(0.01)

    def moving(self, robot: str) -> bool:
        sp = self.setpoints[robot]
        return bool(sp) and math.hypot(sp[-1][1], sp[-1][2]) > 0.02

    def first_hold_after(self, robot: str, t0: float) -> float:
        """Stamp of the first setpoint to ``robot`` after t0 with zero feed-forward velocity."""
        for t, vx, vy, _x, _y in self.setpoints[robot]:
            if t > t0 and vx == 0.0 and vy == 0.0:
                return t
        return math.inf

    def speed(self, body: str, t_from: float, t_to: float) -> float:
        """Largest true speed [m/s] of ``body`` between t_from and t_to (finite differences of the truth)."""
        pts = [(t, x, y) for t, x, y in self.truth.get(body, []) if t_from <= t <= t_to]
        assert len(pts) > 10, (body, t_from, t_to, len(pts))
        best = 0.0
        for (ta, xa, ya), (tb, xb, yb) in zip(pts, pts[5:]):  # ~40 ms apart at 120 Hz: mocap noise averages out
            best = max(best, math.hypot(xb - xa, yb - ya) / max(tb - ta, 1e-6))
        return best

    def fault(self, command: str) -> None:
        self.fault_pub.put(m.string_msg(command))

    def command(self, what: str) -> None:
        self.command_pub.put(m.string_msg(what))

    def wait_for(self, cond, timeout: float = WALL_LIMIT) -> dict:
        """The first mission state message (dict) for which ``cond`` holds, waiting up to ``timeout`` [s] of wall
        time."""
        t_end = time.monotonic() + timeout
        seen = 0
        while time.monotonic() < t_end:
            for _, s in self.states[seen:]:
                if cond(s):
                    return s
            seen = len(self.states)
            time.sleep(0.02)
        raise AssertionError(f"no such mission state in {timeout} s; states: {[s for _, s in self.states][-5:]}")

    def close(self):
        for s in self.subs:
            s.close()
        self.fault_pub.close()
        self.command_pub.close()
        self.owner.undeclare()
        self.observer.close()
        self.session.close()


def start(tmp_path: Path, task: str, run_args: tuple[str, ...] = (), on_stop: str = "abort"):
    dep = deploy_file(tmp_path)
    twin = Proc(cograsp("twin", "serve", task, "--deploy", str(dep), "--sim-time"))
    twin.wait_line("twin up", timeout=120)
    watch = Watch(dep)
    report = tmp_path / "mission.json"
    runtime = Proc(cograsp("-v", "run", task, "--deploy", str(dep), "--sim-time", "--on-stop", on_stop,
                           "--report", str(report), *run_args))
    return twin, watch, runtime, report


def wait_exit(runtime: Proc, watch: Watch, timeout: float = WALL_LIMIT) -> int:
    """The runtime's exit code; on a hang, fails with its last states and output rather than a bare timeout."""
    try:
        return runtime.p.wait(timeout)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"runtime still running after {timeout} s; last states: "
                             f"{[s for _, s in watch.states][-5:]}; runtime output:\n"
                             + runtime.output()[-4000:]) from None


def finish(twin: Proc, watch: Watch, runtime: Proc, timeout: float) -> int:
    try:
        rc = runtime.p.wait(timeout)
    finally:
        runtime.kill()
        twin.terminate(timeout=10)
        watch.close()
        print("the runtime's stops:", *[line for line in runtime.lines if "STOP (" in line], sep="\n")
    return rc


def test_demo_runs_the_whole_mission_and_the_object_reaches_the_goal_without_contact(tmp_path):
    from cograsp.sim_twin.demo import run_demo

    dep = deploy_file(tmp_path)
    r = run_demo(TASK, tmp_path / "demo", deploy=str(dep), gif=True, sim_time=True, timeout=WALL_LIMIT)
    mission = r.mission
    assert mission["outcome"] == "done", (mission.get("reason"), (tmp_path / "demo/runtime.log").read_text()[-3000:])
    states = [t["state"] for t in mission["transitions"]]
    assert states == ["wait_for_system", "situation", "candidates", "ranking", "verify", "approach", "reach",
                      "grasp", "lift", "transport", "place", "release", "retreat", "done"]
    assert all(t["outcome"] == "ok" for t in mission["transitions"])
    d = mission["decision"]
    assert 1 <= d["chosen_rank"] <= d["planner_calls"] <= 20
    assert d["m"] >= 2 and d["ranking_s"] > 0 and d["planning_s"] > 0
    assert d["reach"] == "joint_path", d["reach"]  # into the postures the planner tracked the transport from
    assert r.goal_distance <= 0.25, r.object_final
    assert r.contacts == [], r.contacts
    assert mission["tracking"]["transport"]["base_max_m"] < 0.15
    # in lockstep nothing is ever late: no stop at all, no late tick
    assert mission["stops"] == [], mission["stops"]
    assert mission["tracking"]["late_ticks"] == 0
    for name in ("report", "paths", "gif"):
        assert r.files[name].stat().st_size > 1000
    assert r.ok


def test_object_mocap_lost_mid_transport_stops_both_robots_within_150_ms_and_the_mission_resumes(tmp_path):
    twin, watch, runtime, report = start(tmp_path, TASK, on_stop="wait")
    try:
        t_transport = watch.wait_state("transport", runtime)
        watch.wait_sim(t_transport + 3.0)
        assert watch.moving("robot1") or watch.moving("robot2")
        watch.fault("mocap_off object")
        stopped = watch.wait_for(lambda s: "stopped" in s)
        t_last = max(watch.object_rx)
        assert "mocap of object" in stopped["stopped"] and stopped["state"] == "transport"
        holds = {r: watch.first_hold_after(r, t_last) - t_last for r in ("robot1", "robot2")}
        # the supervisor looks every 10 ms, at its next look past the 100 ms limit; ages read up to one step and one
        # look long (cograsp.runtime.bus.sim_clock): never later, at most 1/240 s + 10 ms earlier
        assert 0.100 - 0.010 - 1 / 240 - 1e-6 <= max(holds.values()) <= STOP_WITHIN, holds
        t_hold = t_last + max(holds.values())
        watch.wait_sim(t_hold + 1.3)
        for body in ("dingo1", "dingo2"):  # the bases brake within their acceleration limit and stand still
            assert watch.speed(body, t_hold + 0.6, t_hold + 1.2) < 0.03, body
        watch.command("resume")  # refused: the object is still not tracked
        blocked = watch.wait_for(lambda s: "blocked" in s)
        assert "mocap of object" in blocked["blocked"]
        n = len(watch.object_rx)
        watch.fault("mocap_on object")
        t_end = time.monotonic() + WALL_LIMIT
        while len(watch.object_rx) == n and time.monotonic() < t_end:
            time.sleep(0.01)
        watch.wait_sim(watch.object_rx[-1] + 0.3)  # tracked again for 0.3 s
        watch.command("resume")
        watch.wait_for(lambda s: "resumed" in s)
        rc = wait_exit(runtime, watch)
    finally:
        rc = finish(twin, watch, runtime, 5)
    rep = json.loads(report.read_text())
    assert rc == 0 and rep["outcome"] == "done", rep["reason"]
    assert len(rep["stops"]) == 1, rep["stops"]  # the injected loss, nothing else
    assert rep["stops"][0]["program"] == "transport" and "mocap of object" in rep["stops"][0]["reason"]
    assert rep["goal"]["reached"]


def test_resume_stale_resumes_by_itself_once_the_object_is_tracked_again(tmp_path):
    """The demo's ``--on-stop resume-stale``: the stop on the stale object pose holds both robots, and the mission
    goes on without a command once the pose is fresh again."""
    twin, watch, runtime, report = start(tmp_path, TASK, on_stop="resume-stale")
    try:
        t_transport = watch.wait_state("transport", runtime)
        watch.wait_sim(t_transport + 2.0)
        watch.fault("mocap_off object")
        stopped = watch.wait_for(lambda s: "stopped" in s)
        assert "mocap of object" in stopped["stopped"] and STALE_MOCAP in stopped["stopped"]
        watch.wait_sim(watch.clock.now() + 1.0)
        assert "resumed" not in watch.states[-1][1]  # held while the object is not tracked
        watch.fault("mocap_on object")
        resumed = watch.wait_for(lambda s: "resumed" in s)
        assert resumed.get("auto") is True
        rc = wait_exit(runtime, watch)
    finally:
        rc = finish(twin, watch, runtime, 5)
    rep = json.loads(report.read_text())
    assert rc == 0 and rep["outcome"] == "done", rep["reason"]
    assert len(rep["stops"]) == 1, rep["stops"]
    assert rep["stops"][0]["program"] == "transport" and rep["goal"]["reached"]


def test_a_killed_driver_stops_the_other_robot(tmp_path):
    twin, watch, runtime, report = start(tmp_path, TASK)
    try:
        t_approach = watch.wait_state("approach", runtime)
        t_end = time.monotonic() + WALL_LIMIT
        while not (watch.moving("robot1") or watch.moving("robot2")) and time.monotonic() < t_end:
            time.sleep(0.02)
        watch.wait_sim(max(t_approach, watch.clock.now()) + 0.5)
        mover = "robot1" if watch.moving("robot1") else "robot2"
        other = "robot2" if mover == "robot1" else "robot1"
        watch.fault(f"kill {other}/base")
        rc = wait_exit(runtime, watch)
    finally:
        rc = finish(twin, watch, runtime, 5)
    rep = json.loads(report.read_text())
    assert rc == 1 and rep["outcome"] == "stopped"
    assert f"driver {other}/base lost" in rep["reason"], rep["reason"]
    kills = [mt for mt in map(KILLED.search, twin.lines) if mt]
    assert [mt.group(1) for mt in kills] == [f"{other}/base"], twin.output()[-2000:]
    t_kill = float(kills[0].group(2))  # simulated time at which the twin killed it
    assert watch.first_hold_after(mover, t_kill) - t_kill <= STOP_WITHIN
    assert rep["stops"][0]["program"] == f"approach {mover}"


def test_no_feasible_pair_among_the_top_k_reports_and_moves_nothing(tmp_path):
    twin, watch, runtime, report = start(tmp_path, BLOCKED_TASK, ("-k", "5"))
    rc = finish(twin, watch, runtime, WALL_LIMIT)
    rep = json.loads(report.read_text())
    assert rc == 1 and rep["outcome"] == "failed"
    assert re.search(r"no feasible pair among the top 5 ranked pairs the prefilters leave possible \((\d+) searched,"
                     r" (\d+) proved infeasible at once\): nothing moved", rep["reason"]), rep["reason"]
    searched = int(re.search(r"\((\d+) searched", rep["reason"]).group(1))
    assert searched <= 5 and rep["decision"]["planned"] == searched
    assert rep["reason"].startswith("verify")
    assert [t["verdict"] for t in rep["decision"]["tried"]] != []
    assert all(v == [] for v in watch.setpoints.values()) and watch.arm_setpoints == 0
    assert "approach" not in watch.state_names()
    runtime_out = runtime.output()
    assert "no feasible pair among the top 5" in runtime_out


@pytest.mark.parametrize("bad, message", [
    ({"top_k": 0}, "top_k: must be 1 to 10000, got 0"),
    ({"usage": 1.5}, "usage: must be in (0, 1], got 1.5"),
    ({"rate": 5}, "rate: must be within [10, 500] Hz, got 5"),
    ({"timeouts": {"transprot": 3}}, "timeouts.transprot: unknown key 'transprot' (allowed: wait_for_system"),
    ({"speed": 1}, "speed: unknown key 'speed' (allowed: type, model, top_k"),
    ({"model": "nowhere.onnx"}, "model: model file 'nowhere.onnx' not found"),
])
def test_mission_config_errors_name_the_field_and_the_allowed_values(tmp_path, bad, message):
    from cograsp.runtime.errors import ConfigError
    from cograsp.runtime.mission.config import parse_mission

    with pytest.raises(ConfigError) as e:
        parse_mission(bad, tmp_path / "m.yaml")
    assert message in str(e.value)


def test_shipped_mission_config_loads_and_matches_the_defaults():
    from cograsp.runtime.mission.config import MissionConfig, load_mission

    cfg = load_mission("default")
    d = MissionConfig()
    assert cfg.model.name == "ce_planner.onnx" and cfg.model.exists()
    assert (cfg.top_k, cfg.max_screened, cfg.per_grasp_pair, cfg.rate, cfg.usage, cfg.arm, cfg.supervisor,
            cfg.timeouts) == \
        (d.top_k, d.max_screened, d.per_grasp_pair, d.rate, d.usage, d.arm, d.supervisor, d.timeouts)
