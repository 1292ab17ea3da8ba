import numpy as np
import pytest

from evade3d.control.goal import goal_command
from evade3d.geometry import angle_between, vector_norm

Q = np.zeros(3)


def test_heads_straight_to_goal_within_turn_limit():
    v = np.array([0.0, 6.0, 0.0])
    goal = np.array([10.0, 100.0, 5.0])
    cmd, branch = goal_command(Q, v, goal, 8.0, 1.2)
    assert branch == "goal"
    np.testing.assert_allclose(cmd, 8.0 * goal / np.linalg.norm(goal))


def test_turns_by_the_maximum_toward_a_goal_behind():
    v = np.array([6.0, 0.0, 0.0])
    goal = np.array([-100.0, 50.0, 0.0])
    cmd, branch = goal_command(Q, v, goal, 8.0, 0.5)
    assert branch == "max-turn"
    assert np.linalg.norm(cmd) == pytest.approx(8.0)  # Eq. (27)
    assert angle_between(v, cmd) == pytest.approx(0.5)  # Eq. (23)
    # it turns toward the goal's side (east, y > 0), in the plane of v and G_q
    assert cmd[1] > 0
    assert abs(np.dot(np.cross(v, goal), cmd)) < 1e-9


def test_goal_exactly_behind_turns_right():
    v = np.array([6.0, 0.0, 0.0])
    cmd, branch = goal_command(Q, v, np.array([-50.0, 0, 0]), 6.0, 0.5)
    assert branch == "max-turn"
    assert cmd[1] > 0 and angle_between(v, cmd) == pytest.approx(0.5)


def test_zero_velocity_heads_to_goal():
    cmd, branch = goal_command(Q, np.zeros(3), np.array([0, 0, 30.0]), 2.0, 0.5)
    np.testing.assert_allclose(cmd, [0, 0, 2.0])
    assert branch == "goal"


def test_angle_and_vector_norm_are_numpys_bit_for_bit():
    # angle_between writes np.cross out and takes norms without np.linalg.norm's checks
    rng = np.random.default_rng(0)
    for i in range(20_000):
        a = rng.normal(size=3) * 10.0 ** rng.uniform(-3, 3)
        b = rng.normal(size=3) * 10.0 ** rng.uniform(-3, 3)
        if i % 3 == 0:  # nearly parallel: the cross product's rounding matters
            b = a * rng.uniform(0.5, 2.0) + rng.normal(size=3) * 1e-9
        numpy_angle = float(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))
        assert angle_between(a, b) == numpy_angle
        assert vector_norm(a) == float(np.linalg.norm(a))
    assert angle_between(np.zeros(3), a) == 0.0
