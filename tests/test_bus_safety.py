"""What reaches a motor is checked where it enters: the exact bad payloads a hostile or broken peer can send, fed
to real drivers (Dingo-O, and Gen3-lite against the fake ``kortex_api``) connected on tcp/127.0.0.1.

Most payloads are handed to the driver's own subscriber as Zenoh would hand them (``Subscriber._sample`` with a
sample carrying the payload, its encoding and its sender's session id), so that each check is deterministic and
counted exactly; one test sends over the bus to show the sender's id really travels.
"""

from __future__ import annotations

import math
import random
import struct
import time
from collections import Counter
from types import SimpleNamespace

import pytest
import zenoh
from bus_helpers import MOCKS, deploy_file, wait_until

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.limits import BaseTwist, TwistLimiter, validate_arm_setpoint, validate_base_setpoint
from cograsp.runtime.bus.liveliness import declare_owner, declare_runtime, session_id
from cograsp.runtime.bus.messages import Reject
from cograsp.runtime.bus.pubsub import SETPOINT, Publisher
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.stamps import STAMP_MAX_LEAD, StreamOrder

Y1970 = 1_000_000_000            # [ns] one second after the epoch
Y2038 = (2**31 - 1) * 1_000_000_000  # [ns] 2038-01-19, the last second a ROS stamp holds
SEQ_MAX = 2**64 - 1
MOTIONS = ("SendTwistCommand", "ExecuteAction", "SendGripperCommand")  # the Kortex calls that move the arm


class FakeSample:
    """What Zenoh hands a subscriber: payload, encoding (``application/cdr;<type>``, or none) and the sender."""

    def __init__(self, payload: bytes, msgtype: str | None, zid: str | None):
        self.kind = zenoh.SampleKind.PUT
        self.encoding = f"application/cdr;{msgtype}" if msgtype else "zenoh/bytes"
        self.payload = SimpleNamespace(to_bytes=lambda: payload)
        self.key_expr = "test"
        self.source_info = None if zid is None else SimpleNamespace(source_id=SimpleNamespace(zid=zid))


def feed(sub, msg, msgtype: str, zid: str | None, as_type: str | None = None) -> None:
    payload = msg if isinstance(msg, bytes) else m.encode(msg, msgtype)
    sub._sample(FakeSample(payload, msgtype if as_type is None else as_type, zid))


def base_sp(seq: int, x=1.0, y=2.0, yaw=0.0, vx=0.0, vy=0.0, wz=0.0, ns: int | None = None):
    return m.base_setpoint(seq, time.time_ns() if ns is None else ns, x, y, yaw, vx, vy, wz)


def mocap(seq: int, xyz=(1.0, 2.0, 0.1), quat=(0.0, 0.0, 0.0, 1.0), valid=True, ns: int | None = None):
    msg = m.mocap_body(seq, seq, time.time_ns() if ns is None else ns, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0,
                       valid)
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = xyz
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = quat
    return msg


class Rig:
    """A driver in this process, a runtime session holding the runtime's tokens, a mocap session holding the mocap
    owner token, and a foreign session holding nothing."""

    def __init__(self, tmp_path, kind: str = "dingo"):
        from cograsp.drivers.dingo import DingoDriver
        from cograsp.drivers.kinova import KinovaDriver

        self.deploy = load_deploy(deploy_file(tmp_path))
        self.keys = Keys(self.deploy.fleet)
        self.rt = open_session(self.deploy, "runtime")
        self.mocap = open_session(self.deploy, "mocap")
        self.foreign = open_session(self.deploy)
        self.tokens = [declare_runtime(self.rt, self.keys), declare_owner(self.mocap, self.keys, "mocap")]
        self.rt_id, self.mocap_id, self.foreign_id = (session_id(s) for s in (self.rt, self.mocap, self.foreign))
        cls = DingoDriver if kind == "dingo" else KinovaDriver
        self.drv = cls(self.deploy, "robot1").connect()
        d = self.drv
        owners = [(d.runtime_owner, self.rt_id)] + ([(d.mocap_owner, self.mocap_id)] if kind == "dingo" else [])
        assert wait_until(lambda: d.watchdog.runtime.alive and all(w.owns(z) for w, z in owners), 10.0)
        by_key = {s.key: s for s in d._subs}
        if kind == "dingo":
            self.sp = by_key[self.keys.base_setpoint("robot1")]
            self.mocap_sub = by_key[self.keys.mocap_body("dingo1")]
            self.twists: list = []
            put = d._cmd_vel.put
            d._cmd_vel.put = lambda msg: (self.twists.append(msg), put(msg))[1]
        else:
            self.sp = by_key[self.keys.arm_setpoint("robot1")]

    def close(self):
        self.drv.disconnect()
        for t in self.tokens:
            t.undeclare()
        for s in (self.rt, self.mocap, self.foreign):
            s.close()


@pytest.fixture
def dingo(tmp_path):
    rig = Rig(tmp_path)
    yield rig
    rig.close()


@pytest.fixture
def kinova(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(MOCKS))
    monkeypatch.setenv("KINOVA_CREDENTIALS", "admin:secret")
    monkeypatch.delenv("FAKE_KORTEX_LOG", raising=False)
    rig = Rig(tmp_path, "kinova")
    calls: list[str] = []
    real = rig.drv.base

    class Recorder:
        def __getattr__(self, name):
            fn = getattr(real, name)
            return lambda *a: (calls.append(name), fn(*a))[1]

    rig.drv.base = Recorder()
    rig.calls = calls
    rig.motions = lambda: [c for c in calls if c in MOTIONS]
    yield rig
    rig.close()


# -- the findings, one payload each -----------------------------------------------------------------------------------
def test_nan_pose_marked_valid_never_drives_the_base(dingo):
    d = dingo.drv
    feed(dingo.mocap_sub, mocap(1), m.MOCAP_BODY, dingo.mocap_id)
    good = d.pose
    assert good is not None and (good.x, good.y) == (1.0, 2.0)
    for seq, xyz in ((2, (math.nan, 2.0, 0.1)), (3, (math.inf, -math.inf, 0.1)), (4, (1.0, 2.0, math.nan))):
        feed(dingo.mocap_sub, mocap(seq, xyz), m.MOCAP_BODY, dingo.mocap_id)
        assert d.pose is good, "a NaN pose marked valid replaced the last good one"
    feed(dingo.mocap_sub, mocap(5, quat=(math.nan, 0.0, 0.0, 1.0)), m.MOCAP_BODY, dingo.mocap_id)
    assert d.rejects == {Reject.NON_FINITE: 4}
    # and should a NaN reach the pose loop anyway, the clamp sends zero, not +limit
    sent = TwistLimiter(d.cfg).limit(BaseTwist(math.nan, math.nan, math.inf), time.monotonic())
    assert (sent.vx, sent.vy, sent.wz) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("fields", [{"x": 1e6}, {"x": 1e308}, {"y": -1e308}, {"yaw": 1e308}, {"vy": 1e308},
                                    {"wz": 1e3}])
def test_huge_setpoint_refused_never_clamped_into_motion(dingo, fields):
    d = dingo.drv
    feed(dingo.sp, base_sp(1, **fields), m.BASE_SETPOINT, dingo.rt_id)
    assert d.setpoint is None and d.state == m.STATE_IDLE
    assert d.rejects == {Reject.OUT_OF_BOUNDS: 1}
    why = validate_base_setpoint(base_sp(1, **fields), d.cfg)
    assert why.kind == Reject.OUT_OF_BOUNDS and next(iter(fields)) in why.detail
    # within LIMIT_MARGIN of the limits a command is still clamped, as before
    assert validate_base_setpoint(base_sp(1, vx=2.0), d.cfg) is None


def test_one_setpoint_with_seq_max_locks_nobody_out(dingo):
    d = dingo.drv
    feed(dingo.sp, base_sp(SEQ_MAX), m.BASE_SETPOINT, dingo.rt_id)
    assert d.setpoint.seq == SEQ_MAX
    for seq in (1, 2, 3):  # the genuine stream, counting from 1, stamped after it
        feed(dingo.sp, base_sp(seq), m.BASE_SETPOINT, dingo.rt_id)
        assert d.setpoint.seq == seq, "a genuine setpoint refused as old"
    assert d.rejected == 0 and d.watchdog.seq.lost == 0  # a new stream, not 2^64 lost setpoints


def test_foreign_messages_that_decode_as_setpoints_are_refused(dingo):
    d = dingo.drv
    pose = m.Types[m.POSE_STAMPED](header=m.header(time.time_ns()), pose=m.pose((0.5, 1.0, 2.0), (0, 0, 0, 1)))
    raw = m.encode(pose, m.POSE_STAMPED)
    m.decode(raw, m.BASE_SETPOINT)  # it does decode, with seq = the bits of 0.5 and wz = 1 rad/s
    feed(dingo.sp, raw, m.BASE_SETPOINT, dingo.rt_id, as_type="")         # unnamed, from the runtime's session
    feed(dingo.sp, raw, m.BASE_SETPOINT, dingo.foreign_id)                # named right, from a session that is not
    feed(dingo.sp, base_sp(SEQ_MAX), m.BASE_SETPOINT, dingo.foreign_id)
    feed(dingo.sp, base_sp(SEQ_MAX), m.BASE_SETPOINT, None)              # a sample that names no sender
    assert d.setpoint is None and d.rejects == {Reject.WRONG_TYPE: 1, Reject.FOREIGN: 3}
    feed(dingo.sp, base_sp(1), m.BASE_SETPOINT, dingo.rt_id)
    assert d.setpoint.seq == 1


def test_estop_latched_and_released_only_by_its_owners(dingo):
    """The e-stop key's owners are the sessions holding an ``estop`` owner token (``cograsp bus estop``; on the lab
    bus the router lets only ``zenoh.access.estop`` declare one): a peer that merely publishes on the key neither
    latches nor releases it."""
    d = dingo.drv
    operator = open_session(dingo.deploy)
    token = declare_owner(operator, dingo.keys, "estop")
    try:
        op_id = session_id(operator)
        assert wait_until(lambda: d.estop_owner.owns(op_id), 10.0)
        sub = next(s for s in d._subs if s.key == dingo.keys.estop)
        for zid in (dingo.foreign_id, dingo.rt_id, None):  # the runtime holds the setpoints' token, not this one
            feed(sub, m.bool_msg(True), m.BOOL, zid)
        assert not d.estopped and sub.rejects == {Reject.FOREIGN: 3}
        feed(sub, m.bool_msg(True), m.BOOL, op_id)
        assert d.estopped and d.state == m.STATE_ESTOP
        feed(sub, m.bool_msg(False), m.BOOL, dingo.foreign_id)
        assert d.estopped and sub.rejects == {Reject.FOREIGN: 4}
        feed(sub, m.bool_msg(False), m.BOOL, op_id)
        assert not d.estopped
    finally:
        token.undeclare()
        operator.close()


def test_the_runtime_takes_estop_and_mission_commands_from_their_owners_only(tmp_path):
    from cograsp.runtime.mission.config import MissionConfig
    from cograsp.runtime.mission.executive import MissionExecutive
    from cograsp.runtime.scene.tasks import load_task

    deploy = load_deploy(deploy_file(tmp_path))
    keys = Keys(deploy.fleet)
    operator, foreign = open_session(deploy), open_session(deploy)
    tokens = [declare_owner(operator, keys, "estop"), declare_owner(operator, keys, "command")]
    ex = MissionExecutive(load_task("configs/tasks/default.yaml").situation, deploy, MissionConfig())
    try:
        live, op_id, foreign_id = ex.live, session_id(operator), session_id(foreign)
        assert wait_until(lambda: live.estop_owner.owns(op_id) and live.command_owner.owns(op_id), 10.0)
        estop = next(s for s in live._subs if s.key == keys.estop)
        feed(estop, m.bool_msg(True), m.BOOL, foreign_id)
        assert not live.estop and estop.rejects == {Reject.FOREIGN: 1}
        feed(estop, m.bool_msg(True), m.BOOL, op_id)
        assert live.estop  # the supervisor stops both robots on it
        feed(estop, m.bool_msg(False), m.BOOL, foreign_id)
        assert live.estop
        feed(estop, m.bool_msg(False), m.BOOL, op_id)
        assert not live.estop
        for zid in (foreign_id, session_id(live.session), None):  # not even the runtime's own session
            feed(ex._cmd_sub, m.string_msg("resume"), m.STRING, zid)
        feed(ex._cmd_sub, m.string_msg("abort"), m.STRING, foreign_id)
        assert ex._commands == [] and ex._cmd_sub.rejects == {Reject.FOREIGN: 4}
        feed(ex._cmd_sub, m.string_msg("resume"), m.STRING, op_id)
        assert ex._commands == ["resume"]
    finally:
        ex.close()
        for t in tokens:
            t.undeclare()
        operator.close()
        foreign.close()


@pytest.mark.parametrize(("ns", "kind"), [(Y1970, Reject.STAMP_OLD), (0, Reject.STAMP_OLD),
                                          (Y2038, Reject.STAMP_FUTURE), (Y2038 + 999_999_999, Reject.STAMP_FUTURE)])
def test_setpoints_stamped_1970_or_2038_refused(dingo, ns, kind):
    d = dingo.drv
    feed(dingo.sp, base_sp(1, ns=ns), m.BASE_SETPOINT, dingo.rt_id)
    feed(dingo.mocap_sub, mocap(1, ns=ns), m.MOCAP_BODY, dingo.mocap_id)
    assert d.setpoint is None and d.pose is None
    assert d.rejects == {kind: 2}


def test_replayed_setpoint_refused_and_counted(dingo):
    d = dingo.drv
    first = m.encode(base_sp(1, x=1.5), m.BASE_SETPOINT)
    feed(dingo.sp, first, m.BASE_SETPOINT, dingo.rt_id)
    feed(dingo.sp, base_sp(2), m.BASE_SETPOINT, dingo.rt_id)
    feed(dingo.sp, first, m.BASE_SETPOINT, dingo.rt_id)
    assert d.setpoint.seq == 2 and d.rejects == {Reject.REPLAY: 1}
    st = d.status()
    assert st.rejected == 1 and m.status_rejects(st) == {Reject.REPLAY: 1} and st.accepted == 2


def test_a_future_stamp_holds_a_stream_up_for_at_most_the_lead():
    o = StreamOrder()
    now = 10**18
    lead = int(STAMP_MAX_LEAD * 1e9)
    assert o.accept(SEQ_MAX, now + lead, now)        # the most a stamp may lead
    assert not o.accept(1, now + 1000, now + 1000)   # genuine ones stamped before it are not new ...
    assert o.accept(2, now + lead + 1, now + lead + 1)  # ... until the clock passes it
    # a clock stepped back: the last stamp is forgotten rather than refusing everything until the clock catches up
    assert o.accept(3, now - 10**9, now - 10**9)


def test_rejects_still_counted_after_shutdown(dingo):
    d = dingo.drv
    for seq in range(1, 8):
        feed(dingo.sp, base_sp(seq, x=math.nan), m.BASE_SETPOINT, dingo.rt_id)
    feed(dingo.sp, base_sp(9, ns=Y1970), m.BASE_SETPOINT, dingo.rt_id)
    d.disconnect()  # the shutdown line of `cograsp driver` reads the count after this
    assert d.rejected == 8 and d.rejects == {Reject.NON_FINITE: 7, Reject.STAMP_OLD: 1}


def test_owner_checked_on_the_bus(dingo):
    d = dingo.drv
    ours = Publisher(dingo.rt, dingo.keys.base_setpoint("robot1"), m.BASE_SETPOINT, SETPOINT)
    theirs = Publisher(dingo.foreign, dingo.keys.base_setpoint("robot1"), m.BASE_SETPOINT, SETPOINT)
    try:
        assert wait_until(lambda: (theirs.put(base_sp(SEQ_MAX)), d.rejects[Reject.FOREIGN] > 0)[1], 5.0)
        assert d.setpoint is None and d.state == m.STATE_IDLE
        assert wait_until(lambda: (ours.put(base_sp(5)), d.setpoint is not None)[1], 5.0)
        assert d.state == m.STATE_ACTIVE and d.setpoint.seq != SEQ_MAX
    finally:
        ours.close()
        theirs.close()


def test_stop_reason_and_state_are_enums_in_the_status(dingo):
    d = dingo.drv
    assert d.status().stop_reason == m.StopReason.NONE and d.status().state == m.DriverState.IDLE
    feed(dingo.sp, base_sp(1), m.BASE_SETPOINT, dingo.rt_id)
    d.watchdog.check(time.monotonic() + 1.0)  # (or the watchdog's own thread, if this one was slow)
    st = m.decode(m.encode(d.status(), m.DRIVER_STATUS), m.DRIVER_STATUS)
    assert st.state == m.DriverState.STOPPED and st.stop_reason == m.StopReason.SETPOINT_TIMEOUT
    d.watchdog.estop(True)
    assert d.status().stop_reason == m.StopReason.ESTOP
    feed(dingo.sp, base_sp(2), m.BASE_SETPOINT, dingo.rt_id)
    assert d.setpoint.seq == 1 and d.rejects == {Reject.ESTOP: 1}


# -- the arm --------------------------------------------------------------------------------------------------------
def arm_sp(seq: int, mode=m.MODE_TWIST, linear=(0.0, 0.0, 0.0), angular=(0.0, 0.0, 0.0), position=(0.3, 0.0, 0.3),
           quat=(0.0, 0.0, 0.0, 1.0), gripper=math.nan, ns: int | None = None):
    return m.arm_setpoint(seq, time.time_ns() if ns is None else ns, mode, linear, angular, position, quat, gripper)


@pytest.mark.parametrize(("fields", "kind"), [
    ({"linear": (1e308, 0, 0)}, Reject.OUT_OF_BOUNDS), ({"angular": (0, 0, math.nan)}, Reject.NON_FINITE),
    ({"mode": m.MODE_POSE, "position": (1e6, 0, 0)}, Reject.OUT_OF_BOUNDS),
    ({"mode": m.MODE_POSE, "quat": (0, 0, 0, 0)}, Reject.OUT_OF_BOUNDS),
    ({"mode": m.MODE_POSE, "position": (math.inf, 0, 0)}, Reject.NON_FINITE),
    ({"gripper": 1e308}, Reject.OUT_OF_BOUNDS), ({"gripper": -math.inf}, Reject.NON_FINITE),
    ({"mode": 7}, Reject.MALFORMED), ({"ns": Y2038}, Reject.STAMP_FUTURE), ({"ns": Y1970}, Reject.STAMP_OLD)])
def test_bad_arm_setpoints_never_reach_kortex(kinova, fields, kind):
    feed(kinova.sp, arm_sp(1, **fields), m.ARM_SETPOINT, kinova.rt_id)
    assert kinova.drv.rejects == {kind: 1}
    assert not kinova.motions()
    assert validate_arm_setpoint(arm_sp(1, linear=(0.6, 0, 0), gripper=1.7), kinova.drv.cfg) is None  # clamped


@pytest.mark.parametrize(("stop", "verdict"), [(1.0, m.GraspState.EMPTY), (0.6, m.GraspState.HOLDING)])
def test_kinova_reports_the_grasp_from_the_grippers_feedback(kinova, monkeypatch, stop, verdict):
    monkeypatch.setenv("FAKE_KORTEX_GRIPPER_STOP", str(stop))
    d = kinova.drv
    assert d.status().grasp == m.GraspState.UNKNOWN  # nothing commanded yet
    feed(kinova.sp, arm_sp(1, gripper=0.0), m.ARM_SETPOINT, kinova.rt_id)
    assert d.status().grasp == m.GraspState.OPEN
    feed(kinova.sp, arm_sp(2, gripper=1.0), m.ARM_SETPOINT, kinova.rt_id)
    # the first read after the close cannot know the fingers stopped (this thread's or the status thread's); the
    # next one decides
    seen = [m.decode(m.encode(d.status(), m.DRIVER_STATUS), m.DRIVER_STATUS).grasp for _ in range(2)]
    assert seen[-1] == verdict and set(seen) <= {m.GraspState.CLOSING, verdict}


# -- a seeded flood of bad payloads ---------------------------------------------------------------------------------

BASE_FUZZ_PAYLOADS = 40_000   # with the arm's, over 50,000 bad payloads in every run (about 10 s)
ARM_FUZZ_PAYLOADS = 12_000
def _bad_base(rng: random.Random, rig: Rig, seq: int, last_good: bytes):
    """(payload, encoding type, sender, the kind it must be refused as) for one bad base setpoint."""
    big = rng.choice([1e6, -1e6, 1e308, -1e308, 1e20, 101.0])
    bad = rng.choice([math.nan, math.inf, -math.inf])
    field = rng.choice(["x", "y", "yaw", "vx", "vy", "wz"])
    case = rng.randrange(9)
    if case == 0:
        return base_sp(seq, **{field: bad}), m.BASE_SETPOINT, rig.rt_id, Reject.NON_FINITE
    if case == 1:
        return base_sp(seq, **{field: big}), m.BASE_SETPOINT, rig.rt_id, Reject.OUT_OF_BOUNDS
    if case == 2:
        ns = rng.choice([0, Y1970, rng.randrange(10**18), time.time_ns() - 10**9 * rng.randrange(1, 10**6)])
        return base_sp(seq, ns=ns), m.BASE_SETPOINT, rig.rt_id, Reject.STAMP_OLD
    if case == 3:
        ns = rng.choice([Y2038, Y2038 + 999_999_999, time.time_ns() + 10**9 * rng.randrange(1, 10**6)])
        return base_sp(seq, ns=ns), m.BASE_SETPOINT, rig.rt_id, Reject.STAMP_FUTURE
    if case == 4:
        return last_good, m.BASE_SETPOINT, rig.rt_id, Reject.REPLAY
    if case == 5:
        return base_sp(rng.choice([SEQ_MAX, seq]), x=rng.uniform(0, 5)), m.BASE_SETPOINT, \
            rng.choice([rig.foreign_id, None, "0123abcd"]), Reject.FOREIGN
    if case == 6:
        return base_sp(SEQ_MAX), rng.choice(["", m.TWIST_STAMPED, m.POSE_STAMPED]), rig.rt_id, Reject.WRONG_TYPE
    if case == 7:
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 120)))
        return rng.choice([junk, b"\x00\x01\x00\x00" + junk]), m.BASE_SETPOINT, rig.rt_id, Reject.MALFORMED
    good = m.encode(base_sp(seq), m.BASE_SETPOINT)
    return good[:-8] + struct.pack("<d", bad), m.BASE_SETPOINT, rig.rt_id, Reject.NON_FINITE  # wz bytes


def _bad_mocap(rng: random.Random, rig: Rig, seq: int, last_good: bytes):
    bad = rng.choice([math.nan, math.inf, -math.inf])
    case = rng.randrange(6)
    if case == 0:
        xyz = [1.0, 2.0, 0.1]
        xyz[rng.randrange(3)] = bad
        return mocap(seq, tuple(xyz)), rig.mocap_id, Reject.NON_FINITE
    if case == 1:
        return mocap(seq, (rng.choice([1e6, 1e308, -200.0]), 2.0, 0.1)), rig.mocap_id, Reject.OUT_OF_BOUNDS
    if case == 2:
        return mocap(seq, quat=rng.choice([(0, 0, 0, 0), (0, 0, 0, 3.0), (1, 1, 1, 1)])), rig.mocap_id, \
            Reject.OUT_OF_BOUNDS
    if case == 3:
        return mocap(seq, ns=rng.choice([0, Y1970])), rig.mocap_id, Reject.STAMP_OLD
    if case == 4:
        return last_good, rig.mocap_id, Reject.REPLAY
    return mocap(SEQ_MAX, (9.0, 9.0, 0.1)), rng.choice([rig.rt_id, rig.foreign_id, None]), Reject.FOREIGN


def test_fuzz_no_bad_payload_moves_the_base_and_each_is_counted_by_kind(dingo):
    rng = random.Random(20240611)
    d = dingo.drv
    expected: Counter = Counter()
    seq = 0

    def genuine():
        nonlocal seq
        seq += 1
        good = m.encode(base_sp(seq, x=1.0 + 0.001 * seq), m.BASE_SETPOINT)
        feed(dingo.sp, good, m.BASE_SETPOINT, dingo.rt_id)
        feed(dingo.mocap_sub, m.encode(mocap(seq), m.MOCAP_BODY), m.MOCAP_BODY, dingo.mocap_id)
        assert d.setpoint.seq == seq, "a genuine setpoint was refused: locked out"
        return good, m.encode(mocap(seq), m.MOCAP_BODY)

    good_sp, _ = genuine()
    feed(dingo.mocap_sub, m.encode(mocap(seq + 10**6), m.MOCAP_BODY), m.MOCAP_BODY, dingo.mocap_id)
    for k in range(BASE_FUZZ_PAYLOADS):
        if k % 100 == 99:
            good_sp, _ = genuine()
        setpoint, pose = d.setpoint, d.pose
        if rng.random() < 0.6:
            payload, as_type, zid, kind = _bad_base(rng, dingo, seq + 1, good_sp)
            feed(dingo.sp, payload, m.BASE_SETPOINT, zid, as_type=as_type)
        else:
            good_pose = m.encode(mocap(seq + 2 * 10**6 + k), m.MOCAP_BODY)
            feed(dingo.mocap_sub, good_pose, m.MOCAP_BODY, dingo.mocap_id)
            pose = d.pose
            msg, zid, kind = _bad_mocap(rng, dingo, seq, good_pose)
            feed(dingo.mocap_sub, msg, m.MOCAP_BODY, zid)
        expected[kind] += 1
        assert d.setpoint is setpoint and d.pose is pose, f"payload {k} ({kind.name}) was acted on"
        assert d.rejects == expected, f"payload {k}: counted {d.rejects - expected} where {kind.name} was due"
    assert set(expected) >= {Reject.NON_FINITE, Reject.OUT_OF_BOUNDS, Reject.STAMP_OLD, Reject.STAMP_FUTURE,
                             Reject.REPLAY, Reject.FOREIGN, Reject.WRONG_TYPE, Reject.MALFORMED}
    # what went to cmd_vel came from the genuine setpoints and poses only: finite, within the limits
    lim = d.cfg
    for tw in dingo.twists:
        v = (tw.twist.linear.x, tw.twist.linear.y, tw.twist.angular.z)
        assert all(math.isfinite(c) for c in v)
        assert abs(v[0]) <= lim.max_speed and abs(v[1]) <= lim.max_speed and abs(v[2]) <= lim.max_yaw_rate
    st = m.decode(m.encode(d.status(), m.DRIVER_STATUS), m.DRIVER_STATUS)
    assert m.status_rejects(st) == expected and st.rejected == sum(expected.values())


def test_fuzz_no_bad_payload_reaches_the_arm(kinova):
    rng = random.Random(7)
    expected: Counter = Counter()
    d = kinova.drv
    feed(kinova.sp, arm_sp(1), m.ARM_SETPOINT, kinova.rt_id)
    good = m.encode(arm_sp(2, linear=(0.01, 0, 0)), m.ARM_SETPOINT)
    feed(kinova.sp, good, m.ARM_SETPOINT, kinova.rt_id)
    n_calls = len(kinova.motions())
    for k in range(ARM_FUZZ_PAYLOADS):
        if k % 100 == 99:
            # a fresh genuine setpoint now and then: the replayed one stays young (a replay older than the stamp
            # bound would count as old on a slow machine)
            good = m.encode(arm_sp(10 + k, linear=(0.01, 0, 0)), m.ARM_SETPOINT)
            feed(kinova.sp, good, m.ARM_SETPOINT, kinova.rt_id)
            n_calls = len(kinova.motions())
        bad = rng.choice([math.nan, math.inf, -math.inf])
        big = rng.choice([1e3, 1e308, -1e6])
        case = rng.randrange(8)
        zid, as_type = kinova.rt_id, m.ARM_SETPOINT
        if case == 0:
            payload, kind = arm_sp(3, linear=(bad, 0, 0), gripper=1.0), Reject.NON_FINITE
        elif case == 1:
            payload, kind = arm_sp(3, mode=m.MODE_POSE, position=(0.3, big, 0.3)), Reject.OUT_OF_BOUNDS
        elif case == 2:
            payload, kind = arm_sp(3, gripper=big), Reject.OUT_OF_BOUNDS
        elif case == 3:
            payload, kind = arm_sp(3, ns=rng.choice([Y1970, 0])), Reject.STAMP_OLD
        elif case == 4:
            payload, kind = arm_sp(3, ns=Y2038), Reject.STAMP_FUTURE
        elif case == 5:
            payload, kind = good, Reject.REPLAY
        elif case == 6:
            payload, kind, zid = arm_sp(SEQ_MAX, gripper=1.0), Reject.FOREIGN, kinova.foreign_id
        else:
            payload, kind, as_type = arm_sp(SEQ_MAX), Reject.WRONG_TYPE, rng.choice(["", m.BASE_SETPOINT])
        feed(kinova.sp, payload, m.ARM_SETPOINT, zid, as_type=as_type)
        expected[kind] += 1
        assert len(kinova.motions()) == n_calls, f"payload {k} ({kind.name}) reached Kortex"
    assert d.rejects == expected
    feed(kinova.sp, arm_sp(3, linear=(0.02, 0, 0)), m.ARM_SETPOINT, kinova.rt_id)
    assert kinova.motions()[n_calls:] == ["SendTwistCommand"], "the genuine stream goes on"
