"""Frames, rotations and distances (Kim 2022, Sections 2, 3 and 5.2).

Inertial frame: NED, x north, y east, z down (z is depth). Yaw ψ turns from
north toward east (clockwise seen from above, so a positive yaw offset is a
right turn). Pitch θ is nose-up positive, so the heading of (ψ, θ) is
h = (cψ·cθ, sψ·cθ, −sθ).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

BODY_FORWARD = np.array([1.0, 0.0, 0.0])  # u in Eq. (12)


def rot_yaw(psi: float) -> FloatArray:
    """r(ψ), Eq. (1): rotation about z by ψ."""
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_pitch(theta: float) -> FloatArray:
    """r(θ), Eq. (2): rotation about y by θ, nose-up positive in NED."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_yaw_pitch(psi: float, theta: float) -> FloatArray:
    """r(ψ, θ) = r(ψ)·r(θ), Eq. (3): body frame into the inertial frame."""
    return rot_yaw(psi) @ rot_pitch(theta)


def heading(psi: float, theta: float) -> FloatArray:
    """Unit heading h(ψ, θ), Eq. (13)."""
    cp, sp, ct, st = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta)
    return np.array([cp * ct, sp * ct, -st])


def yaw_pitch(v: ArrayLike) -> tuple[float, float]:
    """(ψ, θ) of a non-zero vector, Eqs. (14)–(16); ψ in (−π, π], θ in [−π/2, π/2]."""
    h = np.asarray(v, dtype=float)
    theta = float(np.arctan2(-h[2], np.hypot(h[0], h[1])))
    psi = float(np.arctan2(h[1], h[0]))
    return psi, theta


def angle_between(v1: ArrayLike, v2: ArrayLike) -> float:
    """A(v1, v2) = acos(v1·v2 / (‖v1‖‖v2‖)); 0 if either is zero.

    Computed as atan2(‖v1 × v2‖, v1·v2), the same angle without acos's loss of
    precision near 0 and π.
    """
    a = np.asarray(v1, dtype=float)
    b = np.asarray(v2, dtype=float)
    if vector_norm(a) == 0.0 or vector_norm(b) == 0.0:
        return 0.0
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    cross = np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])  # np.cross's
    return float(np.arctan2(vector_norm(cross), np.dot(a, b)))


def vector_norm(x: ArrayLike) -> float:
    """``np.linalg.norm`` of a vector (as float64): the same root of the same dot product,
    without its checks."""
    x = np.asarray(x, dtype=float)
    return math.sqrt(x.dot(x))


def segment_point_distance(a: ArrayLike, b: ArrayLike, points: ArrayLike) -> FloatArray:
    """Distance from each point to the segment L(a, b).

    a : (3,) or (m, 3) float, b : same shape as a, points : (n, 3) float.
    Returns (n,) for a single segment, (m, n) for m segments.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    p = np.asarray(points, dtype=float)
    single = a.ndim == 1
    a2, b2 = np.atleast_2d(a), np.atleast_2d(b)
    d = b2 - a2  # (m, 3)
    ap = p[None, :, :] - a2[:, None, :]  # (m, n, 3)
    dd = np.einsum("mk,mk->m", d, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.einsum("mnk,mk->mn", ap, d) / dd[:, None]
    s = np.where(dd[:, None] > 0.0, np.clip(s, 0.0, 1.0), 0.0)
    closest = a2[:, None, :] + s[..., None] * d[:, None, :]
    dist = np.linalg.norm(p[None, :, :] - closest, axis=-1)
    return dist[0] if single else dist


def unique_rows(rows: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(rows, axis=0, return_index=True, return_inverse=True, return_counts=True)``
    without the slow sort of rows as opaque records: the same rows in the same
    lexicographic order, the first index of each, each row's group and the counts.

    Integer rows whose span fits 62 bits are packed into one key; others are lexsorted.
    Returns (first (k,), inverse (n,), counts (k,)); ``rows[first]`` are the unique rows.
    """
    a = np.asarray(rows)
    if a.ndim != 2:
        raise ValueError(f"unique_rows needs a 2-D array, got shape {a.shape}")
    n = len(a)
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    order = None
    if a.dtype.kind in "iu":
        low = a.min(axis=0)
        span = (a.max(axis=0) - low).astype(np.int64) + 1
        if float(np.prod(span.astype(float))) < 2.0**62:
            key = np.zeros(n, dtype=np.int64)
            for j in range(a.shape[1]):
                key = key * span[j] + (a[:, j] - low[j]).astype(np.int64)
            order = np.argsort(key, kind="stable")
            sorted_key = key[order]
            new = np.r_[True, sorted_key[1:] != sorted_key[:-1]]
    if order is None:
        order = np.lexsort(a.T[::-1])
        s = a[order]
        new = np.r_[True, np.any(s[1:] != s[:-1], axis=1)]
    starts = np.flatnonzero(new)
    group_sorted = np.cumsum(new) - 1
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = group_sorted
    counts = np.diff(np.r_[starts, n])
    return order[starts], inverse, counts
