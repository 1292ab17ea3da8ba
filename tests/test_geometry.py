import numpy as np
import pytest

from evade3d.geometry import (
    angle_between,
    heading,
    rot_pitch,
    rot_yaw,
    rot_yaw_pitch,
    segment_point_distance,
    unique_rows,
    yaw_pitch,
)

rng = np.random.default_rng(7)
ANGLES = [(rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5)) for _ in range(50)]


@pytest.mark.parametrize(("psi", "theta"), ANGLES)
def test_rotation_of_body_forward_is_the_heading(psi, theta):
    np.testing.assert_allclose(
        rot_yaw_pitch(psi, theta) @ [1.0, 0, 0], heading(psi, theta), atol=1e-12
    )


@pytest.mark.parametrize(("psi", "theta"), ANGLES)
def test_yaw_pitch_round_trip(psi, theta):
    p, t = yaw_pitch(7.5 * heading(psi, theta))
    assert p == pytest.approx(psi, abs=1e-12)
    assert t == pytest.approx(theta, abs=1e-12)


def test_round_trip_from_vectors():
    for v in rng.normal(size=(50, 3)):
        psi, theta = yaw_pitch(v)
        np.testing.assert_allclose(heading(psi, theta), v / np.linalg.norm(v), atol=1e-12)


def test_ned_conventions():
    # yaw 90 deg heads east; a positive yaw is a right (clockwise from above) turn
    np.testing.assert_allclose(heading(np.pi / 2, 0.0), [0, 1, 0], atol=1e-15)
    # nose-up pitch climbs, i.e. z (depth) decreases
    assert heading(0.0, 0.3)[2] < 0
    assert yaw_pitch([1.0, 0.0, 1.0])[1] == pytest.approx(-np.pi / 4)  # diving: negative


def test_rotations_are_proper():
    for r in (rot_yaw(0.7), rot_pitch(-0.4), rot_yaw_pitch(2.0, 0.9)):
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(r) == pytest.approx(1.0)


def test_angle_between():
    assert angle_between([1, 0, 0], [0, 1, 0]) == pytest.approx(np.pi / 2)
    assert angle_between([1, 0, 0], [-2, 0, 0]) == pytest.approx(np.pi)
    assert angle_between([1, 1e-9, 0], [1, 0, 0]) == pytest.approx(1e-9, abs=1e-12)
    # the clip keeps acos in range for parallel vectors with rounding
    v = np.array([0.1, 0.2, 0.3])
    assert angle_between(v, 3 * v) == pytest.approx(0.0, abs=1e-7)
    assert angle_between([0, 0, 0], [1, 0, 0]) == 0.0


def test_segment_point_distance_regions():
    a, b = np.array([0.0, 0, 0]), np.array([10.0, 0, 0])
    pts = np.array([[5, 3, 0], [-4, 3, 0], [13, 0, 4], [2, 0, 0]], dtype=float)
    np.testing.assert_allclose(segment_point_distance(a, b, pts), [3, 5, 5, 0])


def test_segment_point_distance_matches_dense_sampling():
    for _ in range(20):
        a, b = rng.normal(size=3) * 10, rng.normal(size=3) * 10
        pts = rng.normal(size=(30, 3)) * 10
        s = np.linspace(0, 1, 20001)
        line = a + s[:, None] * (b - a)
        brute = np.linalg.norm(pts[:, None, :] - line[None], axis=-1).min(axis=1)
        d = segment_point_distance(a, b, pts)
        assert np.all(d <= brute + 1e-12)
        np.testing.assert_allclose(d, brute, atol=1e-3)


def test_degenerate_segment_is_a_point():
    a = np.array([1.0, 2, 3])
    np.testing.assert_allclose(segment_point_distance(a, a, [[1, 2, 7]]), [4.0])


def test_many_segments_shape():
    a = rng.normal(size=(4, 3))
    d = segment_point_distance(a, a + 1, rng.normal(size=(6, 3)))
    assert d.shape == (4, 6)


@pytest.mark.parametrize(
    "rows",
    [
        np.random.default_rng(0).integers(-5, 5, (1000, 4)),
        np.random.default_rng(1).integers(0, 3, (50, 3)),
        np.round(np.random.default_rng(2).normal(size=(500, 3)), 1),  # float rows
        np.array([[2**40, -(2**40), 5], [0, 0, 0], [2**40, -(2**40), 5]]),  # too wide to pack
        np.array([[0.0, -0.0], [-0.0, 0.0]]),  # signed zeros are one row
    ],
)
def test_unique_rows_is_numpys_unique_along_rows(rows):
    u, first, inverse, counts = np.unique(
        rows, axis=0, return_index=True, return_inverse=True, return_counts=True
    )
    f, inv, c = unique_rows(rows)
    np.testing.assert_array_equal(rows[f], u)
    np.testing.assert_array_equal(f, first)
    np.testing.assert_array_equal(inv, inverse.ravel())
    np.testing.assert_array_equal(c, counts)


def test_unique_rows_of_nothing_and_of_a_vector():
    assert all(len(x) == 0 for x in unique_rows(np.zeros((0, 3), dtype=np.int64)))
    with pytest.raises(ValueError, match="2-D"):
        unique_rows(np.arange(3))
