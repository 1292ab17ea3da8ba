"""``method = "vo"``: the classic velocity obstacle (Fiorini & Shiller 1998) in 3D.

Each sensed point p, moving at its perceived velocity v_O (constant, as the classic VO
assumes) with radius r, forbids every velocity v whose relative ray
{q + t·(v − v_O) : t >= 0} passes within r of p — an infinite time horizon (the cone
VO = v_O + {u : the ray along u meets the ball B(p − q, r)}).

The command is chosen among the same dynamically feasible candidates the paper's
method searches (the goal command of Section 6 and the candidates of Algorithms 1 and
2, all within the speed window and the turn limit): the one closest, in velocity, to
the goal command among those outside every VO. When every candidate is inside some VO
(a wall across the whole field of view, or a point already within r), the one inside
the fewest VOs, ties broken by closeness to the goal command (branch ``vo-fallback``).

The infinite horizon is the classic VO's known weakness, kept on purpose: any static
surface whose extension the ray would eventually meet is forbidden, however far, so
the method can find no admissible velocity facing a wall or a narrow window.

The counts follow ``[controller] implementation``: a numba loop with ``compiled`` (the
default), numpy with ``reference`` or ``fast``; the same counts either way.
"""

from __future__ import annotations

import numpy as np

from evade3d.baselines.common import feasible_candidates, goal_seeking, lemma_count
from evade3d.control.situation import Decision, Situation
from evade3d.geometry import FloatArray

_CHUNK_ELEMENTS = 2_000_000  # candidates × points per numpy batch


def ray_clearance_sq(relative_points: FloatArray, directions: FloatArray) -> FloatArray:
    """Squared distance from each point to each ray {t·u, t >= 0}.

    relative_points : (n, 3), p − q. directions : (m, n, 3), the relative velocities
    v_m − v_O,n (need not be unit; a zero one is the point itself, t = 0). Returns (m, n).
    """
    p = relative_points[None, :, :]
    pd = (p * directions).sum(axis=-1)
    dd = (directions * directions).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(dd > 0.0, np.maximum(pd / dd, 0.0), 0.0)
    pp = (relative_points * relative_points).sum(axis=-1)[None, :]
    return np.maximum(pp - 2.0 * s * pd + s * s * dd, 0.0)


def vo_counts(
    position: FloatArray,
    candidates: FloatArray,
    points: FloatArray,
    point_velocities: FloatArray,
    radii: FloatArray,
    compiled: bool = False,
) -> np.ndarray:
    """(m,) int: for each candidate velocity, the number of points whose VO contains it.
    ``compiled``: the same counts from a numba loop (``_kernels.vo_counts``), without the
    (candidates × points) arrays: with the dense sonar's ~10,000 points a step took
    0.3-0.6 s in numpy."""
    m, n = len(candidates), len(points)
    if n == 0:
        return np.zeros(m, dtype=np.int64)
    rel = points - position
    r2 = radii * radii
    out = np.empty(m, dtype=np.int64)
    if compiled:
        from evade3d.baselines import _kernels  # numba: imported on first use only

        c, v = (np.ascontiguousarray(a, dtype=float) for a in (candidates, point_velocities))
        _kernels.vo_counts(c, rel, v, r2, out)  # rel, r2: new arrays, contiguous
        return out
    step = max(1, _CHUNK_ELEMENTS // n)
    for lo in range(0, m, step):
        u = candidates[lo : lo + step, None, :] - point_velocities[None, :, :]
        out[lo : lo + step] = (ray_clearance_sq(rel, u) <= r2).sum(axis=1)
    return out


def decide(s: Situation) -> Decision:
    goal_cmd, goal_branch = goal_seeking(s)
    cands = feasible_candidates(s)  # row 0 is the goal command
    compiled = s.config.implementation == "compiled"
    counts = vo_counts(
        s.position, cands, s.points, s.point_velocities, s.point_radii, compiled=compiled
    )
    distance = np.linalg.norm(cands - goal_cmd, axis=1)
    free = np.flatnonzero(counts == 0)
    if len(free):
        i = int(free[np.argmin(distance[free])])  # argmin keeps the first of equals
        branch = goal_branch if i == 0 else "vo"
    else:
        i = int(np.lexsort((distance, counts))[0])  # fewest VOs, then closest to the goal
        branch = "vo-fallback"
    cmd = cands[i]
    return Decision(cmd, branch, lemma_count(s, cmd), len(cands), {"vo_count": int(counts[i])})
