"""Conservative voxel downsampling of clouds too large to check point by point.

A cloud of more than ``MAX_POINTS`` points (a 10^6-point ping, say) is thinned before
perception: one point is kept per voxel (the first in beam order) and the near-collision
radius of every kept point is widened by the largest distance from a kept point to the
points it stands for (at most the voxel diagonal). Any point p within r of a segment has
its kept point k within r + inflation of it, so a command safe for the thinned cloud is
safe for the full one (Lemma 1 is never weakened, only made stricter). The voxel side is
the smallest found that keeps at most ``MAX_POINTS`` points. Clouds at or under the limit
pass through untouched, so the exact checkers see every point.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evade3d.geometry import FloatArray, unique_rows

MAX_POINTS = 65_536  # the bench's largest ping; beyond it the cloud is thinned
_SEARCH_STEPS = 6  # voxel sizes tried


@dataclass(frozen=True)
class Thinning:
    """What ``thin_cloud`` did: ``inflation`` (m) is added to every radius."""

    inflation: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)


def thin_cloud(points: FloatArray, max_points: int = MAX_POINTS) -> tuple[FloatArray, Thinning]:
    """(k, 3) points with k <= max_points, and the radius inflation that keeps it safe.

    points : (n, 3) finite float. Returns the input itself when n <= max_points.
    """
    n = len(points)
    if n <= max_points:
        return points, Thinning()
    low = points.min(axis=0)
    extent = np.maximum(points.max(axis=0) - low, 1e-9)
    h = float(np.prod(extent) / max_points) ** (1.0 / 3.0)  # fills the box: too coarse
    fits, too_fine = None, None  # smallest voxel known to fit, largest known not to
    for _ in range(_SEARCH_STEPS):
        k = _voxel_count(points, low, h)
        if k <= max_points:
            fits = h if fits is None else min(fits, h)
            if k >= 0.85 * max_points:
                break
        else:
            too_fine = h if too_fine is None else max(too_fine, h)
        if fits is not None and too_fine is not None:
            h = (fits * too_fine) ** 0.5  # bisect in log h
        else:  # a surface: k ~ h^-2
            h *= float(np.clip((k / max_points) ** 0.5 * 1.02, 0.5, 2.0))
    while fits is None:  # not reached in practice: grow until it fits
        h *= 2.0
        if _voxel_count(points, low, h) <= max_points:
            fits = h
    h = fits
    keep, inverse = _voxel_first(points, low, h)
    kept = points[keep]
    spread = float(np.linalg.norm(points - kept[inverse], axis=1).max())
    inflation = spread * (1.0 + 1e-9) + 1e-9
    details = {
        "thinned": {
            "points_in": n,
            "points_kept": len(keep),
            "voxel_m": h,
            "radius_inflation_m": inflation,
        }
    }
    return kept, Thinning(inflation, details)


def _voxel_keys(points: FloatArray, low: FloatArray, h: float) -> np.ndarray:
    """(n,) int64 voxel key, or (n, 3) voxel indices when the key would overflow."""
    vox = np.floor((points - low) / h).astype(np.int64)
    span = vox.max(axis=0) + 1
    if float(np.prod(span.astype(float))) < 2.0**62:
        return (vox[:, 0] * span[1] + vox[:, 1]) * span[2] + vox[:, 2]
    return vox


def _voxel_count(points: FloatArray, low: FloatArray, h: float) -> int:
    key = _voxel_keys(points, low, h)
    if key.ndim == 2:
        return len(unique_rows(key)[0])
    key = np.sort(key)
    return int(np.count_nonzero(key[1:] != key[:-1])) + 1


def _voxel_first(points: FloatArray, low: FloatArray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Index of the first point of every occupied voxel (in input order), and the kept
    row of each point."""
    key = _voxel_keys(points, low, h)
    if key.ndim == 2:
        key = unique_rows(key)[1]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    new = np.r_[True, sorted_key[1:] != sorted_key[:-1]]
    starts = np.flatnonzero(new)
    sizes = np.diff(np.r_[starts, len(key)])
    p = points[order]
    centroid = np.add.reduceat(p, starts, axis=0) / sizes[:, None]
    voxel_sorted = np.cumsum(new) - 1
    off = np.einsum("ij,ij->i", p - centroid[voxel_sorted], p - centroid[voxel_sorted])
    # the point nearest its voxel's centroid stands for the voxel (ties: the first)
    is_min = off == np.minimum.reduceat(off, starts)[voxel_sorted]
    at = np.flatnonzero(is_min)
    nearest = at[np.r_[True, voxel_sorted[at[1:]] != voxel_sorted[at[:-1]]]]
    first = order[nearest]
    voxel = np.empty(len(key), dtype=np.int64)
    voxel[order] = voxel_sorted
    rank = np.empty(len(first), dtype=np.int64)  # kept points in beam order
    by_input = np.argsort(first)
    rank[by_input] = np.arange(len(first))
    return first[by_input], rank[voxel]
