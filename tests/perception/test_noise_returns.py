"""``min_obstacle_extent``: lone returns of a dense sonar dropped as noise, obstacles kept.

Measured before, dense sonar with 1 % outlier beams (~165 random returns a ping): each
a track of unknown velocity, every step in the fallback, 0 of 70 stress episodes reached
the goal (docs/reliability.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from evade3d.config import ControllerConfig, SonarConfig, SphereConfig
from evade3d.perception.segmentation import BeamGrid, euclidean_clusters, isolated_noise
from evade3d.perception.tracked import TrackedPerception, ray_spacing
from evade3d.sonar import Sonar
from evade3d.world import World

R = 10.0  # m, safety radius
DENSE = SonarConfig(
    horizontal_fov_deg=50.0, vertical_fov_deg=50.0, horizontal_rays=128, vertical_rays=128
)
EAST = np.pi / 2  # the sonar looks along +y
Q = np.array([0.0, 0.0, 50.0])


def _grid_points(cells, ranges):
    """Points on the beams (row, col) of ``DENSE`` at ``ranges``, looking east from Q."""
    cells = np.asarray(cells)
    rows, cols = DENSE.vertical_rays, DENSE.horizontal_rays
    az = ((cells[:, 1] + 0.5) / cols - 0.5) * DENSE.horizontal_fov
    el = ((cells[:, 0] + 0.5) / rows - 0.5) * DENSE.vertical_fov
    # body frame at yaw pi/2 (NED): x ahead = world +y, y to starboard = world -x, z down
    body = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)], axis=1)
    world = np.stack([-body[:, 1], body[:, 0], body[:, 2]], axis=1)
    return Q + world * np.asarray(ranges, dtype=float)[:, None]


def _kept(points, extent):
    beams = BeamGrid.of_points(DENSE, points, Q, EAST, 0.0)
    spacing = ray_spacing(DENSE)
    labels, _ = euclidean_clusters(points, Q, spacing, beams)
    return isolated_noise(points, Q, labels, beams, spacing, extent)


def test_the_grid_points_fall_in_their_beams():
    cells = [(10, 20), (64, 64), (100, 3)]
    beams = BeamGrid.of_points(DENSE, _grid_points(cells, [50.0, 80.0, 110.0]), Q, EAST, 0.0)
    assert beams.cell.tolist() == [r * DENSE.horizontal_rays + c for r, c in cells]


def test_a_block_of_beams_is_kept_and_lone_returns_and_pairs_are_dropped():
    block = [(60 + i, 60 + j) for i in range(2) for j in range(2)]  # 2 x 2 at 100 m
    edge = [(62, 62)]  # diagonal to the block, one neighbour: its cluster keeps it
    lone = [(10, 10), (100, 30)]
    pair = [(30, 100), (30, 101)]  # neighbours, 0.5 m apart: one cluster
    cells = block + edge + lone + pair
    ranges = [100.0] * 5 + [40.0, 90.0] + [70.0, 70.5]
    points = _grid_points(cells, ranges)
    beams = BeamGrid.of_points(DENSE, points, Q, EAST, 0.0)
    labels, _ = euclidean_clusters(points, Q, ray_spacing(DENSE), beams)
    assert len(set(labels[:5].tolist())) == 1 and labels[7] == labels[8]
    kept = _kept(points, extent=10.0)
    assert kept is not None
    assert kept.tolist() == [True] * 5 + [False] * 4


def test_nothing_is_dropped_without_a_stated_extent_or_beyond_its_range():
    points = _grid_points([(10, 10), (100, 30)], [40.0, 110.0])
    assert _kept(points, extent=0.0) is None
    # range * spacing <= L / (2 sqrt 2): at 110 m the spacing is 0.75 m, so L >= 2.12 m
    spacing = ray_spacing(DENSE)
    assert _kept(points, extent=2.0 * np.sqrt(2.0) * 100.0 * spacing).tolist() == [False, True]


@pytest.mark.parametrize("seed", range(20))
def test_an_obstacle_of_the_stated_extent_is_never_dropped_whole(seed):
    # a sphere of diameter L = 2 m anywhere in the view out to the range (at 120 m the
    # beams are 0.82 m apart, the rule holds to 2 / (2 sqrt 2 * 0.0068) = 104 m), seen with
    # the sonar's noise and detection rate 0.95: what is dropped is never all of it
    rng = np.random.default_rng(seed)
    extent = 2.0
    reach = extent / (2.0 * np.sqrt(2.0) * ray_spacing(DENSE))
    rng_range = rng.uniform(20.0, min(reach, DENSE.range - extent))
    az, el = rng.uniform(-0.4, 0.4, 2)  # within the 50 deg view
    centre = Q + rng_range * np.array(
        [np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), -np.sin(el)]
    )
    world = World.from_configs(
        [SphereConfig(shape="sphere", center=tuple(centre), radius=extent / 2.0)]
    )
    ping = Sonar(DENSE).ping(world, Q, EAST, 0.0, 0.0, rng)
    assert len(ping.points) >= 4
    kept = _kept(ping.points, extent)
    assert kept is None or kept.sum() >= 1


def _outlier_pings(extent, pings=3):
    sonar = Sonar(DENSE.model_copy(update={"outlier_rate": 0.01}))
    perc = TrackedPerception(ControllerConfig(min_obstacle_extent=extent), R, DENSE)
    rng = np.random.default_rng(0)
    world = World.from_configs([])
    out = []
    for k in range(pings):
        ping = sonar.ping(world, Q, EAST, 0.0, float(k), rng)
        out.append((ping, perc.update(float(k), Q, EAST, 0.0, ping.points)))
    return out


def test_random_returns_in_open_water_make_no_tracks_with_a_stated_extent():
    for ping, seen in _outlier_pings(extent=10.0):
        assert len(ping.points) > 100
        assert seen.details["noise_returns"] == len(ping.points)
        assert seen.details["tracks"] == 0 and len(seen.points) == 0
        assert "lone returns dropped as noise" in seen.status
        # evaluation's per-point arrays still cover every return of the ping
        assert seen.details["point_track_ids"].tolist() == [-1] * len(ping.points)
        assert seen.details["point_velocities"].shape == (len(ping.points), 3)


def test_without_it_each_random_return_is_a_track():
    _, seen = _outlier_pings(extent=0.0, pings=1)[0]
    assert seen.details["noise_returns"] == 0 and seen.details["tracks"] > 100
