"""PaperVelocityEstimator: Section 4 as written, v_O = −t / Δt, Eq. (10).

Velocity tolerance. The object is re-observed at the same surface points with
fresh σ = 0.05 m noise and stays within 9 m of the inertial origin. Over Δt = 2 s
the ICP translation error (≈ 0.01 m, see test_icp.py) plus the lever arm of the
rotation error about the origin (≈ 0.3° × 9 m ≈ 0.05 m) gives ≲ 0.03 m/s;
measured per axis: median 0.005 m/s, worst 0.03 m/s over 600 estimates (200
seeds). TOL = 0.1 m/s. A sign error would be off by 2·3 = 6 m/s per axis and a
scale error (Δt = dt or no division) by ≥ 1.5 m/s.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evade3d.config import ControllerConfig
from evade3d.errors import InputError
from evade3d.perception import MotionStatus, PaperVelocityEstimator

NOISE = 0.05  # m, per-axis sensor noise, Eq. (29)
V_OBSTACLE = np.array([-3.0, -3.0, 0.0])  # m/s, the moving cylinder of Scenario 2
TOL = 0.1  # m/s, per axis


@pytest.fixture
def ping(bumpy):
    """ping(time) -> cloud of a blob moving at V_OBSTACLE, through the origin at t = 2 s."""
    rng = np.random.default_rng(0)
    base = bumpy(rng, 300)

    def make(time: float, velocity=V_OBSTACLE, n: int | None = None) -> np.ndarray:
        pts = base[:n] + np.asarray(velocity) * (time - 2.0)
        return pts + rng.normal(0.0, NOISE, pts.shape)

    return make


def test_estimates_velocity_with_sign_and_scale(ping):
    est = PaperVelocityEstimator(min_points=10, lag_steps=2, max_speed=6.0)

    results = [est.update(float(k), ping(float(k))) for k in range(5)]

    assert [r.status for r in results[:2]] == ["no-history"] * 2
    for r in results[2:]:
        assert r.status == MotionStatus.ESTIMATED
        np.testing.assert_allclose(r.velocity, V_OBSTACLE, atol=TOL)
        # The transform maps S(k) onto S(k − 2): t ≈ −v_O·Δt with Δt = k_d·dt = 2 s.
        np.testing.assert_allclose(r.icp.translation, -2.0 * V_OBSTACLE, atol=2 * TOL)
    np.testing.assert_array_equal(est.velocity, results[-1].velocity)


def test_uses_elapsed_time_between_the_lagged_clouds(ping):
    # Non-uniform sampling: Δt is time(k) − time(k − k_d), not k_d times a nominal dt.
    est = PaperVelocityEstimator(lag_steps=2)
    times = [0.0, 0.4, 1.7, 2.0]

    results = [est.update(t, ping(t)) for t in times]

    assert results[2].status == "estimated"  # Δt = 1.7 s
    assert results[3].status == "estimated"  # Δt = 1.6 s
    np.testing.assert_allclose(results[2].velocity, V_OBSTACLE, atol=TOL)
    np.testing.assert_allclose(results[3].velocity, V_OBSTACLE, atol=TOL)


def test_zero_until_k_d_clouds_of_history(ping):
    est = PaperVelocityEstimator(lag_steps=3)

    results = [est.update(float(k), ping(float(k))) for k in range(4)]

    for r in results[:3]:
        assert r.status == MotionStatus.NO_HISTORY
        assert r.icp is None
        np.testing.assert_array_equal(r.velocity, 0.0)
    assert results[3].status == MotionStatus.ESTIMATED
    np.testing.assert_allclose(results[3].velocity, V_OBSTACLE, atol=TOL)


def test_static_cloud_gives_zero_velocity(ping):
    est = PaperVelocityEstimator()

    results = [est.update(float(k), ping(2.0, velocity=np.zeros(3))) for k in range(4)]

    assert results[-1].status == "estimated"
    np.testing.assert_allclose(results[-1].velocity, 0.0, atol=0.05)


def test_keeps_previous_when_too_few_points(ping):
    est = PaperVelocityEstimator(min_points=10, lag_steps=2)
    for k in range(3):
        previous = est.update(float(k), ping(float(k)))
    assert previous.status == "estimated"

    few = est.update(3.0, ping(3.0, n=10))  # exactly Th_ICP: not more than it
    assert few.status == MotionStatus.TOO_FEW_POINTS
    assert few.icp is None
    np.testing.assert_array_equal(few.velocity, previous.velocity)

    # Two updates later S(k − k_d) is that sparse cloud: still too few.
    assert est.update(4.0, ping(4.0)).status == "estimated"
    lagged = est.update(5.0, ping(5.0))
    assert lagged.status == MotionStatus.TOO_FEW_POINTS


def test_runs_just_above_the_point_threshold(ping):
    est = PaperVelocityEstimator(min_points=10, lag_steps=1, max_speed=100.0)

    est.update(0.0, ping(0.0, n=11))
    result = est.update(1.0, ping(1.0, n=11))

    assert result.status == MotionStatus.ESTIMATED
    assert result.icp is not None


def test_rejects_estimate_faster_than_max_speed(ping):
    est = PaperVelocityEstimator(min_points=10, lag_steps=2, max_speed=6.0)
    for k in range(3):
        previous = est.update(float(k), ping(float(k)))
    assert previous.status == "estimated"

    # The cloud jumps 20 m east between t = 2 and t = 3: ≈ 10 m/s over Δt = 2 s, Eq. (10).
    jumped = est.update(3.0, ping(3.0) + [0.0, 20.0, 0.0])

    assert jumped.status == MotionStatus.REJECTED_TOO_FAST
    np.testing.assert_array_equal(jumped.velocity, previous.velocity)
    np.testing.assert_array_equal(est.velocity, previous.velocity)
    assert jumped.icp is not None
    assert np.linalg.norm(jumped.icp.translation) / 2.0 > 6.0


def test_rejected_before_any_estimate_stays_zero(ping):
    est = PaperVelocityEstimator(lag_steps=1, max_speed=1.0)  # slower than the 4.2 m/s obstacle
    est.update(0.0, ping(0.0))

    result = est.update(1.0, ping(1.0))

    assert result.status == "rejected-too-fast"
    np.testing.assert_array_equal(result.velocity, 0.0)


def test_reset_forgets_history_and_estimate(ping):
    est = PaperVelocityEstimator(lag_steps=1)
    est.update(0.0, ping(0.0))
    assert est.update(1.0, ping(1.0)).status == "estimated"

    est.reset()

    np.testing.assert_array_equal(est.velocity, 0.0)
    first = est.update(0.5, ping(0.5))  # an earlier time is fine after reset
    assert first.status == MotionStatus.NO_HISTORY
    np.testing.assert_array_equal(first.velocity, 0.0)


@pytest.mark.parametrize("second", [1.0, 0.5])
def test_non_increasing_time_raises_and_keeps_state(ping, second):
    est = PaperVelocityEstimator(lag_steps=1)
    est.update(1.0, ping(1.0))

    with pytest.raises(InputError, match="time must increase strictly: got .* after 1.0"):
        est.update(second, ping(second))

    assert est.update(2.0, ping(2.0)).status == "estimated"  # the bad call left no trace


@pytest.mark.parametrize(
    ("time", "points", "message"),
    [
        (float("nan"), np.zeros((20, 3)), "time must be a finite number"),
        (True, np.zeros((20, 3)), "time must be a real number"),
        (0.0, np.zeros((20, 2)), r"points must have shape \(n, 3\), got \(20, 2\)"),
        (0.0, np.full((20, 3), np.inf), "points must be finite"),
    ],
)
def test_invalid_update_raises(time, points, message):
    with pytest.raises(InputError, match=message):
        PaperVelocityEstimator().update(time, points)


def test_empty_ping_is_accepted():
    est = PaperVelocityEstimator(lag_steps=1)
    est.update(0.0, np.empty((0, 3)))

    assert est.update(1.0, np.empty((0, 3))).status == MotionStatus.TOO_FEW_POINTS


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"min_points": 1}, "min_points must be an integer >= 2"),
        ({"lag_steps": 0}, "lag_steps must be an integer >= 1"),
        ({"max_speed": 0.0}, "max_speed must be a positive finite number"),
        ({"max_iterations": 0}, "max_iterations must be an integer >= 1"),
        ({"tolerance": -1.0}, "tolerance must be a positive finite number"),
    ],
)
def test_invalid_parameters_raise(kwargs, message):
    with pytest.raises(InputError, match=message):
        PaperVelocityEstimator(**kwargs)


def test_from_config():
    config = ControllerConfig(
        icp_min_points=12,
        icp_lag_steps=3,
        icp_max_iterations=7,
        icp_tolerance=1e-3,
        max_obstacle_speed=4.5,
    )

    est = PaperVelocityEstimator.from_config(config)

    assert (est.min_points, est.lag_steps, est.max_iterations) == (12, 3, 7)
    assert (est.tolerance, est.max_speed) == (1e-3, 4.5)
    defaults = PaperVelocityEstimator.from_config(ControllerConfig())
    assert (defaults.min_points, defaults.lag_steps) == (10, 2)  # Th_ICP, k_d of Section 7


def test_estimate_is_immutable(ping):
    est = PaperVelocityEstimator(lag_steps=1)
    result = est.update(0.0, ping(0.0))

    with pytest.raises(dataclasses.FrozenInstanceError):
        result.status = MotionStatus.ESTIMATED  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        result.velocity[0] = 1.0
