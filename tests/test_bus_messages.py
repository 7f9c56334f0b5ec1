"""Message types: CDR round trips, wrong types rejected, and bytes a ROS 2 tool would read."""

from __future__ import annotations

import math
import time

import pytest
from rosbags.typesys import Stores, get_typestore

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.keys import Keys, ros_cmd_vel, ros_emergency_stop
from cograsp.runtime.bus.stamps import Stamper, StreamOrder, join_ns, split_ns
from cograsp.runtime.geometry.rotations import yaw_quaternion


def test_round_trip_every_custom_type():
    ns = time.time_ns()
    msgs = {
        m.BASE_SETPOINT: m.base_setpoint(7, ns, 1.0, 2.0, 0.5, 0.1, -0.2, 0.3),
        m.ARM_SETPOINT: m.arm_setpoint(8, ns, m.MODE_POSE, position=(0.4, 0.0, 0.3), gripper=0.5),
        m.MOCAP_BODY: m.mocap_body(9, 100, ns, (1.0, 2.0, 0.1), yaw_quaternion(0.7), 0.002, True),
        m.DRIVER_STATUS: m.driver_status(10, ns, "robot1/base", m.STATE_ACTIVE, sent=(0.1, 0.2, 0.3), clamped=True),
    }
    for msgtype, msg in msgs.items():
        payload = m.encode(msg, msgtype)
        assert payload[:4] == b"\x00\x01\x00\x00"
        back = m.decode(payload, msgtype)
        assert m.encode(back, msgtype) == payload
    back = m.decode(m.encode(msgs[m.BASE_SETPOINT], m.BASE_SETPOINT), m.BASE_SETPOINT)
    assert (back.seq, back.x, back.wz) == (7, 1.0, 0.3) and m.stamp_ns(back.header) == ns
    mb = m.decode(m.encode(msgs[m.MOCAP_BODY], m.MOCAP_BODY), m.MOCAP_BODY)
    assert m.quaternion_yaw(mb.pose.pose.orientation) == pytest.approx(0.7)


def test_invalid_mocap_sample_has_no_pose():
    msg = m.mocap_body(1, 1, 0, (1.0, 2.0, 3.0), (0, 0, 0, 1), 0.0, False)
    assert math.isnan(msg.pose.pose.position.x) and math.isnan(msg.pose.pose.orientation.w)


@pytest.mark.parametrize("payload_type, as_type", [
    (m.TWIST_STAMPED, m.BASE_SETPOINT), (m.BASE_SETPOINT, m.TWIST_STAMPED), (m.ARM_SETPOINT, m.BASE_SETPOINT),
    (m.BASE_SETPOINT, m.MOCAP_BODY), (m.BOOL, m.BASE_SETPOINT), (m.DRIVER_STATUS, m.ARM_SETPOINT),
])
def test_other_types_do_not_decode(payload_type, as_type):
    samples = {
        m.TWIST_STAMPED: m.twist_stamped(1, 1.0, 0.0, 0.0), m.BASE_SETPOINT: m.base_setpoint(1, 1, 0, 0, 0),
        m.ARM_SETPOINT: m.arm_setpoint(1, 1), m.BOOL: m.bool_msg(True),
        m.DRIVER_STATUS: m.driver_status(1, 1, "x", 0),
    }
    with pytest.raises(m.BadPayload, match=f"not a {as_type}"):
        m.decode(m.encode(samples[payload_type], payload_type), as_type)


@pytest.mark.parametrize("junk", [b"", b"\x00\x01", b"\x00\x01\x00\x00" + b"\xff" * 7, b"\x01\x00\x00\x00" * 30])
def test_junk_does_not_decode(junk):
    with pytest.raises(m.BadPayload):
        m.decode(junk, m.BASE_SETPOINT)


def test_twist_stamped_is_what_rosbags_ros2_reads():
    payload = m.encode(m.twist_stamped(1_500_000_000_123, 0.5, -0.25, 1.0), m.TWIST_STAMPED)
    msg = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(payload, "geometry_msgs/msg/TwistStamped")
    assert (msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z) == (0.5, -0.25, 1.0)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1500, 123)


def test_stamps_and_sequence_tracking():
    st = Stamper()
    a, b = st.next(), st.next()
    assert (a.seq, b.seq) == (1, 2) and b.ns >= a.ns
    assert join_ns(*split_ns(b.ns)) == b.ns
    t = StreamOrder()
    now = 10**18
    assert [t.accept(s, now + s, now + 10) for s in (1, 2, 5, 5, 3, 6)] == [True, True, True, False, False, True]
    assert (t.last, t.lost, t.stale) == (6, 2, 2)


def test_keys():
    k = Keys("lab")
    assert k.base_setpoint("robot1") == "cograsp/lab/robot1/base/setpoint"
    assert k.mocap_body("dingo1") == "cograsp/lab/mocap/body/dingo1"
    assert k.alive_driver("robot2/arm") == "cograsp/lab/alive/robot2/arm"
    assert ros_cmd_vel("/dingo1") == "dingo1/cmd_vel" and ros_emergency_stop("dingo1") == \
        "dingo1/platform/emergency_stop"
    with pytest.raises(ValueError, match="one key segment"):
        k.base_setpoint("robot/1")
    with pytest.raises(ValueError, match="one key segment"):
        Keys("lab/*")


def test_junk_that_parses_as_a_bool_is_refused():
    """An e-stop must not be latched or released by junk: a bool byte other than 0/1, or bytes after the end."""
    good_on, good_off = m.encode(m.bool_msg(True), m.BOOL), m.encode(m.bool_msg(False), m.BOOL)
    assert m.decode(good_on, m.BOOL).data is True and m.decode(good_off, m.BOOL).data is False
    for junk in (b"\x00\x01\x00\x00junk", b"\x00\x01\x00\x00\x02", good_off + b"\x07", good_on + b"\x00\x01"):
        with pytest.raises(m.BadPayload):
            m.decode(junk, m.BOOL)
    assert m.decode(good_on + b"\x00\x00", m.BOOL).data is True   # zero padding is padding
