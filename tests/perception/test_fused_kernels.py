"""The fused numba steps of the tracked perception give what the steps they replace give,
bit for bit: the association's cost matrices, the cylinder's count of distinct points."""

from __future__ import annotations

import numpy as np
import pytest

from evade3d.config import BoxConfig, ControllerConfig, SonarConfig
from evade3d.perception import tracking
from evade3d.perception.registration import _distinct_xy
from evade3d.perception.tracked import TrackedPerception
from evade3d.sonar import Sonar
from evade3d.world import World

DENSE = SonarConfig(
    horizontal_fov_deg=50.0, vertical_fov_deg=50.0, horizontal_rays=64, vertical_rays=64
)
OBSTACLES = [  # a wall beside the path and a box crossing it, 60-120 m off
    BoxConfig(
        shape="box", center=(60.0, 110.0, 10.0), size=(30.0, 30.0, 11.0), velocity=(-4, 0, 0)
    ),
    BoxConfig(shape="box", center=(-30.0, 120.0, 10.0), size=(4.0, 60.0, 30.0)),
]


def _fly(sonar_config, pings=10, turn=0.04):
    """Pings of a vehicle flying north and turning (other patches in view every ping)."""
    world, sonar = World.from_configs(OBSTACLES), Sonar(sonar_config)
    perc = TrackedPerception(ControllerConfig(), 10.0, sonar_config)
    rng = np.random.default_rng(3)
    q = np.array([0.0, 0.0, 10.0])
    for k in range(pings):
        psi = np.pi / 2 + turn * k
        ping = sonar.ping(world, q, psi, 0.0, float(k), rng)
        perc.update(float(k), q, psi, 0.0, ping.points)
        q = q + [0.0, 6.0, 0.0]


@pytest.mark.parametrize("sonar_config", [DENSE, SonarConfig()])  # resolved clusters; coarse
def test_association_costs_compiled_equal_the_loop(monkeypatch, sonar_config):
    costs, overlaps = tracking.Tracker._costs, tracking.Tracker._overlaps
    seen = {"costs": 0, "overlaps": 0}

    def both(self, ping, clusters, compiled=True):
        got = costs(self, ping, clusters, compiled=True)
        want = costs(self, ping, clusters, compiled=False)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)
        seen["costs"] += bool(len(self.tracks))
        return got

    def counted(self, *args):
        in_now, in_then = overlaps(self, *args)
        seen["overlaps"] += any(x is not None for x in in_now + in_then)
        return in_now, in_then

    monkeypatch.setattr(tracking.Tracker, "_costs", both)
    monkeypatch.setattr(tracking.Tracker, "_overlaps", counted)
    _fly(sonar_config)
    assert seen["costs"] >= 5  # pings with tracks to associate
    assert seen["overlaps"] >= (5 if sonar_config is DENSE else 0)


def test_distinct_xy_compiled_equals_the_k_d_tree():
    rng = np.random.default_rng(1)
    for trial in range(600):
        pings, per = int(rng.integers(1, 7)), int(rng.integers(1, 300 if trial % 10 else 40))
        tau = np.repeat(-np.arange(pings)[::-1].astype(float), per)
        p = rng.normal(0.0, rng.choice([0.1, 0.5, 2.0]), (len(tau), 3))
        if trial % 3 == 0:  # on a 0.1 m grid: pairs exactly at the cell's distance
            p[:, :2] = np.round(p[:, :2] * 10.0) / 10.0
        cell, enough = float(rng.choice([0.1, 0.2, 0.35])), float(rng.choice([3.0, 10.0, 1e9]))
        want = _distinct_xy(p, tau, cell, enough, compiled=False)
        assert _distinct_xy(p, tau, cell, enough) == want


def test_pairwise_sum_is_numpys_order():
    from evade3d.perception import _kernels

    rng = np.random.default_rng(2)
    for n in [*range(0, 300), 500, 1025]:
        a = 1.0 / rng.integers(1, 7, n)  # sums whose rounding depends on the order
        assert _kernels.pairwise_sum(a) == np.sum(a)
