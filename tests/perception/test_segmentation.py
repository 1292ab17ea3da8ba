"""Clustering of dense clouds: bounded memory, the same obstacles as the exact rule."""

import numpy as np

from evade3d.perception.segmentation import (
    EXACT_MAX_POINTS,
    euclidean_clusters,
    voxel_representatives,
)

SENSOR = np.zeros(3)
COARSE = np.deg2rad(18.0)  # the paper's 10 x 10 rays over 180 deg: the default sonar


def _wall(rng, n, x, y0, y1):
    """n points on the plane x = const, y in [y0, y1], z in [-20, 20]."""
    return np.column_stack(
        [np.full(n, x) + rng.normal(0, 0.05, n), rng.uniform(y0, y1, n), rng.uniform(-20, 20, n)]
    )


def test_voxel_representatives_cover_every_point():
    pts = np.random.default_rng(0).uniform(0, 10, (5000, 3))
    reps, inverse = voxel_representatives(pts, 1.0)
    assert len(reps) <= 1000 and inverse.shape == (5000,)
    cell = np.floor((pts - pts.min(axis=0)) / 1.0)
    assert np.array_equal(cell[reps][inverse], cell)  # each point's voxel holds its rep


def test_dense_clusters_split_what_the_exact_rule_splits():
    rng = np.random.default_rng(1)
    a, b = _wall(rng, 1000, 40.0, -20, 20), _wall(rng, 1000, 80.0, -20, 20)  # 40 m gap
    small = np.vstack([a, b])
    exact, k_exact = euclidean_clusters(small, SENSOR, COARSE)
    assert len(small) <= EXACT_MAX_POINTS and k_exact == 2
    big = np.vstack([_wall(rng, 30_000, 40.0, -20, 20), _wall(rng, 30_000, 80.0, -20, 20)])
    labels, k = euclidean_clusters(big, SENSOR, COARSE)
    assert k == 2
    assert len(set(labels[:30_000])) == 1 and len(set(labels[30_000:])) == 1
    assert labels[0] == 0 and labels[-1] == 1  # numbered by first appearance


def test_sixty_thousand_points_with_the_coarse_spacing_finish():
    # measured before the voxel graph: 23 GB and killed (a radius graph of 19 m at 40 m)
    rng = np.random.default_rng(2)
    pts = np.vstack([_wall(rng, 60_000, 40.0, -60, 60)])
    labels, k = euclidean_clusters(pts, SENSOR, COARSE)
    assert labels.shape == (60_000,) and k >= 1
