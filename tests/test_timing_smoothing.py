"""Smoothing of the planner's chain: the local smoothing keeps every tolerance and spends it where it helps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cograsp.runtime.errors import TimingError
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.timing.limits import axis_limits
from cograsp.runtime.timing.path import ArcPath, ChainPath
from cograsp.runtime.timing.path_following import _weights, time_path
from cograsp.runtime.timing.smoothing import FORMATION_SHARE, SAMPLE, SmoothPath

TOLERANCE = 2e-3   # [m]
YAW_TOLERANCE = 1e-3   # [rad]
LIMITS = axis_limits([1.3] * 4 + [math.inf] * 3, [1.0] * 4 + [math.inf] * 3, [5.0] * 4 + [math.inf] * 3, 7)


def staircase_chain(steps: int = 4, h: float = 0.4) -> Chain:
    """The object (with both bases 0.8 m beside it, no turn) along a staircase of 0.4 m treads and risers (one of
    0.1 m), passing
    each corner at speed (velocity the mean of the neighbouring treads', Catmull-Rom): a C1 chain whose curvature
    steps at every junction, like the planner's paths through a row of regions. At rest at both ends; the last
    tread is 1.5 m long, so a stiff fit gains on it."""
    corners = [np.zeros(2)]
    for k in range(steps):
        size = 0.1 if k == 1 else 0.4   # one small step: with one weight for the path, it sets the stiffness
        corners.append(corners[-1] + [size, 0.0])
        corners.append(corners[-1] + [0.0, size])
    corners.append(corners[-1] + [1.5, 0.0])
    p = np.array(corners)
    v = np.zeros_like(p)
    v[1:-1] = (p[2:] - p[:-2]) / (2 * h)
    offsets = np.array([[0.0, 0.8], [0.0, -0.8]])

    def q(point):
        return np.r_[point + offsets[0], point + offsets[1], point, 0.0]

    C = np.zeros((len(p) - 1, 4, 7))
    for k in range(len(p) - 1):
        C[k] = [q(p[k]), q(p[k] + h * v[k] / 3), q(p[k + 1] - h * v[k + 1] / 3), q(p[k + 1])]
    return Chain(C, h)


@pytest.fixture(scope="module")
def arc():
    return ArcPath(ChainPath(staircase_chain()), _weights(7))


@pytest.mark.parametrize("smoothing", ["local", "uniform"])
def test_every_sample_of_the_fit_keeps_the_tolerances(arc, smoothing):
    smooth = SmoothPath(arc, TOLERANCE, YAW_TOLERANCE, smoothing)
    assert smooth.smoothing == smoothing
    sigma = np.linspace(0.0, arc.length, int(arc.length / (0.2 * SAMPLE)))   # 5x denser than the fitted samples
    q_fit, q_path = smooth.at(sigma).q, arc.path.at(arc.s_of(sigma)).q
    gap = q_fit - q_path
    for ax, ay in ((0, 1), (2, 3), (4, 5)):
        assert np.hypot(gap[:, ax], gap[:, ay]).max() <= TOLERANCE * 1.01
    assert np.abs(gap[:, 6]).max() <= YAW_TOLERANCE * 1.01
    if smoothing == "local":
        bend = max(np.hypot(gap[:, 2 * i] - gap[:, 4], gap[:, 2 * i + 1] - gap[:, 5]).max() for i in range(2))
        assert bend <= FORMATION_SHARE * TOLERANCE * 1.01
    assert np.allclose(q_fit[[0, -1]], q_path[[0, -1]], atol=1e-9)   # the ends are held


def test_both_smoothings_are_timed_within_the_limits_and_the_corridor(arc):
    chain = staircase_chain()
    durations = {}
    for smoothing in ("local", "uniform"):
        t = time_path(chain, LIMITS, tolerance=TOLERANCE, smoothing=smoothing)
        assert max(t.figures.usage) <= 0.9 + 1e-9
        assert t.figures.deviation.position <= TOLERANCE + 0.5e-3
        durations[smoothing] = t.figures.duration
    # equal-sized corners favour one weight for the whole path: here the local fit's pinned corners are no quicker
    # (measured 11.4 s against 11.0 s); on the bench's planner paths it is 1.1-1.7x quicker (docs/benchmarks.md)
    assert 0.8 < durations["local"] / durations["uniform"] < 1.2


def test_unknown_smoothing_is_refused_with_the_allowed_values(arc):
    with pytest.raises(TimingError, match=r"smoothing: 'spline' is not allowed \(allowed: local, uniform\)"):
        SmoothPath(arc, TOLERANCE, YAW_TOLERANCE, "spline")
    with pytest.raises(TimingError, match=r"smoothing: 'spline' is not allowed"):
        time_path(staircase_chain(), LIMITS, smoothing="spline")
