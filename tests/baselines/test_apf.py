import numpy as np
import pytest

from evade3d.baselines.apf import BALANCE_RADII, INFLUENCE_RADII, potential_force


def test_attraction_is_a_unit_pull_toward_the_goal():
    f, nearest = potential_force(np.zeros(3), np.array([0.0, 300.0, 0.0]), np.empty((0, 3)), 10.0)
    np.testing.assert_allclose(f, [0.0, 1.0, 0.0])
    assert nearest == np.inf


def test_one_point_at_the_balance_distance_cancels_the_goal():
    r = 10.0
    goal = np.array([0.0, 300.0, 0.0])
    point = np.array([[0.0, BALANCE_RADII * r, 0.0]])
    f, nearest = potential_force(np.zeros(3), goal, point, r)
    np.testing.assert_allclose(f, 0.0, atol=1e-12)  # the classic local minimum
    assert nearest == pytest.approx(BALANCE_RADII * r)


def test_points_beyond_the_influence_distance_do_nothing():
    r = 10.0
    goal = np.array([0.0, 300.0, 0.0])
    far = np.array([[0.0, INFLUENCE_RADII * r + 1.0, 0.0], [50.0, 0.0, 0.0]])
    f, _ = potential_force(np.zeros(3), goal, far, r)
    np.testing.assert_allclose(f, [0.0, 1.0, 0.0])


def test_repulsion_grows_as_the_point_nears_and_points_away_from_it():
    r = 10.0
    goal = np.array([0.0, 300.0, 0.0])
    mags = []
    for d in (35.0, 25.0, 15.0, 11.0):
        f, _ = potential_force(np.zeros(3), goal, np.array([[d, 0.0, 0.0]]), r)
        assert f[0] < 0.0  # pushed away from the point at +x
        mags.append(-f[0])
    assert mags == sorted(mags)
