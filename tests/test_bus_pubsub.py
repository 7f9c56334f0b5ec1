"""Publishers, subscribers and liveliness between two processes over tcp/127.0.0.1."""

from __future__ import annotations

import sys
import time

import zenoh
from bus_helpers import PROCS, Proc, deploy_file, wait_until

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import AliveWatch, declare_token
from cograsp.runtime.bus.pubsub import Subscriber
from cograsp.runtime.bus.session import open_session


def _peer(mode, path):
    return Proc([sys.executable, str(PROCS / "bus_peer.py"), mode, str(path)])


def test_bad_payloads_counted_good_ones_delivered_with_qos(tmp_path):
    path = deploy_file(tmp_path)
    d = load_deploy(path)
    keys = Keys(d.fleet)
    got, qos = [], []
    with open_session(d, "mocap") as session:
        def on(msg, key, t):
            got.append(msg)

        sub = Subscriber(session, keys.base_setpoint("robot1"), m.BASE_SETPOINT, on,
                         validate=lambda msg: None if m.all_finite(msg.x) else m.Rejection(m.Reject.NON_FINITE, "x"))
        raw = session.declare_subscriber(keys.base_setpoint("robot1"),
                                         lambda s: qos.append((s.priority, s.congestion_control, s.express)))
        token = declare_token(session, keys.alive_driver("mocap"))
        with _peer("publish", path) as peer:
            peer.wait_line("SENT")
            assert wait_until(lambda: sub.accepted + sub.rejected >= 9, 3.0), (sub.accepted, sub.rejected)
        assert [g.seq for g in got] == [1, 2, 3, 4, 5]
        assert sub.rejected == 4
        # the unnamed payloads (junk, an arm setpoint) are refused for naming no type before anything is decoded
        assert sub.rejects == {m.Reject.WRONG_TYPE: 3, m.Reject.NON_FINITE: 1}
        assert qos[0] == (zenoh.Priority.REAL_TIME, zenoh.CongestionControl.DROP, True)
        token.undeclare()
        raw.undeclare()
        sub.close()


def test_killed_process_token_gone_within_ms(tmp_path):
    path = deploy_file(tmp_path)
    d = load_deploy(path)
    with open_session(d) as session:
        watch = AliveWatch(session, Keys(d.fleet).alive_runtime)
        with _peer("token", path) as peer:
            peer.wait_line("READY")
            assert watch.wait(True, 5.0)
            t_kill = time.monotonic()
            peer.p.kill()
            assert watch.wait(False, 2.0)
            gone_after = watch.since - t_kill
        watch.close()
    assert watch.appeared == 1
    assert gone_after < 0.1, f"token of a killed process went after {gone_after * 1000:.0f} ms"
