"""Contract of every baseline: same interface and limits as the paper's method."""

import numpy as np
import pytest

from evade3d import ControllerConfig, Evader, VehicleConfig
from evade3d.baselines import BASELINES
from evade3d.control.controller import METHODS
from evade3d.control.goal import goal_command
from evade3d.control.limits import VehicleLimits, limit_violations
from evade3d.scenario import load_scenario
from evade3d.sim import simulate

from ..conftest import SCENARIO_DIR

GOAL = np.array([0.0, 500.0, 10.0])
Q = np.array([0.0, 50.0, 10.0])
V = np.array([0.0, 6.0, 0.0])
VEH = VehicleConfig()
LIM = VehicleLimits.from_config(VEH)


def evader(method: str, **kw) -> Evader:
    return Evader(VEH, ControllerConfig(method=method, **kw))


def test_every_baseline_is_registered_and_selectable():
    assert set(BASELINES) == {"none", "apf", "vo", "dwa"}
    for name in BASELINES:
        assert METHODS[name] is BASELINES[name]
        assert ControllerConfig(method=name).method == name
    assert ControllerConfig().method == "evade3d"


@pytest.mark.parametrize("method", sorted(BASELINES))
def test_commands_within_limits_from_random_states(method):
    rng = np.random.default_rng(7)
    for _ in range(30):
        speed = rng.uniform(0.0, 2 * VEH.max_speed)  # also outside [s_min, s_max]
        d = rng.normal(size=3)
        v = speed * d / np.linalg.norm(d)
        pts = Q + rng.uniform(-80, 80, size=(int(rng.integers(0, 60)), 3))
        cmd, rec = evader(method, grid=4).step(0.0, Q, v, pts, Q + rng.normal(size=3) * 300)
        assert np.all(np.isfinite(cmd))
        assert limit_violations(v, cmd, LIM, 1.0) == (), (method, rec.branch)
        assert rec.safe == (rec.collision_count == 0)


@pytest.mark.parametrize("method", sorted(BASELINES))
def test_free_water_heads_for_the_goal(method):
    cmd, _ = evader(method).step(0.0, Q, V, np.empty((0, 3)), GOAL)
    assert cmd[1] > 0.0 and abs(cmd[0]) < 1e-9 and abs(cmd[2]) < 1e-9


@pytest.mark.parametrize("method", ["apf", "vo", "dwa"])
def test_avoiding_methods_steer_away_from_a_post_near_the_path(method):
    # a post 30 m ahead, 2 m to port (x > 0 is north, the vehicle heads east)
    post = np.array([[2.0, 80.0, 10.0], [2.5, 80.0, 10.0], [1.5, 80.0, 10.0]])
    cmd, rec = evader(method).step(0.0, Q, V, post, GOAL)
    assert cmd[0] < 0.0  # away from the post, to starboard
    if method != "apf":  # the potential field has no notion of Lemma 1
        assert rec.safe


@pytest.mark.parametrize("method", sorted(BASELINES))
def test_every_method_flies_a_bundled_scenario_within_limits(method):
    sc = load_scenario(SCENARIO_DIR / "paper-2.toml")
    sc = sc.model_copy(
        update={"max_time": 25.0, "controller": sc.controller.model_copy(update={"method": method})}
    )
    a, b = simulate(sc, seed=3), simulate(sc, seed=3)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.summary()["limit_violations"] == 0


def test_none_is_the_goal_command_whatever_it_sees():
    wall = np.array([[x, 60.0, z] for x in range(-20, 21, 4) for z in range(0, 21, 4)], float)
    cmd, rec = evader("none").step(0.0, Q, V, wall, GOAL)
    expected, branch = goal_command(Q, V, GOAL, 8.0, 1.2)
    np.testing.assert_array_equal(cmd, expected)
    assert rec.branch == branch and not rec.safe
