"""The non-collision requirement: Lemma 1 per objectPoint and col() (Algorithm 4).

A candidate velocity v is safe for an objectPoint o_p moving at v_O when the
segment L(q, q + (v − v_O)·k_p·dt) does not meet the sphere S_r(o_p) (Eq. 11,
tested on the continuous segment, the stronger form of the sampled test).
"""

from __future__ import annotations

import numpy as np

from evade3d.geometry import FloatArray

_CHUNK_ELEMENTS = 2_000_000  # candidates × points evaluated per numpy batch


def segment_clearance_sq(relative_points: FloatArray, displacements: FloatArray) -> FloatArray:
    """Squared distance from each point p_i to each segment [0, d_mi].

    relative_points : (n, 3) float, o_p − q.
    displacements : (m, n, 3) or (m, 1, 3) float, (v_m − v_O,i)·k_p·dt.
    Returns (m, n).
    """
    p = relative_points[None, :, :]
    pd = (p * displacements).sum(axis=-1)
    dd = (displacements * displacements).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(dd > 0.0, np.clip(pd / dd, 0.0, 1.0), 0.0)
    pp = (relative_points * relative_points).sum(axis=-1)[None, :]
    return np.maximum(pp - 2.0 * s * pd + s * s * dd, 0.0)


def collision_counts(
    position: FloatArray,
    candidates: FloatArray,
    points: FloatArray,
    point_velocities: FloatArray,
    safety_radius: float,
    horizon: float,
    max_count: int,
) -> FloatArray:
    """col(V, objectSet) of Algorithm 4 for each candidate: the number of points whose
    Lemma 1 test fails, capped at max_count + 1 exactly as the loop's ``break`` does.

    position : (3,), candidates : (m, 3), points : (n, 3),
    point_velocities : (n, 3) or (3,) (one velocity for all points),
    horizon : k_p·dt in s. Returns (m,) int64.
    """
    m, n = len(candidates), len(points)
    if n == 0:
        return np.zeros(m, dtype=np.int64)
    rel = points - position
    vo = np.broadcast_to(np.asarray(point_velocities, dtype=float), (n, 3))
    uniform = np.ndim(point_velocities) == 1
    r2 = safety_radius * safety_radius
    counts = np.empty(m, dtype=np.int64)
    step = max(1, _CHUNK_ELEMENTS // n)
    for lo in range(0, m, step):
        c = candidates[lo : lo + step]
        if uniform:
            disp = ((c - vo[0]) * horizon)[:, None, :]
        else:
            disp = (c[:, None, :] - vo[None, :, :]) * horizon
        fails = segment_clearance_sq(rel, disp) <= r2
        counts[lo : lo + step] = fails.sum(axis=1)
    return np.minimum(counts, max_count + 1)


def is_safe(
    position: FloatArray,
    command: FloatArray,
    points: FloatArray,
    point_velocities: FloatArray,
    safety_radius: float,
    horizon: float,
) -> bool:
    """True when ``command`` meets the non-collision requirement for every point."""
    count = collision_counts(
        position,
        np.asarray(command, float)[None, :],
        points,
        point_velocities,
        safety_radius,
        horizon,
        max_count=0,
    )
    return bool(count[0] == 0)


class LemmaChecker:
    """The non-collision requirement for one step's points, for many candidates.

    The literal reference: every candidate against every point. Faster checkers
    subclass it and must decide the same (``tests/control/test_fast.py``).

    position : (3,); points : (n, 3); point_velocities : (n, 3); radii : (n,) the
    near-collision radius r per point (inflated where the velocity is uncertain);
    horizon : k_p·dt in s; max_count : maxColNum.
    """

    name = "reference"

    def __init__(
        self,
        position: FloatArray,
        points: FloatArray,
        point_velocities: FloatArray,
        radii: FloatArray,
        horizon: float,
        max_count: int,
    ) -> None:
        self.position = position
        self.points = points
        self.point_velocities = point_velocities
        self.radii = radii
        self.horizon = horizon
        self.max_count = max_count

    def counts(self, candidates: FloatArray) -> np.ndarray:
        """col() of Algorithm 4 for each candidate (capped at maxColNum + 1)."""
        m, n = len(candidates), len(self.points)
        if n == 0:
            return np.zeros(m, dtype=np.int64)
        rel = self.points - self.position
        r2 = self.radii * self.radii
        out = np.empty(m, dtype=np.int64)
        step = max(1, _CHUNK_ELEMENTS // n)
        for lo in range(0, m, step):
            c = candidates[lo : lo + step]
            disp = (c[:, None, :] - self.point_velocities[None, :, :]) * self.horizon
            out[lo : lo + step] = (segment_clearance_sq(rel, disp) <= r2).sum(axis=1)
        return np.minimum(out, self.max_count + 1)

    def safe_mask(self, candidates: FloatArray) -> np.ndarray:
        """(m,) bool: which candidates meet the requirement for every point."""
        return self.counts(candidates) == 0

    def first_safe(self, candidates: FloatArray) -> int | None:
        """Index of the first candidate that meets the requirement for every point."""
        hits = np.flatnonzero(self.counts(candidates) == 0)
        return int(hits[0]) if len(hits) else None
