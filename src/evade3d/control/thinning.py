"""Conservative voxel downsampling of clouds too large to check point by point.

A cloud of more than ``MAX_POINTS`` points (a 10^6-point ping, say) is thinned before
perception: one point is kept per voxel (the one nearest the voxel's centroid; kept points
stay in beam order) and the near-collision radius of every kept point is widened by the
largest distance from a kept point to the points it stands for (at most the voxel
diagonal). Any point p within r of a segment has
its kept point k within r + inflation of it, so a command safe for the thinned cloud is
safe for the full one (Lemma 1 is never weakened, only made stricter). The voxel side is
the smallest found that keeps at most ``MAX_POINTS`` points; each voxel size tried costs
one pass over the points (``_kernels.voxel_ids``, a hash table); the search starts from
the side that fitted the previous ping when one is given (consecutive pings of one sonar
need about the same, and it then often takes one pass) and then settles for the best
fit after two sizes: near the limit the count jumps by ±20 % between sides 1 % apart,
so more sizes rarely keep more points (measured, 11 bench pings at 10^6 rays: 1-6
passes and 29-88 ms before, 1-2 after; more only while no size fits). Clouds at or
under the limit pass through untouched, so the exact checkers see every point.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evade3d.geometry import FloatArray

MAX_POINTS = 65_536  # the bench's largest ping; beyond it the cloud is thinned
_SEARCH_STEPS = 6  # voxel sizes tried, at most
_BAND = 0.85  # the search stops at a size that keeps between this and 1 x max_points
_TARGET = 0.92  # x max_points: the count each next size aims at
_COUNT_LIMIT = 4  # x max_points: a voxel count stops there
_WARM_STEPS = 2  # from the last ping's side: settle for a fit after this many sizes


@dataclass(frozen=True)
class Thinning:
    """What ``thin_cloud`` did: ``inflation`` (m) is added to every radius."""

    inflation: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)


def thin_cloud(
    points: FloatArray, max_points: int = MAX_POINTS, voxel_hint: float | None = None
) -> tuple[FloatArray, Thinning]:
    """(k, 3) points with k <= max_points, and the radius inflation that keeps it safe.

    points : (n, 3) finite float. Returns the input itself when n <= max_points.
    voxel_hint : m, the first voxel side tried (the last ping's ``voxel_m``), or None.
    """
    n = len(points)
    if n <= max_points:
        return points, Thinning()
    from evade3d.control import _kernels  # numba: imported on first use only

    low, high = _kernels.bounds(points)
    extent = np.maximum(high - low, 1e-9)
    h = float(np.prod(extent) / max_points) ** (1.0 / 3.0)  # fills the box: too coarse
    if voxel_hint is not None and np.isfinite(voxel_hint) and voxel_hint > 0.0:
        h = min(h, float(voxel_hint))
    limit = _COUNT_LIMIT * max_points  # counts stop there (an underestimate beyond)
    fits, too_fine = None, None  # smallest voxel known to fit, largest known not to
    ids = (np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64))
    spare, voxel, count = 0, ids[1], 0  # the voxels of ``fits`` are kept, not recounted
    samples: list[tuple[float, int]] = []
    warm = h == voxel_hint
    for step in range(_SEARCH_STEPS):
        k = _kernels.voxel_ids(points, low, h, ids[spare], limit)
        if k <= max_points:
            if fits is None or h < fits:
                fits, voxel, count, spare = h, ids[spare], k, 1 - spare
            if k >= _BAND * max_points:
                break
        else:
            too_fine = h if too_fine is None else max(too_fine, h)
        if warm and fits is not None and step >= _WARM_STEPS - 1:
            break
        samples.append((h, k))
        h = _next_size(samples, _TARGET * max_points, fits, too_fine, limit)
    while fits is None:  # not reached in practice: grow until it fits
        h *= 2.0
        k = _kernels.voxel_ids(points, low, h, ids[spare], max_points)
        if k <= max_points:
            fits, voxel, count = h, ids[spare], k
    h = fits
    keep, spread = _kernels.nearest_to_centroid(points, voxel, count)
    kept = points[np.sort(keep)]  # in beam order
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


def _next_size(
    samples: list[tuple[float, int]],
    target: float,
    fits: float | None,
    too_fine: float | None,
    limit: int,
) -> float:
    """The next voxel side to count: the count k ~ h^-p through the last two sizes (p = 2,
    a surface, from one size or when a count stopped at ``limit``), aimed at ``target``;
    bisected in log h when that leaves the bracket (too_fine, fits) already known."""
    h, k = samples[-1]
    p = 2.0
    if len(samples) >= 2 and max(k, samples[-2][1]) <= limit:
        h0, k0 = samples[-2]
        if k0 != k and h0 != h:
            p = float(np.clip(np.log(k / k0) / np.log(h0 / h), 0.5, 3.0))
    nxt = h * (max(k, 1) / target) ** (1.0 / p)
    if fits is not None and too_fine is not None and not too_fine < nxt < fits:
        nxt = (fits * too_fine) ** 0.5
    return float(np.clip(nxt, h / 20.0, h * 4.0))
