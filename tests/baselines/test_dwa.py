import numpy as np

from evade3d import ControllerConfig, Evader, VehicleConfig
from evade3d.baselines import dwa
from evade3d.control.limits import VehicleLimits, limit_violations

Q = np.array([0.0, 50.0, 10.0])
V = np.array([0.0, 6.0, 0.0])
GOAL = np.array([0.0, 500.0, 10.0])


def _situation(points):
    # perception "paper": the clearance arithmetic below is checked against the plain
    # safety radius r; "tracked" (the default) widens the points of a new track to 2r
    ev = Evader(controller=ControllerConfig(method="dwa", perception="paper"))
    seen = {}

    def spy(s):
        seen["s"] = s
        return dwa.decide(s)

    ev.decide = spy
    ev.step(0.0, Q, V, points, GOAL)
    return seen["s"]


def test_window_samples_are_all_feasible():
    s = _situation(np.empty((0, 3)))
    samples = dwa.window_samples(s)
    lim = VehicleLimits.from_config(VehicleConfig())
    assert len(samples) > dwa.SPEED_SAMPLES * dwa.ANGLE_SAMPLES
    assert all(limit_violations(V, c, lim, 1.0) == () for c in samples)


def test_rollout_clearance_is_distance_along_the_held_command_minus_r():
    s = _situation(np.array([[0.0, 120.0, 10.0]]))
    samples = np.array([[0.0, 8.0, 0.0], [8.0, 0.0, 0.0]])
    c = dwa.rollout_clearance(s, samples)
    # straight on at 8 m/s the held command reaches the point 70 m ahead within T = 10 s
    np.testing.assert_allclose(c[0], -10.0)
    np.testing.assert_allclose(c[1], 70.0 - 10.0)


def test_fallback_when_surrounded_picks_the_widest_clearance():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(200, 3))
    pts = Q + 5.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
    _, rec = Evader(controller=ControllerConfig(method="dwa")).step(0.0, Q, V, pts, GOAL)
    assert rec.branch == "dwa-fallback" and not rec.safe
