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


def test_dense_clusters_compiled_equal_numpy():
    # three walls, one oblique: the k-NN graph's range rule, its slack, the oblique pairs
    from evade3d.perception.segmentation import _dense_clusters, oblique_pairs

    rng = np.random.default_rng(5)
    walls = [_wall(rng, 3000, 40.0, -20, 20), _wall(rng, 3000, 55.0, 25, 60)]
    oblique = _wall(rng, 2000, 90.0, -5, 5)
    oblique[:, 0] += 0.8 * oblique[:, 1]
    pts = np.vstack([*walls, oblique])
    ranges = np.linalg.norm(pts - SENSOR, axis=1)
    counts = []
    for spacing in (COARSE, np.deg2rad(1.0)):
        oi, oj = oblique_pairs(pts, SENSOR, ranges, spacing)
        got, k = _dense_clusters(pts, ranges, spacing, oi, oj)
        want, k_want = _dense_clusters(pts, ranges, spacing, oi, oj, compiled=False)
        assert k == k_want and np.array_equal(got, want)
        counts.append(k)
    assert counts == [3, 3]  # the walls apart, each one whole


def test_sixty_thousand_points_with_the_coarse_spacing_finish():
    # measured before the voxel graph: 23 GB and killed (a radius graph of 19 m at 40 m)
    rng = np.random.default_rng(2)
    pts = np.vstack([_wall(rng, 60_000, 40.0, -60, 60)])
    labels, k = euclidean_clusters(pts, SENSOR, COARSE)
    assert labels.shape == (60_000,) and k >= 1


def _grid_directions(rows, cols, fov_deg):
    """(rows·cols, 3) unit beam directions of a sonar (beam order) and its config."""
    from evade3d.config import SonarConfig
    from evade3d.sonar import Sonar

    cfg = SonarConfig(
        horizontal_fov_deg=fov_deg,
        vertical_fov_deg=fov_deg,
        horizontal_rays=cols,
        vertical_rays=rows,
    )
    return Sonar(cfg).directions_body, cfg


def test_grid_neighbours_are_the_direction_knn_away_from_the_border():
    from evade3d.perception.segmentation import (
        NEIGHBOUR_SPACINGS,
        BeamGrid,
        _direction_neighbours,
        grid_neighbours,
    )

    rows, cols = 24, 32
    u, cfg = _grid_directions(rows, cols, 40.0)
    bound = 2.0 * np.sin(NEIGHBOUR_SPACINGS * np.deg2rad(40.0 / 24) / 2.0)
    knn = set(zip(*[a.tolist() for a in _direction_neighbours(u, bound)], strict=True))
    pairs = grid_neighbours(BeamGrid(rows, cols, np.arange(len(u))))
    grid = set(zip(*[a.tolist() for a in pairs], strict=True))
    row, col = np.divmod(np.arange(len(u)), cols)
    inner = (row >= 2) & (row < rows - 2) & (col >= 2) & (col < cols - 2)
    assert len(grid) > 3 * len(u)
    # a beam with all 8 neighbours present: its k-NN is its 8-neighbourhood
    assert {p for p in knn if inner[p[0]]} == {p for p in grid if inner[p[0]]}
    assert all(a < b for a, b in grid)


def test_grid_neighbours_step_over_a_missed_beam():
    from evade3d.perception.segmentation import BeamGrid, grid_neighbours

    rows, cols = 5, 5
    present = np.array([c for c in range(25) if c != 12])  # the centre beam missed
    i, j = grid_neighbours(BeamGrid(rows, cols, present))
    pairs = {(int(present[a]), int(present[b])) for a, b in zip(i, j, strict=True)}
    assert {(11, 13), (7, 17), (6, 18), (8, 16)} <= pairs  # across the missed beam
    assert (0, 1) in pairs and (0, 6) in pairs and (0, 2) not in pairs


def test_grid_neighbours_keep_the_first_point_of_a_shared_beam():
    from evade3d.perception.segmentation import BeamGrid, grid_neighbours

    i, j = grid_neighbours(BeamGrid(3, 3, np.array([0, 1, 1, 4])))
    assert set(zip(i.tolist(), j.tolist(), strict=True)) == {(0, 1), (0, 3), (1, 3)}


def test_beam_grid_of_a_ping_is_its_beams():
    from evade3d.config import BoxConfig
    from evade3d.perception.segmentation import BeamGrid
    from evade3d.sonar import Sonar
    from evade3d.world import World

    _, cfg = _grid_directions(64, 64, 50.0)
    world = World.from_configs(
        [BoxConfig(shape="box", center=(60.0, 0.0, 0.0), size=(10.0, 80.0, 80.0))]
    )
    q, psi, theta = np.array([1.0, 2.0, 3.0]), 0.3, -0.1
    ping = Sonar(cfg).ping(world, q, psi, theta, 0.0, np.random.default_rng(0))
    assert len(ping.points) > 1000
    beams = BeamGrid.of_points(cfg, ping.points, q, psi, theta)
    assert np.array_equal(beams.cell, ping.ray_ids)
    outside = np.random.default_rng(1).normal(0.0, 100.0, (500, 3))  # all around: clipped
    for pts in (ping.points, outside):
        want = BeamGrid.of_points(cfg, pts, q, psi, theta, compiled=False).cell
        assert np.array_equal(BeamGrid.of_points(cfg, pts, q, psi, theta).cell, want)


def test_components_are_numbered_by_first_point():
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from evade3d.perception.segmentation import _components

    rng = np.random.default_rng(3)
    n = 500
    i, j = rng.integers(0, n, 300), rng.integers(0, n, 300)
    labels, k = _components(n, i, j)
    k_ref, raw = connected_components(coo_matrix((np.ones(300), (i, j)), shape=(n, n)))
    _, first = np.unique(raw, return_index=True)
    assert k == k_ref
    assert np.array_equal(labels, np.argsort(np.argsort(first))[raw])


def test_clusters_with_the_beam_grid_match_the_knn_on_an_oblique_face():
    from evade3d.config import BoxConfig
    from evade3d.perception.segmentation import BeamGrid
    from evade3d.perception.tracked import ray_spacing
    from evade3d.sonar import Sonar
    from evade3d.world import World

    _, cfg = _grid_directions(128, 128, 50.0)
    box = BoxConfig(shape="box", center=(60.0, 110.0, 10.0), size=(30.0, 30.0, 11.0))
    q = np.array([0.0, 0.0, 10.0])
    world = World.from_configs([box])
    ping = Sonar(cfg).ping(world, q, np.pi / 2, 0.0, 0.0, np.random.default_rng(0))
    beams = BeamGrid.of_points(cfg, ping.points, q, np.pi / 2, 0.0)
    knn, k_knn = euclidean_clusters(ping.points, q, ray_spacing(cfg))
    grid, k_grid = euclidean_clusters(ping.points, q, ray_spacing(cfg), beams)
    assert k_knn == k_grid == 1  # the side at 60-70 deg off normal: one cluster either way
    assert np.array_equal(knn, grid)


def test_coarsest_voxels_are_the_doubling_loop_of_voxel_representatives():
    from evade3d.perception.segmentation import coarsest_voxels

    rng = np.random.default_rng(4)
    pts = np.vstack([_wall(rng, 20_000, 40.0, -60, 60), rng.uniform(-3, 97, (3000, 3))])
    for most in (100_000, 4096, 500, 10):
        voxel = 0.5
        while len(voxel_representatives(pts, voxel)[0]) > most:
            voxel *= 2.0
        reps, inverse = voxel_representatives(pts, voxel)
        for compiled in (True, False):
            got_voxel, got_reps, got_inverse = coarsest_voxels(pts, 0.5, most, compiled)
            assert got_voxel == voxel
            assert np.array_equal(got_reps, reps) and np.array_equal(got_inverse, inverse)


def test_same_surface_kernel_decides_as_the_literal_beta_rule():
    from evade3d.perception import _kernels
    from evade3d.perception.segmentation import OBLIQUE_BETA, OBLIQUE_MAX

    rng = np.random.default_rng(5)
    n = 4000
    u = rng.normal(size=(n, 3))
    u[1::2] = u[::2] + rng.normal(scale=0.02, size=(n // 2, 3))  # neighbouring directions
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    ranges = rng.uniform(5.0, 120.0, n)
    ranges[1::2] = ranges[::2] * rng.uniform(0.9, 1.1, n // 2)
    points = u * ranges[:, None]
    i, j = np.arange(0, n, 2), np.arange(1, n, 2)
    bound = 0.05
    chord = np.linalg.norm(u[i] - u[j], axis=1)
    psi = 2.0 * np.arcsin(np.minimum(chord / 2.0, 1.0))
    far, near = np.maximum(ranges[i], ranges[j]), np.minimum(ranges[i], ranges[j])
    beta = np.arctan2(near * np.sin(psi), far - near * np.cos(psi))
    gap = np.linalg.norm(points[i] - points[j], axis=1)
    literal = (chord < bound) & (beta >= OBLIQUE_BETA) & (gap <= OBLIQUE_MAX)
    keep = np.empty(len(i), dtype=np.bool_)
    _kernels.same_surface(u, points, ranges, i, j, bound, OBLIQUE_BETA, OBLIQUE_MAX, keep)
    assert 100 < literal.sum() < len(i) - 100  # both outcomes are tested
    assert np.array_equal(keep, literal)


def test_beam_cells_must_match_the_points():
    import pytest

    from evade3d.perception.segmentation import BeamGrid

    pts = np.array([[10.0, 0.0, 0.0], [10.0, 0.5, 0.0], [10.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match="2 beam cells for 3 points"):
        euclidean_clusters(pts, SENSOR, COARSE, BeamGrid(4, 4, np.array([0, 1])))
    with pytest.raises(ValueError, match=r"cells 0\.\.16 outside the 4 x 4 grid"):
        euclidean_clusters(pts, SENSOR, COARSE, BeamGrid(4, 4, np.array([0, 1, 16])))
    from evade3d.perception.segmentation import grid_neighbours

    with pytest.raises(ValueError, match=r"cells -1\.\.1 outside the 4 x 4 grid"):
        grid_neighbours(BeamGrid(4, 4, np.array([0, 1, -1])))


def test_joined_pairs_compiled_are_the_k_d_tree_ones_either_side_of_the_brute_force_bound():
    from evade3d.perception.segmentation import BRUTE_FORCE_POINTS, _joined_pairs

    rng = np.random.default_rng(8)
    sensor = np.array([0.0, 0.0, -30.0])
    for n in (2, 60, BRUTE_FORCE_POINTS + 40):
        pts = rng.normal(0.0, 20.0, (n, 3))
        ranges = np.linalg.norm(pts - sensor, axis=1)
        for spacing in (0.2, 0.4):  # most pairs within the radius are beyond d_ij
            i, j = _joined_pairs(pts, ranges, spacing)
            ri, rj = _joined_pairs(pts, ranges, spacing, compiled=False)
            want = set(zip(ri.tolist(), rj.tolist(), strict=True))
            assert set(zip(i.tolist(), j.tolist(), strict=True)) == want and len(i) == len(want)
            assert n < 60 or len(want) > 10  # pairs were there to find


def test_beam_clusters_in_one_call_equal_the_steps():
    # euclidean_clusters fuses its steps for a ping of few points (beam_clusters): the
    # same labels as oblique_pairs + _joined_pairs + _components, on sonar pings and on
    # random points with random beams (several points sharing a beam)
    from evade3d.config import BoxConfig, CylinderConfig, SphereConfig
    from evade3d.perception.segmentation import (
        BRUTE_FORCE_POINTS,
        BeamGrid,
        _components,
        _joined_pairs,
        oblique_pairs,
    )
    from evade3d.perception.tracked import ray_spacing
    from evade3d.sonar import Sonar
    from evade3d.world import World

    def steps(points, sensor, spacing, beams):
        ranges = np.linalg.norm(points - sensor, axis=1)
        oi, oj = oblique_pairs(points, sensor, ranges, spacing, beams)
        i, j = _joined_pairs(points, ranges, spacing)
        return _components(len(points), np.concatenate([i, oi]), np.concatenate([j, oj]))

    rng = np.random.default_rng(6)
    world = World.from_configs(
        [
            BoxConfig(shape="box", center=(60.0, -20.0, 0.0), size=(10.0, 30.0, 30.0)),
            CylinderConfig(shape="cylinder", center=(40.0, 25.0, 5.0), radius=6.0, height=30.0),
            SphereConfig(shape="sphere", center=(90.0, 5.0, -10.0), radius=12.0),
        ]
    )
    multi = 0
    for rays, fov in ((10, 180.0), (16, 120.0), (12, 50.0)):
        _, cfg = _grid_directions(rays, rays, fov)
        spacing = ray_spacing(cfg)
        for _ in range(6):
            q, psi, theta = rng.normal(0.0, 3.0, 3), rng.normal(0.0, 0.2), rng.normal(0.0, 0.1)
            ping = Sonar(cfg).ping(world, q, psi, theta, 0.0, rng)
            beams = BeamGrid.of_points(cfg, ping.points, q, psi, theta)
            got = euclidean_clusters(ping.points, q, spacing, beams)
            want = steps(ping.points, q, spacing, beams)
            assert got[1] == want[1] and np.array_equal(got[0], want[0])
            multi += want[1] > 1
        for n in (2, 40, BRUTE_FORCE_POINTS):
            pts = rng.normal(0.0, 15.0, (n, 3)) + [50.0, 0.0, 0.0]
            beams = BeamGrid(rays, rays, rng.integers(0, rays * rays // 2, n))  # shared
            got = euclidean_clusters(pts, SENSOR, spacing, beams)
            want = steps(pts, SENSOR, spacing, beams)
            assert got[1] == want[1] and np.array_equal(got[0], want[0])
    assert multi > 6  # pings of several obstacles, not one cluster each
