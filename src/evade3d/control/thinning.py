"""Conservative voxel downsampling of clouds too large to check point by point.

A cloud of more than ``MAX_POINTS`` points (a 10^6-point ping, say) is thinned before
perception: one point is kept per voxel (the one nearest the voxel's centroid; kept points
stay in beam order) and the near-collision radius of every kept point is widened by the
largest distance from a kept point to the points it stands for (at most the voxel
diagonal). Any point p within r of a segment has
its kept point k within r + inflation of it, so a command safe for the thinned cloud is
safe for the full one (Lemma 1 is never weakened, only made stricter). The voxel side is
the smallest found that keeps at most ``MAX_POINTS`` points; each voxel size tried costs
one pass over the points (``_kernels.voxel_ids``, a hash table). Clouds at or under the
limit pass through untouched, so the exact checkers see every point.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evade3d.geometry import FloatArray

MAX_POINTS = 65_536  # the bench's largest ping; beyond it the cloud is thinned
_SEARCH_STEPS = 6  # voxel sizes tried
_COUNT_LIMIT = 4  # counts above 4 x max_points (> 3.85 x) all scale h by 2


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
    from evade3d.control import _kernels  # numba: imported on first use only

    low, high = _kernels.bounds(points)
    extent = np.maximum(high - low, 1e-9)
    h = float(np.prod(extent) / max_points) ** (1.0 / 3.0)  # fills the box: too coarse
    fits, too_fine = None, None  # smallest voxel known to fit, largest known not to
    voxel = np.empty(n, dtype=np.int64)
    for _ in range(_SEARCH_STEPS):
        # counted up to the first count whose step below is clipped at 2
        k = _kernels.voxel_ids(points, low, h, voxel, _COUNT_LIMIT * max_points)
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
        if _kernels.voxel_ids(points, low, h, voxel, max_points) <= max_points:
            fits = h
    h = fits
    count = _kernels.voxel_ids(points, low, h, voxel, max_points)
    keep, spread = _kernels.nearest_to_centroid(points, voxel, count)
    by_input = np.argsort(keep)  # kept points in beam order
    rank = np.empty(count, dtype=np.int64)
    rank[by_input] = np.arange(count)
    kept = points[keep[by_input]]
    inflation = spread * (1.0 + 1e-9) + 1e-9
    details = {
        "thinned": {
            "points_in": n,
            "points_kept": len(kept),
            "voxel_m": h,
            "radius_inflation_m": inflation,
        }
    }
    return kept, Thinning(inflation, details)
