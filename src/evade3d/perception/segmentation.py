"""Split one ping's objectPoints into obstacles: Euclidean clustering on a k-D tree graph.

Clustering distance rule. Neighbouring beams of a sonar with angular spacing Δα hit a
surface facing the sensor at range ρ about ρ·Δα apart, farther apart on an oblique
surface. Two points i, j are joined when

    ‖p_i − p_j‖ ≤ d_ij = max(CLUSTER_FACTOR · Δα · (ρ_i + ρ_j) / 2, CLUSTER_FLOOR),

ρ the range from the sensor. ``CLUSTER_FACTOR = 1.5`` joins neighbouring beams on
surfaces up to ≈ 48° off normal incidence (1 / cos 48° = 1.5); more oblique surfaces may
split into several clusters, which the tracker merges back (a fragment that falls
within the gate of a track already matched joins its measurement). The floor (1 m)
keeps points of close surfaces together against the sensor noise. Obstacles are told
apart only when the gap between them exceeds d_ij: with the paper's 18° beams that is
0.47 m per metre of range (47 m at 100 m).

Oblique surfaces. A face seen at incidence φ is sampled ρ·Δα / cos φ apart, beyond d_ij
once φ > 48°. Measured with the dense sonar (128 × 128 beams over 50°, Δα = 0.39°): the
side of a crossing box at 63–68° off normal, 100–120 m off, split into one cluster per
column of beams (2 m apart, d_ij = 1.1 m), and the 5 % of missed beams cut columns in
two; 8–34 clusters per ping, as many tracks, none with a velocity. So points of
neighbouring beams (directions at most ``NEIGHBOUR_SPACINGS`` · Δα apart: the next beam
and the one after a missed beam, also diagonally, √5 ≈ 2.24) are joined as well when
they are on one surface by the range-image rule of Bogoslavskyi & Stachniss (2016): the
angle β between the segment joining them and the longer beam,

    β = atan2(ρ₂ sin ψ, ρ₁ − ρ₂ cos ψ),  ρ₁ ≥ ρ₂, ψ the angle between the beams,

is at least ``OBLIQUE_BETA`` (10°: surfaces up to 80° off normal incidence; β does not
depend on ψ, so a missed beam does not change it); a step in range between two objects
gives a small β. That rule says nothing where the beams are far apart (two obstacles in
neighbouring 18° beams can show any β), so it joins only points at most
``OBLIQUE_MAX`` apart: 80° faces at the dense sonar's 120 m range are 4.7 m apart, and
with the paper's 18° beams d_ij already exceeds it beyond 10.6 m (nothing changes there).
The sonar's beams lie on a regular (elevation, azimuth) grid, so the neighbours are
found on it (``BeamGrid``: each point's beam from its direction in the body frame): the
8-neighbourhood of a beam, and along each of its 8 directions the beam after a missed
one (a missed beam cannot split an 8-connected grid), all within 2.5 spacings. Points of
no known beam take the ``OBLIQUE_NEIGHBOURS`` = 8 nearest directions within 2.5
spacings instead (a k-D tree; on a full grid away from its border the same pairs, and
3–7x the time). 24 neighbours (all beams within 2.5 spacings) cost 2.6x the time of 8 at
37,000 points; paired on 200 dense-sonar episodes the outcomes were the same (199 goals,
1 collision either way; 3 clearances differ).

Clusters are the connected components of that graph (union–find, ``_kernels``).

Dense clouds. A radius graph holds every pair within d: on a dense sonar (128 × 128 or
more beams) clustered with a coarse Δα (the paper's 18° when the sonar is not known) that
is billions of pairs (measured: 23 GB and killed at 60,000 points). Above
``EXACT_MAX_POINTS`` points the graph is built instead on voxel representatives (the
first point of each voxel, voxel ``VOXEL_START`` m, doubled until at most
``MAX_REPRESENTATIVES`` remain), each joined to at most ``GRAPH_NEIGHBOURS`` nearest
others within d_ij + the voxel diagonal; every point takes its voxel's label. Memory is
O(n + k·m). Points of one voxel of the first size are at most 0.87 m apart, within the
floor, so they would be joined anyway; a gap narrower than d but wider than the
distance to a representative's ``GRAPH_NEIGHBOURS``-th neighbour can split a surface in
two (the tracker merges fragments back), never join two obstacles the rule keeps apart
by more than the voxel diagonal.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from evade3d.config import SonarConfig
from evade3d.geometry import rot_yaw_pitch
from evade3d.perception._validate import FloatArray
from evade3d.perception.registration import row_norms

CLUSTER_FACTOR = 1.5  # beam spacings: 1 / cos(48°)
CLUSTER_FLOOR = 1.0  # m
EXACT_MAX_POINTS = 2_048  # above: voxel representatives and a k-NN graph (module doc)
MAX_REPRESENTATIVES = 4_096
VOXEL_START = CLUSTER_FLOOR / 2.0  # m
GRAPH_NEIGHBOURS = 16
NEIGHBOUR_SPACINGS = 2.5  # beams this many spacings apart are neighbours (module doc)
OBLIQUE_BETA = np.deg2rad(10.0)  # rad: surfaces up to 80° off normal incidence
OBLIQUE_MAX = 5.0  # m: the oblique rule joins no points farther apart
OBLIQUE_NEIGHBOURS = 8  # nearest directions searched per point
NOISE_SUPPORT = 2  # returns of its cluster around a return, at least (``isolated_noise``)
BRUTE_FORCE_POINTS = 256  # points up to which the pairs within d are found by brute force


def voxel_representatives(
    points: FloatArray, voxel: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """First point of each voxel of edge ``voxel`` [m]: (m,) indices into ``points`` and
    (n,) the voxel (0..m−1) of every point."""
    return _first_of_each(
        _cell_key(np.floor((points - points.min(axis=0)) / voxel).astype(np.int64))
    )


def coarsest_voxels(
    points: FloatArray, voxel: float, most: int, compiled: bool = True
) -> tuple[float, NDArray[np.int64], NDArray[np.int64]]:
    """``voxel_representatives`` at ``voxel`` [m] doubled until at most ``most`` voxels
    remain: that edge and its (reps, inverse). The cells of each doubling are the first
    ones halved (⌊⌊x⌋ / 2⌋ = ⌊x / 2⌋, and halving is exact in floating point: the same
    cells). ``compiled``: the loop in numba, each doubling's voxels counted by hashing
    (``_kernels.coarsest_cells``, stopping past ``most``; measured at 37,716 points:
    1.3 against 9.0 ms), else counted on a sorted key, the last grouped by ``np.unique``."""
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        voxel, key, count, ids, firsts = _kernels.coarsest_cells(points, voxel, most)
        order = np.argsort(key[firsts], kind="stable")  # np.unique's order: by key
        rank = np.empty(count, dtype=np.int64)
        rank[order] = np.arange(count)
        return voxel, firsts[order], rank[ids]
    cell = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
    while True:
        key = _cell_key(cell)
        s = np.sort(key)
        if 1 + np.count_nonzero(s[1:] != s[:-1]) <= most:
            reps, inverse = _first_of_each(key)
            return voxel, reps, inverse
        cell >>= 1
        voxel *= 2.0


def _cell_key(cell: NDArray[np.int64]) -> NDArray[np.int64]:
    """One int64 per (n, 3) non-negative cell, in lexicographic order of the cells."""
    span = cell.max(axis=0) + 1
    return (cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2]


def _first_of_each(key: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return first.astype(np.int64), inverse.reshape(-1).astype(np.int64)


def cluster_distance(ranges: FloatArray, ray_spacing: float) -> FloatArray:
    """(n,) joining distance [m] at (n,) ranges [m] for a beam spacing [rad]."""
    return np.maximum(CLUSTER_FACTOR * ray_spacing * np.asarray(ranges), CLUSTER_FLOOR)


def euclidean_clusters(
    points: FloatArray, sensor: FloatArray, ray_spacing: float, beams: BeamGrid | None = None
) -> tuple[NDArray[np.int64], int]:
    """Label each point with its cluster.

    Parameters
    ----------
    points : (n, 3) float
        objectPoints, inertial frame [m].
    sensor : (3,) float
        Sonar position [m].
    ray_spacing : float
        Angular spacing Δα of neighbouring beams [rad].
    beams : BeamGrid, optional
        The beam of each point: the oblique rule's neighbours are then neighbouring beams
        of the grid (else a k-NN over the point directions).

    Returns
    -------
    labels : (n,) int64
        Cluster index 0..k−1 of each point, numbered by first appearance.
    k : int
        Number of clusters.
    """
    n = len(points)
    if n == 0:
        return np.empty(0, dtype=np.int64), 0
    if beams is not None and len(beams.cell) != n:
        raise ValueError(f"beams: {len(beams.cell)} beam cells for {n} points")
    if beams is not None and 1 < n <= BRUTE_FORCE_POINTS:
        return _beam_clusters(points, sensor, ray_spacing, beams)
    ranges = row_norms(points - sensor)
    oi, oj = oblique_pairs(points, sensor, ranges, ray_spacing, beams)
    if n > EXACT_MAX_POINTS:
        return _dense_clusters(points, ranges, ray_spacing, oi, oj)
    i, j = _joined_pairs(points, ranges, ray_spacing)
    i, j = np.concatenate([i, oi]), np.concatenate([j, oj])
    return _components(n, i, j)


def _beam_clusters(
    points: FloatArray, sensor: FloatArray, ray_spacing: float, beams: BeamGrid
) -> tuple[NDArray[np.int64], int]:
    """``euclidean_clusters``' steps for a ping of up to ``BRUTE_FORCE_POINTS`` points in
    one numba call (``_kernels.beam_clusters``: the same pairs, the same labels)."""
    from evade3d.perception import _kernels  # numba: imported on first use only

    labels, k = _kernels.beam_clusters(
        np.ascontiguousarray(points, dtype=float),
        np.asarray(sensor, dtype=float),
        _checked_cells(beams),
        beams.rows,
        beams.cols,
        2.0 * math.sin(NEIGHBOUR_SPACINGS * ray_spacing / 2.0),  # as oblique_pairs
        OBLIQUE_BETA,
        OBLIQUE_MAX,
        CLUSTER_FACTOR * ray_spacing,  # as cluster_distance multiplies
        CLUSTER_FLOOR,
    )
    return labels, int(k)


def _joined_pairs(
    points: FloatArray, ranges: FloatArray, ray_spacing: float, compiled: bool = True
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(i, j), i < j: the pairs of points within their clustering distance d_ij (module
    doc), ``ranges`` (n,) m from the sensor; up to ``BRUTE_FORCE_POINTS`` points (if
    ``compiled``) by brute force in numba (``_kernels.joined_pairs``: the same test, no
    tree to build), in another order than the k-D tree's (the components do not depend
    on it)."""
    radius = float(cluster_distance(ranges.max(), ray_spacing))
    if compiled and len(points) <= BRUTE_FORCE_POINTS:
        from evade3d.perception import _kernels  # numba: imported on first use only

        factor = CLUSTER_FACTOR * ray_spacing  # as cluster_distance multiplies
        pts = np.ascontiguousarray(points)
        return _kernels.joined_pairs(pts, ranges, radius, factor, CLUSTER_FLOOR)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    limit = cluster_distance((ranges[i] + ranges[j]) / 2.0, ray_spacing)
    keep = np.linalg.norm(points[i] - points[j], axis=1) <= limit
    return i[keep], j[keep]


def oblique_pairs(
    points: FloatArray,
    sensor: FloatArray,
    ranges: FloatArray,
    ray_spacing: float,
    beams: BeamGrid | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(i, j) index pairs of neighbouring beams on one surface (module doc: β rule); the
    neighbours from the beam grid if ``beams`` is given, else by k-NN over directions."""
    n = len(points)
    if n < 2:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    u = (points - sensor) / np.maximum(ranges, 1e-9)[:, None]
    psi_max = NEIGHBOUR_SPACINGS * ray_spacing
    bound = 2.0 * math.sin(psi_max / 2.0)  # chord of psi_max
    if beams is not None and len(beams.cell) != n:
        raise ValueError(f"beams: {len(beams.cell)} beam cells for {n} points")
    i, j = _direction_neighbours(u, bound) if beams is None else grid_neighbours(beams)
    from evade3d.perception import _kernels  # numba: imported on first use only

    keep = np.empty(len(i), dtype=np.bool_)
    _kernels.same_surface(u, points, ranges, i, j, bound, OBLIQUE_BETA, OBLIQUE_MAX, keep)
    return i[keep], j[keep]


def _direction_neighbours(
    u: FloatArray, bound: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(i, j), j > i: j among the ``OBLIQUE_NEIGHBOURS`` directions nearest to u_i within
    the chord ``bound`` (a k-NN: for points of no known beam)."""
    n = len(u)
    k = min(OBLIQUE_NEIGHBOURS + 1, n)
    chord, j = cKDTree(u).query(u, k=k, distance_upper_bound=bound)
    chord, j = chord.reshape(n, k), j.reshape(n, k)
    i = np.repeat(np.arange(n), k).reshape(n, k)
    ok = np.isfinite(chord) & (j > i)  # each pair once
    return i[ok].astype(np.int64), j[ok].astype(np.int64)


@functools.lru_cache(maxsize=8)
def body_rotation(psi: float, theta: float) -> FloatArray:
    """``geometry.rot_yaw_pitch(psi, theta)``, read-only and kept for the last poses (a
    ping's is asked for by the beam grid and every field-of-view test at it)."""
    rot = rot_yaw_pitch(psi, theta)
    rot.setflags(write=False)
    return rot


@dataclass(frozen=True, eq=False)
class BeamGrid:
    """The beam of each point on the sonar's regular grid of ``rows`` (elevation) ×
    ``cols`` (azimuth) beams: ``cell`` (n,) int64, row·cols + col (``sonar.Sonar``'s
    beam index)."""

    rows: int
    cols: int
    cell: NDArray[np.int64]

    @classmethod
    def of_points(
        cls,
        config: SonarConfig,
        points: FloatArray,
        sensor: FloatArray,
        psi: float,
        theta: float,
        compiled: bool = True,
    ) -> BeamGrid:
        """The beam bin each point's direction falls in, body frame of yaw ψ and pitch θ
        [rad] (``Sonar.in_field_of_view``'s angles); directions outside the field of view
        take the outermost bin. ``compiled``: the angles and bins in one numba call
        (``_kernels.beam_cells``: the same arithmetic), else in numpy."""
        body = (points - sensor) @ body_rotation(psi, theta)
        rows, cols = config.vertical_rays, config.horizontal_rays
        if compiled:
            from evade3d.perception import _kernels  # numba: imported on first use only

            hfov, vfov = config.horizontal_fov, config.vertical_fov
            return cls(rows, cols, _kernels.beam_cells(body, hfov, vfov, rows, cols))
        azimuth = np.arctan2(body[:, 1], body[:, 0])
        elevation = np.arctan2(-body[:, 2], np.hypot(body[:, 0], body[:, 1]))
        col = np.floor((azimuth / config.horizontal_fov + 0.5) * cols).astype(np.int64)
        row = np.floor((elevation / config.vertical_fov + 0.5) * rows).astype(np.int64)
        cell = np.clip(row, 0, rows - 1) * cols + np.clip(col, 0, cols - 1)
        return cls(rows, cols, cell)


def _checked_cells(beams: BeamGrid) -> NDArray[np.int64]:
    """The beam cells as int64, each on the grid (the kernels index with them unchecked)."""
    cell = np.asarray(beams.cell, dtype=np.int64)
    if len(cell) and (cell.min() < 0 or cell.max() >= beams.rows * beams.cols):
        raise ValueError(
            f"beams: cells {cell.min()}..{cell.max()} outside the {beams.rows} x {beams.cols} grid"
        )
    return cell


def grid_neighbours(beams: BeamGrid) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(i, j), i < j, each pair once: points of neighbouring beams on the grid, the
    8-neighbourhood, and along each of its directions the beam after a missed one (module
    doc). A beam that holds several points (noise at close range moves a point into the
    next bin) stands for its first; the others get no pair here."""
    from evade3d.perception import _kernels  # numba: imported on first use only

    return _kernels.beam_pairs(_checked_cells(beams), beams.rows, beams.cols)


def isolated_noise(
    points: FloatArray,
    sensor: FloatArray,
    labels: np.ndarray,
    beams: BeamGrid,
    ray_spacing: float,
    extent: float,
) -> np.ndarray | None:
    """(n,) bool, the returns kept; None if all are. With a smallest obstacle extent L >
    0 (``min_obstacle_extent``), the returns of a cluster none of whose returns has
    ``NOISE_SUPPORT`` returns of the cluster in the 8 beams around it (or in its own beam)
    are noise where any obstacle shows a 2 × 2 block of beams, range · Δα <= L / (2√2) (a
    silhouette holding a disc of diameter L holds a square of side L/√2, two beam
    spacings; each return of the block has three of the others around it); a cluster
    with such a return is kept whole. Measured worse as the rule (dense sonar, 1 % outlier
    beams, 70 stress episodes, goals / collisions / timeouts; docs/reliability.md): a
    return alone in its cluster dropped, 6 / 2 / 62 (close to the sonar every beam is
    within the clustering floor of every other, and random returns there join); one with
    no neighbour of its cluster, 59 / 0 / 11 (the oblique rule joins neighbouring beams
    up to ``OBLIQUE_MAX`` apart: ~3 random pairs a ping, all 10 gap episodes timed out);
    each return with fewer than two dropped alone, 69 / 0 / 1, but real clusters lose
    their edges; clusters on the view's outermost beams kept (where an obstacle coming
    into view shows a sliver first), 0 / 4 / 66."""
    n = len(points)
    if extent <= 0.0 or not n:
        return None
    rows, cols, k = beams.rows, beams.cols, int(labels.max()) + 1
    row, col = np.divmod(beams.cell, cols)
    key = beams.cell * k + labels  # a beam's returns of one cluster
    _, of_key, count = np.unique(key, return_inverse=True, return_counts=True)
    support = count[of_key] - 1
    owner = np.full(rows * cols, -1, dtype=np.int64)  # not grid_neighbours: no skipped beam
    owner[beams.cell] = np.arange(n)  # a beam's last return stands for it
    for dr, dc in ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)):
        r, c = row + dr, col + dc
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        j = owner[np.where(inside, r * cols + c, 0)]
        support += inside & (j >= 0) & (labels[np.maximum(j, 0)] == labels)
    strong = np.zeros(k, dtype=bool)
    strong[labels[support >= NOISE_SUPPORT]] = True
    weak = np.flatnonzero(~strong[labels])  # a cluster with one such return is kept whole
    reach = row_norms(points[weak] - sensor) * ray_spacing
    noise = weak[reach <= extent / (2.0 * np.sqrt(2.0))]
    if not len(noise):
        return None
    kept = np.ones(n, dtype=bool)
    kept[noise] = False
    return kept


def renumbered(labels: np.ndarray) -> tuple[np.ndarray, int]:
    """Cluster labels 0..k-1 again, in the same order, after whole clusters are gone."""
    present, labels = np.unique(labels, return_inverse=True)
    return labels.astype(np.int64), len(present)


def _components(
    n: int, i: NDArray[np.int64], j: NDArray[np.int64]
) -> tuple[NDArray[np.int64], int]:
    """Connected components of the graph of edges (i, j) on n nodes, numbered by first
    appearance (union–find, ``_kernels.components``)."""
    from evade3d.perception import _kernels  # numba: imported on first use only

    labels, k = _kernels.components(n, i.astype(np.int64), j.astype(np.int64))
    return labels, int(k)


def _dense_clusters(
    points: FloatArray,
    ranges: FloatArray,
    ray_spacing: float,
    oi: NDArray[np.int64],
    oj: NDArray[np.int64],
    compiled: bool = True,
) -> tuple[NDArray[np.int64], int]:
    """Labels from a k-NN graph on voxel representatives (module docstring).
    ``compiled``: the k-NN on a grid (``_kernels.grid_nearest``) and the graph's edges
    and components in one numba call (``_kernels.graph_components``: the same test), else
    cKDTree's k-NN and numpy's edges."""
    voxel, reps, inverse = coarsest_voxels(points, VOXEL_START, MAX_REPRESENTATIVES)
    m = len(reps)
    p, rho = points[reps], ranges[reps]
    slack = voxel * np.sqrt(3.0)
    k = min(GRAPH_NEIGHBOURS + 1, m)
    reach = float(cluster_distance(rho.max(), ray_spacing)) + slack
    oblique = inverse[oi], inverse[oj]  # oblique pairs join their voxels
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        d, j = _kernels.grid_nearest(np.ascontiguousarray(p), np.ascontiguousarray(p), k, reach)
        factor = CLUSTER_FACTOR * ray_spacing  # as cluster_distance multiplies
        rep_labels, count = _kernels.graph_components(
            d, j.astype(np.int64, copy=False), rho, factor, CLUSTER_FLOOR, slack, *oblique
        )
        count = int(count)
    else:
        d, j = cKDTree(p).query(p, k=k, distance_upper_bound=reach)
        d, j = d.reshape(m, k), j.reshape(m, k)
        i = np.repeat(np.arange(m), k).reshape(m, k)
        ok = np.isfinite(d) & (j != i)
        i, j, d = i[ok], j[ok], d[ok]
        keep = d <= cluster_distance((rho[i] + rho[j]) / 2.0, ray_spacing) + slack
        i, j = np.concatenate([i[keep], oblique[0]]), np.concatenate([j[keep], oblique[1]])
        rep_labels, count = _components(m, i, j)
    first = np.full(count, len(points))  # each label's first point: its earliest voxel's
    np.minimum.at(first, rep_labels, reps)
    order = np.argsort(np.argsort(first))
    return order[rep_labels][inverse].astype(np.int64), count
