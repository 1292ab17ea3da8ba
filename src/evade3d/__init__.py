"""evade3d: reactive 3D collision evasion for AUVs from sonar point clouds.

Public API (imported lazily, so ``evade3d --version`` stays fast):

- ``load_scenario(path)`` -> ``ScenarioConfig``
- ``simulate(scenario, seed=...)`` -> ``Episode`` (``.summary()`` is ``summary.json``)
- ``Evader`` -- the controller alone, for your own loop; ``DecisionRecord``
- ``ScenarioError``, ``InputError`` (both ``ValueError``)
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "load_scenario": "evade3d.scenario",
    "parse_scenario": "evade3d.scenario",
    "dump_scenario": "evade3d.scenario",
    "simulate": "evade3d.sim",
    "Episode": "evade3d.sim",
    "Evader": "evade3d.control.controller",
    "DecisionRecord": "evade3d.control.controller",
    "ScenarioConfig": "evade3d.config",
    "VehicleConfig": "evade3d.config",
    "ControllerConfig": "evade3d.config",
    "SonarConfig": "evade3d.config",
    "GoalConfig": "evade3d.config",
    "ScenarioError": "evade3d.errors",
    "InputError": "evade3d.errors",
    "Evade3dError": "evade3d.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'evade3d' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
