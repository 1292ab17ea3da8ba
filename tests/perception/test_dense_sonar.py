"""Dense sonar (128 x 128 beams over 50 deg): a moving obstacle is one track with its velocity.

Measured before the oblique-surface rule of ``segmentation`` and the two-way association
cost of ``tracking``: the box below was 11 tracks every ping and part of it kept v = 0
(4 m/s off) for all 8 pings; the face growing into view was born again as a new track.
"""

from __future__ import annotations

import numpy as np

from evade3d.config import BoxConfig, ControllerConfig, SonarConfig
from evade3d.perception.registration import fit_surface
from evade3d.perception.segmentation import euclidean_clusters
from evade3d.perception.tracked import TrackedPerception, ray_spacing
from evade3d.perception.tracking import Tracker, TrackerConfig
from evade3d.sonar import Sonar
from evade3d.world import World

R = 10.0  # m, safety radius
DENSE = SonarConfig(
    horizontal_fov_deg=50.0, vertical_fov_deg=50.0, horizontal_rays=128, vertical_rays=128
)
V_BOX = np.array([-4.0, 0.0, 0.0])  # m/s, crossing towards the vehicle's path
# seen on its near side at 60-70 deg off normal incidence, 80-120 m off
BOX = BoxConfig(shape="box", center=(60.0, 110.0, 10.0), size=(30.0, 30.0, 11.0), velocity=V_BOX)


def _flight(pings=8, seed=0):
    world = World.from_configs([BOX])
    sonar = Sonar(DENSE)
    perc = TrackedPerception(ControllerConfig(), R, DENSE)
    rng = np.random.default_rng(seed)
    q, v = np.array([0.0, 0.0, 10.0]), np.array([0.0, 6.0, 0.0])
    for k in range(pings):
        ping = sonar.ping(world, q, np.pi / 2, 0.0, float(k), rng)
        yield ping, q.copy(), perc.update(float(k), q, np.pi / 2, 0.0, ping.points)
        q = q + v


def test_an_oblique_face_is_one_cluster():
    for ping, q, _ in _flight(pings=4):
        assert len(ping.points) > 100
        _, k = euclidean_clusters(ping.points, q, ray_spacing(DENSE))
        assert k == 1  # measured before: 11-26 clusters, one per column of beams


def test_a_moving_box_is_one_track_with_its_velocity_within_three_pings():
    for k, (_ping, _, seen) in enumerate(_flight()):
        ids = seen.details["point_track_ids"]
        assert len(np.unique(ids)) <= 2
        if k >= 2:  # a moving primitive needs three pings (registration.MIN_CLOUDS)
            err = np.linalg.norm(seen.details["point_velocities"] - V_BOX, axis=1)
            assert err.max() <= 0.3, (k, err.max())


def test_an_obstacle_growing_into_view_keeps_its_track():
    # first a 6 x 6 m patch of a wall at the sonar's range, then the whole 40 x 12 m face
    cfg = TrackerConfig(
        ray_spacing=ray_spacing(DENSE),
        max_speed=6.0,
        accel_std=0.05,
        memory_time=10.0,
        registration="surface",
    )
    tracker = Tracker(cfg)
    step = 0.7  # m, beam footprint at ~100 m
    y, z = np.meshgrid(np.arange(-20.0, 20.0, step), np.arange(-6.0, 6.0, step))
    face = np.column_stack([np.full(y.size, 100.0), y.ravel(), z.ravel()])
    patch = face[(np.abs(face[:, 1] - 17.0) <= 3.0) & (np.abs(face[:, 2]) <= 3.0)]
    sensor = np.zeros(3)
    first = tracker.step(0.0, sensor, patch, np.zeros(len(patch), dtype=np.int64), 1)
    second = tracker.step(1.0, sensor, face, np.zeros(len(face), dtype=np.int64), 1)
    assert set(second.tolist()) == set(first.tolist())  # measured before: a new track
    assert len(tracker.tracks) == 1


def test_a_box_face_seen_in_two_pings_completes_the_set_of_planes():
    # a box corner moving at V: face x = 0 in all three pings (a small patch in the
    # first, as at the sonar's range), face y = 0 only in the last two
    v = np.array([3.0, -1.0, 0.0])
    rng = np.random.default_rng(3)
    clouds, times = [], [0.0, 1.0, 2.0]
    for t in times:
        g = np.arange(0.0, 12.0, 0.8)
        a, z = (m.ravel() for m in np.meshgrid(g, g[:10]))
        face_x = np.column_stack([np.zeros(a.size), a, z])  # normal x
        face_y = np.column_stack([a, np.zeros(a.size), z])  # normal y
        pts = face_x[:13] if t == 0.0 else np.vstack([face_x, face_y])
        clouds.append(pts + v * t + rng.normal(0.0, 0.05, pts.shape))
    fit = fit_surface(clouds, times, np.zeros(3), 0.05, max_speed=6.0)
    assert fit is not None and fit.model == "planes"  # measured before: no fit
    err = fit.directions.T @ (fit.velocity - v)
    assert fit.directions.shape[1] == 2 and np.all(np.abs(err) <= 0.1)
