"""Obstacle shapes: signed distance, ray intersection, segment minimum, World queries."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evade3d.config import BoxConfig, CylinderConfig, SphereConfig
from evade3d.errors import InputError
from evade3d.world import Box, Cylinder, Sphere, World, obstacle_from_config

SQ2, SQ3 = np.sqrt(2.0), np.sqrt(3.0)


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_units(rng, n):
    return unit(rng.normal(size=(n, 3)))


def brute_min_along(obs, a, b, t0, t1, n=100_001):
    """Dense sampling of the signed distance along the step, the obstacle moving."""
    s = np.linspace(0.0, 1.0, n)
    x = a + s[:, None] * (b - a)
    t = t0 + s * (t1 - t0)
    # the shape at time t is the shape at 0 shifted by v·t
    return obs.signed_distance(x - t[:, None] * obs.velocity, 0.0).min()


def random_obstacle(rng, kind, moving):
    v = rng.normal(size=3) * 4.0 if moving else np.zeros(3)
    c = rng.normal(size=3) * 3.0
    if kind == "box":
        return Box(c, rng.uniform(0.5, 8.0, 3), v)
    if kind == "cylinder":
        return Cylinder(c, rng.uniform(0.5, 5.0), rng.uniform(0.5, 10.0), v)
    return Sphere(c, rng.uniform(0.5, 5.0), v)


# ---------------------------------------------------------------------------
# Construction
# ---------------------------------------------------------------------------


def test_fields_are_float_arrays_readonly_and_frozen():
    box = Box((1, 2, 3), (2, 4, 6))
    assert box.center.dtype == np.float64 and box.center.shape == (3,)
    np.testing.assert_array_equal(box.velocity, np.zeros(3))
    assert box.is_static
    with pytest.raises(ValueError):
        box.center[0] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        box.center = np.zeros(3)  # type: ignore[misc]


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Box((0, 0, 0), (1, -1, 1)), "Box.size must be positive"),
        (lambda: Box((0, 0), (1, 1, 1)), r"Box.center must have shape \(3,\)"),
        (lambda: Box((0, 0, np.nan), (1, 1, 1)), "Box.center must be finite"),
        (lambda: Cylinder((0, 0, 0), 0.0, 1.0), "Cylinder.radius must be a finite positive"),
        (lambda: Cylinder((0, 0, 0), 1.0, np.inf), "Cylinder.height must be a finite positive"),
        (lambda: Sphere((0, 0, 0), 1.0, (1, 2)), r"Sphere.velocity must have shape \(3,\)"),
    ],
)
def test_invalid_parameters_raise(make, match):
    with pytest.raises(InputError, match=match):
        make()


def test_config_round_trip():
    cfgs = [
        BoxConfig(shape="box", center=(1.0, 2.0, 3.0), size=(4.0, 5.0, 6.0)),
        CylinderConfig(
            shape="cylinder",
            center=(0.0, 200.0, 30.0),
            radius=20.0,
            height=60.0,
            velocity=(-3.0, -3.0, 0.0),
        ),
        SphereConfig(shape="sphere", center=(1.0, 1.0, 1.0), radius=2.0),
    ]
    world = World.from_configs(cfgs)
    assert [type(o) for o in world.obstacles] == [Box, Cylinder, Sphere]
    assert [o.to_config() for o in world.obstacles] == cfgs
    assert not world.obstacles[1].is_static
    np.testing.assert_array_equal(world.velocities, [[0, 0, 0], [-3, -3, 0], [0, 0, 0]])
    with pytest.raises(InputError, match="not an obstacle config"):
        obstacle_from_config("box")  # type: ignore[arg-type]


def test_world_rejects_non_obstacles():
    with pytest.raises(InputError, match=r"obstacles\[1\] is not an obstacle"):
        World((Sphere((0, 0, 0), 1.0), "cylinder"))  # type: ignore[arg-type]


def test_center_at_moves_with_constant_velocity():
    cyl = Cylinder((1.0, 2.0, 3.0), 1.0, 2.0, velocity=(-3.0, -3.0, 0.5))
    np.testing.assert_allclose(cyl.center_at(0.0), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(cyl.center_at(2.0), [-5.0, -4.0, 4.0])
    # the shape at t is the shape at 0 translated
    pts = np.random.default_rng(0).normal(size=(50, 3)) * 5.0
    np.testing.assert_allclose(
        cyl.signed_distance(pts, 2.0), cyl.signed_distance(pts - cyl.velocity * 2.0, 0.0)
    )


# ---------------------------------------------------------------------------
# Signed distance
# ---------------------------------------------------------------------------


def test_box_signed_distance_hand_values():
    box = Box((1.0, 2.0, 3.0), (2.0, 4.0, 6.0))  # half extents (1, 2, 3)
    c = np.array([1.0, 2.0, 3.0])
    cases = {
        (0.0, 0.0, 0.0): -1.0,  # centre: nearest face at 1
        (0.5, 0.0, 0.0): -0.5,
        (0.0, 1.5, 2.0): -0.5,
        (1.0, 0.0, 0.0): 0.0,  # on a face
        (1.0, 2.0, 0.0): 0.0,  # on an edge
        (1.0, 2.0, 3.0): 0.0,  # on a corner
        (3.0, 0.0, 0.0): 2.0,  # off a face
        (-3.0, 0.5, 1.0): 2.0,
        (2.0, 3.0, 0.0): SQ2,  # off an edge
        (2.0, 3.0, 4.0): SQ3,  # off a corner
        (-4.0, -6.0, 0.0): 5.0,  # 3-4-5 off an edge
    }
    pts = c + np.array(list(cases))
    np.testing.assert_allclose(box.signed_distance(pts), list(cases.values()), atol=1e-12)


def test_cylinder_signed_distance_hand_values():
    cyl = Cylinder((0.0, 0.0, 0.0), radius=2.0, height=6.0)
    cases = {
        (0.0, 0.0, 0.0): -2.0,  # centre: side nearer than caps
        (0.0, 0.0, 2.5): -0.5,  # near the cap
        (1.0, 0.0, 0.0): -1.0,
        (3.0, 4.0, 0.0): 3.0,  # radial
        (0.0, 0.0, -5.0): 2.0,  # above the top cap (z up is negative)
        (1.0, 1.0, 4.0): 1.0,  # below the bottom cap, within the radius
        (2.0, 0.0, 0.0): 0.0,  # side
        (2.0, 0.0, 3.0): 0.0,  # on the bottom rim
        (0.0, -2.0, -3.0): 0.0,  # on the top rim
        (SQ2, SQ2, -3.0): 0.0,  # on the top rim, off-axis
        (0.0, 0.0, 3.0): 0.0,  # cap centre
        (5.0, 0.0, 7.0): 5.0,  # off the rim: (3, 4) -> 5
        (0.0, -4.0, -4.0): np.sqrt(4.0 + 1.0),
    }
    np.testing.assert_allclose(
        cyl.signed_distance(np.array(list(cases))), list(cases.values()), atol=1e-12
    )


def test_sphere_signed_distance_hand_values():
    sph = Sphere((1.0, 1.0, 1.0), 2.0)
    pts = np.array([[1.0, 1.0, 1.0], [2.0, 1.0, 1.0], [3.0, 1.0, 1.0], [4.0, 5.0, 1.0]])
    np.testing.assert_allclose(sph.signed_distance(pts), [-2.0, -1.0, 0.0, 3.0])


def test_box_and_cylinder_distance_equal_distance_to_closest_solid_point():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(2000, 3)) * 6.0
    box = Box((0.5, -1.0, 2.0), (3.0, 5.0, 2.0))
    lo, hi = box.center - box.half_size, box.center + box.half_size
    closest = np.clip(pts, lo, hi)
    out = np.any(closest != pts, axis=1)
    sd = box.signed_distance(pts)
    np.testing.assert_allclose(sd[out], np.linalg.norm(pts - closest, axis=1)[out], atol=1e-12)
    # inside: distance to the nearest face plane
    depth = np.minimum(pts - lo, hi - pts).min(axis=1)
    np.testing.assert_allclose(sd[~out], -depth[~out], atol=1e-12)

    cyl = Cylinder((0.5, -1.0, 2.0), 2.5, 4.0)
    rel = pts - cyl.center
    rho = np.hypot(rel[:, 0], rel[:, 1])
    scale = np.minimum(1.0, cyl.radius / rho)
    closest = np.column_stack([rel[:, 0] * scale, rel[:, 1] * scale, np.clip(rel[:, 2], -2.0, 2.0)])
    out = (rho > cyl.radius) | (np.abs(rel[:, 2]) > 2.0)
    sd = cyl.signed_distance(pts)
    np.testing.assert_allclose(sd[out], np.linalg.norm(rel - closest, axis=1)[out], atol=1e-12)
    depth = np.minimum(cyl.radius - rho, 2.0 - np.abs(rel[:, 2]))
    np.testing.assert_allclose(sd[~out], -depth[~out], atol=1e-12)


def test_signed_distance_rejects_bad_shape():
    with pytest.raises(InputError, match=r"points must have shape \(n, 3\)"):
        Sphere((0, 0, 0), 1.0).signed_distance(np.zeros(3))


# ---------------------------------------------------------------------------
# Ray intersection
# ---------------------------------------------------------------------------


def test_box_ray_hand_values():
    box = Box((0.0, 0.0, 0.0), (2.0, 4.0, 6.0))  # half (1, 2, 3)
    o = np.array([-5.0, 0.0, 0.0])
    dirs = unit([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [1, 1, 0]])
    np.testing.assert_allclose(box.ray_distance(o, dirs), [4.0, np.inf, np.inf, np.inf])
    # oblique: enters the face x = -1 at y = 1
    np.testing.assert_allclose(box.ray_distance((-5.0, -3.0, 0.0), dirs[3:]), [4.0 * SQ2])
    # from inside: the exit
    inside = box.ray_distance((0.0, 0.0, 0.0), unit([[1, 0, 0], [0, -1, 0], [0, 0, 1], [1, 1, 1]]))
    np.testing.assert_allclose(inside, [1.0, 2.0, 3.0, SQ3])
    # parallel to a face: inside the slab, on its boundary, just outside
    par = [box.ray_distance((-5.0, y, 0.0), unit([[1, 0, 0]]))[0] for y in (1.9, 2.0, 2.0 + 1e-9)]
    assert par == [4.0, 4.0, np.inf]
    # an oblique ray through the corner region that misses
    assert box.ray_distance((-5.0, 0.0, 0.0), unit([[1, 1.5, 0]]))[0] == np.inf


def test_cylinder_ray_hand_values():
    cyl = Cylinder((0.0, 0.0, 0.0), radius=2.0, height=6.0)
    side = cyl.ray_distance((-5.0, 0.0, 0.0), unit([[1, 0, 0], [-1, 0, 0], [0, 0, 1]]))
    np.testing.assert_allclose(side, [3.0, np.inf, np.inf])
    # oblique horizontal ray: |(-5 + t c, t s)| = 2 -> t = 5c - sqrt(25c² - 21)
    a = np.radians(20.0)
    t = 5 * np.cos(a) - np.sqrt(25 * np.cos(a) ** 2 - 21)
    np.testing.assert_allclose(
        cyl.ray_distance((-5.0, 0.0, 0.0), [[np.cos(a), np.sin(a), 0.0]]), [t], rtol=1e-12
    )
    # vertical rays onto the cap, beside it, down the side line
    vert = [
        cyl.ray_distance(o, [[0.0, 0.0, 1.0]])[0]
        for o in ((0.0, 0.0, -10.0), (2.0 + 1e-9, 0.0, -10.0), (2.0, 0.0, -10.0))
    ]
    assert vert == [7.0, np.inf, 7.0]
    # oblique onto the cap, oblique over the cap and past the side
    d = unit([0.1, 0.0, 1.0])
    np.testing.assert_allclose(cyl.ray_distance((0.0, 0.0, -10.0), [d]), [7.0 / d[2]])
    assert cyl.ray_distance((0.0, 0.0, -10.0), unit([[0.6, 0, 0.8]]))[0] == np.inf
    # from inside: the exit through side or cap
    np.testing.assert_allclose(
        cyl.ray_distance((0.0, 0.0, 0.0), unit([[0, 1, 0], [0, 0, -1], [1, 0, 1]])),
        [2.0, 3.0, 2.0 * SQ2],
    )


def test_sphere_ray_hand_values():
    sph = Sphere((0.0, 0.0, 0.0), 1.0)
    x = unit([[1, 0, 0]])
    assert sph.ray_distance((-5.0, 0.0, 0.0), x)[0] == 4.0
    assert sph.ray_distance((-5.0, 1.0, 0.0), x)[0] == 5.0  # tangent
    assert sph.ray_distance((-5.0, 1.0 + 1e-9, 0.0), x)[0] == np.inf
    assert sph.ray_distance((5.0, 0.0, 0.0), x)[0] == np.inf  # behind
    assert sph.ray_distance((0.5, 0.0, 0.0), x)[0] == 0.5  # inside


def test_ray_against_moving_obstacle_uses_time():
    sph = Sphere((0.0, 0.0, 0.0), 1.0, velocity=(1.0, 0.0, 0.0))
    o, x = (-5.0, 0.0, 0.0), unit([[1, 0, 0]])
    assert sph.ray_distance(o, x, t=0.0)[0] == 4.0
    assert sph.ray_distance(o, x, t=2.0)[0] == 6.0


def test_ray_rejects_non_unit_directions():
    with pytest.raises(InputError, match="unit vectors"):
        Sphere((0, 0, 0), 1.0).ray_distance((5, 0, 0), [[2.0, 0.0, 0.0]])


@pytest.mark.parametrize("kind", ["box", "cylinder", "sphere"])
def test_random_ray_hits_lie_on_surface_and_misses_never_touch(kind):
    rng = np.random.default_rng(7)
    for _ in range(20):
        obs = random_obstacle(rng, kind, moving=True)
        t = rng.uniform(0.0, 5.0)
        c = obs.center_at(t)
        for origin in (c + rng.normal(size=3) * 15.0, c + rng.normal(size=3) * 0.3):
            dirs = random_units(rng, 200)
            dist = obs.ray_distance(origin, dirs, t)
            hit = np.isfinite(dist)
            pts = origin + dist[hit, None] * dirs[hit]
            assert np.all(np.abs(obs.signed_distance(pts, t)) < 1e-9)
            # along every ray: no surface crossing before the reported one
            s = np.linspace(0.0, 1.0, 400)[1:-1]
            stop = np.where(hit, dist, 100.0)
            along = origin + (s[None, :, None] * stop[:, None, None]) * dirs[:, None, :]
            sd = obs.signed_distance(along.reshape(-1, 3), t).reshape(along.shape[:2])
            inside0 = obs.signed_distance(origin[None], t)[0] < 0
            if inside0:
                assert np.all(sd < 1e-9)
                assert np.all(hit)
            else:
                assert np.all(sd > -1e-9)


# ---------------------------------------------------------------------------
# Minimum distance along a step
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["box", "cylinder", "sphere"])
@pytest.mark.parametrize("moving", [False, True])
def test_min_distance_along_matches_dense_sampling(kind, moving):
    rng = np.random.default_rng(11)
    for i in range(40):
        obs = random_obstacle(rng, kind, moving)
        a = rng.normal(size=3) * 8.0
        if i % 4 == 0:  # vertical step
            b = a + np.array([0.0, 0.0, rng.normal() * 10.0])
        elif i % 4 == 1:  # horizontal step
            b = a + np.array([*rng.normal(size=2) * 10.0, 0.0])
        else:
            b = rng.normal(size=3) * 8.0
        t0 = rng.uniform(0.0, 10.0)
        t1 = t0 + 1.0
        exact = obs.min_distance_along(a, b, t0, t1)
        sampled = brute_min_along(obs, a, b, t0, t1)
        rel = np.linalg.norm((b - a) - obs.velocity * (t1 - t0))
        assert exact <= sampled + 1e-6
        assert exact >= sampled - rel / 1e5 - 1e-9  # 1-Lipschitz, sample spacing rel/1e5


@pytest.mark.parametrize("kind", ["box", "cylinder", "sphere"])
def test_min_distance_along_near_edges_and_rims(kind):
    """Segments aimed just past the shape's boundary: edges, corners, rims."""
    rng = np.random.default_rng(3)
    for _ in range(60):
        obs = random_obstacle(rng, kind, moving=False)
        # a surface point pushed outward a little
        probe = obs.center + random_units(rng, 1)[0] * 20.0
        hit = obs.ray_distance(probe, unit([obs.center - probe]))[0]
        surf = probe + hit * unit(obs.center - probe)
        mid = surf + random_units(rng, 1)[0] * rng.uniform(0.0, 0.5)
        d = random_units(rng, 1)[0] * rng.uniform(1.0, 30.0)
        f = rng.uniform()
        a, b = mid - f * d, mid + (1.0 - f) * d
        exact = obs.min_distance_along(a, b, 0.0, 1.0)
        sampled = brute_min_along(obs, a, b, 0.0, 1.0)
        assert sampled - np.linalg.norm(d) / 1e5 - 1e-9 <= exact <= sampled + 1e-6


def test_min_distance_along_detects_a_mid_step_graze():
    sph = Sphere((0.0, 0.0, 0.0), 5.0)
    box = Box((0.0, 0.0, 0.0), (10.0, 10.0, 10.0))
    cyl = Cylinder((0.0, 0.0, 0.0), 5.0, 10.0)
    a, b = np.array([-50.0, 5.5, 0.0]), np.array([50.0, 5.5, 0.0])
    for obs in (sph, box, cyl):
        ends = obs.signed_distance(np.stack([a, b]))
        assert np.all(ends > 40.0)
        assert obs.min_distance_along(a, b, 0.0, 1.0) == pytest.approx(0.5, abs=1e-12)
    # over the cylinder's rim: closest point is the rim at (0, 5, -5)
    a, b = np.array([-50.0, 6.0, -6.0]), np.array([50.0, 6.0, -6.0])
    assert cyl.min_distance_along(a, b, 0.0, 1.0) == pytest.approx(SQ2, abs=1e-12)


def test_min_distance_along_detects_an_obstacle_crossing_a_still_vehicle():
    # the box sweeps through the vehicle between the sample instants
    box = Box((-50.0, 0.0, 0.0), (2.0, 2.0, 2.0), velocity=(100.0, 0.0, 0.0))
    q = np.zeros(3)
    assert box.signed_distance(q[None], 0.0)[0] > 40.0
    assert box.signed_distance(q[None], 1.0)[0] > 40.0
    assert box.min_distance_along(q, q, 0.0, 1.0) == pytest.approx(-1.0, abs=1e-12)


def test_min_distance_along_degenerate_steps():
    rng = np.random.default_rng(5)
    for kind in ("box", "cylinder", "sphere"):
        obs = random_obstacle(rng, kind, moving=False)
        a = rng.normal(size=3) * 5.0
        # no motion at all, and motion exactly following the obstacle
        assert obs.min_distance_along(a, a, 0.0, 1.0) == pytest.approx(
            obs.signed_distance(a[None])[0], abs=1e-12
        )
        moving = dataclasses.replace(obs, velocity=np.array([1.0, 2.0, 3.0]))
        assert moving.min_distance_along(a, a + moving.velocity, 0.0, 1.0) == pytest.approx(
            moving.signed_distance(a[None], 0.0)[0], abs=1e-12
        )


def test_min_distance_along_segment_inside():
    box = Box((0.0, 0.0, 0.0), (10.0, 20.0, 30.0))
    # through the centre: deepest point is the centre, distance -5
    assert box.min_distance_along((-20, 0, 0), (20, 0, 0), 0.0, 1.0) == pytest.approx(-5.0)
    cyl = Cylinder((0.0, 0.0, 0.0), 4.0, 6.0)
    assert cyl.min_distance_along((0, 0, -20), (0, 0, 20), 0.0, 1.0) == pytest.approx(-3.0)


# ---------------------------------------------------------------------------
# World
# ---------------------------------------------------------------------------


def make_world():
    return World(
        (
            Box((0.0, 100.0, 0.0), (20.0, 20.0, 20.0)),
            Cylinder((0.0, 200.0, 20.0), 20.0, 60.0, velocity=(-3.0, -3.0, 0.0)),
            Sphere((40.0, 0.0, 0.0), 5.0),
            Box((0.0, 300.0, 0.0), (20.0, 20.0, 20.0), velocity=(0.0, -2.0, 0.0)),
        )
    )


def test_world_signed_distance_is_min_over_obstacles():
    world = make_world()
    pts = np.random.default_rng(2).normal(size=(100, 3)) * 150.0
    each = np.stack([o.signed_distance(pts, 4.0) for o in world.obstacles])
    np.testing.assert_allclose(world.signed_distance(pts, 4.0), each.min(axis=0))
    empty = World()
    assert np.all(empty.signed_distance(pts) == np.inf)
    assert empty.velocities.shape == (0, 3)


def test_world_ray_cast_nearest_obstacle_and_range():
    world = make_world()
    o = np.array([0.0, 0.0, 0.0])
    dirs = unit([[0, 1, 0], [1, 0, 0], [-1, 0, 0]])
    dist, idx = world.ray_cast(o, dirs, 0.0, 120.0)
    np.testing.assert_allclose(dist, [90.0, 35.0, np.inf])
    np.testing.assert_array_equal(idx, [0, 2, -1])
    assert idx.dtype == np.int64
    dist, idx = world.ray_cast(o, dirs, 0.0, 50.0)  # the box at 90 m is out of range
    np.testing.assert_allclose(dist, [np.inf, 35.0, np.inf])
    np.testing.assert_array_equal(idx, [-1, 2, -1])
    dist, idx = World().ray_cast(o, dirs, 0.0, 50.0)
    assert np.all(dist == np.inf) and np.all(idx == -1)


def test_world_ray_cast_matches_per_obstacle_rays():
    world = make_world()
    rng = np.random.default_rng(9)
    o = np.array([10.0, 150.0, 5.0])
    dirs = random_units(rng, 300)
    dist, idx = world.ray_cast(o, dirs, 7.0, 500.0)
    each = np.stack([ob.ray_distance(o, dirs, 7.0) for ob in world.obstacles])
    np.testing.assert_allclose(dist, each.min(axis=0))
    hit = np.isfinite(dist)
    assert hit.any() and (~hit).any()
    np.testing.assert_array_equal(idx[hit], each.argmin(axis=0)[hit])


def test_world_min_distance_along_matches_obstacles_and_sampling():
    world = make_world()
    rng = np.random.default_rng(4)
    for _ in range(30):
        a = rng.uniform([-40, 0, -30], [40, 320, 40])
        b = a + rng.normal(size=3) * 10.0
        t0 = rng.uniform(0.0, 30.0)
        dist, index = world.min_distance_along(a, b, t0, t0 + 1.0)
        each = [o.min_distance_along(a, b, t0, t0 + 1.0) for o in world.obstacles]
        assert dist == pytest.approx(min(each), abs=1e-12)
        assert index == int(np.argmin(each))
        sampled = min(brute_min_along(o, a, b, t0, t0 + 1.0, n=20_001) for o in world.obstacles)
        assert dist <= sampled + 1e-9
    assert World().min_distance_along((0, 0, 0), (1, 0, 0), 0.0, 1.0) == (np.inf, -1)


def test_skipping_far_shapes_changes_no_ray_and_no_step():
    # ray_cast skips shapes whose outer ball no ray reaches within range, and
    # min_distance_along those whose lower bound exceeds another's upper bound: a field
    # of 40 shapes, most far from any origin, gives what each shape alone gives
    rng = np.random.default_rng(21)
    shapes = []
    for _ in range(40):
        kind = rng.choice(["box", "cylinder", "sphere"])
        center = rng.uniform(-300.0, 300.0, size=3)
        velocity = rng.normal(size=3) * rng.uniform(0.0, 2.0)
        size = rng.uniform(2.0, 40.0, size=3)
        if kind == "box":
            shapes.append(Box(center=center, size=size, velocity=velocity))
        elif kind == "cylinder":
            shapes.append(
                Cylinder(center=center, radius=size[0], height=size[1], velocity=velocity)
            )
        else:
            shapes.append(Sphere(center=center, radius=size[0], velocity=velocity))
    world = World(tuple(shapes))
    skipped_rays = skipped_steps = 0
    for trial in range(60):
        o = rng.uniform(-300.0, 300.0, size=3)
        if trial % 4 == 0:  # inside a shape's outer ball
            o = shapes[trial % 40].center + rng.normal(size=3)
        t, max_range = rng.uniform(0.0, 20.0), rng.uniform(10.0, 200.0)
        dirs = random_units(rng, 200)
        dist, idx = world.ray_cast(o, dirs, t, max_range)
        each = np.stack([s.ray_distance(o, dirs, t) for s in shapes])
        best = each.min(axis=0)
        miss = ~(best <= max_range)
        np.testing.assert_array_equal(dist, np.where(miss, np.inf, best))
        np.testing.assert_array_equal(idx, np.where(miss, -1, each.argmin(axis=0)))
        skipped_rays += int((np.sqrt(((np.stack([s.center_at(t) for s in shapes]) - o) ** 2).sum(1))
                             > max_range + 60.0).sum())  # fmt: skip
        b = o + rng.normal(size=3) * 8.0
        got, index = world.min_distance_along(o, b, t, t + 1.0)
        alone = [s.min_distance_along(o, b, t, t + 1.0) for s in shapes]
        assert got == pytest.approx(min(alone), abs=1e-12)
        assert index == int(np.argmin(alone))
        skipped_steps += sum(a > got + 50.0 for a in alone)
    assert skipped_rays > 1000 and skipped_steps > 1000  # far shapes were in the trials
