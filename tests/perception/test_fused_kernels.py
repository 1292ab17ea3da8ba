"""The fused numba steps of the tracked perception give what the steps they replace give,
bit for bit: the association's cost matrices, the cylinder's count of distinct points, the
planes' draws from a fixed stream, the filter's prediction, the normals shared with earlier
clouds, a fit's window, the field of view on its edges."""

from __future__ import annotations

import numpy as np
import pytest

from evade3d.config import BoxConfig, ControllerConfig, SonarConfig
from evade3d.geometry import rot_yaw_pitch as sonar_rotation
from evade3d.perception import tracking
from evade3d.perception.registration import _distinct_xy
from evade3d.perception.tracked import TrackedPerception
from evade3d.sonar import Sonar
from evade3d.world import World

DENSE = SonarConfig(
    horizontal_fov_deg=50.0, vertical_fov_deg=50.0, horizontal_rays=64, vertical_rays=64
)
OBSTACLES = [  # a wall beside the path and a box crossing it, 60-120 m off
    BoxConfig(
        shape="box", center=(60.0, 110.0, 10.0), size=(30.0, 30.0, 11.0), velocity=(-4, 0, 0)
    ),
    BoxConfig(shape="box", center=(-30.0, 120.0, 10.0), size=(4.0, 60.0, 30.0)),
]


def _fly(sonar_config, pings=10, turn=0.04):
    """Pings of a vehicle flying north and turning (other patches in view every ping)."""
    world, sonar = World.from_configs(OBSTACLES), Sonar(sonar_config)
    perc = TrackedPerception(ControllerConfig(), 10.0, sonar_config)
    rng = np.random.default_rng(3)
    q = np.array([0.0, 0.0, 10.0])
    for k in range(pings):
        psi = np.pi / 2 + turn * k
        ping = sonar.ping(world, q, psi, 0.0, float(k), rng)
        perc.update(float(k), q, psi, 0.0, ping.points)
        q = q + [0.0, 6.0, 0.0]


@pytest.mark.parametrize("sonar_config", [DENSE, SonarConfig()])  # resolved clusters; coarse
def test_association_costs_compiled_equal_the_loop(monkeypatch, sonar_config):
    costs, overlaps = tracking.Tracker._costs, tracking.Tracker._overlaps
    seen = {"costs": 0, "overlaps": 0}

    def both(self, ping, clusters, compiled=True):
        got = costs(self, ping, clusters, compiled=True)
        want = costs(self, ping, clusters, compiled=False)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)
        seen["costs"] += bool(len(self.tracks))
        return got

    def counted(self, *args):
        in_now, in_then = overlaps(self, *args)
        seen["overlaps"] += any(x is not None for x in in_now + in_then)
        return in_now, in_then

    monkeypatch.setattr(tracking.Tracker, "_costs", both)
    monkeypatch.setattr(tracking.Tracker, "_overlaps", counted)
    _fly(sonar_config)
    assert seen["costs"] >= 5  # pings with tracks to associate
    assert seen["overlaps"] >= (5 if sonar_config is DENSE else 0)


def test_distinct_xy_compiled_equals_the_k_d_tree():
    rng = np.random.default_rng(1)
    for trial in range(600):
        pings, per = int(rng.integers(1, 7)), int(rng.integers(1, 300 if trial % 10 else 40))
        tau = np.repeat(-np.arange(pings)[::-1].astype(float), per)
        p = rng.normal(0.0, rng.choice([0.1, 0.5, 2.0]), (len(tau), 3))
        if trial % 3 == 0:  # on a 0.1 m grid: pairs exactly at the cell's distance
            p[:, :2] = np.round(p[:, :2] * 10.0) / 10.0
        cell, enough = float(rng.choice([0.1, 0.2, 0.35])), float(rng.choice([3.0, 10.0, 1e9]))
        want = _distinct_xy(p, tau, cell, enough, compiled=False)
        assert _distinct_xy(p, tau, cell, enough) == want


def test_pairwise_sum_is_numpys_order():
    from evade3d.perception import _kernels

    rng = np.random.default_rng(2)
    for n in [*range(0, 300), 500, 1025]:
        a = 1.0 / rng.integers(1, 7, n)  # sums whose rounding depends on the order
        assert _kernels.pairwise_sum(a) == np.sum(a)


def test_a_stream_of_words_draws_what_the_generator_draws():
    from evade3d.perception import _kernels, registration

    rng = np.random.default_rng(5)
    for trial in range(300):  # a search's consecutive draws; few points: many redraws
        sizes = rng.integers(4, 12, 3) if trial % 3 == 0 else rng.integers(4, 2000, 3)
        generator = registration._seeded()
        stream = (registration._stream(1 << 16), np.zeros(1, dtype=np.int64))
        for m in sizes.tolist():
            want = _kernels.four_point_samples(m, generator, 64)
            np.testing.assert_array_equal(_kernels.four_point_samples(m, stream, 64), want)
        assert stream[1][0] > 0
    short = (registration._stream(100), np.zeros(1, dtype=np.int64))
    _kernels.four_point_samples(300, short, 64)
    assert short[1][0] == -1  # ran out: said so


def test_moving_faces_from_the_stream_equal_the_generators(monkeypatch):
    from evade3d.perception import _kernels, registration

    rng = np.random.default_rng(9)
    v = np.array([1.5, -0.5, 0.0])
    tau = np.repeat(np.arange(-4.0, 1.0), 40)  # two faces of a moving box, as above
    s, z = rng.uniform(0.0, 10.0, len(tau)), rng.uniform(-5.0, 5.0, len(tau))
    face = rng.random(len(tau)) < 0.5
    p = np.where(face[:, None], np.c_[s, np.zeros_like(s), z], np.c_[np.zeros_like(s), s, z])
    p = p + v * tau[:, None] + rng.normal(0.0, 0.03, p.shape)
    p -= p.mean(axis=0)
    args = (0.05, 6.0, registration.FACE_PINGS, *registration._plane_limits())
    faces = registration.MAX_PLANES
    want = _kernels.moving_faces(p, tau, registration._seeded(), 0.2, faces, 64, args)
    assert want[0] >= 2
    got = registration._compiled_faces(p, tau, 0.05, 6.0, 0.2)
    monkeypatch.setattr(registration, "STREAM_WORDS", 64)  # runs out: more words
    again = registration._compiled_faces(p, tau, 0.05, 6.0, 0.2)
    for planes, scale, which in (got, again):
        assert len(planes) == want[0] and scale == want[5]
        np.testing.assert_array_equal(which, want[4])
        for i, pl in enumerate(planes):
            np.testing.assert_array_equal(pl.n, want[1][i])
            assert (pl.u, pl.d, pl.scale, pl.var_u, pl.pings) == (*want[2][i], want[3][i])
    dist, which = registration._nearest_face(got[0], p, tau, compiled=False)
    np.testing.assert_array_equal(which, want[4])
    assert registration._scale(dist, 0.05, compiled=False) == want[5]


def test_predict_adds_the_process_noise_as_the_matrix_sum_did():
    from evade3d.perception.kalman import VelocityKF

    rng = np.random.default_rng(4)
    diagonal = np.eye(3, dtype=bool)
    for _ in range(3000):
        kf = VelocityKF(prior_std=rng.uniform(0.1, 5.0), accel_std=rng.uniform(0.01, 1.0))
        a = rng.normal(size=(3, 3))
        kf.P = a @ a.T * rng.uniform(0.0, 5.0)
        kf.P[0, 1] = kf.P[1, 0] = -0.0 if rng.random() < 0.2 else kf.P[0, 1]
        dt = float(rng.choice([0.0, 0.1, 1.0, rng.uniform(0.0, 20.0)]))
        want = kf.P + kf.accel_var * dt * dt * diagonal  # the formula before
        np.minimum(want, kf.prior_var, out=want, where=diagonal)
        kf.predict(dt)
        np.testing.assert_array_equal(kf.P, want)
        np.testing.assert_array_equal(np.signbit(kf.P), np.signbit(want))


def test_matched_clusters_are_joined_in_point_order():
    clusters = [np.array([0, 3, 7]), np.array([1, 2, 9]), np.array([4])]
    assert tracking._joined(clusters, [1]) is clusters[1]
    np.testing.assert_array_equal(tracking._joined(clusters, [2, 0]), [0, 3, 4, 7])


@pytest.mark.parametrize("sonar_config", [DENSE, SonarConfig()])
def test_shared_normals_compiled_equal_numpy(monkeypatch, sonar_config):
    import copy

    share = tracking.Tracker._share_normals
    seen = {"shared": 0}

    def both(self, newest, history, fit, compiled=True):
        twins = copy.deepcopy(history)
        share(self, newest, twins, fit, compiled=False)
        share(self, newest, history, fit, compiled=True)
        for cloud, twin in zip(history, twins, strict=True):
            np.testing.assert_array_equal(cloud.normals, twin.normals)
        seen["shared"] += fit.model != "plane"  # the nearest-point path

    monkeypatch.setattr(tracking.Tracker, "_share_normals", both)
    _fly(sonar_config, pings=12)
    assert seen["shared"] >= 1


def test_window_compiled_equals_numpy():
    from evade3d.perception.registration import _window

    rng = np.random.default_rng(7)
    for _ in range(500):
        sizes = rng.integers(1, 260, int(rng.integers(1, 7))).tolist()
        pts = rng.normal(0.0, 50.0, (sum(sizes), 3)) + rng.normal(0.0, 300.0, 3)
        times = np.cumsum(rng.uniform(0.05, 2.0, len(sizes))).tolist()
        got, want = _window(pts, times, sizes), _window(pts, times, sizes, compiled=False)
        np.testing.assert_array_equal(got[0], want[0])  # p
        np.testing.assert_array_equal(got[1], want[1])  # τ


def test_remembered_clouds_move_on_and_radii_as_numpy_computes_them():
    from evade3d.perception import _kernels
    from evade3d.perception.segmentation import CLUSTER_FACTOR, CLUSTER_FLOOR, cluster_distance

    rng = np.random.default_rng(8)
    for _ in range(300):
        counts = rng.integers(1, 80, int(rng.integers(1, 9)))
        points = rng.normal(0.0, 100.0, (counts.sum(), 3))
        vel, age = rng.normal(0.0, 3.0, (len(counts), 3)), rng.uniform(0.0, 10.0, len(counts))
        world, ages = _kernels.moved_clouds(points, vel, age, counts)
        want_age = np.repeat(age, counts)  # the numpy steps before
        np.testing.assert_array_equal(
            world, points + np.repeat(vel, counts, axis=0) * want_age[:, None]
        )
        np.testing.assert_array_equal(ages, want_age)
        ranges, kept = rng.uniform(0.0, 300.0, 400), np.sort(rng.choice(400, 50, replace=False))
        spacing = float(rng.choice([0.314, 0.0068, 0.05]))
        want = np.maximum(cluster_distance(ranges[kept], spacing), 5.0)
        got = _kernels.joining_radius(ranges, kept, CLUSTER_FACTOR * spacing, CLUSTER_FLOOR, 5.0)
        np.testing.assert_array_equal(got, want)


def test_cluster_reach_is_the_joining_distance_at_the_median_range():
    from evade3d.perception import _kernels
    from evade3d.perception.registration import median
    from evade3d.perception.segmentation import CLUSTER_FACTOR, CLUSTER_FLOOR, cluster_distance

    rng = np.random.default_rng(11)
    for _ in range(300):
        ranges = rng.uniform(0.5, 300.0, 500)
        order = rng.permutation(500)[: int(rng.integers(1, 500))]
        cuts = np.sort(rng.choice(np.arange(1, len(order)), min(5, len(order) - 1), replace=False))
        clusters = np.split(order, cuts)  # odd and even sizes
        spacing = float(rng.choice([0.314, 0.0068]))
        want = cluster_distance(np.array([median(ranges[c]) for c in clusters]), spacing)
        sizes = np.array([len(c) for c in clusters])
        got = _kernels.cluster_reach(ranges, order, sizes, CLUSTER_FACTOR * spacing, CLUSTER_FLOOR)
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("fov_deg", [(180.0, 180.0), (50.0, 30.0), (360.0, 180.0), (2.0, 179.0)])
def test_field_of_view_on_its_edges_equals_the_sonar(fov_deg):
    # angles within 1e-6 rad of each bound (its arctan2 decides) and far from them
    from evade3d.perception.tracked import FieldOfView

    config = SonarConfig(horizontal_fov_deg=fov_deg[0], vertical_fov_deg=fov_deg[1])
    sonar, rng = Sonar(config), np.random.default_rng(12)
    h, v = config.horizontal_fov / 2.0, config.vertical_fov / 2.0
    near = np.concatenate([np.linspace(-1e-6, 1e-6, 801), [0.0, 1e-15, -1e-15, 1e-10, -1e-10]])
    azimuth = np.concatenate([h + near, -h + near, rng.uniform(-np.pi, np.pi, 800)])
    elevation = np.concatenate([v + near, -v - near, rng.uniform(-np.pi / 2, np.pi / 2, 800)])
    az, el = rng.permutation(azimuth), rng.permutation(elevation)  # each edge with others
    rho = rng.uniform(0.0, 1.2 * config.range, len(az))
    body = rho[:, None] * np.column_stack(
        [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)]
    )
    body = np.vstack([body, [[0.0, 0.0, 0.0], [0.0, 0.0, 5.0], [-5.0, 0.0, 0.0], [0.0, 5.0, 0.0]]])
    for psi, theta in ((0.0, 0.0), (-2.0, 0.4)):
        q = rng.normal(0.0, 20.0, 3)
        points = q + body @ sonar_rotation(psi, theta).T
        want = FieldOfView(sonar, compiled=False)(q, psi, theta, points)
        np.testing.assert_array_equal(FieldOfView(sonar)(q, psi, theta, points), want)


def _planar_reference(cloud, neighbours, rows, normals, planar_ratio, linear_ratio):
    """``_kernels.planar_normals`` as it was: numpy's mean and scatter, ``eigh3``."""
    from evade3d.perception import _kernels

    for i, nb in enumerate(neighbours):
        mean = np.zeros(3)
        for j in nb:
            mean += cloud[j]
        mean /= len(nb)
        scatter = np.zeros((3, 3))
        for j in nb:
            dev = cloud[j] - mean
            scatter += dev[:, None] * dev[None, :]
        lam, vec = _kernels.eigh3(scatter)
        if lam[0] <= planar_ratio * lam[1] and lam[1] >= linear_ratio * lam[2]:
            normals[rows[i]] = vec[:, 0]


def test_planar_normals_in_scalars_equal_eigh3s():
    from evade3d.perception import _kernels

    rng = np.random.default_rng(13)
    for trial in range(60):
        n = int(rng.integers(6, 120))
        cloud = rng.normal(0.0, 5.0, (n, 3))
        if trial % 4 == 1:
            cloud[:, 2] *= 1e-3  # a patch of surface
        if trial % 4 == 2:
            cloud = np.round(cloud)  # a lattice: equal eigenvalues, zeros
        if trial % 4 == 3:
            cloud[:, 1:] = 0.0  # a line
        neighbours, rows = rng.integers(0, n, (n, 6)), np.arange(n)
        want = rng.normal(size=(n, 3))
        got = want.copy()
        _planar_reference(cloud, neighbours, rows, want, 0.1, 0.05)
        _kernels.planar_normals(cloud, neighbours, rows, got, 0.1, 0.05)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(np.signbit(got), np.signbit(want))
