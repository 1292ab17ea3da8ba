"""The compiled steps of the moving-primitive fits equal the literal numpy ones; a set of
moving planes counts only distinct faces."""

import numpy as np

from evade3d.perception.registration import (
    RANSAC_SAMPLES,
    _distinct_faces,
    _four_point_samples,
    _independent,
    _moving_ball,
    _moving_plane,
    _MovingPlane,
    _nearest_face,
    _observable,
    _plane_irls,
    _planes,
    _ransac_plane,
    _scale,
    median,
    row_norms,
    unit_rows,
)


def _moving_wall(rng, pings=5, per_ping=80):
    """Points of the plane n·p = 20 + 1.5·τ (n tilted), with noise and 5 % outliers."""
    n = np.array([0.9, 0.3, 0.1])
    n /= np.linalg.norm(n)
    t1 = np.cross(n, [0.0, 0.0, 1.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    tau = np.repeat(-np.arange(pings)[::-1].astype(float), per_ping)
    s, t = rng.uniform(-10, 10, (2, len(tau)))
    p = (20.0 + 1.5 * tau)[:, None] * n + s[:, None] * t1 + t[:, None] * t2
    p += rng.normal(0, 0.05, p.shape)
    out = rng.random(len(tau)) < 0.05
    p[out] += rng.normal(0, 3.0, (out.sum(), 3))
    return p - p.mean(axis=0), tau


def test_row_norms_and_unit_rows_compiled_equal_numpy():
    rng = np.random.default_rng(9)
    v = rng.normal(0.0, 1.0, (500, 3)) * rng.uniform(1e-12, 1e3, (500, 1))
    v[:3] = 0.0  # zero rows stay zero
    for x in (v, v[:, [2, 0, 1]], v[::3], v[:, :2]):  # other orders and layouts, a plane
        np.testing.assert_array_equal(row_norms(x), row_norms(x, compiled=False))
    for x in (v, v[:, [2, 0, 1]], v[::3]):
        np.testing.assert_array_equal(unit_rows(x), unit_rows(x, compiled=False))


def test_median_and_scale_compiled_equal_numpy():
    rng = np.random.default_rng(10)
    for n in (1, 2, 7, 40, 41):  # odd and even
        e = rng.normal(0.0, 1.0, n)
        assert median(e) == median(e, compiled=False) == np.median(e)
        assert median(e[::-1]) == median(e[::-1], compiled=False)
        for noise in (0.01, 10.0):  # the scale from the residuals; the noise
            assert _scale(np.abs(e), noise) == _scale(np.abs(e), noise, compiled=False)
    assert _scale(np.empty(0), 0.05) == _scale(np.empty(0), 0.05, compiled=False) == np.inf


def test_plane_irls_compiled_equals_numpy():
    p, tau = _moving_wall(np.random.default_rng(0))
    a0, b0, lam0, vec0, e0, w0 = _plane_irls(p, tau, 0.05, compiled=False)
    a1, b1, lam1, vec1, e1, w1 = _plane_irls(p, tau, 0.05, compiled=True)
    assert np.allclose(a1, a0, rtol=0, atol=1e-12) and np.allclose(b1, b0, rtol=0, atol=1e-12)
    assert np.allclose(lam1, lam0, rtol=1e-10)
    assert np.allclose(np.abs(vec1.T @ vec0), np.eye(3), atol=1e-10)  # up to sign
    assert np.allclose(e1, np.abs(e0), atol=1e-12) and np.allclose(w1, w0, atol=1e-12)
    assert w0.min() < 0.5  # the outliers were down-weighted


def test_moving_plane_compiled_equals_numpy():
    p, tau = _moving_wall(np.random.default_rng(1))
    ref = _moving_plane(p, tau, 0.05, 3.0, compiled=False)
    got = _moving_plane(p, tau, 0.05, 3.0, compiled=True)
    assert ref is not None and got is not None
    assert abs(abs(ref.u) - 1.5) < 0.05
    assert np.isclose(got.u * (got.n @ ref.n), ref.u, rtol=0, atol=1e-12)
    assert np.isclose(got.var_u, ref.var_u, rtol=1e-9)
    assert np.isclose(got.scale, ref.scale, rtol=1e-9)


def test_moving_plane_compiled_refuses_what_numpy_refuses():
    rng = np.random.default_rng(3)
    p, tau = _moving_wall(rng, pings=2, per_ping=20)  # two pings: u from too few
    blob = rng.normal(0.0, 5.0, (60, 3))  # no plane
    blob_tau = np.repeat([-2.0, -1.0, 0.0], 20)
    for compiled in (False, True):
        assert _moving_plane(p, tau, 0.05, 3.0, compiled=compiled) is None
        assert _moving_plane(p, tau, 0.05, 3.0, 2, compiled=compiled) is not None
        assert _moving_plane(p[:5], tau[:5], 0.05, 3.0, 1, compiled=compiled) is None
        assert _moving_plane(blob, blob_tau, 0.05, 3.0, compiled=compiled) is None


def test_moving_ball_compiled_equals_numpy():
    rng = np.random.default_rng(2)
    c, v, r = np.array([5.0, -3.0, 2.0]), np.array([1.0, -0.5, 0.2]), 6.0
    tau = np.repeat(-np.arange(5)[::-1].astype(float), 60)
    d = rng.normal(size=(len(tau), 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    q = c + v * tau[:, None] + r * d + rng.normal(0, 0.05, (len(tau), 3))
    for k in (3, 2):  # a sphere, and a vertical cylinder's section
        start_c, start_v = c[:k] + 0.5, np.zeros(k)
        ref = _moving_ball(q[:, :k], tau, start_v, start_c, 0.05, compiled=False)
        got = _moving_ball(q[:, :k], tau, start_v, start_c, 0.05, compiled=True)
        assert ref is not None and got is not None
        assert np.allclose(ref[0][k : 2 * k], v[:k], atol=0.05)
        assert np.allclose(got[0], ref[0], rtol=0, atol=1e-10)
        assert np.allclose(got[1], ref[1], rtol=1e-8, atol=1e-14) and np.isclose(got[2], ref[2])


def test_ransac_plane_compiled_equals_numpy():
    # one moving face, or two (the second turned 90 deg): the same largest inlier set
    # from the same draws, and it is the first face's points
    turn = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for seed in range(40):
        rng = np.random.default_rng(seed)
        p, tau = _moving_wall(rng, int(rng.integers(3, 7)), int(rng.integers(20, 60)))
        face = len(p)
        if seed % 2:
            q, t2 = _moving_wall(rng, pings=3, per_ping=8)
            p, tau = np.vstack([p, q @ turn + 5.0]), np.concatenate([tau, t2])
        ref = _ransac_plane(p, tau, 0.2, np.random.default_rng(0), compiled=False)
        got = _ransac_plane(p, tau, 0.2, np.random.default_rng(0), compiled=True)
        assert ref is not None and got is not None
        assert np.array_equal(got, ref)
        assert np.mean(got < face) > 0.9 and len(got) > 0.8 * face


def test_ransac_plane_needs_a_rank_four_sample():
    # every point of one ping on one line: no four of them fix a moving plane
    p = np.column_stack([np.linspace(-5.0, 5.0, 12), np.zeros(12), np.zeros(12)])
    tau = np.zeros(12)
    for compiled in (False, True):
        assert _ransac_plane(p, tau, 0.2, np.random.default_rng(0), compiled=compiled) is None


def test_four_point_samples_are_distinct_and_drawn_alike():
    from evade3d.perception import _kernels

    for m in (6, 9, 300):  # few points: most first draws repeat one
        ref = _four_point_samples(m, np.random.default_rng(m))
        got = _kernels.four_point_samples(m, np.random.default_rng(m), RANSAC_SAMPLES)
        np.testing.assert_array_equal(got, ref)
        assert all(len(set(row)) == 4 for row in got.tolist()) and got.max() < m


def test_planes_compiled_equals_numpy():
    # two faces of a box moving at (1.5, -0.5, 0) (a corner: no single plane fits)
    rng = np.random.default_rng(9)
    v = np.array([1.5, -0.5, 0.0])
    tau = np.repeat(np.arange(-4.0, 1.0), 40)
    s, z = rng.uniform(0.0, 10.0, len(tau)), rng.uniform(-5.0, 5.0, len(tau))
    face = rng.random(len(tau)) < 0.5
    p = np.where(face[:, None], np.c_[s, np.zeros_like(s), z], np.c_[np.zeros_like(s), s, z])
    p = p + v * tau[:, None] + rng.normal(0.0, 0.03, p.shape)
    p -= p.mean(axis=0)
    newest = p[tau == 0.0]
    ref = _planes(p, tau, np.zeros(3), 0.05, newest, 6.0, compiled=False)
    got = _planes(p, tau, np.zeros(3), 0.05, newest, 6.0, compiled=True)
    assert ref is not None and got is not None and got.model == ref.model == "planes"
    assert np.allclose(ref.velocity[:2], v[:2], atol=0.05)  # the horizontal is observed
    np.testing.assert_allclose(got.velocity, ref.velocity, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.variances, ref.variances, rtol=1e-6)
    np.testing.assert_array_equal(np.abs(got.normals @ ref.normals.T).max(axis=1) > 0.999, True)


def _tunnel(rng, v, pings=5, mouth=60, wall=20):
    """A tunnel moving at v, seen from before its mouth: ``mouth`` points per ping on the
    mouth's face (y = 0) around a 30 m x 40 m window, ``wall`` on each of the window's
    four walls inside (x = +-15, z = +-20, 0 < y < 40)."""
    sizes = [mouth, wall, wall, wall, wall]
    face = np.tile(np.repeat(np.arange(5), sizes), pings)
    tau = np.repeat(np.arange(-pings + 1.0, 1.0), sum(sizes))
    a, b = rng.uniform(0.0, 1.0, (2, len(tau)))
    x_out = np.where(a < 0.5, -15.0 - 20.0 * a, 15.0 + 20.0 * (a - 0.5))  # beside the window
    p = np.select(
        [face[:, None] == k for k in range(5)],
        [
            np.c_[x_out, np.zeros_like(a), -40.0 + 80.0 * b],
            np.c_[np.full_like(a, -15.0), 40.0 * a, -20.0 + 40.0 * b],
            np.c_[np.full_like(a, 15.0), 40.0 * a, -20.0 + 40.0 * b],
            np.c_[-15.0 + 30.0 * a, 40.0 * b, np.full_like(a, -20.0)],
            np.c_[-15.0 + 30.0 * a, 40.0 * b, np.full_like(a, 20.0)],
        ],
    )
    p = p + v * tau[:, None] + rng.normal(0.0, 0.03, p.shape)
    return p - p.mean(axis=0), tau


def test_a_tunnel_s_mouth_and_walls_give_its_velocity_in_every_direction():
    # five faces, more than a box shows: the walls give x and z, which the mouth does
    # not. Measured, 20 seeds: 16 fits of all three directions, 3 with MAX_PLANES = 3
    # (the walls left over: no fit, x and z left at the prior)
    v = np.array([0.4, -0.2, 0.3])
    good = {False: 0, True: 0}
    for seed in range(20):
        p, tau = _tunnel(np.random.default_rng(seed), v)
        for compiled in good:
            fit = _planes(p, tau, np.zeros(3), 0.05, p[tau == 0.0], 6.0, compiled=compiled)
            good[compiled] += bool(
                fit is not None
                and fit.directions.shape[1] == 3
                and np.allclose(fit.velocity, v, atol=0.05)
                and np.sqrt(fit.variances).max() < 0.05
            )
    assert good[False] == good[True] >= 15


def test_each_thread_draws_its_own_fixed_stream():
    # a Dask worker runs episodes on threads: a shared Generator reset per fit interleaved
    # their draws, and a threaded sweep differed from a serial one (seen in CI)
    import threading

    from evade3d.perception import registration

    seen = {}

    def draw(name):
        rng = registration._seeded()
        seen[name] = (rng, rng.random(3))

    threads = [threading.Thread(target=draw, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert seen[0][0] is not seen[1][0]
    expected = np.random.default_rng(0).random(3)
    for _, values in seen.values():
        np.testing.assert_array_equal(values, expected)


def test_a_face_near_an_earlier_ones_direction_adds_none():
    def face(normal):
        n = np.asarray(normal, dtype=float)
        return _MovingPlane(n / np.linalg.norm(n), 0.0, 0.0, 0.05, 1e-4, 3)

    deg = np.deg2rad
    front, side, top = face([0, 1, 0]), face([1, 0, 0]), face([0, 0, 1])
    corner = face([np.sin(deg(23.0)), np.cos(deg(23.0)), 0])  # 23 deg off the front
    oblique = face([np.sin(deg(40.0)), np.cos(deg(40.0)), 0])
    assert _distinct_faces([front, corner]) == [front]
    assert _distinct_faces([front, corner, side]) == [front, side]
    assert _distinct_faces([front, side, top]) == [front, side, top]
    assert _distinct_faces([front, oblique]) == [front, oblique]


def test_independent_normals_by_minors_equal_the_eigenvalue_count():
    # Sylvester's criterion on the Gram matrix against _observable's eigenvalues of
    # Σ n nᵀ: random normals, and near-parallel ones around the 26 deg threshold
    rng = np.random.default_rng(4)
    agree = near = 0
    for k in (1, 2, 3):
        for i in range(3000):
            n = rng.normal(size=(k, 3))
            if k > 1 and i % 2:
                n[1] = n[0] / np.linalg.norm(n[0]) + rng.normal(0.0, 0.3, 3)
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            expected = len(_observable(n.T @ n)[0]) == k
            agree += _independent(list(n)) == expected
            near += k == 2 and not expected
    assert agree == 9000 and near > 300


def test_nearest_face_compiled_equals_numpy():
    rng = np.random.default_rng(5)
    p, tau = rng.normal(0.0, 5.0, (200, 3)), np.repeat(np.arange(-3.0, 1.0), 50)
    n = rng.normal(size=(3, 3))
    planes = [_MovingPlane(u / np.linalg.norm(u), *rng.normal(size=2), 0.05, 1e-4, 3) for u in n]
    for count in (1, 2, 3):
        dist, which = _nearest_face(planes[:count], p, tau)
        ref_dist, ref_which = _nearest_face(planes[:count], p, tau, compiled=False)
        np.testing.assert_allclose(dist, ref_dist, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(which, ref_which)
        assert which.max() == count - 1
