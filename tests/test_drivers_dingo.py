"""Dingo-O adapter over real Zenoh on 127.0.0.1 between processes; only the ROS side is faked (rosbags decodes
the CDR it receives)."""

from __future__ import annotations

import math
import time

import pytest
from bus_helpers import deploy_file, driver, runtime, wait_until
from mocks.fake_ros import FakeRosSide

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import MAX_SETPOINT_TIMEOUT, load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import AliveWatch, declare_owner
from cograsp.runtime.bus.pubsub import SETPOINT, STATUS, Publisher, Subscriber
from cograsp.runtime.bus.session import open_session

# mock mocap puts dingo1 at (1.0, 2.0), yaw 0 (configs/deploy/loopback.yaml)


class Bench:
    """The test's own bus view: the fake ROS side of dingo1, its status, and a raw publisher."""

    def __init__(self, path):
        self.deploy = load_deploy(path)
        self.keys = Keys(self.deploy.fleet)
        self.session = open_session(self.deploy)
        self.ros = FakeRosSide(self.session, "dingo1")
        self.status: list = []
        self.status_sub = Subscriber(self.session, self.keys.base_status("robot1"), m.DRIVER_STATUS,
                                     lambda msg, k, t: self.status.append(msg))
        self.setpoint_rx: list[tuple[float, int]] = []
        self.sp_sub = Subscriber(self.session, self.keys.base_setpoint("robot1"), m.BASE_SETPOINT,
                                 lambda msg, k, t: self.setpoint_rx.append((t, msg.seq)))
        self.driver_alive = AliveWatch(self.session, self.keys.alive_driver("robot1/base"))

    def close(self):
        for s in (self.status_sub, self.sp_sub, self.driver_alive, self.ros):
            s.close()
        self.session.close()


@pytest.fixture
def bench_of(tmp_path):
    made = []

    def make(**safety):
        path = deploy_file(tmp_path, safety=safety or None)
        b = Bench(path)
        made.append(b)
        return path, b

    yield make
    for b in made:
        b.close()


def _first_zero_after(twists, t0):
    return next((t for t, vx, vy, wz in twists if t > t0 and vx == vy == wz == 0.0), None)


def test_pose_loop_clamped_cdr_and_stop_after_last_setpoint(bench_of):
    path, b = bench_of()
    with driver("dingo", path) as drv, driver("mocap", path) as mocap:
        assert b.driver_alive.wait(True, 15), drv.output()
        # target 0.6 m ahead in x and a big feed-forward: the loop asks for far more than the limits allow
        target = ["--target", "1.6", "2.0", "0.0", "3.0", "0", "0"]
        with runtime(path, "--duration", "0.6", "--hold", "1.0", *target) as rt:
            last = rt.wait_line("LAST")
            t_last_sent = float(last.split()[2])
            assert wait_until(lambda: b.ros.twists() and _first_zero_after(b.ros.twists(), t_last_sent), 2.0)
        mocap.kill()
    tw = b.ros.twists()
    moving = [x for x in tw if x[0] < t_last_sent and x[1] > 0]
    assert len(moving) >= 15, f"expected ~30 cmd_vel at 50 Hz, got {len(moving)}"
    cfg = b.deploy.robot("robot1").base
    # CDR decodes as TwistStamped with the clamped values: speed ramps at <= 1.0 m/s^2, never above 1.3 m/s
    vx = [x[1] for x in moving]
    assert max(vx) <= cfg.max_speed + 1e-9
    steps = [b2 - a for a, b2 in zip(vx, vx[1:])]
    assert max(steps) <= cfg.max_accel * 2.0 / cfg.rate + 1e-9
    assert all(abs(x[2]) < 1e-9 and abs(x[3]) < 1e-9 for x in moving), "no y or yaw error: vy = wz = 0"
    assert b.ros.undecodable == 0
    # what the driver reported as sent is what the ROS side decoded
    active = [s for s in b.status if s.state == m.STATE_ACTIVE and len(s.sent) == 3]
    assert active and any(s.clamped for s in active)
    decoded = {round(x[1], 12) for x in tw}
    assert any(round(float(s.sent[0]), 12) in decoded for s in active)
    # and it stopped within 150 ms of the last setpoint
    t_last_rx = max(t for t, _ in b.setpoint_rx)
    t_zero = _first_zero_after(tw, t_last_rx)
    assert t_zero is not None and t_zero - t_last_rx <= 0.150, f"stop after {(t_zero or math.inf) - t_last_rx:.3f} s"
    assert t_zero - t_last_sent <= 0.150
    after = [x for x in tw if x[0] >= t_zero]
    assert all(x[1] == x[2] == x[3] == 0.0 for x in after), "nothing but zeros after the stop"


def test_stops_when_runtime_killed(bench_of):
    # the longest setpoint timeout a config may set (0.5 s): only the liveliness token can explain a stop within 150 ms
    path, b = bench_of(setpoint_timeout=MAX_SETPOINT_TIMEOUT)
    with driver("dingo", path) as drv, driver("mocap", path):
        assert b.driver_alive.wait(True, 15), drv.output()
        with runtime(path, "--duration", "-1", "--target", "1.3", "2.0", "0.0") as rt:
            rt.wait_line("READY")
            assert wait_until(lambda: len(b.ros.twists()) > 10, 5.0), drv.output()
            t_kill = time.monotonic()
            rt.p.kill()  # SIGKILL: no goodbye, the TCP link just drops
            rt.p.wait()
            assert wait_until(lambda: _first_zero_after(b.ros.twists(), t_kill), 1.0), drv.output()
        assert wait_until(lambda: any(s.detail == "runtime liveliness lost" and s.state == m.STATE_STOPPED
                                      and not s.runtime_alive for s in b.status), 1.0), drv.output()
    t_zero = _first_zero_after(b.ros.twists(), t_kill)
    assert t_zero - t_kill <= 0.150, f"stopped {t_zero - t_kill:.3f} s after the kill"


def test_malformed_and_wrong_type_rejected_and_counted(bench_of):
    path, b = bench_of()
    raw = b.session.declare_publisher(b.keys.base_setpoint("robot1"))
    wrong = Publisher(b.session, b.keys.base_setpoint("robot1"), m.TWIST_STAMPED, SETPOINT)
    junk_status = Publisher(b.session, b.keys.estop, m.TWIST_STAMPED, STATUS)
    with driver("dingo", path) as drv, driver("mocap", path):
        assert b.driver_alive.wait(True, 15), drv.output()
        with runtime(path, "--duration", "1.5", "--hold", "0.5", "--target", "1.0", "2.0", "0.0") as rt:
            rt.wait_line("READY")
            time.sleep(0.2)
            for payload in (b"", b"\x00\x01\x00\x00garbage", bytes(range(256)) * 4):
                raw.put(payload)
            wrong.put(m.twist_stamped(time.time_ns(), 1.0, 0.0, 0.0))     # wrong type, named in the encoding
            raw.put(m.encode(m.twist_stamped(time.time_ns(), 1.0, 0.0, 0.0), m.TWIST_STAMPED))  # wrong, unnamed
            raw.put(m.encode(m.base_setpoint(10**9, time.time_ns(), math.nan, 0, 0), m.BASE_SETPOINT))  # NaN
            junk_status.put(m.twist_stamped(time.time_ns(), 0, 0, 0))     # junk on the e-stop key
            assert wait_until(lambda: b.status and b.status[-1].rejected >= 7, 3.0), [s.rejected for s in b.status]
            n_before = len(b.ros.twists())
            assert wait_until(lambda: len(b.ros.twists()) > n_before + 5, 2.0), "still driving after the junk"
            rt.wait_line("LAST")
        assert drv.p.poll() is None, "the driver survived"
        assert drv.terminate() == 0
    final = b.status[-1]
    assert final.rejected >= 7 and final.state != m.STATE_ESTOP
    assert "payloads rejected" in drv.output()


def test_estop_latches_and_releases(bench_of):
    path, b = bench_of()
    owner = declare_owner(b.session, b.keys, "estop")  # the driver takes the e-stop from its owners only
    estop = Publisher(b.session, b.keys.estop, m.BOOL, SETPOINT)
    with driver("dingo", path) as drv, driver("mocap", path):
        assert b.driver_alive.wait(True, 15), drv.output()
        with runtime(path, "--duration", "1.2", "--hold", "0.3", "--target", "1.5", "2.0", "0.0") as rt:
            rt.wait_line("READY")
            assert wait_until(lambda: len(b.ros.twists()) > 5, 3.0)
            t_e = time.monotonic()
            estop.put(m.bool_msg(True))
            assert wait_until(lambda: b.ros.estop and b.ros.estop[-1].msg.data, 1.0)
            assert wait_until(lambda: _first_zero_after(b.ros.twists(), t_e), 1.0)
            time.sleep(0.3)
            t_z = _first_zero_after(b.ros.twists(), t_e)
            assert all(x[1] == 0.0 for x in b.ros.twists() if x[0] >= t_z), "setpoints ignored while e-stopped"
            estop.put(m.bool_msg(False))
            assert wait_until(lambda: not b.ros.estop[-1].msg.data, 1.0)
            rt.wait_line("LAST")
    owner.undeclare()
    assert b.ros.estop[0].t - t_e < 0.15


def test_holds_still_without_mocap(bench_of):
    path, b = bench_of()
    with driver("dingo", path) as drv:  # no mocap driver: the loop has no pose to close on
        assert b.driver_alive.wait(True, 15), drv.output()
        with runtime(path, "--duration", "0.5", "--hold", "0.3", "--target", "5.0", "2.0", "0.0", "1.0") as rt:
            rt.wait_line("LAST")
        assert wait_until(lambda: any(s.detail == "no fresh mocap pose: holding still" for s in b.status), 1.0)
    tw = b.ros.twists()
    assert len(tw) >= 15, "it keeps sending, zeros"
    assert all(x[1] == x[2] == x[3] == 0.0 for x in tw)
