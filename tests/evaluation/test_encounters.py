import numpy as np
import pytest

from evade3d.cli import main
from evade3d.errors import InputError, ScenarioError
from evade3d.evaluation.encounters import (
    CLASSES,
    MOVING_CLASSES,
    EncounterParams,
    episode_seeds,
    generate,
    simulation_seed,
)
from evade3d.results import write_episode
from evade3d.scenario import check_scenario_geometry, load_scenario, write_scenario
from evade3d.sim import simulate
from evade3d.world import World

P = EncounterParams()


@pytest.mark.parametrize("cls", CLASSES)
def test_every_class_is_valid_by_construction(cls):
    for seq in episode_seeds(11, cls, 25):
        sc = generate(cls, seq)
        check_scenario_geometry(sc)
        world = World.from_configs(sc.obstacles)
        start = np.array(sc.vehicle.position)
        goal = np.array(sc.goal.position)
        assert world.signed_distance(start[None], 0.0)[0] >= P.start_clearance
        # moving obstacles do not start on top of the vehicle, nor run over it early
        assert world.min_distance_along(start, start, 0.0, P.start_guard_time)[0] >= 30.0
        # and never swallow the goal
        assert world.min_distance_along(goal, goal, 0.0, sc.max_time)[0] >= P.goal_clearance
        assert sc.seed == simulation_seed(seq)
        speeds = np.linalg.norm(world.velocities, axis=1)
        assert np.all(speeds <= sc.controller.max_obstacle_speed + 1e-9)


@pytest.mark.parametrize("cls", MOVING_CLASSES)
def test_moving_encounters_are_on_a_collision_course(cls):
    # a vehicle flying straight at the nominal speed would hit the obstacle most times
    hits = 0
    for seq in episode_seeds(3, cls, 20):
        sc = generate(cls, seq)
        world = World.from_configs(sc.obstacles)
        q0, q1 = np.array(sc.vehicle.position), np.array(sc.goal.position)
        t1 = np.linalg.norm(q1 - q0) / P.nominal_speed
        hits += world.min_distance_along(q0, q1, 0.0, t1)[0] < sc.vehicle.collision_radius
    assert hits >= 15


def test_classes_have_their_geometry():
    seq = episode_seeds(0, "crossing-right", 1)[0]
    v = World.from_configs(generate("crossing-right", seq).obstacles).velocities[0]
    assert v[0] > 0.0  # from starboard (x < 0 heading east) toward port
    seq = episode_seeds(0, "crossing-left", 1)[0]
    assert World.from_configs(generate("crossing-left", seq).obstacles).velocities[0][0] < 0.0
    seq = episode_seeds(0, "head-on", 1)[0]
    v = World.from_configs(generate("head-on", seq).obstacles).velocities[0]
    assert v[1] < 0.0 and abs(v[0]) < 1e-9
    seq = episode_seeds(0, "overtaking", 1)[0]
    v = World.from_configs(generate("overtaking", seq).obstacles).velocities[0]
    assert 0.0 < v[1] <= 0.5 * P.nominal_speed
    gap = generate("gap", episode_seeds(0, "gap", 1)[0])
    assert len(gap.obstacles) == 4 and all(o.shape == "box" for o in gap.obstacles)
    assert all(o.velocity == (0.0, 0.0, 0.0) for o in gap.obstacles)


def test_same_seed_same_scenario_and_independent_of_method_and_other_classes():
    a = generate("mixed", episode_seeds(5, "mixed", 4)[3], method="paper")
    b = generate("mixed", episode_seeds(5, "mixed", 10)[3], method="vo")
    assert a.obstacles == b.obstacles and a.seed == b.seed
    assert b.controller.method == "vo"
    c = generate("mixed", episode_seeds(6, "mixed", 4)[3])
    assert c.obstacles != a.obstacles


def test_unknown_class_and_bad_params_raise():
    with pytest.raises(InputError, match="unknown encounter class"):
        episode_seeds(0, "vortex", 1)
    with pytest.raises(InputError, match="min_obstacle_speed"):
        EncounterParams(min_obstacle_speed=7.0, max_obstacle_speed=6.0)
    with pytest.raises(InputError, match="unknown sonar 'sidescan'; known: paper, dense"):
        EncounterParams(sonar="sidescan")
    for extent in (-1.0, 10.5, float("nan")):  # the generator's smallest obstacle is 10 m
        with pytest.raises(InputError, match="min_obstacle_extent"):
            EncounterParams(min_obstacle_extent=extent)


def test_a_stated_smallest_obstacle_reaches_the_controller_and_nothing_else():
    seq = episode_seeds(0, "gap", 1)[0]
    stated = generate("gap", seq, EncounterParams(min_obstacle_extent=10.0))
    plain = generate("gap", seq, P)
    assert plain.controller.min_obstacle_extent == 0.0
    assert stated.controller.min_obstacle_extent == 10.0
    assert stated.model_copy(update={"controller": plain.controller}) == plain


def test_controller_keys_reach_every_episode_and_nothing_else():
    seq = episode_seeds(0, "crossing-left", 1)[0]
    keys = {"track_outline": False, "track_memory_time": 15}  # a mapping, or pairs
    set_ = generate("crossing-left", seq, EncounterParams(controller=keys), method="evade3d")
    plain = generate("crossing-left", seq, P, method="evade3d")
    assert set_.controller.track_outline is False and set_.controller.track_memory_time == 15
    assert plain.controller.track_outline is True and plain.controller.track_memory_time == 10
    assert set_.model_copy(update={"controller": plain.controller}) == plain
    assert EncounterParams(controller=keys) == EncounterParams(controller=sorted(keys.items()))


@pytest.mark.parametrize(
    "keys, error, message",
    [
        ({"track_memory_tim": 15.0}, ScenarioError, "did you mean 'track_memory_time'"),
        ({"track_memory_time": -1.0}, ScenarioError, "controller.track_memory_time: must be >= 0"),
        ({"grid": "ten"}, ScenarioError, "controller.grid: expected an integer"),
        ({"method": "paper"}, InputError, "'method': set by the method flown"),
        ({"max_obstacle_speed": 3.0}, InputError, "EncounterParams.max_obstacle_speed"),
        ({"min_obstacle_extent": 10.0}, InputError, "EncounterParams.min_obstacle_extent"),
    ],
)
def test_bad_controller_keys_are_named(keys, error, message):
    with pytest.raises(error, match=message):
        EncounterParams(controller=keys)


def test_dense_sonar_preset_changes_only_the_sonar():
    seq = episode_seeds(0, "crossing-right", 1)[0]
    paper = generate("crossing-right", seq, P)
    dense = generate("crossing-right", seq, EncounterParams(sonar="dense"))
    assert (dense.sonar.horizontal_rays, dense.sonar.vertical_rays) == (128, 128)
    assert dense.sonar.horizontal_fov_deg == dense.sonar.vertical_fov_deg == 50.0
    assert dense.sonar.range == paper.sonar.range
    assert dense.obstacles == paper.obstacles and dense.seed == paper.seed


@pytest.mark.parametrize("cls", ["gap", "crossing-left", "mixed"])
def test_generated_scenario_replays_exactly_from_its_file(cls, tmp_path):
    seq = episode_seeds(2, cls, 2)[1]
    sc = generate(cls, seq, EncounterParams(max_time=40.0), method="paper")
    path = tmp_path / "sc.toml"
    write_scenario(sc, path)
    loaded = load_scenario(path)
    assert loaded == sc
    a, b = simulate(sc, seed=sc.seed), simulate(loaded)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.commands, b.commands)
    # and through the command line: the same trajectory file, byte for byte
    write_episode(a, tmp_path / "direct")
    assert main(
        ["run", str(path), "--seed", str(sc.seed), "--out", str(tmp_path / "cli"), "--no-figures"]
    ) in (0, 1)
    direct = (tmp_path / "direct" / "trajectory.csv").read_bytes()
    replay = (tmp_path / "cli" / sc.name / f"seed-{sc.seed}" / "trajectory.csv").read_bytes()
    assert direct == replay
