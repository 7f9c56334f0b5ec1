"""``cograsp twin serve`` over real Zenoh on 127.0.0.1: the twin in its own process, this test (or a runtime
process) on the other side, exactly as a runtime would meet the lab.

The twin runs on simulated time (``--sim-time``) and this process follows its clock in lockstep, its test thread
taking part (``cograsp.runtime.bus.sim_clock``): the twin steps only while the test waits on the clock, so rates, speeds
and the 150 ms bounds are measured in simulated time and hold on a loaded host. The real-time loop is measured by
``bench/twin_serve.py``.
"""

from __future__ import annotations

import math
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from bus_helpers import Proc, deploy_file, runtime

from cograsp.runtime.arm.poses import grasp_heights, grasp_tool_rotation
from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import AliveWatch, declare_owner, declare_runtime
from cograsp.runtime.bus.pubsub import ESTOP, SETPOINT, Publisher, Subscriber
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.sim_clock import ClockFollower
from cograsp.runtime.bus.stamps import Stamper
from cograsp.runtime.clock import NS, SimClock
from cograsp.runtime.config.robots import DEFAULT_ARM_MOUNT
from cograsp.runtime.geometry.rotations import matrix_quaternion
from cograsp.runtime.scene.tasks import load_task

CHASSIS_TOP = DEFAULT_ARM_MOUNT[2]

TASK = "configs/tasks/default.yaml"  # bases start at the two candidates farthest apart: (2.253, 1.626), (0.747, 0.774)
DEVICES = ("robot1/base", "robot1/arm", "robot2/base", "robot2/arm", "mocap")


def twin(path: Path, *args: str) -> Proc:
    exe = Path(sys.executable).parent / "cograsp"
    proc = Proc([str(exe), "twin", "serve", TASK, "--deploy", str(path), "--sim-time", *args])
    proc.wait_line("twin up", timeout=60)
    return proc


class View:
    """The test's side of the bus: mocap, truth, cmd_vel and status of everything, each with its stamp (the twin's
    simulated time of the step that sent it). This process follows the clock and holds it while its test thread
    runs."""

    def __init__(self, path: Path):
        self.deploy = load_deploy(path)
        self.keys = k = Keys(self.deploy.fleet)
        self.session = s = open_session(self.deploy)
        self.clock = c = SimClock()
        self.follower = ClockFollower(s, k, c)
        self.mocap: dict[str, list] = {}
        self.truth: dict[str, list] = {}
        self.cmd_vel: dict[str, list] = {}
        self.status: dict[str, list] = {}
        rec = lambda store, name: store.setdefault(name, []).append
        at = lambda header: m.stamp_ns(header) / NS
        self.subs = [
            Subscriber(s, k.mocap_bodies, m.MOCAP_BODY, lambda msg, key, _t: rec(self.mocap, key.rsplit("/", 1)[1])(
                (at(msg.pose.header), msg)), clock=c),
            Subscriber(s, k.prefix + "/twin/truth/*", m.MOCAP_BODY,
                       lambda msg, key, _t: rec(self.truth, key.rsplit("/", 1)[1])((at(msg.pose.header), msg)),
                       clock=c),
            Subscriber(s, k.prefix + "/twin/*/base/cmd_vel", m.TWIST_STAMPED,
                       lambda msg, key, _t: rec(self.cmd_vel, key.split("/")[-3])((at(msg.header), msg.twist)),
                       clock=c),
            *(Subscriber(s, key, m.DRIVER_STATUS,
                         lambda msg, key, _t: rec(self.status, msg.driver)((at(msg.header), msg)), clock=c)
              for key in (k.prefix + "/*/*/status", k.mocap_status)),
        ]
        self.alive = {d: AliveWatch(s, k.alive_driver(d), clock=c) for d in DEVICES}

    def position(self, body: str, store=None) -> np.ndarray:
        p = (store or self.truth)[body][-1][1].pose.pose.position
        return np.array([p.x, p.y, p.z])

    def last_status(self, driver: str):
        return self.status[driver][-1][1]

    def wait_until(self, pred, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] of simulated time (the twin steps meanwhile)."""
        return self.clock.wait_until(pred, timeout, poll=0.01)

    def close(self):
        for s in (*self.subs, *self.alive.values()):
            s.close()
        self.follower.close()
        self.session.close()


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    path = deploy_file(tmp_path_factory.mktemp("twin"))
    view = View(path)
    with view.clock.attach(), twin(path) as proc:  # simulated time passes only while the test waits on it
        view.follower.wait_started(30)
        assert all(w.wait(True, 20) for w in view.alive.values()), proc.output()
        assert view.wait_until(lambda: len(view.truth.get("dingo2", [])) > 0, 1.0)
        yield path, view, proc
    view.close()


class FakeRuntime:
    """The runtime's part played in this process: its token and setpoint publishers, stamped on the view's
    clock."""

    def __init__(self, view: View):
        self.view = view
        self.token = declare_runtime(view.session, view.keys)
        self.stamps = Stamper(clock=view.clock)
        self.pubs: dict[str, Publisher] = {}

    def base(self, robot: str, x, y, yaw=0.0, vx=0.0, vy=0.0) -> float:
        key = self.view.keys.base_setpoint(robot)
        pub = self.pubs.get(key) or self.pubs.setdefault(key, Publisher(self.view.session, key, m.BASE_SETPOINT,
                                                                         SETPOINT))
        st = self.stamps.next()
        pub.put(m.base_setpoint(st.seq, st.ns, x, y, yaw, vx, vy))
        return self.view.clock.now()

    def arm(self, robot: str, position, gripper: float) -> None:
        key = self.view.keys.arm_setpoint(robot)
        pub = self.pubs.get(key) or self.pubs.setdefault(key, Publisher(self.view.session, key, m.ARM_SETPOINT,
                                                                         SETPOINT))
        st = self.stamps.next()
        q = tuple(float(v) for v in matrix_quaternion(grasp_tool_rotation(np.asarray(position))))
        pub.put(m.arm_setpoint(st.seq, st.ns, m.MODE_POSE, position=position, quaternion_xyzw=q, gripper=gripper))

    def close(self):
        for p in self.pubs.values():
            p.close()
        self.token.undeclare()


def _speed(samples, t_from: float, t_to: float) -> float:
    """Mean speed [m/s] of a body between two times [s], from its truth samples."""
    sel = [(t, s.pose.pose.position) for t, s in samples if t_from <= t <= t_to]
    (t0, a), (t1, b) = sel[0], sel[-1]
    return math.hypot(b.x - a.x, b.y - a.y) / (t1 - t0)


def _wait_line(proc: Proc, text: str, timeout: float = 30.0) -> None:
    """Wait (wall time, the simulated clock held) for a line of the twin's output holding ``text``."""
    t_end = time.monotonic() + timeout
    while not any(text in line for line in proc.lines):
        if time.monotonic() > t_end:
            raise AssertionError(f"no line with {text!r} in {timeout} s:\n" + proc.output()[-3000:])
        time.sleep(0.01)


def test_tokens_status_and_mocap_like_the_lab(served):
    path, view, proc = served
    for d in ("robot1/base", "robot1/arm", "robot2/base", "robot2/arm", "mocap"):
        assert view.wait_until(lambda d=d: d in view.status, 0.2), d  # status at 10 Hz
        assert view.last_status(d).state in (m.STATE_IDLE, m.STATE_ACTIVE, m.STATE_STOPPED, m.STATE_ESTOP)
    n0 = {b: len(view.mocap[b]) for b in ("dingo1", "dingo2", "object")}
    view.clock.sleep(1.0)
    for body, n in n0.items():
        rate = len(view.mocap[body]) - n
        assert 119 <= rate <= 121, f"{body}: {rate} samples in 1 s of simulated time, expected 120"
        samples = [s for _, s in view.mocap[body][-100:]]
        assert all(s.valid for s in samples)
        steps = [b.seq - a.seq for a, b in zip(samples, samples[1:])]
        assert all(d == 1 for d in steps), steps  # in order, none lost
    # mocap = truth + noise of 0.5 mm per axis (the default): close, but not a copy
    truth = {s.seq: s for _, s in view.truth["dingo1"][-200:]}
    err = np.array([[s.pose.pose.position.x - truth[s.seq].pose.pose.position.x,
                     s.pose.pose.position.y - truth[s.seq].pose.pose.position.y]
                    for _, s in view.mocap["dingo1"][-100:] if s.seq in truth])
    assert len(err) > 50
    assert 0.0002 < float(np.std(err)) < 0.001
    # the object rests on its table (on its handles: 1 cm below grasp height) where the task puts it
    sit = load_task(TASK).situation
    p_obj = view.position("object")
    assert p_obj[:2] == pytest.approx(sit.T_world_object_start[:2], abs=0.005)
    assert p_obj[2] == pytest.approx(grasp_heights(sit).rest, abs=0.003)


def test_the_twin_steps_only_while_its_follower_waits(served):
    _, view, _ = served
    t0, n0 = view.clock.now(), len(view.truth["object"])
    time.sleep(0.5)  # this thread runs (half a second of wall time): the twin must not step
    assert view.clock.now() == t0
    # a sample of a step before t0 may still arrive (it can overtake its clock message); none of a later step
    late = [t for t, _ in view.truth["object"][n0:]]
    assert all(t <= t0 + 1e-9 for t in late), (t0, late)
    view.clock.sleep(0.25)
    t1 = view.clock.now()
    assert t1 == pytest.approx(t0 + 0.25, abs=1 / 240)
    stepped = [t for t, _ in view.truth["object"] if t0 + 1e-9 < t <= t1 + 1e-9]
    assert len(stepped) == pytest.approx(30, abs=1)  # 120 Hz (the last may still be on its way)


@pytest.mark.slow  # ~6 s: the reach from the home posture alone takes 2.9 s at the joints' speed limit
def test_arm_grasps_lifts_and_releases_the_object(served):
    # runs before the base tests move robot 1 away from its start next to the object
    _, view, proc = served
    sit = load_task(TASK).situation
    rt = FakeRuntime(view)
    clock = view.clock
    try:
        obj = view.truth["object"][-1][1].pose.pose
        yaw = m.quaternion_yaw(obj.orientation)
        c, s = math.cos(yaw), math.sin(yaw)
        p_grasp = np.array([[obj.position.x + c * x - s * y, obj.position.y + s * x + c * y]
                            for x, y in sit.object.grasp_points])
        base = view.position("dingo1")
        k = int(np.argmin(np.linalg.norm(p_grasp - base[:2], axis=1)))
        rel = np.r_[p_grasp[k] - base[:2], obj.position.z - CHASSIS_TOP]  # arm base frame (base yaw 0)

        def hold(position, gripper, seconds):
            t_end = clock.now() + seconds
            while clock.now() < t_end:
                rt.arm("robot1", tuple(position), gripper)
                clock.sleep(0.02)

        hold(rel + [0, 0, 0.10], 0.0, 3.2)   # above the handle
        hold(rel, 0.0, 0.9)                  # down onto it
        hold(rel, 1.0, 0.6)                  # close
        assert view.last_status("robot1/arm").detail.endswith(f"holding object.grasp_{k}"), proc.output()
        z0 = view.position("object")[2]
        hold(rel + [0, 0, 0.06], 1.0, 0.8)   # lift this end by 6 cm: the bar pivots on its other end
        assert view.position("object")[2] - z0 > 0.02
        hold(rel + [0, 0, 0.06], 0.0, 0.8)   # release: the bar drops back onto the table
        assert "holding" not in view.last_status("robot1/arm").detail
        assert view.position("object")[2] == pytest.approx(z0, abs=0.003)
    finally:
        rt.close()


def test_bad_payloads_are_counted_never_crash(served):
    _, view, proc = served
    rt = FakeRuntime(view)
    try:
        before = view.last_status("robot2/arm").rejected
        raw = view.session.declare_publisher(view.keys.arm_setpoint("robot2"))
        raw.put(b"\x00\x01\x00\x00\x07\x07")
        raw.put(m.encode(m.base_setpoint(1, view.clock.time_ns(), 0, 0, 0), m.BASE_SETPOINT))
        wrong = Publisher(view.session, view.keys.arm_setpoint("robot2"), m.TWIST_STAMPED, SETPOINT)
        wrong.put(m.twist_stamped(view.clock.time_ns(), 1, 2, 3))
        assert view.wait_until(lambda: view.last_status("robot2/arm").rejected >= before + 3, 0.5), \
            view.last_status("robot2/arm")
        assert proc.p.poll() is None
        n = len(view.mocap["object"])
        assert view.wait_until(lambda: len(view.mocap["object"]) > n + 10, 0.2)  # still serving
        raw.undeclare()
        wrong.close()
    finally:
        rt.close()


def test_base_follows_setpoints_and_stops_within_150_ms_of_the_last(served):
    _, view, proc = served
    rt = FakeRuntime(view)
    clock = view.clock
    try:
        # setpoints are refused until the twin has seen the runtime's token
        t_rt = clock.now()
        assert view.wait_until(lambda: any(t > t_rt and st.runtime_alive
                                           for t, st in view.status.get("robot1/base", [])), 1.0)
        x0, y0, _ = view.position("dingo1")
        v = 0.3  # [m/s] a ramp along +x, with its feed-forward
        t_start = clock.now()
        t, t_last = 0.0, t_start
        while t < 1.2:
            t = clock.now() - t_start
            t_last = rt.base("robot1", x0 + v * t, y0, 0.0, vx=v)
            clock.sleep(0.02)
        target = x0 + v * t
        p_mocap, p_true = view.position("dingo1", view.mocap), view.position("dingo1")
        assert p_mocap[0] == pytest.approx(target, abs=0.03)
        assert p_mocap[1] == pytest.approx(y0, abs=0.01)
        assert np.linalg.norm(p_mocap - p_true) < 0.004  # mocap reports the base within its noise
        assert _speed(view.truth["dingo1"], t_last - 0.6, t_last) == pytest.approx(v, abs=0.05)
        st = view.last_status("robot1/base")
        assert st.state == m.STATE_ACTIVE and st.accepted > 40 and max(abs(x) for x in st.sent) <= 1.3
        assert view.wait_until(lambda: any(tt > t_last and tw.linear.x == 0.0 for tt, tw in view.cmd_vel["robot1"]),
                               1.0)
        t_stop = next(tt for tt, tw in view.cmd_vel["robot1"] if tt > t_last and tw.linear.x == 0.0)
        # the watchdog looks every 10 ms: the setpoint is 100 ms old at most one look and one step later; never
        # sooner (simulated time steps by 1/240 s, so the stop can fall on 100 ms itself, up to float rounding)
        assert 0.100 - 1e-9 < t_stop - t_last <= 0.100 + 0.010 + 2 / 240, f"stop {1e3 * (t_stop - t_last):.1f} ms after"
        # the controller ramps down at 1 m/s^2: at rest 0.3 s after the stop
        clock.sleep(0.6)
        assert _speed(view.truth["dingo1"], t_stop + 0.4, t_stop + 0.55) < 0.01
        st = view.last_status("robot1/base")
        assert st.state == m.STATE_STOPPED and "older than 100 ms" in st.detail
    finally:
        rt.close()


def test_base_stops_when_the_runtime_process_is_killed(served):
    path, view, proc = served
    clock = view.clock
    x0, y0, _ = view.position("dingo2")
    with runtime(path, "--sim-time", "--robot", "robot2", "--duration", "-1", "--target", f"{x0:.4f}",
                 f"{y0 - 0.4:.4f}", "0") as rt:
        rt.wait_line("READY")
        assert view.wait_until(lambda: view.position("dingo2")[1] < y0 - 0.05, 3.0)
        n_lines = len(proc.lines)
        t_kill = clock.now()  # this thread holds the clock from here until it waits on it
        rt.kill()
    _wait_line(proc, "robot2/base stopped: runtime liveliness lost")
    assert not any("robot2/base stopped" in line for line in proc.lines[n_lines:] if "liveliness" not in line)
    assert view.wait_until(lambda: any(t >= t_kill and tw.linear.y == 0.0 for t, tw in view.cmd_vel["robot2"]), 1.0)
    t_stop = next(t for t, tw in view.cmd_vel["robot2"] if t >= t_kill and tw.linear.y == 0.0)
    assert t_stop - t_kill <= 0.150, f"stop {1000 * (t_stop - t_kill):.0f} ms after SIGKILL"
    clock.sleep(0.8)
    assert _speed(view.truth["dingo2"], t_stop + 0.6, t_stop + 0.75) < 0.01
    st = view.last_status("robot2/base")
    assert st.state == m.STATE_STOPPED and "runtime liveliness lost" in st.detail and not st.runtime_alive


def test_estop_halts_the_bases_at_once_and_latches_until_released(served):
    _, view, proc = served
    rt = FakeRuntime(view)
    clock = view.clock
    estop = Publisher(view.session, view.keys.estop, m.BOOL, ESTOP)
    foreign = m.status_rejects(view.last_status("robot1/base")).get(m.Reject.FOREIGN, 0)
    estop.put(m.bool_msg(True))  # this session holds no e-stop owner token yet: refused
    assert view.wait_until(lambda: m.status_rejects(view.last_status("robot1/base")).get(m.Reject.FOREIGN, 0)
                           == foreign + 1, 0.5)
    assert view.last_status("robot1/base").state != m.STATE_ESTOP
    owner = declare_owner(view.session, view.keys, "estop")  # only the e-stop's owners may latch or release it
    try:
        x0, y0, _ = view.position("dingo1")
        t_start = clock.now()
        while clock.now() - t_start < 0.6:
            rt.base("robot1", x0 - 0.5, y0)  # back towards its start
            clock.sleep(0.02)
        assert _speed(view.truth["dingo1"], clock.now() - 0.15, clock.now()) > 0.2
        t_sent = clock.now()
        # latched once the twin has seen the owner token (sent again every 10 ms until then; status at 10 Hz)
        assert view.wait_until(lambda: (estop.put(m.bool_msg(True)),
                                        view.last_status("robot1/base").state == m.STATE_ESTOP)[1], 0.5)
        assert clock.now() - t_sent < 0.2
        t_e = clock.now()
        while clock.now() - t_e < 0.4:  # setpoints keep coming: refused while the e-stop is latched
            rt.base("robot1", x0 - 0.5, y0)
            clock.sleep(0.02)
        assert _speed(view.truth["dingo1"], t_e + 0.01, t_e + 0.4) < 0.005, proc.output()[-2000:]
        assert all(view.last_status(d).state == m.STATE_ESTOP for d in ("robot1/base", "robot2/base"))
        estop.put(m.bool_msg(False))
        assert view.wait_until(lambda: view.last_status("robot1/base").state == m.STATE_STOPPED, 0.5)
    finally:
        estop.put(m.bool_msg(False))
        view.wait_until(lambda: view.last_status("robot1/base").state != m.STATE_ESTOP, 0.5)
        estop.close()
        owner.undeclare()
        rt.close()


def test_mocap_dropouts_are_invalid_samples(tmp_path):
    path = deploy_file(tmp_path)
    view = View(path)
    try:
        with view.clock.attach(), twin(path, "--dropout", "0.3", "--dropout-length", "4", "--noise", "0",
                                        "--angle-noise", "0"):
            view.follower.wait_started(30)
            assert view.alive["mocap"].wait(True, 20)
            view.clock.sleep(1.5)
        samples = [s for _, s in view.mocap["dingo1"]]
        assert len(samples) == pytest.approx(180, abs=2)
        # an invalid sample is still sent: skipping them would leave a gap per burst (dozens here)
        steps = [b.seq - a.seq for a, b in zip(samples, samples[1:])]
        assert all(d == 1 for d in steps), steps
        invalid = [s for s in samples if not s.valid]
        assert 0.15 < len(invalid) / len(samples) < 0.45
        assert all(math.isnan(s.pose.pose.position.x) and math.isnan(s.pose.pose.orientation.w) for s in invalid)
        assert all(math.isfinite(s.pose.pose.position.x) for s in samples if s.valid)
        runs, run = [], 0
        for s in samples:
            if not s.valid:
                run += 1
            elif run:
                runs.append(run)
                run = 0
        assert np.mean(runs) > 2.0  # bursts, as occlusions come
    finally:
        view.close()


def test_bad_options_name_the_option_and_the_allowed_values(capsys):
    from cograsp.sim_twin.backends.mocap_model import MocapModel, MocapNoise
    from cograsp.sim_twin.backends.server import ServeOptions, TwinServeError, TwinServer

    sit, deploy = load_task(TASK).situation, load_deploy("loopback")
    with pytest.raises(TwinServeError, match=r"--object-body 'crate' is not a mocap body .*bodies: dingo1, "
                                             r"dingo2, object\)"):
        TwinServer(sit, deploy, ServeOptions(object_body="crate"))
    with pytest.raises(TwinServeError, match=r"--bases: robot 2 at \(9.00, 1.00\) is outside the map"):
        TwinServer(sit, deploy, ServeOptions(bases=((2.25, 1.63), (9.0, 1.0))))
    with pytest.raises(TwinServeError, match=r"--bases: robot1\.\w+ starts in contact with table_1 \(\d+ mm deep\)"):
        TwinServer(sit, deploy, ServeOptions(bases=((1.5, 1.2), (0.75, 0.77))))
    with pytest.raises(ValueError, match=r"dropout must be in \[0, 1\)"):
        MocapModel(("a",), MocapNoise(dropout=1.0))
    # the robots never run on simulated time: neither the twin nor the runtime takes it on a lab config
    with pytest.raises(TwinServeError, match=r"--sim-time: .*lab.yaml is a lab deploy config"):
        TwinServer(sit, load_deploy("configs/deploy/lab.yaml"), ServeOptions(sim_time=True))
    from cograsp.runtime.cli.main import main

    assert main(["run", TASK, "--deploy", "configs/deploy/lab.yaml", "--sim-time"]) == 2
    assert "--sim-time: configs/deploy/lab.yaml is a lab deploy config" in capsys.readouterr().err


def test_dropout_model_share_and_burst_length():
    from cograsp.sim_twin.backends.mocap_model import MocapModel, MocapNoise

    model = MocapModel(("a",), MocapNoise(0.0, 0.0, dropout=0.2, dropout_length=5.0), seed=1)
    valid = [model.observe("a", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))[2] for _ in range(20000)]
    lost = 1.0 - np.mean(valid)
    assert lost == pytest.approx(0.2, abs=0.02)
    starts = sum(1 for a, b in zip(valid, valid[1:]) if a and not b)
    assert (len(valid) - sum(valid)) / starts == pytest.approx(5.0, rel=0.15)


def test_a_slow_step_is_logged_with_where_its_time_went(tmp_path, caplog):
    from cograsp.sim_twin.backends.server import TwinServer

    server = TwinServer(load_task(TASK).situation, load_deploy(deploy_file(tmp_path)))
    try:
        arm = server.arms[0]
        control = arm.control

        def slow_control(dt):  # an IK solve that takes 40 ms
            time.sleep(0.04)
            control(dt)

        arm.control = slow_control
        with caplog.at_level("WARNING", logger="cograsp.sim_twin.backends.server"):
            stats = server.run(duration=0.3)
    finally:
        server.close()
    slow = [r.getMessage() for r in caplog.records if r.getMessage().startswith("slow step")]
    assert slow and all(re.search(rf"{arm.name} 4\d\.\d", s) for s in slow), slow
    assert stats.stalls >= 1 and any("loop stall" in r.getMessage() for r in caplog.records)
