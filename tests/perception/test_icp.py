"""robust_icp: accuracy, robustness, convergence, Hessian and input checks.

Tolerances. Both clouds carry σ = 0.05 m noise per axis, so a residual has
σ·√2 ≈ 0.07 m per axis. With ~300 points the translation error of the
least-squares solution with *known* correspondences is ≈ 0.07·√(3/300) ≈ 0.007 m
and its rotation error ≈ 0.2° (measured: median 0.18° on the bumpy blob). ICP
with nearest-neighbour matching measured median 0.007 m / 0.3°, worst
0.02 m / 0.85° over 100 seeds; the bounds below (0.05 m, 1°) leave a margin
of 2.5× the worst case and still fail by far if the motion is not recovered
(the motions are 2°..10° and up to 5 m).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from evade3d.errors import InputError
from evade3d.perception import IcpResult, robust_icp
from evade3d.perception.icp import rotation_angle

NOISE = 0.05  # m, per-axis sensor noise, Eq. (29)
N_POINTS = 300
SEEDS = range(5)


def errors(result: IcpResult, R: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """Translation error (m) and rotation error (deg) of a result against the truth."""
    return (
        float(np.linalg.norm(result.translation - t)),
        math.degrees(rotation_angle(result.rotation @ R.T)),
    )


def noisy_pair(rng, sample, motion, n=N_POINTS):
    """Source = surface + noise; target = the same surface points moved by (R, t) + noise."""
    base = sample(rng, n)
    R, t = motion(rng)
    source = base + rng.normal(0.0, NOISE, base.shape)
    target = base @ R.T + t + rng.normal(0.0, NOISE, base.shape)
    return source, target, R, t


@pytest.mark.parametrize("seed", SEEDS)
def test_recovers_rigid_motion_of_noisy_surface(surface, motion, seed):
    rng = np.random.default_rng(seed)
    source, target, R, t = noisy_pair(rng, surface, motion)

    result = robust_icp(source, target)

    t_err, r_err = errors(result, R, t)
    assert t_err < 0.05
    assert r_err < 1.0
    assert result.converged
    assert 2 <= result.iterations < 30
    assert result.rmse < 4 * NOISE  # residual is noise-sized, not motion-sized
    assert result.num_inliers > 0.6 * N_POINTS


def test_recovers_translation_of_resampled_surface(box, motion):
    # Each cloud a fresh sample of the surface, as successive sonar pings are. Point-to-point
    # matching is then biased by the sample spacing (~0.3 m here): measured translation errors
    # median 0.04 m, worst 0.12 m over 50 seeds.
    rng = np.random.default_rng(7)
    R, t = motion(rng)
    source = box(rng, N_POINTS) + rng.normal(0.0, NOISE, (N_POINTS, 3))
    target = box(rng, N_POINTS) @ R.T + t + rng.normal(0.0, NOISE, (N_POINTS, 3))

    t_err, _ = errors(robust_icp(source, target), R, t)

    assert t_err < 0.25


def test_result_maps_source_into_target_frame(bumpy, motion):
    rng = np.random.default_rng(11)
    source, target, R, t = noisy_pair(rng, bumpy, motion)

    result = robust_icp(source, target)

    moved = result.transform(source)
    assert np.sqrt(np.mean(np.sum((moved - target) ** 2, axis=1))) < 3 * NOISE
    T = result.T_target_source
    np.testing.assert_allclose(T[:3, :3], result.rotation)
    np.testing.assert_allclose(T[:3, 3], result.translation)
    np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(result.rotation @ result.rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(result.rotation) == pytest.approx(1.0)


def test_identical_clouds_give_identity(bumpy):
    x = bumpy(np.random.default_rng(0), N_POINTS) + [10.0, -20.0, 5.0]

    result = robust_icp(x, x)

    np.testing.assert_allclose(result.rotation, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(result.translation, 0.0, atol=1e-12)
    assert result.converged
    assert result.iterations == 1
    assert result.rmse == pytest.approx(0.0, abs=1e-12)
    assert result.num_inliers == N_POINTS


@pytest.mark.parametrize("seed", SEEDS)
def test_huber_weights_resist_gross_outliers(surface, motion, seed):
    # 10 % clutter in a 2 m cube beside the object: 0.5..4.5 m from the surface.
    rng = np.random.default_rng(100 + seed)
    source, target, R, t = noisy_pair(rng, surface, motion)
    n_out = N_POINTS // 10
    clutter = np.array([3.5, 0.0, 0.0]) + rng.uniform(-1.0, 1.0, (n_out, 3))
    source = np.vstack([source, clutter])

    robust = robust_icp(source, target)
    plain = robust_icp(source, target, huber_k=math.inf)  # every weight 1

    t_rob, r_rob = errors(robust, R, t)
    t_plain, _ = errors(plain, R, t)
    assert t_rob < 0.08
    assert r_rob < 1.5
    assert t_plain > 2.0 * t_rob  # the weighting is what removes the bias
    assert t_plain > 0.08
    assert plain.num_inliers == N_POINTS + n_out  # unweighted: every match counts
    assert robust.num_inliers <= N_POINTS  # the clutter is down-weighted


@pytest.mark.parametrize("seed", SEEDS)
def test_partial_overlap(bumpy, motion, seed):
    # Source misses the top 10 % of the object along a random direction, target the bottom
    # 10 %: each cloud has ~11 % of points without counterpart and Eq. (9) starts off-centre.
    # Measured over 100 seeds: median 0.02 m / 0.35°; 1 seed of 100 ends in a local minimum.
    rng = np.random.default_rng(200 + seed)
    base = bumpy(rng, 400)
    u = Rotation.random(random_state=seed).apply([1.0, 0.0, 0.0])
    lo, hi = np.quantile(base @ u, [0.1, 0.9])
    src_base, tgt_base = base[base @ u < hi], base[base @ u > lo]
    R, t = motion(rng)
    source = src_base + rng.normal(0.0, NOISE, src_base.shape)
    target = tgt_base @ R.T + t + rng.normal(0.0, NOISE, tgt_base.shape)
    initial_error = np.linalg.norm(target.mean(0) - source.mean(0) - t)

    result = robust_icp(source, target)

    t_err, r_err = errors(result, R, t)
    assert t_err < 0.08
    assert t_err < initial_error
    assert r_err < 1.5
    assert result.converged
    assert result.num_inliers < len(source)  # the unmatched rim is down-weighted


def test_stops_at_max_iterations_without_converging(bumpy, motion):
    source, target, _, _ = noisy_pair(np.random.default_rng(3), bumpy, motion)

    result = robust_icp(source, target, max_iterations=1)

    assert result.iterations == 1
    assert not result.converged


def test_initial_guess_is_used(bumpy, motion):
    source, target, R, t = noisy_pair(np.random.default_rng(4), bumpy, motion)
    # Rotating the blob 180° about z puts ICP into a wrong local minimum from Eq. (9).
    flip = Rotation.from_euler("z", 180.0, degrees=True).as_matrix()
    target = target @ flip.T
    R, t = flip @ R, flip @ t

    from_default = robust_icp(source, target)
    from_guess = robust_icp(source, target, initial_rotation=R, initial_translation=t)

    assert errors(from_default, R, t)[1] > 10.0
    t_err, r_err = errors(from_guess, R, t)
    assert t_err < 0.05
    assert r_err < 1.0
    assert from_guess.iterations < from_default.iterations


def test_prebuilt_tree_gives_same_result(bumpy, motion):
    source, target, _, _ = noisy_pair(np.random.default_rng(5), bumpy, motion)

    own = robust_icp(source, target)
    shared = robust_icp(source, target, target_tree=cKDTree(target))

    np.testing.assert_array_equal(own.rotation, shared.rotation)
    np.testing.assert_array_equal(own.translation, shared.translation)
    assert own.iterations == shared.iterations


def test_hessian_is_symmetric_psd(surface, motion):
    rng = np.random.default_rng(6)
    source, target, _, _ = noisy_pair(rng, surface, motion)
    source = np.vstack([source, rng.uniform(-5.0, 5.0, (30, 3))])  # uneven weights

    H = robust_icp(source, target).hessian

    assert H.shape == (6, 6)
    np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-9 * np.abs(H).max())
    assert np.linalg.eigvalsh(H).min() > 0.0  # a 3D surface: all six directions observable


def test_hessian_matches_finite_differences(bumpy):
    # Identical clouds: weights 1, p_i = x_i. Residuals r_i(ω, τ) = Exp(ω)·x_i + τ − x_i.
    x = bumpy(np.random.default_rng(8), 50) + [3.0, -1.0, 2.0]
    H = robust_icp(x, x).hessian

    def residuals(delta):
        return (Rotation.from_rotvec(delta[:3]).apply(x) + delta[3:] - x).ravel()

    h = 1e-6
    J = np.column_stack([(residuals(h * e) - residuals(-h * e)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(H, J.T @ J, rtol=1e-6, atol=1e-6)


def test_hessian_null_direction_for_collinear_points():
    # Rotation about the line is unobservable: (ω, τ) = (e_x, c × e_x) is in the null space.
    c = np.array([1.0, 2.0, 3.0])
    x = c + np.outer(np.linspace(-3.0, 3.0, 20), [1.0, 0.0, 0.0])
    H = robust_icp(x, x).hessian

    null = np.concatenate([[1.0, 0.0, 0.0], np.cross(c, [1.0, 0.0, 0.0])])
    np.testing.assert_allclose(H @ null, 0.0, atol=1e-9)
    assert np.linalg.matrix_rank(H, tol=1e-9 * np.abs(H).max()) == 5


def test_result_is_immutable(bumpy):
    x = bumpy(np.random.default_rng(0), 20)
    result = robust_icp(x, x)

    with pytest.raises(dataclasses.FrozenInstanceError):
        result.converged = False  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        result.translation[0] = 1.0


GOOD = np.random.default_rng(0).normal(size=(10, 3))


def with_entry(value: float) -> np.ndarray:
    bad = GOOD.copy()
    bad[4, 1] = value
    return bad


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"source": GOOD[:, :2]}, r"source must have shape \(n, 3\), got \(10, 2\)"),
        ({"target": GOOD.ravel()}, r"target must have shape \(n, 3\), got \(30,\)"),
        ({"source": GOOD[None]}, r"source must have shape \(n, 3\), got \(1, 10, 3\)"),
        ({"source": with_entry(np.nan)}, "source must be finite"),
        ({"target": with_entry(-np.inf)}, "target must be finite"),
        ({"source": GOOD.astype(str)}, "source must be a real-valued array"),
        ({"source": GOOD.astype(complex)}, "source must be a real-valued array"),
        ({"source": GOOD[:2]}, "source must have at least 3 points, got 2"),
        ({"target": np.empty((0, 3))}, "target must have at least 3 points, got 0"),
        ({"initial_rotation": np.eye(2)}, r"initial_rotation must have shape \(3, 3\)"),
        ({"initial_rotation": 2 * np.eye(3)}, "initial_rotation must be a rotation"),
        ({"initial_rotation": np.diag([1.0, 1.0, -1.0])}, "initial_rotation must be a rotation"),
        ({"initial_translation": [1.0, 2.0]}, r"initial_translation must have shape \(3,\)"),
        ({"max_iterations": 0}, "max_iterations must be an integer >= 1"),
        ({"max_iterations": 2.5}, "max_iterations must be an integer >= 1"),
        ({"tolerance": 0.0}, "tolerance must be a positive finite number"),
        ({"huber_k": -1.0}, "huber_k must be a positive finite number"),
        ({"target_tree": "tree"}, "target_tree must be a scipy.spatial.cKDTree"),
        ({"target_tree": cKDTree(GOOD[:5])}, "target_tree must be built over target"),
    ],
)
def test_invalid_input_raises(kwargs, message):
    args = {"source": GOOD, "target": GOOD} | kwargs
    with pytest.raises(InputError, match=message):
        robust_icp(args.pop("source"), args.pop("target"), **args)


def test_input_error_is_value_error():
    with pytest.raises(ValueError, match="source"):
        robust_icp(np.zeros((4, 2)), GOOD)


def test_accepts_lists_and_integers():
    cube = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]]
    result = robust_icp(cube, cube)
    np.testing.assert_allclose(result.translation, 0.0, atol=1e-12)
