import numpy as np
import pytest

from evade3d.control.limits import SpeedWindow
from evade3d.control.search import (
    algorithm1_candidates,
    algorithm2_candidates,
    fewest_collisions,
    first_safe,
    pitch_offsets,
    speeds,
    yaw_offsets,
)
from evade3d.geometry import angle_between, heading, yaw_pitch

W = SpeedWindow(4.3, 8.3, recovering=False)
TURN = 1.2


def test_speeds_from_slow_to_fast_including_both_ends():
    s = speeds(W, 10)
    assert len(s) == 11
    assert s[0] == 4.3
    assert s[-1] == pytest.approx(8.3, rel=1e-15)
    assert np.all(np.diff(s) > 0)
    assert speeds(SpeedWindow(3.0, 3.0, True), 10).tolist() == [3.0]


def test_yaw_order_straight_then_right_before_left():
    y = yaw_offsets(TURN, 4)
    np.testing.assert_allclose(y, [0, 0.3, -0.3, 0.6, -0.6, 0.9, -0.9, 1.2, -1.2])


def test_pitch_order_follows_designated_depth():
    down_first = pitch_offsets(TURN, 4, +1)
    np.testing.assert_allclose(down_first, [-1.2, -0.6, 0.0, 0.6])
    np.testing.assert_allclose(pitch_offsets(TURN, 4, 0), down_first)
    np.testing.assert_allclose(pitch_offsets(TURN, 4, -1), [1.2, 0.6, 0.0, -0.6])


def test_algorithm1_candidates_keep_pitch_and_turn_right_first():
    psi, theta = 0.5, 0.2
    c = algorithm1_candidates(psi, theta, W, TURN, 10)
    assert len(c) == 11 * 21
    v0 = c.velocities[0]
    np.testing.assert_allclose(v0 / np.linalg.norm(v0), heading(psi, theta), atol=1e-12)
    # second candidate: a right turn (yaw increases) at the lowest speed
    assert yaw_pitch(c.velocities[1])[0] > psi
    assert yaw_pitch(c.velocities[2])[0] < psi
    np.testing.assert_allclose(np.linalg.norm(c.velocities, axis=1), c.speed)
    assert c.speed[0] == W.low


def test_every_candidate_respects_the_combined_turn_limit():
    rng = np.random.default_rng(0)
    for _ in range(20):
        psi, theta = rng.uniform(-np.pi, np.pi), rng.uniform(-1.4, 1.4)
        turn = rng.uniform(0.1, 1.5)
        h = heading(psi, theta)
        for cands in (
            algorithm1_candidates(psi, theta, W, turn, 6),
            algorithm2_candidates(psi, theta, W, turn, 6, 1),
        ):
            ang = [angle_between(h, v) for v in cands.velocities]
            assert max(ang) <= turn + 1e-9
            assert np.all((cands.speed >= W.low) & (cands.speed <= W.high + 1e-12))


def test_algorithm2_pitches_down_first_toward_deeper_depth():
    c = algorithm2_candidates(0.0, 0.0, W, TURN, 10, depth_preference=+1)
    assert c.velocities[0][2] > 0  # nose down: z (depth) grows
    c = algorithm2_candidates(0.0, 0.0, W, TURN, 10, depth_preference=-1)
    assert c.velocities[0][2] < 0


def test_algorithm2_drops_only_combined_turns_beyond_limit():
    c = algorithm2_candidates(0.0, 0.0, W, TURN, 10)
    assert len(c) < 11 * 10 * 21
    # the pure pitch candidates (psi0 = 0) are all kept
    assert np.count_nonzero(c.yaw_offset == 0.0) == 11 * 10


def test_first_safe_and_fallback_pick_first_in_order():
    counts = np.array([3, 2, 0, 0, 2])
    assert first_safe(counts) == 2
    assert first_safe(np.array([1, 1])) is None
    assert fewest_collisions(np.array([5, 2, 7, 2])) == 1
