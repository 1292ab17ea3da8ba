"""Contract checks run over every bundled scenario file."""

import numpy as np
import pytest

from evade3d.scenario import dump_scenario, load_scenario, parse_scenario
from evade3d.sim import simulate
from evade3d.world import World

from .conftest import BUNDLED


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: p.stem)
def test_bundled_scenario_contract(path):
    sc = load_scenario(path)
    assert sc.name == path.stem
    assert parse_scenario(dump_scenario(sc)) == sc
    world = World.from_configs(sc.obstacles)
    start = np.array([sc.vehicle.position])
    assert world.signed_distance(start, 0.0)[0] > sc.vehicle.safety_radius
    short = sc.model_copy(update={"max_time": 20.0})
    a, b = simulate(short, seed=1), simulate(short, seed=1)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.summary()["limit_violations"] == 0
    assert np.all(np.isfinite(a.commands))
