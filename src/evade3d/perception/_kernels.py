"""Compiled kernels of ``segmentation`` (numba; imported on first use).

``same_surface`` is ``segmentation.oblique_pairs``' test of one pair of neighbouring
beams (the β rule and the gap), pair by pair; ``components`` labels the connected
components of an edge list by union–find, numbered by first appearance (what
``scipy.sparse.csgraph.connected_components`` and a renumbering give).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, fastmath=False)


@_jit
def same_surface(u, points, ranges, i, j, bound, beta_min, max_gap, keep):
    """keep[k] = the chord ‖u_i − u_j‖ < ``bound``, β ≥ ``beta_min`` and the gap
    ‖p_i − p_j‖ ≤ ``max_gap``, for the pair (i[k], j[k]); no trigonometry per pair."""
    cos_min, sin_min = math.cos(beta_min), math.sin(beta_min)
    for k in range(i.shape[0]):
        a, b = i[k], j[k]
        d0 = u[a, 0] - u[b, 0]
        d1 = u[a, 1] - u[b, 1]
        d2 = u[a, 2] - u[b, 2]
        chord = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        g0 = points[a, 0] - points[b, 0]
        g1 = points[a, 1] - points[b, 1]
        g2 = points[a, 2] - points[b, 2]
        gap = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        if chord >= bound or gap > max_gap:
            keep[k] = False
            continue
        # ψ = 2·asin(chord / 2): sin ψ = chord·√(1 − chord²/4), cos ψ = 1 − chord²/2; and
        # β = atan2(y, x) ∈ [0, π] (y ≥ 0) is ≥ β_min iff sin(β − β_min) ≥ 0
        half = min(chord / 2.0, 1.0)
        sin_psi = 2.0 * half * math.sqrt(1.0 - half * half)
        cos_psi = 1.0 - 2.0 * half * half
        far, near = max(ranges[a], ranges[b]), min(ranges[a], ranges[b])
        y, x = near * sin_psi, far - near * cos_psi
        keep[k] = y * cos_min - x * sin_min >= 0.0 and (y > 0.0 or x < 0.0)  # atan2(0, 0) = 0


@_jit
def _root(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]  # path halving
        a = parent[a]
    return a


@_jit
def components(n, i, j):
    """(n,) int64 labels 0..k−1 of the connected components of the graph with edges
    (i[e], j[e]) on n nodes, numbered by their first node; and k."""
    parent = np.arange(n)
    for e in range(i.shape[0]):
        a, b = _root(parent, i[e]), _root(parent, j[e])
        if a != b:
            if a < b:
                parent[b] = a
            else:
                parent[a] = b
    labels = np.full(n, -1, dtype=np.int64)
    out = np.empty(n, dtype=np.int64)
    k = 0
    for p in range(n):
        r = _root(parent, p)
        if labels[r] < 0:
            labels[r] = k
            k += 1
        out[p] = labels[r]
    return out, k
