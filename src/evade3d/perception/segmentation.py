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

Clusters are the connected components of that graph (``scipy.sparse.csgraph``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from evade3d.perception._validate import FloatArray

CLUSTER_FACTOR = 1.5  # beam spacings: 1 / cos(48°)
CLUSTER_FLOOR = 1.0  # m


def cluster_distance(ranges: FloatArray, ray_spacing: float) -> FloatArray:
    """(n,) joining distance [m] at (n,) ranges [m] for a beam spacing [rad]."""
    return np.maximum(CLUSTER_FACTOR * ray_spacing * np.asarray(ranges), CLUSTER_FLOOR)


def euclidean_clusters(
    points: FloatArray, sensor: FloatArray, ray_spacing: float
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
    ranges = np.linalg.norm(points - sensor, axis=1)
    pairs = cKDTree(points).query_pairs(
        float(cluster_distance(ranges.max(), ray_spacing)), output_type="ndarray"
    )
    i, j = pairs[:, 0], pairs[:, 1]
    limit = cluster_distance((ranges[i] + ranges[j]) / 2.0, ray_spacing)
    keep = np.linalg.norm(points[i] - points[j], axis=1) <= limit
    graph = coo_matrix((np.ones(int(keep.sum())), (i[keep], j[keep])), shape=(n, n))
    k, raw = connected_components(graph, directed=False)
    _, first = np.unique(raw, return_index=True)
    order = np.argsort(np.argsort(first))  # component -> rank of its first point
    return order[raw].astype(np.int64), int(k)
