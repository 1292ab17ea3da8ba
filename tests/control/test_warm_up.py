"""``Evader.warm_up`` leaves nothing for numba to compile in a later step."""

from __future__ import annotations

import json
import subprocess
import sys

_PROBE = """
import json, sys
import numpy as np
from evade3d import Evader
from evade3d.cli import bundled_scenario
from evade3d.control import _kernels as control_kernels
from evade3d.perception import _kernels as perception_kernels
from evade3d.scenario import load_scenario
from evade3d.sim import simulate

def signatures():
    return {f"{m.__name__}.{k}": len(f.signatures) for m in (control_kernels, perception_kernels)
            for k, f in vars(m).items() if hasattr(f, "signatures")}

start = signatures()
evader = Evader()
evader.warm_up()
warm = signatures()
assert evader._last_time is None and evader.perception.tracker.tracks == []
for name in ("paper-2", "paper-3-dense"):  # paper and dense sonar, every branch
    simulate(load_scenario(bundled_scenario(name)), seed=0)
rng = np.random.default_rng(0)
d = rng.normal(size=(100_000, 3))
pts = np.array([0.0, 60.0, 10.0]) + 30.0 * d / np.linalg.norm(d, axis=1)[:, None]
Evader().step(0.0, np.zeros(3), np.array([0.0, 6.0, 0.0]), pts, [0.0, 500.0, 0.0])
json.dump({"start": start, "warm": warm, "after": signatures()}, sys.stdout)
"""


def test_after_warm_up_a_run_compiles_nothing():
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], check=True, capture_output=True, text=True
    ).stdout
    sig = json.loads(out)
    assert sum(sig["warm"].values()) > sum(sig["start"].values())  # warm_up compiled
    assert sig["after"] == sig["warm"]  # and the runs needed nothing more
