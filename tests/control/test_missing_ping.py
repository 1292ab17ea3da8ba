"""points=None is a missing ping: the last data aged, flagged, never reused as fresh."""

import numpy as np
import pytest

from evade3d import ControllerConfig, Evader

GOAL = np.array([0.0, 500.0, 10.0])
V = np.array([0.0, 6.0, 0.0])
V_OBS = np.array([0.0, -2.0, 0.0])  # the wall approaches along its normal at 2 m/s


def _wall(t: float) -> np.ndarray:
    """A plane patch 60 m ahead (y = 110), translating at V_OBS, 9 x 9 points."""
    xs, zs = np.meshgrid(np.linspace(-20, 20, 9), np.linspace(0, 20, 9))
    pts = np.stack([xs.ravel(), np.full(xs.size, 110.0), zs.ravel()], axis=1)
    return pts + V_OBS * t


def _run(perception: str, pings: int) -> Evader:
    ev = Evader(controller=ControllerConfig(perception=perception))
    for k in range(pings):
        _, rec = ev.step(float(k), np.array([0.0, 50.0, 10.0]), V, _wall(k), GOAL)
        assert not rec.ping_missing and rec.data_age == 0.0
    return ev


@pytest.mark.parametrize("perception", ["paper", "tracked"])
def test_missing_ping_is_flagged_with_its_age(perception):
    ev = _run(perception, 6)
    _, rec = ev.step(6.0, np.array([0.0, 50.0, 10.0]), V, None, GOAL)
    assert rec.ping_missing and rec.data_age == pytest.approx(1.0)
    assert any("ping missing" in n for n in rec.notes)
    assert rec.points_used > 0  # the obstacle is not forgotten
    _, rec = ev.step(7.0, np.array([0.0, 50.0, 10.0]), V, None, GOAL)
    assert rec.ping_missing and rec.data_age == pytest.approx(2.0)


def test_empty_cloud_is_a_ping_that_saw_nothing():
    ev = _run("paper", 3)
    _, rec = ev.step(3.0, np.array([0.0, 50.0, 10.0]), V, np.empty((0, 3)), GOAL)
    assert not rec.ping_missing and rec.points_used == 0


def test_paper_coast_moves_the_last_cloud_by_v_o_and_keeps_the_estimator():
    ev = _run("paper", 6)
    est = ev.perception.estimator
    v, history = est.velocity.copy(), list(est._history)
    np.testing.assert_allclose(v, V_OBS, atol=0.05)  # ICP has the velocity
    seen = ev.perception.coast(7.5, np.zeros(3), 0.0, 0.0)
    np.testing.assert_allclose(seen.points, _wall(5) + v * 2.5)
    assert seen.status == "coasted" and seen.details["data_age"] == pytest.approx(2.5)
    assert [h[0] for h in est._history] == [h[0] for h in history]  # not updated
    assert all(a[1] is b[1] for a, b in zip(est._history, history, strict=True))
    assert np.array_equal(est.velocity, v)


def test_tracked_coast_predicts_tracks_and_grows_uncertainty():
    ev = _run("tracked", 8)
    tracks = ev.perception.tracker.tracks
    before = [(tr.time, tr.kf.P.copy(), tr.kf.v.copy(), tr.updates) for tr in tracks]
    q = np.array([0.0, 50.0, 10.0])
    one = ev.perception.coast(8.0, q, np.pi / 2, 0.0)
    three = ev.perception.coast(10.0, q, np.pi / 2, 0.0)
    tr = max(tracks, key=lambda t: t.updates)
    np.testing.assert_allclose(tr.velocity, V_OBS, atol=0.3)
    newest = tr.clouds[-1]
    expected = newest.points + tr.velocity * 1.0
    assert np.min(np.linalg.norm(one.points[:, None] - expected[None], axis=2), axis=0).max() < 1e-9
    assert three.radii.min() > one.radii.min() > ev.vehicle.safety_radius  # grows with age
    after = [(tr.time, tr.kf.P, tr.kf.v, tr.updates) for tr in tracks]
    for (t0, p0, v0, u0), (t1, p1, v1, u1) in zip(before, after, strict=True):
        assert t0 == t1 and u0 == u1 and np.array_equal(p0, p1) and np.array_equal(v0, v1)


def test_tracked_coast_then_ping_equals_a_skipped_ping():
    """The coast leaves no trace: the next ping decides as if the missing one never came."""
    a, b = _run("tracked", 6), _run("tracked", 6)
    q = np.array([0.0, 50.0, 10.0])
    a.step(6.0, q, V, None, GOAL)
    cmd_a, rec_a = a.step(7.0, q, V, _wall(7), GOAL)
    b._last_time = 6.0  # b simply never saw step 6
    cmd_b, rec_b = b.step(7.0, q, V, _wall(7), GOAL)
    np.testing.assert_array_equal(cmd_a, cmd_b)
    assert rec_a.motion_status == rec_b.motion_status


@pytest.mark.parametrize("perception", ["paper", "tracked"])
def test_without_a_ping_the_default_method_slows_at_the_max_rate(perception):
    # blind, the vehicle slows down (the distance flown on aged data shrinks); with a
    # ping it may speed up again
    ev = _run(perception, 6)
    cmd, rec = ev.step(6.0, np.array([0.0, 50.0, 10.0]), V, None, GOAL)
    low, high = rec.speed_window
    assert rec.ping_missing and high > low
    assert np.linalg.norm(cmd) == pytest.approx(low)
    cmd, rec = ev.step(7.0, np.array([0.0, 50.0, 10.0]), V, np.empty((0, 3)), GOAL)
    assert not rec.ping_missing and np.linalg.norm(cmd) > low + 1e-9
