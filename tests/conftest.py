from pathlib import Path

import pytest

from evade3d.scenario import load_scenario

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "src" / "evade3d" / "scenarios"
BUNDLED = sorted(SCENARIO_DIR.glob("*.toml"))


@pytest.fixture(scope="session")
def paper_scenarios():
    return {n: load_scenario(SCENARIO_DIR / f"paper-{n}.toml") for n in (1, 2, 3)}
