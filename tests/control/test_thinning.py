"""The voxel kernels behind ``thinning.thin_cloud``, against numpy oracles."""

from __future__ import annotations

import numpy as np
import pytest

from evade3d.control import _kernels
from evade3d.control.thinning import thin_cloud


def _cloud(seed: int, n: int = 20_000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)) * [30.0, 10.0, 5.0] + [0.0, 80.0, 40.0]


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("h", [0.3, 1.0, 7.0])
def test_voxel_ids_partition_the_points_as_the_voxel_indices_do(seed, h):
    pts = _cloud(seed)
    low = pts.min(axis=0)
    ids = np.empty(len(pts), dtype=np.int64)
    count = _kernels.voxel_ids(pts, low, h, ids, len(pts))
    vox = np.floor((pts - low) / h).astype(np.int64)
    _, first, oracle = np.unique(vox, axis=0, return_index=True, return_inverse=True)
    assert count == len(first)
    # numbered by first appearance: relabel the oracle the same way
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    np.testing.assert_array_equal(ids, relabel[oracle.ravel()])


def test_voxel_ids_stop_past_the_limit():
    pts = _cloud(0)
    low = pts.min(axis=0)
    ids = np.empty(len(pts), dtype=np.int64)
    full = _kernels.voxel_ids(pts, low, 0.5, ids, len(pts))
    assert full > 1_000
    assert _kernels.voxel_ids(pts, low, 0.5, ids, 1_000) == 1_001
    assert _kernels.voxel_ids(pts, low, 0.5, ids, full) == full


def test_the_kept_point_is_the_nearest_to_its_voxel_centroid():
    pts = _cloud(4)
    low = pts.min(axis=0)
    ids = np.empty(len(pts), dtype=np.int64)
    count = _kernels.voxel_ids(pts, low, 2.0, ids, len(pts))
    keep, spread = _kernels.nearest_to_centroid(pts, ids, count)
    for v in range(0, count, 97):
        members = np.flatnonzero(ids == v)
        off = np.sum((pts[members] - pts[members].mean(axis=0)) ** 2, axis=1)
        assert ids[keep[v]] == v
        assert off[members == keep[v]][0] <= off.min() + 1e-9
    assert spread == pytest.approx(np.linalg.norm(pts - pts[keep[ids]], axis=1).max())
    assert spread <= 2.0 * np.sqrt(3.0)


def test_every_point_has_a_kept_point_within_the_inflation():
    pts = _cloud(5, n=200_000)
    kept, thinning = thin_cloud(pts, max_points=5_000)
    assert 2_500 <= len(kept) <= 5_000  # fits, and not needlessly coarse
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(kept).query(pts)
    assert gap.max() <= thinning.inflation
    assert thinning.details["thinned"]["points_kept"] == len(kept)


def test_a_voxel_hint_is_where_the_search_starts_and_keeps_it_safe():
    pts = _cloud(6, n=100_000)
    kept, cold = thin_cloud(pts, max_points=5_000)
    calls = []
    original = _kernels.voxel_ids

    def counted(*args):
        calls.append(args[2])
        return original(*args)

    _kernels.voxel_ids = counted
    try:
        again, warm = thin_cloud(
            pts, max_points=5_000, voxel_hint=cold.details["thinned"]["voxel_m"]
        )
    finally:
        _kernels.voxel_ids = original
    assert calls[0] == cold.details["thinned"]["voxel_m"]
    assert len(calls) == 1  # the last ping's size fits again: one pass
    np.testing.assert_array_equal(again, kept)
    assert warm.inflation == cold.inflation


@pytest.mark.parametrize("seed", range(3))
def test_row_ids_group_rows_as_np_unique_does(seed):
    rng = np.random.default_rng(seed)
    keys = rng.integers(-3, 4, size=(5_000, 6))
    ids = np.empty(len(keys), dtype=np.int64)
    count = _kernels.row_ids(keys, ids, len(keys))
    _, first, oracle = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    assert count == len(first)
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[np.argsort(first)] = np.arange(len(first))
    np.testing.assert_array_equal(ids, relabel[oracle.ravel()])
    assert _kernels.row_ids(keys, ids, 100) == 101


def test_group_spheres_are_numpys_centroids_means_and_covering_radii():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(4_000, 3)) * 20.0
    vel = rng.normal(size=(4_000, 3))
    radii = rng.uniform(1.0, 5.0, size=4_000)
    ids = rng.integers(0, 300, size=4_000)
    ids[:300] = np.arange(300)
    centre, mean_v, radius = _kernels.group_spheres(pts, vel, radii, ids, 300)
    counts = np.bincount(ids)
    oracle_c, oracle_v = np.zeros((300, 3)), np.zeros((300, 3))
    np.add.at(oracle_c, ids, pts)
    np.add.at(oracle_v, ids, vel)
    oracle_c /= counts[:, None]
    oracle_v /= counts[:, None]
    oracle_r = np.zeros(300)
    np.maximum.at(oracle_r, ids, np.linalg.norm(pts - oracle_c[ids], axis=1) + radii)
    np.testing.assert_array_equal(centre, oracle_c)  # bit for bit: numpy's operation order
    np.testing.assert_array_equal(mean_v, oracle_v)
    np.testing.assert_array_equal(radius, oracle_r)


def test_from_a_hint_the_search_settles_for_a_fit_after_two_sizes():
    pts = _cloud(6, n=100_000)
    _, cold = thin_cloud(pts, max_points=5_000)
    coarse = 1.3 * cold.details["thinned"]["voxel_m"]  # fits, but keeps too few
    calls = []
    original = _kernels.voxel_ids

    def counted(*args):
        calls.append(original(*args))
        return calls[-1]

    _kernels.voxel_ids = counted
    try:
        kept, warm = thin_cloud(pts, max_points=5_000, voxel_hint=coarse)
    finally:
        _kernels.voxel_ids = original
    assert calls[0] < 0.85 * 5_000  # below the band: a cold search would go on
    assert len(calls) == 2
    assert len(kept) in [c for c in calls if c <= 5_000]  # a fit found, kept
    from scipy.spatial import cKDTree

    assert cKDTree(kept).query(pts)[0].max() <= warm.inflation
