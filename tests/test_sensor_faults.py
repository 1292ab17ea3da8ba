"""Sensor faults of the simulator (issue 6): ping dropout, outlier returns, the stress table."""

import math

import numpy as np
import pytest

from evade3d.config import ScenarioConfig, SonarConfig, SphereConfig
from evade3d.evaluation.sweep import FAULTS, STRESS_FAULTS
from evade3d.sim import Dropout, simulate
from evade3d.sonar import Sonar
from evade3d.world import Box, World

WALL = World((Box((30.0, 0.0, 0.0), (1.0, 1e4, 1e4)),))


def _scenario(**sonar) -> ScenarioConfig:
    return ScenarioConfig(
        name="faults",
        max_time=60.0,
        sonar=SonarConfig(**sonar),
        obstacles=[SphereConfig(shape="sphere", center=(0.0, 200.0, 10.0), radius=20.0)],
    )


def test_nominal_sonar_draws_what_it_drew_before_outliers():
    rng, ref = np.random.default_rng(3), np.random.default_rng(3)
    s = Sonar(SonarConfig())
    s.ping(WALL, np.zeros(3), 0.0, 0.0, 0.0, rng)
    ref.random(s.num_rays), ref.standard_normal((s.num_rays, 3))
    assert rng.random() == ref.random()


def test_outliers_replace_returns_with_random_ranges():
    cfg = SonarConfig(outlier_rate=0.3, detection_rate=1.0, noise_std=0.0, range=120.0)
    s, rng = Sonar(cfg), np.random.default_rng(0)
    ids, ranges = [], []
    for _ in range(50):
        p = s.ping(World(()), np.zeros(3), 0.0, 0.0, 0.0, rng)  # open water: only outliers
        ids.append(p.obstacle_ids), ranges.append(p.ranges)
        np.testing.assert_allclose(np.linalg.norm(p.points, axis=1), p.ranges)
    ids, ranges = np.concatenate(ids), np.concatenate(ranges)
    assert np.all(ids == -1) and len(ids) / (50 * s.num_rays) == pytest.approx(0.3, abs=0.03)
    assert 0.0 < ranges.min() and ranges.max() <= 120.0
    assert np.mean(ranges) == pytest.approx(60.0, abs=3.0)  # uniform in (0, range]


def test_outlier_pings_are_deterministic():
    s = Sonar(SonarConfig(outlier_rate=0.1))
    a = s.ping(WALL, np.zeros(3), 0.0, 0.0, 0.0, np.random.default_rng(9))
    b = s.ping(WALL, np.zeros(3), 0.0, 0.0, 0.0, np.random.default_rng(9))
    np.testing.assert_array_equal(a.points, b.points)
    assert (a.obstacle_ids == -1).any() and (a.obstacle_ids == 0).any()


@pytest.mark.parametrize(("rate", "burst"), [(0.3, 0.0), (0.1, 3.0)])
def test_dropout_rate_and_bursts(rate, burst):
    d = Dropout(rate, burst, np.random.default_rng(1))
    miss = np.array([d.missing(float(k)) for k in range(20000)])
    b = max(1, math.ceil(burst))
    assert miss.mean() == pytest.approx(rate * b / (1 + rate * (b - 1)), abs=0.02)
    if burst:  # every dropout lasts exactly 3 pings (or runs into the next one)
        starts = np.flatnonzero(miss[1:] & ~miss[:-1]) + 1
        runs = [np.argmin(miss[s:]) for s in starts[:-1]]
        assert min(runs) >= 3 and all(r % 3 == 0 for r in runs)


def test_dropped_pings_reach_the_controller_as_missing():
    ep = simulate(_scenario(ping_dropout_rate=0.3), seed=2)
    assert 0 < ep.ping_missing.sum() < ep.steps
    assert np.all(np.isnan(ep.sensed_distance[ep.ping_missing]))  # nothing recorded as sensed
    assert not np.isin(ep.points_step, np.flatnonzero(ep.ping_missing)).any()
    again = simulate(_scenario(ping_dropout_rate=0.3), seed=2)
    np.testing.assert_array_equal(ep.positions, again.positions)


def test_faults_off_leave_the_run_unchanged():
    nominal = simulate(_scenario(), seed=4)
    assert not nominal.ping_missing.any()
    zero = simulate(_scenario(ping_dropout_rate=0.0, outlier_rate=0.0), seed=4)
    np.testing.assert_array_equal(nominal.positions, zero.positions)


def test_stress_faults_are_valid_scenarios():
    assert {"dropout-10", "dropout-30", "burst-3s", "outliers-1"} <= set(STRESS_FAULTS)
    sc = _scenario()
    for name in STRESS_FAULTS:
        faulty = FAULTS[name](sc)
        ScenarioConfig.model_validate(faulty.model_dump())  # still a valid scenario file
    burst = FAULTS["burst-3s"](sc).sonar
    assert burst.ping_dropout_burst == 3.0
    assert burst.ping_dropout_rate == pytest.approx(0.1 / 2.8)
