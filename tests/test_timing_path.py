"""Path-following timing: limits, rest at both ends, deviation from the path, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cograsp.runtime.errors import TimingError
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.timing.limits import BASE_AXES, axis_limits, limit_usage
from cograsp.runtime.timing.path import ChainPath
from cograsp.runtime.timing.path_following import MAX_CHORD, SMOOTHING_TOLERANCE, rest_padded, time_path

RATE = 50.0
# [m] the smoothing's tolerance (the planner re-check's 1 mm) plus the chords: far inside the 3 cm footprint margin
DEVIATION_BOUND = SMOOTHING_TOLERANCE + MAX_CHORD


def formation_chain(segments: int = 12, h: float = 0.25) -> Chain:
    """An arc of the object (radius 2 m, a third of a turn, turning with it) with both bases rigidly beside it,
    at rest at both ends (smoothstep in time), as C1 Hermite -> Bezier segments."""
    T = segments * h
    offsets = np.array([[0.0, 0.8], [0.0, -0.8]])

    def state(t):
        u = t / T
        w, dw = 3 * u**2 - 2 * u**3, (6 * u - 6 * u**2) / T
        a, da = w * 2.0 * math.pi / 3.0, dw * 2.0 * math.pi / 3.0
        p = np.array([2.0 * math.sin(a), 2.0 - 2.0 * math.cos(a)])
        dp = np.array([2.0 * math.cos(a), 2.0 * math.sin(a)]) * da
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        drot = np.array([[-math.sin(a), -math.cos(a)], [math.cos(a), -math.sin(a)]]) * da
        q = np.concatenate([p + rot @ offsets[0], p + rot @ offsets[1], p, [a]])
        dq = np.concatenate([dp + drot @ offsets[0], dp + drot @ offsets[1], dp, [da]])
        return q, dq

    C = np.zeros((segments, 4, 7))
    for k in range(segments):
        q0, v0 = state(k * h)
        q1, v1 = state((k + 1) * h)
        C[k] = [q0, q0 + h * v0 / 3, q1 - h * v1 / 3, q1]
    return Chain(C, h)


LIMITS = axis_limits([1.3] * 4 + [math.inf] * 3, [1.0] * 4 + [math.inf] * 3, [5.0] * 4 + [math.inf] * 3, 7)


@pytest.fixture(scope="module")
def timed():
    return time_path(formation_chain(), LIMITS, rate=RATE)


def test_every_sample_within_90_percent_of_velocity_acceleration_and_jerk(timed):
    dt = 1.0 / RATE
    assert np.allclose(np.diff(timed.times), dt)
    q = rest_padded(timed.q)[:, list(BASE_AXES)]   # at rest before and after, as the robots are
    v = np.abs(np.diff(q, axis=0)) / dt
    a = np.abs(np.diff(q, n=2, axis=0)) / dt**2
    j = np.abs(np.diff(q, n=3, axis=0)) / dt**3
    assert v.max() <= 0.9 * 1.3 + 1e-9
    assert a.max() <= 0.9 * 1.0 + 1e-9
    assert j.max() <= 0.9 * 5.0 + 1e-9
    # and it uses a fair share of them: not a trivially slow timing
    assert v.max() > 0.5 * 1.3 or a.max() > 0.5 * 1.0 or j.max() > 0.5 * 5.0
    assert timed.figures.usage == limit_usage(rest_padded(timed.q), dt, LIMITS)


def test_starts_and_ends_at_rest_on_the_path_ends(timed):
    chain = formation_chain()
    path = ChainPath(chain)
    assert np.allclose(timed.q[0], path.at(0.0).q[0])
    assert np.allclose(timed.q[-1], path.at(path.length).q[0])
    assert np.allclose(timed.dq[0], 0.0) and np.allclose(timed.dq[-1], 0.0)
    assert np.abs(timed.q[-1] - timed.q[-2]).max() * RATE < 0.05  # it arrives slowly, not with a jump
    assert np.all(np.diff(timed.s) >= -1e-12)


def test_deviation_from_the_planner_path_below_bound(timed):
    dev = timed.figures.deviation
    assert 0.0 < dev.position <= DEVIATION_BOUND
    assert dev.yaw < 1.5e-3
    assert timed.figures.smoothing.position <= SMOOTHING_TOLERANCE
    # the formation stays rigid: bases keep their 0.8 m offsets from the object
    for k in range(2):
        d = np.linalg.norm(timed.q[:, 2 * k:2 * k + 2] - timed.q[:, 4:6], axis=1)
        assert np.allclose(d, 0.8, atol=2e-3)


def test_path_that_cannot_be_smoothed_close_enough_fails_clearly():
    with pytest.raises(TimingError, match=r"no smooth path within 0\.00 mm of the planner's path"):
        time_path(formation_chain(), LIMITS, tolerance=1e-9)
    with pytest.raises(TimingError, match=r"tolerance: 0\.1 m is not allowed"):
        time_path(formation_chain(), LIMITS, tolerance=0.1)


def test_setpoints_farther_than_allowed_from_the_planner_path_are_not_streamed(monkeypatch):
    import cograsp.runtime.timing.path_following as pf

    # the chords' allowance made negative: any measured deviation is then too far
    monkeypatch.setattr(pf, "MAX_CHORD", -SMOOTHING_TOLERANCE)
    with pytest.raises(TimingError, match=r"the timed setpoints stray .* mm .* from the planner's path"):
        time_path(formation_chain(), LIMITS)


def test_velocities_match_the_positions(timed):
    mid = 0.5 * (timed.dq[1:] + timed.dq[:-1])
    fd = np.diff(timed.q, axis=0) * RATE
    assert np.abs(mid - fd)[:, list(BASE_AXES)].max() < 0.02


def test_bad_input_gives_clear_errors():
    chain = formation_chain()
    bad = chain.control_points.copy()
    bad[3, 2, 5] = np.nan
    with pytest.raises(TimingError, match=r"control_points\[3, 2, 5\].*not finite"):
        time_path(Chain(bad, chain.h), LIMITS)
    with pytest.raises(TimingError, match=r"max_velocity\[1\]: 0 is not allowed \(must be > 0"):
        axis_limits([1.3, 0.0, 1.3, 1.3, math.inf, math.inf, math.inf], 1.0, 5.0, 7)
    with pytest.raises(TimingError, match=r"max_jerk\[0\]: nan"):
        axis_limits(1.3, 1.0, float("nan"), 7)
    with pytest.raises(TimingError, match=r"chain.h"):
        time_path(Chain(chain.control_points, 0.0), LIMITS)
    with pytest.raises(TimingError, match=r"rate: 0 Hz"):
        time_path(chain, LIMITS, rate=0.0)
    with pytest.raises(TimingError, match=r"limits: 4 axes given for a path with 7"):
        time_path(chain, axis_limits(1.3, 1.0, 5.0, 4))


def test_setpoint_chain_passes_through_the_setpoints_with_their_velocities(timed):
    from cograsp.runtime.timing.verified import setpoint_chain

    chain = setpoint_chain(timed)
    assert chain.segments == len(timed.q) - 1 and np.isclose(chain.h, 1.0 / RATE)
    assert np.allclose(chain.at(timed.times), timed.q)
    t, _, dq, _ = chain.sample(2)   # both ends of every segment
    assert np.allclose(dq[0::2], timed.dq[:-1]) and np.allclose(dq[1::2], timed.dq[1:])


@pytest.fixture(scope="module")
def default_plan():
    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.scene.tasks import load_task

    situation = load_task("configs/tasks/default.yaml").situation
    plan = CooperativePlanner(situation).plan_pair(42, 116)
    assert plan.feasible
    return situation, plan


@pytest.mark.slow
def test_planned_default_pair_is_timed_within_limits(default_plan):
    from cograsp.runtime.timing.limits import formation_limits

    situation, plan = default_plan
    limits = formation_limits(situation.robots)
    timed = time_path(plan.chain, limits)
    assert max(timed.figures.usage) <= 0.9 + 1e-9
    assert timed.figures.deviation.position <= DEVIATION_BOUND
    assert np.allclose(timed.q[-1], plan.chain.at(plan.chain.duration)[0])


@pytest.mark.slow
def test_verified_timing_passes_the_re_check_and_stays_within_1_3_of_toppra(default_plan):
    from cograsp.runtime.timing.limits import USAGE, formation_limits
    from cograsp.runtime.timing.toppra import toppra_duration
    from cograsp.runtime.timing.verified import TOLERANCES, time_verified

    situation, plan = default_plan
    limits = formation_limits(situation.robots)
    v = time_verified(situation, plan.formation, plan.chain, limits)
    assert v.recheck.ok and v.tolerance in TOLERANCES
    f = v.timed.figures
    assert max(f.usage) <= USAGE + 1e-9
    assert f.deviation.position <= v.tolerance + MAX_CHORD
    toppra, *_ = toppra_duration(plan.chain, limits, USAGE, 50.0)
    assert f.duration <= 1.3 * toppra


@pytest.mark.slow
def test_verified_timing_fails_clearly_when_no_tolerance_passes_the_re_check(default_plan):
    from cograsp.runtime.timing.limits import formation_limits
    from cograsp.runtime.timing.verified import time_verified

    situation, plan = default_plan
    moved = plan.chain.control_points.copy()
    moved[..., 4] += 0.05   # the object 5 cm off its start and goal: no smoothing can fix that
    with pytest.raises(TimingError, match=r"no timing passed the planner's re-check \(2\.00 mm: start"):
        time_verified(situation, plan.formation, Chain(moved, plan.chain.h), formation_limits(situation.robots))


@pytest.mark.slow
def test_verified_timing_of_the_bar_path_stays_within_1_3_of_toppra():
    """A bench path with corners of many sizes (bench_bar (21, 67); the old (31, 71), 1.59x before the local
    smoothing, turns the bar further than joint 1 follows and is no longer feasible)."""
    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.scene.tasks import load_task
    from cograsp.runtime.timing.limits import USAGE, formation_limits
    from cograsp.runtime.timing.toppra import toppra_duration
    from cograsp.runtime.timing.verified import time_verified

    situation = load_task("configs/tasks/bench_bar.yaml").situation
    plan = CooperativePlanner(situation).plan_pair(21, 67)
    assert plan.feasible
    limits = formation_limits(situation.robots)
    v = time_verified(situation, plan.formation, plan.chain, limits)
    assert v.recheck.ok
    f = v.timed.figures
    assert max(f.usage) <= USAGE + 1e-9
    assert f.deviation.position <= v.tolerance + MAX_CHORD
    toppra, *_ = toppra_duration(plan.chain, limits, USAGE, 50.0)
    assert f.duration <= 1.3 * toppra
