"""Motion-capture adapter in its own process: the real ``motioncapture`` mock backend, and a scripted source
with dropouts; samples checked over Zenoh."""

from __future__ import annotations

import math
import sys
import threading

import pytest
from bus_helpers import MOCKS, Proc, deploy_file, driver, wait_until
from mocks.scripted_mocap import ABSENT, CYCLE, NAN_POS, ZERO_QUAT, scripted_x

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import AliveWatch
from cograsp.runtime.bus.pubsub import Subscriber
from cograsp.runtime.bus.session import open_session

pytest.importorskip("motioncapture")  # in the dev and lab extras


class Samples:
    def __init__(self, path):
        self.deploy = load_deploy(path)
        self.keys = Keys(self.deploy.fleet)
        self.session = open_session(self.deploy)
        self.by_body: dict[str, list] = {}
        self._lock = threading.Lock()
        self.sub = Subscriber(self.session, self.keys.mocap_bodies, m.MOCAP_BODY, self._on)
        self.alive = AliveWatch(self.session, self.keys.alive_driver("mocap"))

    def _on(self, msg, key, t):
        with self._lock:
            self.by_body.setdefault(key.rsplit("/", 1)[1], []).append(msg)

    def count(self, body):
        with self._lock:
            return len(self.by_body.get(body, []))

    def close(self):
        self.sub.close()
        self.alive.close()
        self.session.close()


def test_mock_backend_bodies_and_untracked_body(tmp_path):
    path = deploy_file(tmp_path, mocap={"bodies": ["dingo1", "dingo2", "object", "ghost"]})
    s = Samples(path)
    try:
        with driver("mocap", path) as drv:
            assert s.alive.wait(True, 15), drv.output()
            assert wait_until(lambda: s.count("ghost") >= 40, 3.0), drv.output()
            assert drv.terminate() == 0
        d1 = s.by_body["dingo1"]
        assert all(x.valid for x in d1)
        p = d1[-1].pose.pose.position
        assert (p.x, p.y, p.z) == pytest.approx((1.0, 2.0, 0.1), abs=1e-6)
        assert d1[-1].pose.header.frame_id == "world"
        frames = [x.frame for x in d1]
        assert frames == sorted(frames) and len(set(frames)) == len(frames)
        assert all(0.0 <= x.latency < 0.05 for x in d1)
        ghost = s.by_body["ghost"]
        assert not any(x.valid for x in ghost), "a body the system does not report is invalid"
        assert all(math.isnan(x.pose.pose.position.x) for x in ghost)
        dt = (m.stamp_ns(d1[-1].pose.header) - m.stamp_ns(d1[0].pose.header)) / 1e9
        assert (len(d1) - 1) / dt > 50.0, "mock runs at ~100 Hz or more"
    finally:
        s.close()


def test_dropouts_are_invalid_samples_never_frozen_poses(tmp_path):
    path = deploy_file(tmp_path)
    s = Samples(path)
    try:
        with Proc([sys.executable, str(MOCKS / "scripted_mocap.py"), "--deploy", str(path)]) as proc:
            assert s.alive.wait(True, 15), proc.output()
            assert wait_until(lambda: s.count("dingo1") >= 1.6 * CYCLE, 5.0), proc.output()
            assert proc.terminate() == 0
        samples = s.by_body["dingo1"]
        seen = {(x.frame - 1) % CYCLE for x in samples}
        assert seen >= set(ABSENT) | set(NAN_POS) | set(ZERO_QUAT), "every dropout kind was received"
        for x in samples:
            k = (x.frame - 1) % CYCLE
            dropped = k in ABSENT or k in NAN_POS or k in ZERO_QUAT
            p = x.pose.pose.position
            if dropped:
                assert not x.valid and math.isnan(p.x) and math.isnan(x.pose.pose.orientation.w), x
            else:
                assert x.valid and p.x == pytest.approx(scripted_x(x.frame)), x
        # the other bodies kept coming, valid, through dingo1's dropouts
        assert all(x.valid for x in s.by_body["dingo2"]) and s.count("dingo2") >= CYCLE
    finally:
        s.close()
