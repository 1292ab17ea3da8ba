"""Faces far larger than the sonar's footprint: the dense sonar's (128 x 128 beams over
50 deg), and a tunnel that the paper's sonar sees from inside.

Measured on paper-2-dense (the tunnel's 175 x 100 m box faces): the vehicle turning and
pitching in front of the tunnel saw a different patch of the same face every ping, so
each ping was born again as a new track that never reached the three pings of a fit;
its remembered points grew by max_obstacle_speed x age (radii to 70 m, no safe
candidate, 2 of 20 seeds timed out). The association now compares the part both pings
could see and, for patches meeting along an edge, their contact. And a face whose
velocity along its normal was known kept, in the clouds seen before its first fit, the
view direction as the normal, along which the tangents' prior leaked into the widening.
"""

from __future__ import annotations

import numpy as np

from evade3d.config import BoxConfig, ControllerConfig, SonarConfig
from evade3d.perception.tracked import TrackedPerception
from evade3d.sonar import Sonar
from evade3d.world import World

R = 10.0  # m, safety radius
DENSE = SonarConfig(
    horizontal_fov_deg=50.0, vertical_fov_deg=50.0, horizontal_rays=128, vertical_rays=128
)
# a static face y = 60 m, 400 m by 400 m: the sonar sees a patch of it
WALL = BoxConfig(shape="box", center=(0.0, 110.0, 50.0), size=(400.0, 100.0, 400.0))


def _pings(poses, position=(0.0, 0.0, 50.0), seed=0):
    """The perception's output for pings from one position at (yaw, pitch) poses."""
    world = World.from_configs([WALL])
    sonar = Sonar(DENSE)
    perc = TrackedPerception(ControllerConfig(), R, DENSE)
    rng = np.random.default_rng(seed)
    q = np.array(position)
    out = []
    for k, (psi, theta) in enumerate(poses):
        ping = sonar.ping(world, q, psi, theta, float(k), rng)
        out.append((ping, perc.update(float(k), q, psi, theta, ping.points)))
    return perc, out


def test_a_face_sliding_through_the_view_keeps_one_track_and_gets_its_velocity():
    # the sonar turns 30 deg right and 30 deg up per ping: each patch shares a corner
    # with the one before, less than half of either (measured before the field-of-view
    # overlap: tracks 0, 0, 1, 1, none with a velocity)
    poses = [(np.pi / 2 + np.deg2rad(a), np.deg2rad(a)) for a in (-45.0, -15.0, 15.0, 45.0)]
    _assert_one_static_track(_pings(poses)[1], updates=2)  # fits at the third and fourth


def test_a_static_face_seen_obliquely_is_remembered_without_widening():
    # four pings at 40-55 deg off the face's normal, then five looking away: the face's
    # velocity along its normal is fitted from the third ping, so its remembered points
    # grow as their velocity along the normal allows, not by the tangents' prior
    # (measured before the fit's and the local normals: the two clouds before the first
    # fit kept the view direction as their normal, sigma 2.5 m/s along it, widening
    # beyond 46.6 m for 10 % of the remembered points after 5 s; with them, 4.0 m at
    # most, the filter's sigma along the normal 0.11 m/s)
    away = np.pi / 2 + np.pi
    poses = [(np.pi / 2 - np.deg2rad(a), 0.0) for a in (55.0, 50.0, 45.0, 40.0)]
    perc, out = _pings(poses + [(away, 0.0)] * 5)
    assert all(len(ping.points) > 1000 for ping, _ in out[:4])
    assert out[3][1].details["point_track_updates"].min() == 2
    last = out[-1][1]
    assert last.details["remembered_points"] > 100 and len(out[-1][0].points) == 0
    widening = last.radii - R
    assert widening.max() <= R, np.quantile(widening, [0.5, 0.9, 1.0])


def test_adjacent_patches_of_one_face_are_one_track():
    # the sonar turns by its whole 50 deg field of view per ping: each patch meets the one
    # before along an edge and shares no part of it (measured before the contact cost:
    # tracks 0, 1, 2, none with a velocity)
    poses = [(np.pi / 2 + np.deg2rad(a), 0.0) for a in (-50.0, 0.0, 50.0)]
    _assert_one_static_track(_pings(poses)[1], updates=1)  # the plane fit at the third


def _assert_one_static_track(out, updates: int) -> None:
    """Every ping of ``out`` saw the face (> 1,000 points) as one and the same track, whose
    last ping's points have ``updates`` fits and no speed along the face's normal y."""
    ids = [set(seen.details["point_track_ids"].tolist()) for _, seen in out]
    assert all(len(ping.points) > 1000 for ping, _ in out)
    assert all(i == ids[0] for i in ids) and len(ids[0]) == 1, ids
    last = out[-1][1]
    assert last.details["point_track_updates"].min() == updates
    assert np.abs(last.details["point_velocities"][:, 1]).max() <= 0.05


def _box(xa, xb, za, zb, y0=60.0, y1=120.0):
    centre = ((xa + xb) / 2.0, (y0 + y1) / 2.0, (za + zb) / 2.0)
    return BoxConfig(shape="box", center=centre, size=(xb - xa, y1 - y0, zb - za))


def test_inside_a_tunnel_its_walls_are_not_widened():
    # the paper's sonar flying down a 60 m tunnel (a window 33 m x 52 m in a wall): its
    # mouth and four walls are one track, whose fit needs five faces; with three
    # (registration.MAX_PLANES before) the walls' motion across the tunnel stayed at
    # the prior, and the points within 40 m had radii to 48-72 m (2r and more)
    w, h = 16.5, 26.0
    tunnel = [
        _box(-250.0, -w, -150.0, 150.0),
        _box(w, 250.0, -150.0, 150.0),
        _box(-w, w, -150.0, -h),
        _box(-w, w, h, 150.0),
    ]
    world, sonar = World.from_configs(tunnel), Sonar(SonarConfig())
    perc = TrackedPerception(ControllerConfig(), R, SonarConfig())
    rng = np.random.default_rng(0)
    inside = []
    for k in range(16):
        q = np.array([0.0, 6.0 * k, 0.0])  # the mouth at y = 60 m: inside from ping 11
        ping = sonar.ping(world, q, np.pi / 2, 0.0, float(k), rng)
        out = perc.update(float(k), q, np.pi / 2, 0.0, ping.points)
        near = np.linalg.norm(out.points - q, axis=1) < 40.0
        if q[1] > 60.0:
            inside.append(out.radii[near].max())
    assert len(inside) == 5 and max(inside) < 1.5 * R
