"""Gen3-lite adapter in its own process against a fake ``kortex_api`` that records calls; the bus is real."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest
from bus_helpers import MOCKS, deploy_file, driver, runtime, wait_until

from cograsp.runtime.bus.deploy import MAX_SETPOINT_TIMEOUT, load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import AliveWatch
from cograsp.runtime.bus.session import open_session


def _calls(log: Path) -> list[dict]:
    if not log.exists():
        return []
    return [json.loads(line) for line in log.read_text().splitlines() if line.strip()]


@pytest.fixture
def arm(tmp_path):
    path = deploy_file(tmp_path)
    deploy = load_deploy(path)
    session = open_session(deploy)
    alive = AliveWatch(session, Keys(deploy.fleet).alive_driver("robot1/arm"))
    log = tmp_path / "kortex.jsonl"
    env = {"PYTHONPATH": str(MOCKS), "FAKE_KORTEX_LOG": str(log), "KINOVA_CREDENTIALS": "admin:secret"}
    yield path, alive, log, env
    alive.close()
    session.close()


def test_twist_clamped_then_stop_within_150ms(arm):
    path, alive, log, env = arm
    with driver("kinova", path, env=env) as drv:
        assert alive.wait(True, 15), drv.output()
        # 0.6 m/s asked, the arm allows 0.3 m/s; gripper beyond its range
        with runtime(path, "--kind", "arm", "--duration", "0.5", "--hold", "0.5",
                     "--target", "0.6", "0", "0", "0", "0", "0.5", "1.7") as rt:
            t_last = float(rt.wait_line("LAST").split()[2])
            assert wait_until(lambda: any(c["call"] == "Stop" and c["t"] > t_last for c in _calls(log)), 1.0)
        assert drv.terminate() == 0
    calls = _calls(log)
    names = [c["call"] for c in calls]
    assert names[:4] == ["RouterClient", "TCPTransport.connect", "CreateSession", "SetServoingMode"]
    assert calls[1]["args"] == {"ip": "127.0.0.1", "port": 10000}
    assert calls[2]["args"]["username"] == "admin"
    twists = [c for c in calls if c["call"] == "SendTwistCommand"]
    assert len(twists) >= 15
    for c in twists:
        tw = c["args"]["twist"]
        assert tw["linear_x"] == pytest.approx(0.3) and tw["linear_y"] == 0.0
        assert tw["angular_z"] == pytest.approx(math.degrees(0.5))
        assert c["args"]["reference_frame"] == 3 and c["args"]["duration"] == 0
    grip = [c for c in calls if c["call"] == "SendGripperCommand"]
    assert len(grip) == 1, "the same gripper target is sent once"
    assert grip[0]["args"]["gripper"]["finger"][0]["value"] == 1.0
    stop = next(c for c in calls if c["call"] == "Stop" and c["t"] > t_last)
    assert stop["t"] - t_last <= 0.150, f"Stop() {stop['t'] - t_last:.3f} s after the last setpoint"
    assert not [c for c in calls if c["call"] == "SendTwistCommand" and c["t"] > stop["t"]]
    assert names[-2:] == ["CloseSession", "TCPTransport.disconnect"]


def test_stop_when_runtime_killed(tmp_path):
    path = deploy_file(tmp_path, safety={"setpoint_timeout": MAX_SETPOINT_TIMEOUT})
    deploy = load_deploy(path)
    session = open_session(deploy)
    alive = AliveWatch(session, Keys(deploy.fleet).alive_driver("robot1/arm"))
    log = tmp_path / "kortex.jsonl"
    env = {"PYTHONPATH": str(MOCKS), "FAKE_KORTEX_LOG": str(log), "KINOVA_CREDENTIALS": "admin:secret"}
    try:
        with driver("kinova", path, env=env) as drv:
            assert alive.wait(True, 15), drv.output()
            with runtime(path, "--kind", "arm", "--duration", "-1", "--target", "0.1") as rt:
                assert wait_until(lambda: sum(c["call"] == "SendTwistCommand" for c in _calls(log)) > 5, 5.0)
                t_kill = time.monotonic()
                rt.p.kill()
                rt.p.wait()
                assert wait_until(lambda: any(c["call"] == "Stop" and c["t"] > t_kill for c in _calls(log)), 1.0)
        stop = next(c for c in _calls(log) if c["call"] == "Stop" and c["t"] > t_kill)
        assert stop["t"] - t_kill <= 0.150
    finally:
        alive.close()
        session.close()


def test_missing_kortex_is_a_clear_error(tmp_path):
    path = deploy_file(tmp_path)
    with driver("kinova", path, env={"KINOVA_CREDENTIALS": "a:b"}) as drv:
        rc = drv.p.wait(30)
        drv._t.join(2)
    assert rc == 2
    assert "cograsp driver: error: kortex_api is not installed" in drv.output()
    assert "docs/deploy.md" in drv.output()


def test_unreachable_arm_and_missing_credentials(tmp_path):
    path = deploy_file(tmp_path)
    with driver("kinova", path, env={"PYTHONPATH": str(MOCKS), "KINOVA_CREDENTIALS": "a:b",
                                     "FAKE_KORTEX_FAIL_CONNECT": "1"}) as drv:
        assert drv.p.wait(30) == 2
        drv._t.join(2)
    assert "cannot reach the Gen3-lite at 127.0.0.1:10000" in drv.output()
    with driver("kinova", path, env={"PYTHONPATH": str(MOCKS), "KINOVA_CREDENTIALS": ""}) as drv:
        assert drv.p.wait(30) == 2
        drv._t.join(2)
    assert "set KINOVA_CREDENTIALS=user:password" in drv.output()
