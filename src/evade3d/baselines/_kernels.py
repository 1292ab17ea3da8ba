"""The compiled kernel of the ``vo`` baseline (numba; imported on first use)."""

from __future__ import annotations

import numba


@numba.njit(cache=True, nogil=True, fastmath=False)
def vo_counts(candidates, rel, velocities, r2, out):
    """``vo.vo_counts`` one candidate and point at a time, in ``ray_clearance_sq``'s
    order of operations: the same counts."""
    for i in range(candidates.shape[0]):
        c0, c1, c2 = candidates[i, 0], candidates[i, 1], candidates[i, 2]
        count = 0
        for j in range(rel.shape[0]):
            p0, p1, p2 = rel[j, 0], rel[j, 1], rel[j, 2]
            u0, u1, u2 = c0 - velocities[j, 0], c1 - velocities[j, 1], c2 - velocities[j, 2]
            pd = p0 * u0 + p1 * u1 + p2 * u2
            dd = u0 * u0 + u1 * u1 + u2 * u2
            s = 0.0
            if dd > 0.0:
                s = max(pd / dd, 0.0)
            pp = p0 * p0 + p1 * p1 + p2 * p2
            if max(pp - 2.0 * s * pd + s * s * dd, 0.0) <= r2[j]:
                count += 1
        out[i] = count
