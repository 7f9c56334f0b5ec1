"""The Dingo pose loop and the clamps, without the bus."""

from __future__ import annotations

import math

import pytest

from cograsp.drivers.dingo import BaseTwist, MocapPose, clamp_twist, pose_loop, wrap_angle
from cograsp.drivers.kinova import clamp_arm_twist
from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy

DEPLOY = load_deploy("loopback")
BASE = DEPLOY.robot("robot1").base
ARM = DEPLOY.robot("robot1").arm


def test_world_error_turned_into_body_frame():
    sp = m.base_setpoint(1, 0, 1.0, 0.0, math.pi / 2)
    # base at the origin facing +y: a target 1 m along world +x is 1 m to the base's right (-y body)
    cmd = pose_loop(sp, MocapPose(0.0, 0.0, math.pi / 2, 0.0), BASE)
    assert cmd.vx == pytest.approx(0.0, abs=1e-12) and cmd.vy == pytest.approx(-BASE.position_gain)
    assert cmd.wz == pytest.approx(0.0)
    ff = pose_loop(m.base_setpoint(1, 0, 0.0, 0.0, 0.0, vx=0.2, wz=0.1), MocapPose(0.0, 0.0, 0.0, 0.0), BASE)
    assert (ff.vx, ff.vy, ff.wz) == pytest.approx((0.2, 0.0, 0.1))


def test_yaw_error_takes_the_short_way():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    cmd = pose_loop(m.base_setpoint(1, 0, 0, 0, math.pi - 0.1), MocapPose(0, 0, -math.pi + 0.1, 0), BASE)
    assert cmd.wz == pytest.approx(-0.2 * BASE.yaw_gain)


def test_clamp_speed_and_acceleration_per_axis():
    dt = 1.0 / BASE.rate
    out = clamp_twist(BaseTwist(5.0, -5.0, 10.0), BaseTwist(1.29, -1.29, 3.99), dt, BASE)
    assert (out.vx, out.vy, out.wz) == pytest.approx((1.3, -1.3, 4.0)) and out.clamped
    out = clamp_twist(BaseTwist(1.0, 0.0, 0.0), BaseTwist(0.0, 0.0, 0.0), dt, BASE)
    assert out.vx == pytest.approx(BASE.max_accel * dt) and out.clamped
    same = clamp_twist(BaseTwist(0.01, 0.0, 0.0), BaseTwist(0.0, 0.0, 0.0), dt, BASE)
    assert same == BaseTwist(0.01, 0.0, 0.0, False)


def test_arm_twist_scaled_keeping_direction():
    out = clamp_arm_twist((0.3, 0.4, 0.0), (0.0, 0.0, 2.0), ARM)
    assert out.linear == pytest.approx((0.18, 0.24, 0.0)) and out.angular == pytest.approx((0.0, 0.0, 1.0))
    assert out.clamped
    assert not clamp_arm_twist((0.1, 0.0, 0.0), (0.0, 0.0, 0.5), ARM).clamped
