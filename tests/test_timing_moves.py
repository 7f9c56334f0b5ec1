"""Point-to-point moves and stops with Ruckig."""

from __future__ import annotations

import numpy as np
import pytest

from cograsp.runtime.errors import TimingError
from cograsp.runtime.timing.limits import axis_limits
from cograsp.runtime.timing.point_to_point import move, stop

LIMITS = axis_limits(1.3, 1.0, 5.0, 2, allow_unlimited=False)


def test_move_reaches_its_target_at_rest_within_limits():
    m = move([0.5, -0.2], [2.5, 1.3], LIMITS)
    assert np.allclose(m.q[-1], [2.5, 1.3], atol=1e-9)
    assert np.allclose(m.dq[[0, -1]], 0.0, atol=1e-9)
    assert m.usage.velocity <= 0.9 + 1e-6 and m.usage.acceleration <= 0.9 + 1e-6 and m.usage.jerk <= 0.9 + 1e-6
    # both axes arrive together (time-synchronised): the y axis is not done before the x axis
    assert np.abs(m.q[-3] - m.q[-1]).min() > 0
    assert m.times[-1] == pytest.approx(np.ceil(m.duration * 50) / 50)


def test_stop_brings_a_moving_base_to_rest():
    s = stop([1.0, 1.0], [1.0, -0.5], LIMITS)
    assert np.allclose(s.dq[-1], 0.0, atol=1e-9)
    assert s.usage.acceleration <= 0.9 + 1e-6
    assert s.q[-1][0] > 1.0 and s.q[-1][1] < 1.0  # it keeps moving the way it went while braking
    assert s.duration < 2.0


def test_bad_moves_are_refused_with_a_clear_message():
    with pytest.raises(TimingError, match=r"target: .*non-finite"):
        move([0.0, 0.0], [np.inf, 0.0], LIMITS)
    with pytest.raises(TimingError, match=r"start: needs 2 values"):
        move([0.0], [1.0, 0.0], LIMITS)
    with pytest.raises(TimingError, match=r"max_acceleration\[0\]: 0 is not allowed \(must be finite and > 0\)"):
        axis_limits(1.3, 0.0, 5.0, 2, allow_unlimited=False)
    with pytest.raises(TimingError, match=r"finite velocity, acceleration and jerk"):
        move([0.0, 0.0], [1.0, 0.0], axis_limits([1.0, np.inf], 1.0, 5.0, 2))
