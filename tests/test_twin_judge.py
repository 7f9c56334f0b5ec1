"""The twin as the mission's judge: a TwinServer on loopback Zenoh, the bases at a feasible pair's grasp positions,
both arms driven over the bus through pre-grasp, grasp, close, lift, lower and release with the targets of
``cograsp.runtime.arm.poses``: both grippers hold, the object rises by the lift, and ``twin/contacts`` reports
nothing; an arm pushed into the table is reported, with its bodies. The twin runs on simulated time in lockstep
with this test's thread (``cograsp.runtime.bus.sim_clock``), so the reaches' timings hold on a loaded host."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from bus_helpers import deploy_file

pytest.importorskip("pybullet")

from cograsp.runtime.arm.poses import grasp_heights, grasp_targets  # noqa: E402
from cograsp.runtime.bus import messages as m  # noqa: E402
from cograsp.runtime.bus.deploy import load_deploy  # noqa: E402
from cograsp.runtime.bus.keys import Keys  # noqa: E402
from cograsp.runtime.bus.liveliness import declare_runtime  # noqa: E402
from cograsp.runtime.bus.pubsub import SETPOINT, Publisher, Subscriber  # noqa: E402
from cograsp.runtime.bus.session import open_session  # noqa: E402
from cograsp.runtime.bus.sim_clock import ClockFollower  # noqa: E402
from cograsp.runtime.bus.stamps import Stamper  # noqa: E402
from cograsp.runtime.clock import SimClock  # noqa: E402
from cograsp.runtime.geometry.transforms import Pose2  # noqa: E402
from cograsp.runtime.grasping.candidates import sample_grasp_candidates  # noqa: E402
from cograsp.runtime.scene.tasks import load_task  # noqa: E402

TASK = "configs/tasks/default.yaml"
PAIR = (42, 116)  # feasible (tests/test_twin_replay.py plans it): the bar's two ends, grasp points 3 and 7
ROBOTS = ("robot1", "robot2")


class Bench:
    """A TwinServer in a thread on simulated time and this test's side of the bus, following its clock with this
    thread taking part: arm setpoints out; status, truth and contacts in."""

    def __init__(self, tmp_path):
        from cograsp.sim_twin.backends.server import ServeOptions, TwinServer

        self.situation = sit = load_task(TASK).situation
        cand = sample_grasp_candidates(sit)
        self.bases = np.array([cand.p_world_base[k] for k in PAIR])
        self.grasps = tuple(int(cand.grasp_index[k]) for k in PAIR)
        deploy = load_deploy(deploy_file(tmp_path))
        self.server = TwinServer(sit, deploy, ServeOptions(bases=tuple(map(tuple, self.bases)), sim_time=True))
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        self.keys = k = Keys(deploy.fleet)
        self.session = s = open_session(deploy)
        self.clock = c = SimClock()
        self._attached = c.attach()  # simulated time passes only while this thread waits on the clock
        self._attached.__enter__()
        self.follower = ClockFollower(s, k, c)
        self.follower.wait_started(30)
        self.token = declare_runtime(s, k)
        self.reported: list = []
        self.status: dict[str, object] = {}
        self.object = None
        self.subs = [
            Subscriber(s, k.twin_contacts, m.TWIN_CONTACT, lambda msg, key, t: self.reported.append(msg)),
            Subscriber(s, k.twin_truth("object"), m.MOCAP_BODY, lambda msg, key, t: setattr(self, "object", msg)),
            *(Subscriber(s, k.arm_status(r), m.DRIVER_STATUS,
                         lambda msg, key, t: self.status.__setitem__(msg.driver, msg)) for r in ROBOTS),
        ]
        self.pubs = {r: Publisher(s, k.arm_setpoint(r), m.ARM_SETPOINT, SETPOINT) for r in ROBOTS}
        self.stamps = Stamper(clock=c)
        assert c.wait_until(lambda: self.object is not None and len(self.status) == 2, 1.0)

    def object_pose(self) -> tuple[Pose2, float]:
        p = self.object.pose.pose
        return Pose2(p.position.x, p.position.y, m.quaternion_yaw(p.orientation)), p.position.z

    def hold(self, z: float, gripper: float, seconds: float, T_world_object: Pose2) -> None:
        """Send both arms the tool targets at grasp height ``z`` [m] for ``seconds``, at 50 Hz."""
        targets = grasp_targets(self.situation, T_world_object, self.bases, self.grasps, z)
        t_end = self.clock.now() + seconds
        while self.clock.now() < t_end:
            for r, tt in zip(ROBOTS, targets):
                st = self.stamps.next()
                self.pubs[r].put(m.arm_setpoint(st.seq, st.ns, m.MODE_POSE, position=tuple(tt.p_arm_tool),
                                                quaternion_xyzw=tuple(tt.quat_arm_tool), gripper=gripper))
            self.clock.sleep(0.02)

    def detail(self, robot: str) -> str:
        return self.status[f"{robot}/arm"].detail

    def close(self):
        for x in (*self.subs, *self.pubs.values()):
            x.close()
        self.token.undeclare()
        self.server.request_exit()
        self.thread.join(5)
        self.follower.close()
        self._attached.__exit__(None, None, None)
        self.session.close()
        self.server.close()


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    b = Bench(tmp_path_factory.mktemp("judge"))
    yield b
    b.close()


@pytest.mark.slow  # ~10 s of simulated time: the reach from the home posture alone takes ~3 s at the joints' limit
def test_grasp_lift_lower_release_is_clean(bench):
    h = grasp_heights(bench.situation)
    T0, z0 = bench.object_pose()
    assert z0 == pytest.approx(h.rest, abs=0.003)  # the twin rests the object where arm_poses says
    bench.hold(h.pre_grasp, 0.0, 4.0, T0)
    bench.hold(h.rest, 0.0, 1.0, T0)
    bench.hold(h.rest, 1.0, 0.8, T0)
    for r, g in zip(ROBOTS, bench.grasps):
        assert bench.detail(r).endswith(f"holding object.grasp_{g}"), bench.detail(r)
    bench.hold(h.carry, 1.0, 1.0, T0)
    _, z_lift = bench.object_pose()
    assert z_lift - z0 == pytest.approx(h.carry - h.rest, abs=0.003)
    assert bench.reported == [] and bench.server.contacts() == [], [c.describe() for c in bench.server.contacts()]
    # lower back onto the table (place: 5 mm above resting) and release: the object settles where it started
    place = h.rest + 0.005
    bench.hold(place, 1.0, 0.8, T0)
    bench.hold(place, 0.0, 0.8, T0)
    assert all("holding" not in bench.detail(r) for r in ROBOTS)
    T1, z1 = bench.object_pose()
    assert z1 == pytest.approx(z0, abs=0.003) and np.hypot(T1.x - T0.x, T1.y - T0.y) < 0.01
    bench.hold(h.pre_grasp, 0.0, 1.0, T0)  # retreat
    bench.clock.sleep(0.2)
    assert bench.reported == [] and bench.server.contacts() == [], [c.describe() for c in bench.server.contacts()]


@pytest.mark.slow
def test_an_arm_pushed_into_the_table_is_reported(bench):
    # robot 1's tool 5 cm below the top of table_1, beside the object: a collision the monitor must see
    T0, _ = bench.object_pose()
    table = next(o for o in bench.situation.scene.obstacles if o.name == "table_1")
    n0 = len(bench.reported)
    bench.hold(table.height - 0.05, 0.0, 2.5, T0)
    assert bench.clock.wait_until(lambda: len(bench.reported) > n0, 1.0), bench.server.contacts()
    kinds = {(c.kind, c.body_b) for c in bench.reported[n0:]}
    assert any(kind == "arm_table" and body == "table_1" for kind, body in kinds), kinds
    first = bench.reported[n0]
    assert first.index == n0 + 1 and first.depth > 0 and first.body_a.startswith(("robot1.", "robot2."))
    ours = bench.server.contacts()
    assert len(ours) == len(bench.reported) and bench.server.contact_counts()[(ours[0].kind, ours[0].body_a,
                                                                                ours[0].body_b)] >= 1
