import pytest

from evade3d.scenario import load_scenario, parse_scenario
from evade3d.sim import simulate

from ..conftest import SCENARIO_DIR

# box, cylinder and a moving sphere, for the MCAP scene entities
SHAPES = """
name = "shapes"
max_time = 20.0
[vehicle]
process_noise = 0.5
[[obstacles]]
shape = "box"
center = [0.0, 150.0, 10.0]
size = [30.0, 10.0, 30.0]
[[obstacles]]
shape = "cylinder"
center = [40.0, 120.0, 30.0]
radius = 8.0
height = 60.0
[[obstacles]]
shape = "sphere"
center = [-30.0, 140.0, 10.0]
radius = 10.0
velocity = [1.0, -0.5, 0.0]
"""


@pytest.fixture(scope="session")
def field_episode():
    """A run with every branch but algorithm-2 (goal, max-turn, algorithm-1, fallback)."""
    sc = load_scenario(SCENARIO_DIR / "sphere-field.toml")
    return simulate(sc, seed=0)


@pytest.fixture(scope="session")
def shapes_episode():
    return simulate(parse_scenario(SHAPES), seed=1)
