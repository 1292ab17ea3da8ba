import hashlib
import json

import numpy as np
import pytest

from evade3d.config import ScenarioConfig, SphereConfig
from evade3d.geometry import segment_point_distance
from evade3d.results import read_trajectory, write_episode
from evade3d.sim import process_noise, reaches_goal, simulate


def small_scenario(**kw) -> ScenarioConfig:
    base = dict(
        name="small",
        max_time=120.0,
        obstacles=[SphereConfig(shape="sphere", center=(0.0, 250.0, 30.0), radius=20.0)],
    )
    base.update(kw)
    return ScenarioConfig(**base)


def test_same_seed_same_trajectory_bit_for_bit(tmp_path):
    sc = small_scenario()
    a, b = simulate(sc, seed=5), simulate(sc, seed=5)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.commands, b.commands)
    fa = write_episode(a, tmp_path / "a")["trajectory"].read_bytes()
    fb = write_episode(b, tmp_path / "b")["trajectory"].read_bytes()
    assert hashlib.sha256(fa).digest() == hashlib.sha256(fb).digest()
    c = simulate(sc, seed=6)
    assert not np.array_equal(a.positions, c.positions)


def test_summary_matches_summary_json(tmp_path):
    ep = simulate(small_scenario(), seed=1)
    files = write_episode(ep, tmp_path)
    on_disk = json.loads(files["summary"].read_text())
    assert on_disk == json.loads(json.dumps(ep.summary()))
    for key in (
        "scenario",
        "seed",
        "reached_goal",
        "collided",
        "min_clearance",
        "time_to_goal",
        "steps",
        "path_length",
        "limit_violations",
        "wall_time",
    ):
        assert key in on_disk


def test_trajectory_file_round_trips(tmp_path):
    ep = simulate(small_scenario(), seed=2)
    tr = read_trajectory(write_episode(ep, tmp_path)["trajectory"])
    np.testing.assert_array_equal(tr["x"], ep.positions[:, 0])
    np.testing.assert_array_equal(tr["vy"][:-1], ep.commands[:, 1])
    assert list(tr["branch"][:-1]) == list(ep.branch)


def test_free_water_goes_straight_to_goal():
    sc = small_scenario(obstacles=[], controller={"method": "paper"})
    ep = simulate(sc, seed=0)
    assert ep.reached_goal and not ep.collided
    assert set(ep.branch) <= {"goal", "max-turn"}
    assert ep.summary()["min_clearance"] is None
    assert ep.summary()["limit_violations"] == 0
    # ends within tolerance of the goal, at the last segment
    assert ep.time_to_goal == ep.steps * sc.dt


def test_collision_detected_along_segment_with_no_avoidance_possible():
    # an obstacle too close to avoid at full speed: the run must end in a collision
    sc = small_scenario(
        vehicle={"velocity": (0.0, 12.0, 0.0), "process_noise": 0.0},
        obstacles=[SphereConfig(shape="sphere", center=(0.0, 85.0, 10.0), radius=20.0)],
        sonar={"detection_rate": 0.0},
    )
    ep = simulate(sc, seed=0)
    assert ep.collided and not ep.reached_goal
    assert ep.clearance[-1] < sc.vehicle.collision_radius
    assert ep.outcome == "collision"


def test_mid_segment_graze_counts_as_collision():
    # the vehicle passes through a thin sphere between two samples
    sc = small_scenario(
        dt=1.0,
        vehicle={"velocity": (0.0, 12.0, 0.0), "process_noise": 0.0},
        obstacles=[SphereConfig(shape="sphere", center=(0.0, 56.0, 10.0), radius=1.0)],
        sonar={"detection_rate": 0.0},
    )
    ep = simulate(sc, seed=0)
    # samples at y = 50, 62, ... are >5 m away from the sphere surface; the segment is not
    assert ep.collided
    assert ep.steps == 1


def test_timeout_when_goal_unreachable_in_time():
    ep = simulate(small_scenario(obstacles=[], max_time=5.0), seed=0)
    assert not ep.reached_goal and not ep.collided and ep.outcome == "timeout"
    assert ep.steps == 5


def test_reaches_goal_decides_as_segment_point_distance():
    rng = np.random.default_rng(3)
    for trial in range(3000):
        a = rng.uniform(-500, 500, size=3)
        b = a + rng.normal(size=3) * rng.uniform(0, 15)
        tol = float(rng.uniform(1, 20))
        u = rng.normal(size=3)
        g = a + rng.uniform(0, 1) * (b - a) + u / np.linalg.norm(u) * tol  # on the border
        g = g + rng.normal(size=3) * 10.0 ** rng.uniform(-12, 2) * (trial % 4 > 0)
        want = bool(segment_point_distance(a, b, g[None, :])[0] <= tol)
        assert reaches_goal(a, b, g, tol) == want


def test_process_noise_is_a_cube_of_side_np():
    rng = np.random.default_rng(0)
    draws = np.array([process_noise(rng, 2.0) for _ in range(2000)])
    assert np.all(np.abs(draws) <= 1.0)
    assert np.abs(draws).max() > 0.95
    assert np.abs(draws.mean(axis=0)).max() < 0.1


@pytest.mark.parametrize("n", [1, 2, 3])
def test_paper_scenarios_never_violate_limits(paper_scenarios, n):
    ep = simulate(paper_scenarios[n], seed=0)
    assert ep.summary()["limit_violations"] == 0
    assert np.all(ep.speed <= paper_scenarios[n].vehicle.max_speed + 1e-9)


def test_side_flips_count_sign_changes_of_the_yaw_offset_while_avoiding():
    ep = simulate(small_scenario(), seed=0)
    flips = ep.side_flips()
    assert flips["avoiding_steps"] == int(
        np.count_nonzero(~np.isin(ep.branch, ("goal", "max-turn")))
    )
    assert 0 <= flips["side_flips"] < max(flips["avoiding_steps"], 1)
    # a hand-made zig-zag: alternate left and right turns while avoiding
    import dataclasses

    yaw = np.array([0.1, -0.1, 0.1, -0.1, 0.1])
    zig = dataclasses.replace(
        ep, yaw=yaw, branch=np.array(["algorithm-1"] * 5), time=np.arange(5.0)
    )
    start = zig.side_flips()
    # offsets from the start heading (pi/2): -, -, +, -, +  ->  3 flips
    assert start["avoiding_steps"] == 5 and start["side_flips"] == 3


def test_a_collision_names_the_obstacle_hit_and_what_the_sonar_saw_of_it():
    # method none flies straight at a wall 150 m ahead (obstacle 1; a sphere far to the
    # side is obstacle 0): every ping with the wall in range sees it, the colliding one too
    from evade3d.config import BoxConfig

    wall = BoxConfig(shape="box", center=(0.0, 150.0, 30.0), size=(200.0, 10.0, 200.0))
    aside = SphereConfig(shape="sphere", center=(400.0, 0.0, 30.0), radius=5.0)
    sc = small_scenario(
        obstacles=[aside, wall],
        controller={"method": "none"},
        vehicle={"velocity": (0.0, 10.0, 0.0), "process_noise": 0.0},
    )
    ep = simulate(sc, seed=0)
    assert ep.collided and ep.collider == 1
    seen = ep.collider_sightings()
    in_range = np.count_nonzero(145.0 - ep.positions[:-1, 1] <= sc.sonar.range)  # face at 145 m
    assert in_range >= 5 and seen["collider_pings"] == in_range
    assert seen["collider_last_seen_s"] == 0.0
    assert ep.summary()["collider_pings"] == seen["collider_pings"]


def test_an_obstacle_from_behind_is_hit_unseen():
    # a sphere overtaking from straight behind at 20 m/s: the forward-looking sonar
    # never returns a point of it before it reaches the vehicle
    chaser = SphereConfig(
        shape="sphere", center=(0.0, -40.0, 30.0), radius=5.0, velocity=(0.0, 20.0, 0.0)
    )
    sc = small_scenario(
        obstacles=[chaser],
        controller={"method": "none"},
        vehicle={"position": (0.0, 0.0, 30.0), "velocity": (0.0, 2.0, 0.0), "process_noise": 0.0},
        goal={"position": (0.0, 500.0, 30.0)},
    )
    ep = simulate(sc, seed=0)
    assert ep.collided and ep.collider == 0
    assert ep.collider_sightings() == {"collider_pings": 0, "collider_last_seen_s": None}
    calm = simulate(small_scenario(obstacles=[]), seed=0)
    assert calm.collider == -1
    assert calm.collider_sightings() == {"collider_pings": None, "collider_last_seen_s": None}
