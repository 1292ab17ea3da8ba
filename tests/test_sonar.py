"""Forward-looking sonar: beam pattern, ray casting, detection, noise, reproducibility."""

from __future__ import annotations

import numpy as np
import pytest

from evade3d.config import SonarConfig
from evade3d.errors import InputError
from evade3d.geometry import heading, rot_yaw_pitch
from evade3d.sonar import Ping, Sonar, bin_centres
from evade3d.world import Box, Sphere, World


def sonar(**kw) -> Sonar:
    return Sonar(SonarConfig(**kw))


def exact(**kw) -> Sonar:
    """Noise-free sonar that uses every ray."""
    return sonar(noise_std=0.0, detection_rate=1.0, **kw)


def wall_world() -> World:
    """A wide wall 30 m ahead (north) filling the whole forward half-space."""
    return World((Box((30.0, 0.0, 0.0), (1.0, 1e4, 1e4)),))


def test_beam_count_and_bin_centre_angles():
    s = sonar(horizontal_rays=10, vertical_rays=6, vertical_fov_deg=120.0)
    assert s.num_rays == 60
    assert s.directions_body.shape == (60, 3)
    np.testing.assert_allclose(
        np.degrees(s.azimuths), [-81, -63, -45, -27, -9, 9, 27, 45, 63, 81], atol=1e-12
    )
    np.testing.assert_allclose(np.degrees(s.elevations), [-50, -30, -10, 10, 30, 50], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(s.directions_body, axis=1), 1.0)
    # elevation-major order, angles recovered from the body directions
    d = s.directions_body
    az = np.arctan2(d[:, 1], d[:, 0])
    el = np.arctan2(-d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    np.testing.assert_allclose(az, np.tile(s.azimuths, 6), atol=1e-12)
    np.testing.assert_allclose(el, np.repeat(s.elevations, 10), atol=1e-12)
    with pytest.raises(ValueError):
        s.directions_body[0, 0] = 1.0


def test_no_two_beams_coincide_over_full_circle():
    s = sonar(horizontal_fov_deg=360.0, vertical_fov_deg=180.0, horizontal_rays=12)
    d = s.directions_body
    gram = d @ d.T - np.eye(len(d))
    assert gram.max() < 1.0 - 1e-6
    np.testing.assert_allclose(bin_centres(np.pi, 1), [0.0])


def test_beam_signs_right_and_up():
    s = sonar(horizontal_rays=2, vertical_rays=2, horizontal_fov_deg=90.0, vertical_fov_deg=90.0)
    d = s.directions_body
    # beam 0: elevation -22.5 (down, +z), azimuth -22.5 (left, -y); beam 3: up and right
    assert d[0, 1] < 0 and d[0, 2] > 0
    assert d[3, 1] > 0 and d[3, 2] < 0


@pytest.mark.parametrize(("psi", "theta"), [(0.0, 0.0), (0.7, 0.3), (-2.0, -0.9), (3.0, 1.2)])
def test_single_beam_points_along_heading(psi, theta):
    s = sonar(horizontal_rays=1, vertical_rays=1)
    np.testing.assert_allclose(s.directions_body, [[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(s.directions(psi, theta)[0], heading(psi, theta), atol=1e-15)


def test_sphere_ahead_gives_points_on_its_surface():
    world = World((Sphere((40.0, 0.0, 0.0), 15.0),))
    s = exact()
    ping = s.ping(world, np.zeros(3), 0.0, 0.0, 0.0, np.random.default_rng(0))
    assert isinstance(ping, Ping)
    assert ping.num_points > 0
    assert ping.points.dtype == np.float64 and ping.points.shape == (ping.num_points, 3)
    np.testing.assert_allclose(world.signed_distance(ping.points), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(ping.points, axis=1), ping.ranges, rtol=1e-12)
    np.testing.assert_array_equal(ping.obstacle_ids, 0)
    # the hits are exactly the beams whose ray meets the sphere
    d = s.directions_body
    meets = np.linalg.norm(np.cross(d, [40.0, 0.0, 0.0]), axis=1) <= 15.0
    meets &= d[:, 0] > 0
    np.testing.assert_array_equal(ping.ray_ids, np.flatnonzero(meets))


def test_detection_rate_zero_and_one():
    world = wall_world()
    none = sonar(detection_rate=0.0).ping(
        world, np.zeros(3), 0.0, 0.0, 0.0, np.random.default_rng(1)
    )
    assert none.num_points == 0
    assert none.points.shape == (0, 3)
    assert none.obstacle_ids.shape == none.ray_ids.shape == none.ranges.shape == (0,)
    assert none.obstacle_ids.dtype == none.ray_ids.dtype == np.int64
    s = sonar(detection_rate=1.0, range=1e5)
    # every forward beam hits the wall; the 180° fov has no beam at ±90°
    all_hits = s.ping(world, np.zeros(3), 0.0, 0.0, 0.0, np.random.default_rng(1))
    np.testing.assert_array_equal(all_hits.ray_ids, np.arange(s.num_rays))


def test_detection_rate_on_average():
    world = wall_world()
    s = sonar(detection_rate=0.95, range=1e5)
    rng = np.random.default_rng(2)
    counts = [s.ping(world, np.zeros(3), 0.0, 0.0, 0.0, rng).num_points for _ in range(400)]
    rate = np.mean(counts) / s.num_rays
    # binomial standard error sqrt(0.95·0.05/40000) ≈ 0.0011
    assert rate == pytest.approx(0.95, abs=0.005)
    assert np.std(counts) > 0


def test_noise_std_matches_configuration():
    world = wall_world()
    s = sonar(detection_rate=1.0, noise_std=0.05, range=1e5)
    rng = np.random.default_rng(3)
    errors = []
    for _ in range(100):
        ping = s.ping(world, np.zeros(3), 0.0, 0.0, 0.0, rng)
        true = ping.ranges[:, None] * s.directions_body[ping.ray_ids]
        errors.append(ping.points - true)
    err = np.concatenate(errors)
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=0.002)
    np.testing.assert_allclose(err.std(axis=0), 0.05, rtol=0.03)
    # per-axis noise is independent
    assert abs(np.corrcoef(err.T)[0, 1]) < 0.03


def test_points_beyond_range_are_dropped():
    world = World((Sphere((50.0, 0.0, 0.0), 20.0), Sphere((0.0, 150.0, 0.0), 30.0)))
    s = exact(range=120.0, horizontal_rays=20, vertical_rays=20)
    ping = s.ping(world, np.zeros(3), 0.0, 0.0, 0.0, np.random.default_rng(0))
    assert ping.num_points > 0
    assert np.all(ping.ranges <= 120.0)
    np.testing.assert_array_equal(ping.obstacle_ids, 0)  # the far sphere is 120 m away or more
    far = exact(range=200.0, horizontal_rays=20, vertical_rays=20)
    ping2 = far.ping(world, np.zeros(3), 0.0, 0.0, 0.0, np.random.default_rng(0))
    assert set(ping2.obstacle_ids.tolist()) == {0, 1}
    assert ping2.ranges.max() > 120.0


def test_same_seed_gives_identical_ping_and_fixed_consumption():
    world = World((Sphere((40.0, 0.0, 0.0), 15.0), Sphere((0.0, 20.0, 0.0), 5.0)))
    s = sonar()
    p1 = s.ping(world, np.zeros(3), 0.2, 0.1, 3.0, np.random.default_rng(42))
    p2 = s.ping(world, np.zeros(3), 0.2, 0.1, 3.0, np.random.default_rng(42))
    for f in ("points", "obstacle_ids", "ray_ids", "ranges"):
        np.testing.assert_array_equal(getattr(p1, f), getattr(p2, f))
    # the generator advances by the same draws whatever is hit
    r1, r2 = np.random.default_rng(7), np.random.default_rng(7)
    s.ping(world, np.zeros(3), 0.0, 0.0, 0.0, r1)
    s.ping(World(), np.zeros(3), 0.0, 0.0, 0.0, r2)
    assert r1.random() == r2.random()
    ref = np.random.default_rng(7)
    ref.random(s.num_rays)
    ref.standard_normal((s.num_rays, 3))
    r3 = np.random.default_rng(7)
    s.ping(world, np.zeros(3), 0.0, 0.0, 0.0, r3)
    assert r3.random() == ref.random()


@pytest.mark.parametrize(("psi", "theta"), [(0.8, 0.0), (0.0, -0.5), (-2.5, 0.4)])
def test_rotating_the_pose_rotates_the_points(psi, theta):
    q = np.array([5.0, -3.0, 12.0])
    r = rot_yaw_pitch(psi, theta)
    centres, radii = np.array([[40.0, 5.0, -3.0], [20.0, -25.0, 8.0]]), (20.0, 8.0)
    s = sonar(detection_rate=0.9, noise_std=0.0, horizontal_rays=20, vertical_rays=20)
    # a world seen from the origin at zero attitude, and the same world rotated and moved to q
    w0 = World(tuple(Sphere(c, rad) for c, rad in zip(centres, radii, strict=True)))
    w1 = World(tuple(Sphere(q + r @ c, rad) for c, rad in zip(centres, radii, strict=True)))
    p0 = s.ping(w0, np.zeros(3), 0.0, 0.0, 0.0, np.random.default_rng(5))
    p1 = s.ping(w1, q, psi, theta, 0.0, np.random.default_rng(5))
    assert p0.num_points > 10
    assert set(p0.obstacle_ids.tolist()) == {0, 1}
    np.testing.assert_array_equal(p0.ray_ids, p1.ray_ids)
    np.testing.assert_array_equal(p0.obstacle_ids, p1.obstacle_ids)
    np.testing.assert_allclose(p1.points, q + p0.points @ r.T, atol=1e-9)
    np.testing.assert_allclose(p1.ranges, p0.ranges, rtol=1e-12)


def test_obstacle_ids_with_two_obstacles():
    world = World((Box((30.0, -20.0, 0.0), (5.0, 10.0, 10.0)), Sphere((30.0, 20.0, 0.0), 6.0)))
    s = exact(horizontal_rays=30, vertical_rays=30)
    ping = s.ping(world, np.zeros(3), 0.0, 0.0, 0.0, np.random.default_rng(0))
    assert set(ping.obstacle_ids.tolist()) == {0, 1}
    # west points are the box's, east points the sphere's
    np.testing.assert_array_equal(ping.obstacle_ids, (ping.points[:, 1] > 0).astype(np.int64))
    for k, obs in enumerate(world.obstacles):
        pts = ping.points[ping.obstacle_ids == k]
        np.testing.assert_allclose(obs.signed_distance(pts), 0.0, atol=1e-9)


def test_moving_obstacle_seen_at_ping_time():
    world = World((Sphere((40.0, 0.0, 0.0), 10.0, velocity=(0.0, 5.0, 0.0)),))
    s = exact()
    ping = s.ping(world, np.zeros(3), 0.0, 0.0, 4.0, np.random.default_rng(0))
    assert ping.num_points > 0
    np.testing.assert_allclose(world.signed_distance(ping.points, 4.0), 0.0, atol=1e-9)
    assert np.mean(ping.points[:, 1]) > 5.0


def test_in_field_of_view():
    s = sonar(range=100.0, horizontal_fov_deg=120.0, vertical_fov_deg=60.0)
    q = np.array([0.0, 0.0, 10.0])
    pts = q + np.array(
        [
            [50.0, 0.0, 0.0],  # ahead
            [150.0, 0.0, 0.0],  # too far
            [-10.0, 0.0, 0.0],  # behind
            [10.0, 10.0, 0.0],  # azimuth 45° right
            [10.0, 20.0, 0.0],  # azimuth 63° right: outside 60°
            [10.0, 0.0, -5.0],  # elevation 26.6° up
            [10.0, 0.0, 7.0],  # elevation 35° down: outside 30°
        ]
    )
    np.testing.assert_array_equal(
        s.in_field_of_view(q, 0.0, 0.0, pts), [True, False, False, True, False, True, False]
    )
    # yawed 90° to the east: the east point is ahead, the north one is off to the left
    east = q + np.array([[0.0, 50.0, 0.0], [50.0, 0.0, 0.0]])
    np.testing.assert_array_equal(s.in_field_of_view(q, np.pi / 2, 0.0, east), [True, False])
    # pitched 45° nose up: a point above-ahead is in view
    up = q + 30.0 * heading(0.0, np.pi / 4)[None]
    assert s.in_field_of_view(q, 0.0, np.pi / 4, up)[0]
    assert not s.in_field_of_view(q, 0.0, 0.0, up)[0]
    # every hit of a ping is in the field of view
    world = World((Sphere((40.0, 10.0, 15.0), 12.0),))
    ping = exact(range=100.0, horizontal_fov_deg=120.0, vertical_fov_deg=60.0).ping(
        world, q, 0.2, 0.1, 0.0, np.random.default_rng(0)
    )
    assert ping.num_points > 0
    assert np.all(s.in_field_of_view(q, 0.2, 0.1, ping.points))


def test_ping_rejects_bad_input():
    s = sonar()
    with pytest.raises(InputError, match="rng must be a numpy.random.Generator"):
        s.ping(World(), np.zeros(3), 0.0, 0.0, 0.0, np.random.RandomState(0))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="position"):
        s.ping(World(), np.zeros(2), 0.0, 0.0, 0.0, np.random.default_rng(0))
    with pytest.raises(InputError, match=r"points must have shape \(n, 3\)"):
        s.in_field_of_view(np.zeros(3), 0.0, 0.0, np.zeros(3))
