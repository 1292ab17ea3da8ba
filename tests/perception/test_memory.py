"""Short-term memory of ``tracked``: past points out of the field of view, moved on."""

from __future__ import annotations

import numpy as np

from evade3d.config import ControllerConfig, SonarConfig
from evade3d.perception.kalman import VelocityKF
from evade3d.perception.tracked import MEMORY_VOXEL, WIDEN_SIGMAS, TrackedPerception
from evade3d.perception.tracking import Cloud, Track

R = 10.0
NOW = 3.0


def _track(tid, velocity, clouds):
    kf = VelocityKF(prior_std=3.0, accel_std=0.1)
    kf.v = np.array(velocity, dtype=float)
    kf.P = np.diag([0.04, 1.0, 9.0])
    tr = Track(id=tid, born=0.0, kf=kf, time=NOW)
    for t, pts in clouds:
        tr.clouds.append(Cloud(t, np.array(pts, dtype=float), np.zeros(3)))
    return tr


def test_memory_keeps_the_newest_moved_point_per_voxel_out_of_view():
    perc = TrackedPerception(ControllerConfig(track_memory_time=10.0), R, SonarConfig())
    behind = [[-31.0, 0.3, 0.2], [-31.0, 5.0, 1.0], [-40.0, -8.0, 3.0]]  # the sonar looks +x
    ahead = [[40.0, 0.0, 0.0]]
    later = [[-30.5, 0.5, 0.5], [-39.0, -7.5, 3.5]]  # moved on: in the voxels of behind[0, 2]
    older = _track(
        0, (1.0, 0.0, 0.0), [(-20.0, behind), (1.0, behind + ahead), (2.0, later), (NOW, behind)]
    )
    newer = _track(1, (0.0, 0.0, 0.0), [(2.0, [[-29.0, 0.2, 0.1], [-50.0, 20.0, 5.0]])])
    perc.tracker.tracks = [older, newer]
    pts, vel, sig, reach = perc._memory(NOW, np.zeros(3), 0.0, 0.0)

    # literal: every cloud within the memory time before now, moved on with its track's
    # velocity, out of view; the newest track's newest cloud first, one point per voxel
    rows = []
    for tr in reversed(perc.tracker.tracks):
        for cloud in reversed(tr.clouds):
            age = NOW - cloud.time
            if not 0.0 < age <= 10.0:
                continue
            world = cloud.points + tr.velocity * age
            out = ~perc.sonar.in_field_of_view(np.zeros(3), 0.0, 0.0, world)
            s_n = tr.kf.std_along(cloud.surface_normals()[out])
            for p, s in zip(world[out], s_n, strict=True):
                rows.append((p, tr.velocity, s, min(WIDEN_SIGMAS * s, 6.0) * age))
    first = {}
    for row in rows:
        first.setdefault(tuple(np.floor(row[0] / MEMORY_VOXEL)), row)
    want = sorted(first.values(), key=lambda row: tuple(np.floor(row[0] / MEMORY_VOXEL)))
    assert len(want) == len(pts) == 4  # of 8: one in view, three in a voxel of a newer
    np.testing.assert_array_equal(pts, [row[0] for row in want])
    np.testing.assert_array_equal(vel, [row[1] for row in want])
    np.testing.assert_array_equal(sig, [row[2] for row in want])
    np.testing.assert_array_equal(reach, [row[3] for row in want])
    kept = pts.tolist()
    assert [-29.0, 0.2, 0.1] in kept  # the newer track's point, not the older one's two
    assert [-38.0, -7.5, 3.5] in kept and [-38.0, -8.0, 3.0] not in kept  # the newer cloud's
