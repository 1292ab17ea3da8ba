import numpy as np
import pytest

from evade3d.control.safety import collision_counts, is_safe

Q = np.zeros(3)


def brute_count(q, v, points, vo, r, horizon, max_count):
    """Algorithm 4 as a loop, with the segment test sampled finely (oracle)."""
    s = np.linspace(0.0, 1.0, 4001)
    count = 0
    for p, u in zip(points, np.broadcast_to(vo, points.shape), strict=True):
        seg = q + s[:, None] * (v - u) * horizon
        if np.min(np.linalg.norm(seg - p, axis=1)) <= r:
            count += 1
        if count > max_count:
            break
    return count


def test_point_ahead_blocks_and_point_aside_does_not():
    pts = np.array([[50.0, 0.0, 0.0]])
    assert not is_safe(Q, np.array([1.0, 0, 0]), pts, np.zeros(3), 10.0, 80.0)
    assert is_safe(Q, np.array([0.0, 1.0, 0]), pts, np.zeros(3), 10.0, 80.0)


def test_horizon_limits_the_check():
    pts = np.array([[100.0, 0.0, 0.0]])
    # 1 m/s for 80 s reaches 80 m < 100 - 10
    assert is_safe(Q, np.array([1.0, 0, 0]), pts, np.zeros(3), 10.0, 80.0)
    assert not is_safe(Q, np.array([1.2, 0, 0]), pts, np.zeros(3), 10.0, 80.0)


def test_relative_velocity_is_used():
    # a point approaching head-on collides even if the vehicle stays still-ish sideways
    pts = np.array([[0.0, 100.0, 0.0]])
    vo = np.array([0.0, -3.0, 0.0])
    assert not is_safe(Q, np.array([0.0, 0.1, 0.0]), pts, vo, 10.0, 80.0)
    # matching the obstacle's velocity keeps the distance constant
    assert is_safe(Q, np.array([0.0, -3.0, 0.0]), pts, vo, 10.0, 80.0)


def test_counts_match_the_loop_with_cap():
    rng = np.random.default_rng(3)
    for _ in range(30):
        pts = rng.uniform(-100, 100, size=(60, 3))
        vo = rng.normal(size=(60, 3))
        cands = rng.normal(size=(8, 3)) * 3
        got = collision_counts(Q, cands, pts, vo, 10.0, 20.0, max_count=5)
        want = [brute_count(Q, c, pts, vo, 10.0, 20.0, 5) for c in cands]
        np.testing.assert_array_equal(got, want)


def test_uniform_velocity_equals_per_point_velocity():
    rng = np.random.default_rng(4)
    pts = rng.uniform(-80, 80, size=(200, 3))
    cands = rng.normal(size=(50, 3)) * 5
    vo = np.array([1.0, -2.0, 0.5])
    a = collision_counts(Q, cands, pts, vo, 10.0, 80.0, 1000)
    b = collision_counts(Q, cands, pts, np.tile(vo, (200, 1)), 10.0, 80.0, 1000)
    np.testing.assert_array_equal(a, b)


def test_empty_cloud_is_safe():
    assert collision_counts(
        Q, np.ones((3, 3)), np.empty((0, 3)), np.zeros(3), 10, 80, 100
    ).tolist() == [0, 0, 0]


def test_point_inside_the_sphere_fails_every_candidate():
    pts = np.array([[3.0, 0.0, 0.0]])
    cands = np.array([[-1.0, 0, 0], [0, 1.0, 0]])
    assert collision_counts(Q, cands, pts, np.zeros(3), 10.0, 80.0, 100).tolist() == [1, 1]


@pytest.mark.parametrize("n", [1, 7, 30000])
def test_chunking_does_not_change_counts(n):
    rng = np.random.default_rng(n)
    pts = rng.uniform(-100, 100, size=(n, 3))
    cands = rng.normal(size=(120, 3)) * 4
    full = collision_counts(Q, cands, pts, np.zeros(3), 10.0, 80.0, 10**9)
    each = np.array(
        [collision_counts(Q, c[None], pts, np.zeros(3), 10.0, 80.0, 10**9)[0] for c in cands]
    )
    np.testing.assert_array_equal(full, each)
