import numpy as np
import pytest

from evade3d.control.limits import VehicleLimits, limit_violations, speed_window

LIM = VehicleLimits(min_speed=1.2, max_speed=12.75, max_accel=2.0, max_turn_rate=1.2)


def test_speed_window_eq17():
    w = speed_window(6.3, LIM, 1.0)
    assert (w.low, w.high, w.recovering) == (pytest.approx(4.3), pytest.approx(8.3), False)
    w = speed_window(12.0, LIM, 1.0)
    assert w.high == 12.75 and w.low == pytest.approx(10.0)
    w = speed_window(2.0, LIM, 1.0)
    assert w.low == 1.2 and w.high == pytest.approx(4.0)


def test_window_moves_back_toward_limits_when_outside():
    w = speed_window(20.0, LIM, 1.0)  # far above s_max: slow down at a_max
    assert (w.low, w.high, w.recovering) == (18.0, 18.0, True)
    slow = VehicleLimits(min_speed=1.2, max_speed=12.75, max_accel=0.5, max_turn_rate=1.2)
    w = speed_window(0.0, slow, 1.0)  # stopped, cannot reach s_min in one step
    assert (w.low, w.high, w.recovering) == (0.5, 0.5, True)
    w = speed_window(13.5, LIM, 1.0)  # above s_max but s_max within reach
    assert (w.low, w.high, w.recovering) == (11.5, 12.75, False)


def test_limit_violations_names_each_limit():
    v = np.array([0.0, 6.0, 0.0])
    assert limit_violations(v, [0.0, 7.0, 0.0], LIM, 1.0) == ()
    assert "speed_rate" in limit_violations(v, [0.0, 9.0, 0.0], LIM, 1.0)
    turned = 6.0 * np.array([np.sin(1.3), np.cos(1.3), 0.0])
    assert limit_violations(v, turned, LIM, 1.0) == ("turn",)
    assert limit_violations(v, [np.nan, 0, 0], LIM, 1.0) == ("non_finite",)
    fast = np.array([0.0, 12.0, 0.0])
    assert "speed" in limit_violations(fast, [0.0, 13.5, 0.0], LIM, 1.0)


def test_turn_at_exactly_the_limit_is_allowed():
    v = np.array([6.0, 0.0, 0.0])
    c = 6.0 * np.array([np.cos(1.2), np.sin(1.2), 0.0])
    assert limit_violations(v, c, LIM, 1.0) == ()
