"""Compiled kernels of ``segmentation``, ``tracking``, ``registration`` and ``kalman``
(numba; imported, and all compiled or loaded from the cache, on first use).

Segmentation: ``same_surface`` is ``segmentation.oblique_pairs``' test of one pair of
neighbouring beams (the β rule and the gap), pair by pair; ``beam_cells`` the beam of each
point (``segmentation.BeamGrid``); ``beam_pairs`` is ``segmentation.grid_neighbours``
(``grid_pairs`` walks its padded grid); ``beam_clusters`` a small ping's whole
clustering in one call; ``joined_pairs`` is ``cKDTree.query_pairs`` and the
clustering distance's test by brute force for a small ping; ``components`` labels the
connected components of an edge list by union–find, numbered by first appearance (what
``scipy.sparse.csgraph.connected_components`` and a renumbering give), ``graph_components``
those of the dense clouds' k-NN graph (``segmentation._dense_clusters``), whose voxels
``coarsest_cells`` finds (``key_groups`` groups int64 keys by hashing); ``in_view`` is the
field-of-view test of ``tracked.FieldOfView``, ``deep_in_view`` the same by a margin;
``outline_steps`` the outline of ``outline.outline_directions`` (``hull_outline`` its
convex hull).

Tracking: ``nearest`` is a brute-force k-nearest-neighbour query, ``grid_nearest`` the
same on a uniform grid (also the dense clusters' k-NN, with cKDTree's upper bound),
``nearest_one`` either for k = 1 as ``tracking.nearest`` picks; ``association_costs``
the association's cost matrices (``tracking.Tracker._costs``), ``shared_normals`` the
normals a fit gives earlier clouds (``tracking.Tracker._share_normals``), ``moved_clouds``
the remembered clouds moved on (``tracked``), ``joining_radius`` a cloud's neighbourhoods,
``cluster_reach`` the clusters' joining distances (``tracking.Tracker._costs``);
``planar_normals`` the neighbourhood scatters of ``tracking.local_normals`` and their
eigen-decompositions (``eigh3``, Jacobi rotations), ``local_normals`` both at once;
``row_norms`` and ``unit_rows`` are ``registration``'s norms and unit directions.

Registration: ``plane_scatter`` and ``huber_weights`` are the sums of one IRLS step of a
moving plane, ``plane_irls`` the loop, ``moving_plane`` all of
``registration._moving_plane`` (with ``residual_scale``); ``median`` is
``registration.median``; ``ransac_inliers`` scores the four-point hypotheses of
``registration._ransac_plane``, ``ransac_plane`` draws them too (``four_point_samples``,
``repeated_rows``; from a numpy Generator or, ``stream_integers``, from an array of its
words), ``moving_faces`` is the search of ``registration._planes``;
``ball_system`` the residuals and normal equations of ``registration._moving_ball``,
``ball_gauss_newton`` its Gauss–Newton loop; ``distinct_xy`` is
``registration._distinct_xy`` (``pairwise_sum`` numpy's order of ``np.sum``);
``centred_window`` is ``registration._window``.

Velocity filter: ``velocity_update`` is ``kalman.VelocityKF.update``'s arithmetic,
``std_along`` its ``std_along``.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import types
from numba.extending import overload

_jit = numba.njit(cache=True, nogil=True, fastmath=False)
CELLS_PER_POINT = 0.5  # grid_nearest's grid: cells per reference point
FAR_CELLS, FAR_ROWS = 2.0, 1024  # grid_nearest: a query this many cells outside a grid of
# at most that many points scans them all (about as fast as a k-d tree, measured)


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
def in_view(body, max_range, half_h, half_v):
    """``sonar.Sonar.in_field_of_view``'s test of body-frame points (n, 3), with its
    arithmetic: within ``max_range`` [m], |azimuth| ≤ ``half_h`` and |elevation| ≤
    ``half_v`` [rad]; (n,) bool. Each angle is first compared by its cosine
    (``_clearly``): only within 1e-9 of the bound's is its arctan2 taken."""
    cos_h, cos_v = math.cos(half_h), math.cos(half_v)
    out = np.empty(body.shape[0], dtype=np.bool_)
    for r in range(body.shape[0]):
        x, y, z = body[r, 0], body[r, 1], body[r, 2]
        horiz = np.hypot(x, y)
        reach = np.hypot(horiz, z)
        if not reach <= max_range:
            out[r] = False
            continue
        side = _clearly(x, horiz, cos_h)  # |azimuth| vs half_h
        if side == 0:
            side = 1 if abs(np.arctan2(y, x)) <= half_h else -1
        if side < 0:
            out[r] = False
            continue
        side = _clearly(horiz, reach, cos_v)  # |elevation| vs half_v
        if side == 0:
            side = 1 if abs(np.arctan2(-z, horiz)) <= half_v else -1
        out[r] = side > 0
    return out


@_jit
def deep_in_view(body, max_range, half_h, half_v, reach):
    """Which body-frame points (n, 3) are in view by at least ``reach`` (n,) m: their
    range ``reach`` short of ``max_range``, their azimuth and elevation ``reach`` / range
    inside the bounds [rad] (``outline``'s test of the view's border; not the sonar's
    exact arithmetic, which ``in_view`` keeps)."""
    out = np.empty(body.shape[0], dtype=np.bool_)
    for r in range(body.shape[0]):
        x, y, z = body[r, 0], body[r, 1], body[r, 2]
        horiz = np.hypot(x, y)
        length = np.hypot(horiz, z)
        if not (length + reach[r] <= max_range and length > 0.0):
            out[r] = False
            continue
        margin = reach[r] / length
        out[r] = (
            abs(np.arctan2(y, x)) + margin <= half_h
            and abs(np.arctan2(-z, horiz)) + margin <= half_v
        )
    return out


@_jit
def _clearly(near, length, cos_bound):
    """+1 if the angle θ ∈ [0, π] with cos θ = ``near`` / ``length`` is below the bound
    whose cosine is ``cos_bound`` by more than 1e-9 in cosine (so by more than 1e-9 rad,
    beyond any rounding of arctan2, hypot and cos), −1 if above it so, else 0."""
    if near > length * (cos_bound + 1e-9):
        return 1
    if near < length * (cos_bound - 1e-9):
        return -1
    return 0


@_jit
def grid_pairs(at, first, grid, steps):
    """``segmentation.grid_neighbours``' walk: for each step s of ``steps`` and each beam
    ``first[p]`` at padded cell ``at[p]``, the point in the cell s on, else 2s on (after
    a missed beam), if any; (i, j) in that order (steps outer)."""
    n = at.shape[0]
    i = np.empty(n * steps.shape[0], dtype=np.int64)
    j = np.empty(n * steps.shape[0], dtype=np.int64)
    k = 0
    for step in steps:
        for p in range(n):
            other = grid[at[p] + step]
            if other < 0:
                other = grid[at[p] + 2 * step]
            if other >= 0:
                i[k], j[k] = first[p], other
                k += 1
    return i[:k], j[:k]


@_jit
def _joined(points, ranges, a, b, r2, factor, floor):
    """Points a, b within ``r2`` squared and within max(``factor``·(ρ_a + ρ_b) / 2,
    ``floor``): ``segmentation._joined_pairs``' test, summed as numpy sums it."""
    d0 = points[a, 0] - points[b, 0]
    d1 = points[a, 1] - points[b, 1]
    d2 = points[a, 2] - points[b, 2]
    s = d0 * d0 + d1 * d1 + d2 * d2
    return s <= r2 and math.sqrt(s) <= max(factor * ((ranges[a] + ranges[b]) / 2.0), floor)


@_jit
def joined_pairs(points, ranges, radius, factor, floor):
    """(i, j), i < j in lexicographic order: the pairs of ``points`` (n, 3) within
    ``radius`` (``cKDTree.query_pairs``, its squared distances against radius²) and
    within their clustering distance (``_joined``)."""
    n, r2 = points.shape[0], radius * radius
    count = 0
    for a in range(n):
        for b in range(a + 1, n):
            count += _joined(points, ranges, a, b, r2, factor, floor)
    i = np.empty(count, dtype=np.int64)
    j = np.empty(count, dtype=np.int64)
    k = 0
    for a in range(n):
        for b in range(a + 1, n):
            if _joined(points, ranges, a, b, r2, factor, floor):
                i[k], j[k] = a, b
                k += 1
    return i, j


@_jit
def beam_pairs(cell, rows, cols):
    """``segmentation.grid_neighbours``: the beam ``cell`` (n,) of each point on the
    ``rows`` × ``cols`` grid, padded by two beams on every side (no bounds checks); a
    beam's first point stands for it; the pairs of ``grid_pairs``' walk, (i, j), i < j."""
    n = cell.shape[0]
    width = cols + 4
    grid = np.full((rows + 4) * width, -1, dtype=np.int64)
    at = (cell // cols + 2) * width + cell % cols + 2
    first = np.empty(n, dtype=np.int64)
    owned = 0
    for p in range(n):
        if grid[at[p]] < 0:
            grid[at[p]] = p
            first[owned] = p
            owned += 1
    first = first[:owned]
    steps = np.array([1, width - 1, width, width + 1])  # right, and the three below
    i, j = grid_pairs(at[first], first, grid, steps)
    return np.minimum(i, j), np.maximum(i, j)


@_jit
def beam_clusters(points, sensor, cell, rows, cols, bound, beta_min, max_gap, factor, floor):
    """``segmentation.euclidean_clusters`` of a ping with its beam grid in one call: the
    ranges, the oblique pairs of neighbouring beams (``beam_pairs``, ``same_surface``),
    the pairs within their clustering distance (``joined_pairs``, radius at the largest
    range) and their components; the same pairs, so the same labels (the components do
    not depend on the pairs' order)."""
    n = points.shape[0]
    rel = points - sensor
    ranges = row_norms(rel)
    u = rel / np.maximum(ranges, 1e-9).reshape(n, 1)
    oi, oj = beam_pairs(cell, rows, cols)
    keep = np.empty(oi.shape[0], dtype=np.bool_)
    same_surface(u, points, ranges, oi, oj, bound, beta_min, max_gap, keep)
    ji, jj = joined_pairs(points, ranges, max(factor * ranges.max(), floor), factor, floor)
    i = np.concatenate((ji, oi[keep]))
    j = np.concatenate((jj, oj[keep]))
    return components(n, i, j)


@_jit
def beam_cells(body, hfov, vfov, rows, cols):
    """``segmentation.BeamGrid.of_points``' beam of each body-frame point (n, 3), with its
    arithmetic: (n,) int64 row·cols + col, clipped to the grid of ``rows`` × ``cols``
    beams over ``hfov`` × ``vfov`` rad."""
    cell = np.empty(body.shape[0], dtype=np.int64)
    for r in range(body.shape[0]):
        x, y, z = body[r, 0], body[r, 1], body[r, 2]
        azimuth = np.arctan2(y, x)
        elevation = np.arctan2(-z, np.hypot(x, y))
        col = int(np.floor((azimuth / hfov + 0.5) * cols))
        row = int(np.floor((elevation / vfov + 0.5) * rows))
        cell[r] = min(max(row, 0), rows - 1) * cols + min(max(col, 0), cols - 1)
    return cell


@_jit
def row_norms(v):
    """``registration.row_norms``: the norm of each row of ``v`` (n, k), its squares
    summed in order as numpy sums them."""
    out = np.empty(v.shape[0])
    for r in range(v.shape[0]):
        s = 0.0
        for c in range(v.shape[1]):
            s += v[r, c] * v[r, c]
        out[r] = math.sqrt(s)
    return out


@_jit
def unit_rows(v):
    """``registration.unit_rows``: each row of ``v`` (n, 3) over its norm, at least 1e-9
    (the norm as numpy sums it)."""
    out = np.empty_like(v)
    for r in range(v.shape[0]):
        norm = max(math.sqrt(v[r, 0] * v[r, 0] + v[r, 1] * v[r, 1] + v[r, 2] * v[r, 2]), 1e-9)
        for c in range(3):
            out[r, c] = v[r, c] / norm
    return out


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


@_jit
def graph_components(d, j, rho, factor, floor, slack, oi, oj):
    """``segmentation._dense_clusters``' graph and its ``components``: representative r
    joined to each other one j[r, c] found (d finite) within max(``factor``·(ρ_r +
    ρ_j) / 2, ``floor``) + ``slack``, and the oblique pairs (oi, oj); (labels, count)."""
    m, k = d.shape
    n = 0
    for r in range(m):
        for c in range(k):
            n += _graph_edge(d, j, rho, factor, floor, slack, r, c)
    i = np.empty(n + oi.shape[0], dtype=np.int64)
    o = np.empty(n + oi.shape[0], dtype=np.int64)
    e = 0
    for r in range(m):
        for c in range(k):
            if _graph_edge(d, j, rho, factor, floor, slack, r, c):
                i[e], o[e] = r, j[r, c]
                e += 1
    i[n:], o[n:] = oi, oj
    return components(m, i, o)


@_jit
def _graph_edge(d, j, rho, factor, floor, slack, r, c):
    """``graph_components``' test of the c-th neighbour of r."""
    if not np.isfinite(d[r, c]) or j[r, c] == r:
        return False
    return d[r, c] <= max(factor * ((rho[r] + rho[j[r, c]]) / 2.0), floor) + slack


@_jit
def plane_scatter(p, tau, w, resid):
    """One IRLS step of ``registration._moving_plane``: the weighted line p ≈ τ·a + b, the
    residuals p − τ·a − b into ``resid`` (m, 3) and their weighted scatter (3, 3); a, b."""
    m = p.shape[0]  # sums in scalars (registers), each in the order of its loop over r
    sw = st = s0 = s1 = s2 = 0.0
    for r in range(m):
        sw += w[r]
        st += w[r] * tau[r]
        s0 += w[r] * p[r, 0]
        s1 += w[r] * p[r, 1]
        s2 += w[r] * p[r, 2]
    t_bar = st / sw
    p_bar = np.array([s0, s1, s2]) / sw
    b0, b1, b2 = p_bar[0], p_bar[1], p_bar[2]
    n0 = n1 = n2 = den = 0.0
    for r in range(m):
        wd = w[r] * (tau[r] - t_bar)
        den += wd * (tau[r] - t_bar)
        n0 += wd * (p[r, 0] - b0)
        n1 += wd * (p[r, 1] - b1)
        n2 += wd * (p[r, 2] - b2)
    a = np.array([n0, n1, n2]) / max(den, 1e-300)
    b = p_bar - a * t_bar
    a0, a1, a2, b0, b1, b2 = a[0], a[1], a[2], b[0], b[1], b[2]
    c00 = c01 = c02 = c11 = c12 = c22 = 0.0
    for r in range(m):
        e0 = p[r, 0] - tau[r] * a0 - b0
        e1 = p[r, 1] - tau[r] * a1 - b1
        e2 = p[r, 2] - tau[r] * a2 - b2
        resid[r, 0], resid[r, 1], resid[r, 2] = e0, e1, e2
        c00 += w[r] * e0 * e0
        c01 += w[r] * e0 * e1
        c02 += w[r] * e0 * e2
        c11 += w[r] * e1 * e1
        c12 += w[r] * e1 * e2
        c22 += w[r] * e2 * e2
    scatter = np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]])
    return a, b, scatter


@_jit
def huber_weights(e, noise, huber_k, mad_to_sigma, w):
    """``registration._huber`` of |e| into ``w``, in place; the largest change of a weight."""
    delta = huber_k * max(mad_to_sigma * np.median(e), noise)
    change = 0.0
    for r in range(e.shape[0]):
        new = delta / max(e[r], delta)
        change = max(change, abs(new - w[r]))
        w[r] = new
    return change


@_jit
def plane_irls(p, tau, noise, iterations, tolerance, huber_k, mad_to_sigma):
    """``registration._plane_irls``: up to ``iterations`` Huber-IRLS steps of the moving
    plane (``plane_scatter``, the eigen-decomposition of the scatter, ``huber_weights``),
    until no weight moves by ``tolerance``; (a, b, lam, vec, |e|, w)."""
    m = p.shape[0]
    w = np.ones(m)
    resid = np.empty((m, 3))
    e = np.empty(m)
    a, b = np.zeros(3), np.zeros(3)
    lam, vec = np.zeros(3), np.eye(3)
    for _ in range(iterations):
        a, b, scatter = plane_scatter(p, tau, w, resid)
        lam, vec = np.linalg.eigh(scatter)
        for r in range(m):
            e[r] = abs(resid[r, 0] * vec[0, 0] + resid[r, 1] * vec[1, 0] + resid[r, 2] * vec[2, 0])
        if huber_weights(e, noise, huber_k, mad_to_sigma, w) < tolerance:
            break  # the next iteration would repeat this one
    return a, b, lam, vec, e, w


@_jit
def median(e):
    """``registration.median`` of a 1-D array: numba's ``np.median`` (its middle order
    statistic, or the two middle ones' sum over 2)."""
    return float(np.median(e))


@_jit
def residual_scale(e, noise, mad_to_sigma, p90_to_sigma):
    """``registration._scale`` of |e| (m,): max(MAD σ, p90 / 1.645, noise)."""
    if e.shape[0] == 0:
        return math.inf
    s = np.sort(e)
    h = (s.shape[0] - 1) * 0.9
    lo = int(math.floor(h))
    hi = min(lo + 1, s.shape[0] - 1)
    p90 = s[lo] + (h - lo) * (s[hi] - s[lo])
    return max(max(mad_to_sigma * np.median(s), p90 / p90_to_sigma), noise)


@_jit
def moving_plane(
    p, tau, noise, speed, min_pings, limits, iterations, tolerance, huber_k, mad_to_sigma
):
    """``registration._moving_plane`` in one call: (ok, n, u, d, scale, var_u, pings);
    ``limits`` = (MIN_PLANE_POINTS, MIN_CLOUDS, PLANAR_RATIO, max condition, P90_TO_SIGMA)."""
    min_points, min_clouds, planar_ratio, max_condition, p90_to_sigma = limits
    n = np.zeros(3)
    t = np.sort(tau)
    pings, full, run = 0, 0, 0
    for r in range(t.shape[0]):
        run = run + 1 if r and t[r] == t[r - 1] else 1
        pings += run == 1
        full += run == min_points  # pings of at least min_points points
    fail = (False, n, 0.0, 0.0, 0.0, 0.0, pings)
    if p.shape[0] < min_points or (pings < min_clouds and full < min_pings):
        return fail
    a, b, lam, vec, e, w = plane_irls(p, tau, noise, iterations, tolerance, huber_k, mad_to_sigma)
    n[:] = vec[:, 0]
    if lam[0] > planar_ratio**2 * lam[1]:
        return fail
    H = np.zeros((4, 4))
    J = np.empty(4)
    for r in range(p.shape[0]):
        J[0] = p[r, 0] * vec[0, 1] + p[r, 1] * vec[1, 1] + p[r, 2] * vec[2, 1]
        J[1] = p[r, 0] * vec[0, 2] + p[r, 1] * vec[1, 2] + p[r, 2] * vec[2, 2]
        J[2], J[3] = -tau[r], -1.0
        for c in range(4):
            for k in range(4):
                H[c, k] += w[r] * J[c] * J[k]
    mu = np.abs(np.linalg.eigvalsh(H))
    if not mu.min() > 0.0 or mu.max() / mu.min() > max_condition:
        return fail
    scale = residual_scale(e, noise, mad_to_sigma, p90_to_sigma)
    cov = scale**2 * np.linalg.inv(H)
    var_u = cov[2, 2] + (cov[0, 0] + cov[1, 1]) * speed**2
    return True, n, a @ n, b @ n, scale, var_u, pings


@_jit
def ball_system(q, tau, x, noise, huber_k, mad_to_sigma):
    """``registration._moving_ball``'s residual e = ‖q − c − v·τ‖ − R (k = q.shape[1]
    dimensions, x = (c, v, R)) and its Huber-weighted normal equations: e, H = JᵀWJ,
    g = JᵀWe."""
    m, k = q.shape
    n = 2 * k + 1
    e = np.empty(m)
    J = np.empty((m, n))
    for r in range(m):
        s = 0.0
        for c in range(k):
            d = q[r, c] - x[c] - x[k + c] * tau[r]
            J[r, c] = d  # the offset, for now
            s += d * d
        rho = max(math.sqrt(s), 1e-9)
        for c in range(k):
            u = J[r, c] / rho
            J[r, c] = -u
            J[r, k + c] = -u * tau[r]
        J[r, 2 * k] = -1.0
        e[r] = rho - x[2 * k]
    w = np.empty(m)
    huber_weights(np.abs(e), noise, huber_k, mad_to_sigma, w)
    H = np.zeros((n, n))
    g = np.zeros(n)
    for r in range(m):
        for c in range(n):
            wj = w[r] * J[r, c]
            g[c] += wj * e[r]
            for d in range(c, n):
                H[c, d] += wj * J[r, d]
    for c in range(n):
        for d in range(c):
            H[c, d] = H[d, c]
    return e, H, g


# Laplace expansion of a 4 × 4 determinant along rows 0–1: columns (a, b) of a top 2 × 2
# minor, the complementary columns (c, d) of its bottom one, and the sign.
_LAPLACE = np.array(
    [
        [0, 1, 2, 3, 1],
        [0, 2, 1, 3, -1],
        [0, 3, 1, 2, 1],
        [1, 2, 0, 3, 1],
        [1, 3, 0, 2, -1],
        [2, 3, 0, 1, 1],
    ]
)


@_jit
def _minor4(m, skip):
    """Determinant of the (4, 5) matrix ``m`` without its column ``skip``."""
    det = 0.0
    for t in range(6):
        a, b, c, d = _LAPLACE[t, 0], _LAPLACE[t, 1], _LAPLACE[t, 2], _LAPLACE[t, 3]
        a, b, c, d = a + (a >= skip), b + (b >= skip), c + (c >= skip), d + (d >= skip)
        top = m[0, a] * m[1, b] - m[0, b] * m[1, a]
        det += _LAPLACE[t, 4] * top * (m[2, c] * m[3, d] - m[2, d] * m[3, c])
    return det


@_jit
def _sum_squares(a):
    """``np.sum(a * a)`` (its order: C order from 0), without the temporary array."""
    s = 0.0
    for v in a.flat:
        s += v * v
    return s


@_jit
def _count_within(cols, x, bound, inlier):
    """Rows r with |Σ_c cols[c, r]·x[c]| ≤ ``bound`` into ``inlier``; how many."""
    count = 0
    for r in range(cols.shape[1]):
        inlier[r] = _within(cols, r, x[0], x[1], x[2], x[3], x[4], bound)
        count += inlier[r]
    return count


@_jit
def _within(cols, r, x0, x1, x2, x3, x4, bound):
    e = cols[0, r] * x0 + cols[1, r] * x1 + cols[2, r] * x2
    e += cols[3, r] * x3 + cols[4, r] * x4
    return abs(e) <= bound


@_jit
def _how_many_within(cols, x, bound):
    """``_count_within``'s count alone (no rows stored)."""
    x0, x1, x2, x3, x4 = x[0], x[1], x[2], x[3], x[4]
    count = 0
    for r in range(cols.shape[1]):
        count += _within(cols, r, x0, x1, x2, x3, x4, bound)
    return count


@_jit
def repeated_rows(picks):
    """Indices of the rows of ``picks`` (S, k) that hold some value twice."""
    again = np.zeros(picks.shape[0], dtype=np.bool_)
    for s in range(picks.shape[0]):
        for a in range(picks.shape[1]):
            for b in range(a):
                again[s] |= picks[s, a] == picks[s, b]
    return np.flatnonzero(again)


def _integers(source, m, rows):
    """(rows, 4) ``integers(0, m)`` from a numpy Generator or a ``stream`` (words, at)."""


@overload(_integers)
def _integers_of(source, m, rows):
    if isinstance(source, types.NumPyRandomGeneratorType):
        return lambda source, m, rows: source.integers(0, m, (rows, 4))
    return lambda source, m, rows: stream_integers(source[0], source[1], m, 4 * rows).reshape(
        (rows, 4)
    )


def _exhausted(source):
    """Whether a ``stream``'s words ran out (a Generator's never do)."""


@overload(_exhausted)
def _exhausted_of(source):
    if isinstance(source, types.NumPyRandomGeneratorType):
        return lambda source: False
    return lambda source: source[1][0] < 0


@_jit
def stream_integers(words, at, m, count):
    """``Generator.integers(0, m, count)`` (int64, 0 < m < 2**32) of the Generator whose
    next 32-bit outputs are ``words[at[0]:]``: numpy's bounded Lemire rejection on them
    (``buffered_bounded_lemire_uint32``); at[0] moved past the words used, −1 (and the
    values 0) if they ran out."""
    out = np.zeros(count, dtype=np.int64)
    if m == 1:
        return out  # numpy draws nothing for a range of one value
    excl = np.uint64(m)
    low = np.uint64(0xFFFFFFFF)
    threshold = (low - np.uint64(m - 1)) % excl
    k, end = at[0], words.shape[0]
    for i in range(count):
        if k >= end:
            at[0] = -1
            return out
        prod = np.uint64(words[k]) * excl
        k += 1
        while (prod & low) < threshold:  # implies < m: numpy's first test
            if k >= end:
                at[0] = -1
                return out
            prod = np.uint64(words[k]) * excl
            k += 1
        out[i] = np.int64(prod >> np.uint64(32))
    at[0] = k
    return out


@_jit
def four_point_samples(m, rng, samples):
    """``registration._four_point_samples``: the same draws from the numpy Generator
    ``rng`` (numba's ``integers`` is numpy's stream) or from a ``stream`` (words, at) of
    its words (``stream_integers``); stops at once if the stream runs out."""
    picks = _integers(rng, m, samples)
    again = repeated_rows(picks)
    while again.shape[0] and not _exhausted(rng):
        redraw = _integers(rng, m, again.shape[0])
        for r in range(again.shape[0]):
            picks[again[r]] = redraw[r]
        again = repeated_rows(picks)
    return picks


@_jit
def ransac_plane(p, tau, rng, samples, bound):
    """``registration._ransac_plane``'s draws and scoring: indices of the points within
    ``bound`` of the best of ``samples`` four-point moving planes (``ransac_inliers``)."""
    picks = four_point_samples(p.shape[0], rng, samples)
    return np.flatnonzero(ransac_inliers(p, tau, picks, bound))


@_jit
def ransac_inliers(p, tau, picks, bound):
    """(m,) bool: the points of ``p`` (m, 3), ``tau`` (m,) within ``bound`` of the moving
    plane through the points ``picks`` (S, 4) that has the most such points (the first of
    equals); all False if none has rank 4. A hypothesis is the null vector x of its four
    rows of A = [p, −τ, −1] (their signed 4 × 4 minors) over ‖x[:3]‖, a unit normal;
    rank 4 unless ‖x‖ ≤ 1e-9·‖rows‖_F⁴ (implied by the numpy path's s₄ ≤ 1e-9·s₁, as
    ‖x‖ = s₁s₂s₃s₄) or ‖x[:3]‖ ≤ 1e-6·‖x‖."""
    m = p.shape[0]
    cols = np.empty((5, m))  # Aᵀ: the sums below run along the rows of A
    cols[:3] = p.T
    cols[3] = -tau
    cols[4] = -1.0
    rows = np.empty((4, 5))
    x = np.empty(5)
    best = np.zeros(5)
    best_count = -1
    inlier = np.zeros(m, dtype=np.bool_)
    for s in range(picks.shape[0]):
        for r in range(4):
            rows[r] = cols[:, picks[s, r]]
        frob = _sum_squares(rows)
        for j in range(5):
            x[j] = (1.0 - 2.0 * (j % 2)) * _minor4(rows, j)
        size = math.sqrt(_sum_squares(x))
        normal = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        if size <= 1e-9 * frob * frob or normal <= 1e-6 * size:
            continue
        x /= normal
        count = _how_many_within(cols, x, bound)
        if count > best_count:
            best_count = count
            best[:] = x
    if best_count < 0:
        inlier[:] = False
    else:
        _count_within(cols, best, bound, inlier)
    return inlier


@_jit
def velocity_update(v, P, z, H, variances, prior_var, gate, restart, angle_var, near_prior):
    """``kalman.VelocityKF.update`` of v (3,), P (3, 3) by z along the rows of H (r, 3):
    (outlier, fused, v, P); an outlier is fused only if ``restart`` (from the prior)."""
    y = H @ (z - v)
    M = P + np.outer(v, v)
    tangential = np.trace(M) - np.diag(H @ M @ H.T)
    R = np.diag(variances)
    R_angle = np.diag(variances + angle_var * tangential)
    S = H @ P @ H.T + R
    outlier = y @ np.linalg.solve(S, y) > gate
    if outlier and not restart:
        return True, False, v, P
    if outlier:
        P = prior_var * np.eye(3)
        S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    N = _unobserved(P, H, R_angle, prior_var, near_prior)
    K = K - N @ (N.T @ K)
    IKH = np.eye(3) - K @ H
    return outlier, True, v + K @ y, IKH @ P @ IKH.T + K @ R @ K.T


@_jit
def std_along(d, P):
    """``kalman.VelocityKF.std_along``: √max(dᵀ P d, 0) for each row d of ``d`` (n, 3),
    summed as ``np.einsum("ni,ij,nj->n")`` sums it for a C-ordered P."""
    out = np.empty(d.shape[0])
    for r in range(d.shape[0]):
        s = 0.0
        for i in range(3):
            for j in range(3):
                s += d[r, i] * P[i, j] * d[r, j]
        out[r] = math.sqrt(max(s, 0.0))
    return out


@_jit
def _unobserved(P, H, R, prior_var, near_prior):
    """``kalman.VelocityKF._unobserved``: (3, m) directions left at the prior."""
    lam, vec = np.linalg.eigh(P)
    U = np.ascontiguousarray(vec[:, lam >= near_prior * prior_var])
    if not U.shape[1]:
        return U
    A = H @ U
    mu, w = np.linalg.eigh(A.T @ np.linalg.solve(R, A))
    return U @ np.ascontiguousarray(w[:, mu * prior_var < 1.0])


@_jit
def eigh3(a):
    """Eigen-decomposition of a symmetric 3 × 3 matrix by cyclic Jacobi rotations (what
    ``np.linalg.eigh`` gives, to rounding and the sign of each vector): ascending
    eigenvalues (3,) and unit eigenvectors as the columns of a (3, 3)."""
    a = a.copy()
    vec = np.eye(3)
    _jacobi3(a, vec)
    lam = np.array([a[0, 0], a[1, 1], a[2, 2]])
    order = np.argsort(lam)
    return lam[order], np.ascontiguousarray(vec[:, order])


@_jit
def _jacobi3(a, vec):
    """``eigh3``'s rotations in place: ``a`` to its eigenvalues on its diagonal, ``vec``
    (the identity) to their eigenvectors, its columns."""
    for _ in range(32):
        off = a[0, 1] ** 2 + a[0, 2] ** 2 + a[1, 2] ** 2
        if off <= 1e-34 * (a[0, 0] ** 2 + a[1, 1] ** 2 + a[2, 2] ** 2):
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            if a[p, q] == 0.0:
                continue
            theta = (a[q, q] - a[p, p]) / (2.0 * a[p, q])
            t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
            c = 1.0 / math.sqrt(t * t + 1.0)
            s = t * c
            for m in (a, vec):  # columns p, q of a and vec: times the rotation
                for k in range(3):
                    mp, mq = m[k, p], m[k, q]
                    m[k, p], m[k, q] = c * mp - s * mq, s * mp + c * mq
            for k in range(3):  # rows p, q of a: the rotation's transpose times them
                ap, aq = a[p, k], a[q, k]
                a[p, k], a[q, k] = c * ap - s * aq, s * ap + c * aq
            a[p, q] = a[q, p] = 0.0


@_jit
def _below(a, b):
    """numba's float order of ``np.argsort``: a < b, NaN last."""
    return not np.isnan(a) and (np.isnan(b) or a < b)


@_jit
def _order3(x0, x1, x2):
    """``np.argsort`` of three values as numba sorts so few (insertion, stable)."""
    values, order = (x0, x1, x2), [0, 1, 2]
    for i in range(1, 3):
        j = i
        while j > 0 and _below(values[i], values[order[j - 1]]):
            order[j] = order[j - 1]
            j -= 1
        order[j] = i
    return order[0], order[1], order[2]


@_jit
def planar_normals(cloud, neighbours, rows, normals, planar_ratio, linear_ratio):
    """``tracking.local_normals``' step: for each i, the least-variance axis of the points
    ``cloud[neighbours[i]]`` into ``normals[rows[i]]`` if they spread as a patch of surface
    (λ_min ≤ ``planar_ratio`` · λ_mid and λ_mid ≥ ``linear_ratio`` · λ_max): ``eigh3``'s
    arithmetic, in scalars and two work matrices (no array made per point)."""
    k = neighbours.shape[1]
    a, vec = np.empty((3, 3)), np.empty((3, 3))
    for i in range(neighbours.shape[0]):
        m0 = m1 = m2 = 0.0
        for n in range(k):
            j = neighbours[i, n]
            m0, m1, m2 = m0 + cloud[j, 0], m1 + cloud[j, 1], m2 + cloud[j, 2]
        m0, m1, m2 = m0 / k, m1 / k, m2 / k
        s00 = s01 = s02 = s11 = s12 = s22 = 0.0
        for n in range(k):
            j = neighbours[i, n]
            d0, d1, d2 = cloud[j, 0] - m0, cloud[j, 1] - m1, cloud[j, 2] - m2
            s00, s01, s02 = s00 + d0 * d0, s01 + d0 * d1, s02 + d0 * d2
            s11, s12, s22 = s11 + d1 * d1, s12 + d1 * d2, s22 + d2 * d2
        a[0, 0], a[0, 1], a[0, 2] = s00, s01, s02
        a[1, 0], a[1, 1], a[1, 2] = s01, s11, s12
        a[2, 0], a[2, 1], a[2, 2] = s02, s12, s22
        vec[:] = 0.0
        vec[0, 0] = vec[1, 1] = vec[2, 2] = 1.0
        _jacobi3(a, vec)
        o0, o1, o2 = _order3(a[0, 0], a[1, 1], a[2, 2])
        lam0, lam1, lam2 = a[o0, o0], a[o1, o1], a[o2, o2]
        if lam0 <= planar_ratio * lam1 and lam1 >= linear_ratio * lam2:
            normals[rows[i], 0] = vec[0, o0]
            normals[rows[i], 1] = vec[1, o0]
            normals[rows[i], 2] = vec[2, o0]


@_jit
def local_normals(cloud, points, sensor, radius, k, planar_ratio, linear_ratio):
    """``tracking.local_normals``' steps by brute force: the view directions from
    ``sensor`` (``unit_rows``), the ``k`` nearest points of ``cloud`` to each of
    ``points`` (``nearest``), and where all are within ``radius`` (n,)
    ``planar_normals`` in their place; (n, 3)."""
    normals = unit_rows(points - sensor)
    d, j = nearest(cloud, points, k)
    rows = np.flatnonzero(d[:, k - 1] <= radius)
    planar_normals(cloud, j[rows], rows, normals, planar_ratio, linear_ratio)
    return normals


@_jit
def nearest(ref, query, k):
    """The ``k`` nearest rows of ``ref`` (m, 3) to each row of ``query`` (n, 3) by brute
    force: distances (n, k) ascending, as ``scipy.spatial.cKDTree`` sums them, and their
    indices (n, k), the lower first among equal distances; m and inf where m < k."""
    n, m = query.shape[0], ref.shape[0]
    dist = np.full((n, k), np.inf)
    idx = np.full((n, k), m, dtype=np.int64)
    for i in range(n):
        for r in range(m):
            a = query[i, 0] - ref[r, 0]
            b = query[i, 1] - ref[r, 1]
            c = query[i, 2] - ref[r, 2]
            s = a * a + b * b + c * c
            if s < dist[i, k - 1]:  # insert it among the k nearest so far
                t = k - 1
                while t > 0 and dist[i, t - 1] > s:
                    dist[i, t], idx[i, t] = dist[i, t - 1], idx[i, t - 1]
                    t -= 1
                dist[i, t], idx[i, t] = s, r
        for t in range(k):
            dist[i, t] = math.sqrt(dist[i, t])
    return dist, idx


@_jit
def nearest_one(ref, query, grid_pairs):
    """``tracking.nearest`` with k = 1: (n,) distances and indices of the row of ``ref``
    nearest to each of ``query``, by brute force (``nearest``) up to ``grid_pairs``
    query × reference pairs, else on the grid (``grid_nearest``)."""
    if ref.shape[0] * query.shape[0] > grid_pairs:
        d, j = grid_nearest(ref, query, 1, np.inf)
    else:
        d, j = nearest(ref, query, 1)
    return d[:, 0], j[:, 0]


@_jit
def shared_normals(newest, points, ages, velocity, radius, normals, fitted, grid_pairs):
    """``tracking.Tracker._share_normals``' step: each earlier point of ``points`` moved
    on by ``velocity`` × its age; where its nearest newest point (``nearest_one``) is
    within its ``radius``, that point's ``fitted`` normal into ``normals``, in place."""
    moved = np.empty_like(points)
    for r in range(points.shape[0]):
        for a in range(3):
            moved[r, a] = points[r, a] + velocity[a] * ages[r]
    d, j = nearest_one(newest, moved, grid_pairs)
    for r in range(points.shape[0]):
        if d[r] <= radius[r]:
            normals[r] = fitted[j[r]]


@_jit
def moved_clouds(points, velocity, age, counts):
    """``tracked.TrackedPerception._memory``'s clouds moved on: cloud c's ``counts[c]``
    rows of ``points`` plus ``velocity[c]`` × ``age[c]`` (``tracking.Track.now``); and
    each point's age."""
    moved, ages = np.empty_like(points), np.empty(points.shape[0])
    r = 0
    for c in range(counts.shape[0]):
        for _ in range(counts[c]):
            for a in range(3):
                moved[r, a] = points[r, a] + velocity[c, a] * age[c]
            ages[r] = age[c]
            r += 1
    return moved, ages


@_jit
def joining_radius(ranges, kept, factor, floor, least):
    """``tracking.Tracker._cloud``'s neighbourhood radius of the points ``kept``: their
    clustering distance max(``factor``·ρ, ``floor``) (``segmentation.cluster_distance``),
    at least ``least``."""
    out = np.empty(kept.shape[0])
    for i in range(kept.shape[0]):
        out[i] = max(max(factor * ranges[kept[i]], floor), least)
    return out


@_jit
def cluster_reach(ranges, members, sizes, factor, floor):
    """``tracking.Tracker._costs``' joining distance of each cluster: max(``factor``·m,
    ``floor``) (``segmentation.cluster_distance``), m the median (``np.median``) of the
    ``ranges`` of its points, cluster c the next ``sizes[c]`` indices of ``members``."""
    out = np.empty(sizes.shape[0])
    end = 0
    for c in range(sizes.shape[0]):
        rows = members[end : end + sizes[c]]
        end += sizes[c]
        out[c] = max(factor * np.median(ranges[rows]), floor)
    return out


@_jit
def _smaller(a, b):
    """Python's ``min(a, b)`` of two floats: b only if b < a."""
    return b if b < a else a


@_jit
def _surface_offsets(normals, q, moved, near, touch):
    """|n_j·(q − moved_j)| of each touching row of ``q`` and its nearest j = ``near``,
    the three products summed in order (as ``np.sum(axis=1)`` sums them)."""
    off = np.empty(np.count_nonzero(touch))
    k = 0
    for r in range(q.shape[0]):
        if touch[r]:
            j = near[r]
            a0 = normals[j, 0] * (q[r, 0] - moved[j, 0])
            a1 = normals[j, 1] * (q[r, 1] - moved[j, 1])
            a2 = normals[j, 2] * (q[r, 2] - moved[j, 2])
            off[k] = abs(a0 + a1 + a2)
            k += 1
    return off


@_jit
def association_costs(every, ends, moved, track_ends, normals, reach, sigma, overlap, limits):
    """``tracking.Tracker._costs``' loop over tracks and clusters: (cost, gate, same),
    each (clusters, tracks). Cluster r's points are ``every[ends[r − 1]:ends[r]]``, track
    c's newest ones, moved on to now, ``moved[track_ends[c − 1]:track_ends[c]]`` with
    their ``normals``; ``overlap`` = (in_now (tracks' points,) bool, now_ok (tracks,),
    in_then (tracks, clusters' points) bool, then_ok (tracks,)); ``limits`` =
    (OBLIQUE_MAX, MIN_OVERLAP, GATE_SIGMAS, GRID_PAIRS)."""
    in_now, now_ok, in_then, then_ok = overlap
    oblique_max, min_overlap, gate_sigmas, grid_pairs = limits
    m, n = ends.shape[0], track_ends.shape[0]
    cost, same = np.full((m, n), np.inf), np.full((m, n), np.inf)
    gate = np.zeros((m, n))
    for c in range(n):
        t0, t1 = track_ends[c - 1] if c else 0, track_ends[c]
        mv, seen_now = moved[t0:t1], in_now[t0:t1]
        ahead_all, near_all = nearest_one(mv, every, grid_pairs)  # cluster -> track
        now_enough = now_ok[c] and np.count_nonzero(seen_now) >= min_overlap
        for r in range(m):
            r0, r1 = ends[r - 1] if r else 0, ends[r]
            q, ahead = every[r0:r1], ahead_all[r0:r1]
            s = np.median(ahead)
            contact = np.inf
            if reach[r] <= oblique_max:  # a resolved cluster
                back = nearest_one(q, mv, grid_pairs)[0]  # track -> cluster
                s = _smaller(s, np.median(back))
                if now_enough:
                    s = _smaller(s, np.median(back[seen_now]))
                then = in_then[c, r0:r1]
                if then_ok[c] and np.count_nonzero(then) >= min_overlap:
                    s = _smaller(s, np.median(ahead[then]))
                touch = ahead <= oblique_max  # where the two patches meet
                if np.count_nonzero(touch) >= min_overlap:
                    off = np.median(_surface_offsets(normals[t0:t1], q, mv, near_all[r0:r1], touch))
                    if off <= reach[r]:  # on the track's surface
                        contact = off
            same[r, c] = s
            cost[r, c] = _smaller(s, contact)
            gate[r, c] = reach[r] + gate_sigmas * sigma[c]
    return cost, gate, same


@_jit
def key_groups(key, most):
    """Group of each of (n,) int64 ``key`` by hashing, groups in order of first
    appearance: (count, ids (n,), first row of each group); count ``most`` + 1 as soon
    as more than ``most`` keys differ (ids then incomplete)."""
    n = key.shape[0]
    size = 2
    while size < 2 * min(n, most + 1):
        size *= 2
    slot_group = np.full(size, -1, dtype=np.int64)
    firsts = np.empty(min(n, most + 1), dtype=np.int64)
    ids = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):
        s = key[i]
        s = (s ^ (s >> 29) ^ (s * 1000003)) & (size - 1)
        while True:
            g = slot_group[s]
            if g < 0:
                if count == most:
                    return count + 1, ids, firsts
                slot_group[s] = count
                firsts[count] = i
                ids[i] = count
                count += 1
                break
            if key[firsts[g]] == key[i]:
                ids[i] = g
                break
            s = (s + 1) & (size - 1)
    return count, ids, firsts[:count]


@_jit
def coarsest_cells(points, voxel, most):
    """``segmentation.coarsest_voxels``' loop: the cells ⌊(p − min) / voxel⌋ halved (and
    ``voxel`` doubled) until at most ``most`` differ; (voxel, their keys, ``key_groups``
    of them)."""
    n = points.shape[0]
    lo = np.empty(3)
    for a in range(3):
        lo[a] = points[:, a].min()
    cell = np.empty((n, 3), dtype=np.int64)
    for i in range(n):
        for a in range(3):
            cell[i, a] = int(math.floor((points[i, a] - lo[a]) / voxel))
    key = np.empty(n, dtype=np.int64)
    while True:
        span = np.zeros(3, dtype=np.int64)
        for i in range(n):
            for a in range(3):
                span[a] = max(span[a], cell[i, a] + 1)
        for i in range(n):
            key[i] = (cell[i, 0] * span[1] + cell[i, 1]) * span[2] + cell[i, 2]
        count, ids, firsts = key_groups(key, most)
        if count <= most:
            return voxel, key, count, ids, firsts
        for i in range(n):
            for a in range(3):
                cell[i, a] >>= 1
        voxel *= 2.0


@_jit
def _grid_cells(ref, cells):
    """A uniform grid over ``ref`` (m, 3) of about ``cells`` cells: (lower corner, side,
    cells per axis, each cell's first slot in ``order``, ref rows in cell order)."""
    m = ref.shape[0]
    lo, hi = ref[0].copy(), ref[0].copy()
    for r in range(m):
        for a in range(3):
            lo[a] = min(lo[a], ref[r, a])
            hi[a] = max(hi[a], ref[r, a])
    ext = hi - lo
    floor = max(ext.max(), 1e-9) / cells  # a flat axis spans one cell
    side = (max(ext[0], floor) * max(ext[1], floor) * max(ext[2], floor) / cells) ** (1 / 3)
    dims = np.empty(3, dtype=np.int64)
    while True:
        for a in range(3):
            dims[a] = int(ext[a] / side) + 1
        if dims[0] * dims[1] * dims[2] <= 4 * cells:
            break
        side *= 1.25
    cell = np.empty(m, dtype=np.int64)
    start = np.zeros(dims[0] * dims[1] * dims[2] + 1, dtype=np.int64)
    for r in range(m):
        c = 0
        for a in range(3):
            c = c * dims[a] + min(int((ref[r, a] - lo[a]) / side), dims[a] - 1)
        cell[r] = c
        start[c + 1] += 1
    for c in range(start.shape[0] - 1):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for r in range(m):
        order[fill[cell[r]]] = r
        fill[cell[r]] += 1
    return lo, side, dims, start, order


@_jit
def grid_nearest(ref, query, k, upper):
    """``cKDTree(ref).query(query, k, distance_upper_bound=upper)`` on a uniform grid:
    distances (n, k) ascending, squared and summed as cKDTree does, neighbours at or past
    ``upper`` left out (inf, index m); indices the lower first among equal distances (as
    ``nearest``). Each query visits the grid's cells in shells of growing Chebyshev
    radius s around its own (clamped into the grid) and stops once the cells outside the
    shell, in the slabs of the grid beside it, cannot hold a nearer point."""
    n, m = query.shape[0], ref.shape[0]
    dist = np.full((n, k), np.inf)
    idx = np.full((n, k), m, dtype=np.int64)
    if m == 0:
        return dist, idx
    lo, side, dims, start, order = _grid_cells(ref, max(int(m * CELLS_PER_POINT), 1))
    ub2 = upper * upper
    # cells were found by rounded divisions: a point may sit this far outside its own
    margin = 1e-6 * side + 1e-12 * (np.abs(lo).max() + dims.max() * side)
    bd, bi = np.empty(k), np.empty(k, dtype=np.int64)  # this query's nearest so far
    top = lo + dims * side
    outside = np.empty(3)
    for i in range(n):
        q = query[i]
        q0, q1, q2 = q[0], q[1], q[2]
        for a in range(3):  # how far q lies outside the grid along each axis
            outside[a] = max(lo[a] - q[a], q[a] - top[a], 0.0)
        o0, o1, o2 = outside[0] ** 2, outside[1] ** 2, outside[2] ** 2
        others = (o1 + o2, o0 + o2, o0 + o1)
        h0 = min(max(int(math.floor((q0 - lo[0]) / side)), 0), dims[0] - 1)
        h1 = min(max(int(math.floor((q1 - lo[1]) / side)), 0), dims[1] - 1)
        h2 = min(max(int(math.floor((q2 - lo[2]) / side)), 0), dims[2] - 1)
        bd[:] = np.inf
        bi[:] = m
        worst = ub2  # squared: what a point must beat to get in
        s = 0
        far = m <= FAR_ROWS and o0 + o1 + o2 > (FAR_CELLS * side) ** 2  # scan every row
        while True:
            x0, x1 = max(h0 - s, 0), min(h0 + s, dims[0] - 1)
            y0, y1 = max(h1 - s, 0), min(h1 + s, dims[1] - 1)
            z0, z1 = max(h2 - s, 0), min(h2 + s, dims[2] - 1)
            for x in range(x0, x1 + 1):
                for y in range(y0, y1 + 1):
                    row = (x * dims[1] + y) * dims[2]
                    inner = abs(x - h0) < s and abs(y - h1) < s
                    step = z1 - z0 if inner and z1 - z0 > 0 else 1  # inner: z faces only
                    for z in range(z0, z1 + 1, step):
                        if inner and abs(z - h2) < s:
                            continue
                        slots = (0, m) if far else (start[row + z], start[row + z + 1])
                        for t in range(slots[0], slots[1]):
                            r = t if far else order[t]
                            a, b, c = q0 - ref[r, 0], q1 - ref[r, 1], q2 - ref[r, 2]
                            d = a * a + b * b + c * c
                            if d > worst or (d == worst and (d == ub2 or r >= bi[k - 1])):
                                continue
                            u = k - 1  # insert: ascending (distance, index)
                            while u > 0 and (bd[u - 1] > d or (bd[u - 1] == d and bi[u - 1] > r)):
                                bd[u], bi[u] = bd[u - 1], bi[u - 1]
                                u -= 1
                            bd[u], bi[u] = d, r
                            worst = min(bd[k - 1], ub2)
            # the unvisited cells lie in up to six slabs of the grid beside the shell:
            # q's distance to the nearest slab bounds theirs from below
            gap2 = np.inf
            for a, lo_cell, hi_cell in ((0, x0, x1), (1, y0, y1), (2, z0, z1)):
                rest = others[a]  # the other axes: how far outside the grid q is
                if lo_cell > 0:
                    d = max(lo[a] - q[a], q[a] - (lo[a] + lo_cell * side), 0.0)
                    gap2 = min(gap2, rest + d * d)
                if hi_cell < dims[a] - 1:
                    d = max(q[a] - top[a], lo[a] + (hi_cell + 1) * side - q[a], 0.0)
                    gap2 = min(gap2, rest + d * d)
            if far or gap2 == np.inf:
                break  # every row seen, or the shell covers the grid
            gap = max(math.sqrt(gap2) - margin, 0.0)
            if gap * gap > worst or gap * gap >= ub2:
                break
            s += 1
        for u in range(k):
            dist[i, u], idx[i, u] = math.sqrt(bd[u]), bi[u]
    return dist, idx


@_jit
def centred_window(pts, times, sizes):
    """``registration._window``: the points ``pts`` (n, 3) less their mean (each column
    summed from 0 in row order, as numpy sums along axis 0, over n) and each point's
    time ``times[c] − times[−1]``, ``sizes[c]`` points per cloud c; (p, τ)."""
    n = pts.shape[0]
    tau = np.empty(n)
    k = 0
    for c in range(sizes.shape[0]):
        t = times[c] - times[-1]
        for _ in range(sizes[c]):
            tau[k] = t
            k += 1
    s0 = s1 = s2 = 0.0
    for r in range(n):
        s0 += pts[r, 0]
        s1 += pts[r, 1]
        s2 += pts[r, 2]
    c0, c1, c2 = s0 / n, s1 / n, s2 / n
    p = np.empty((n, 3))
    for r in range(n):
        p[r, 0], p[r, 1], p[r, 2] = pts[r, 0] - c0, pts[r, 1] - c1, pts[r, 2] - c2
    return p, tau


@_jit
def pairwise_sum(a):
    """``np.sum`` of a 1-D float64 array in numpy's order: halves (the first a multiple
    of 8) summed apart down to blocks of at most 128, each in eight running sums (numpy's
    ``pairwise_sum``), from 0. Without recursion (numba's cache cannot load it): the
    halves on a stack, their sums on another."""
    lo, size = np.zeros(64, dtype=np.int64), np.zeros(64, dtype=np.int64)
    state = np.zeros(64, dtype=np.int64)  # 0: go left, 1: go right, 2: add the two
    sums = np.empty(64)
    size[0] = a.shape[0]
    top, done = 0, 0
    while top >= 0:
        n = size[top]
        if n <= 128:
            sums[done] = _block_sum(a, lo[top], n)
            done += 1
            top -= 1
            continue
        half = n // 2 - (n // 2) % 8
        if state[top] == 2:
            sums[done - 2] += sums[done - 1]
            done -= 1
            top -= 1
            continue
        state[top] += 1
        first = lo[top] if state[top] == 1 else lo[top] + half
        top += 1
        lo[top], size[top], state[top] = first, half if state[top - 1] == 1 else n - half, 0
    return sums[0]


@_jit
def _block_sum(a, lo, n):
    """numpy's ``pairwise_sum`` of n <= 128 values from ``lo``."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r = a[lo : lo + 8].copy()
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += a[lo + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for k in range(lo + i, lo + n):
        res += a[k]
    return res


@_jit
def distinct_xy(p, tau, cell, enough):
    """``registration._distinct_xy`` by brute force: per ping from the newest, Σ 1 / (the
    points of its ping within ``cell`` horizontally, itself too: cKDTree's
    ``query_ball_point`` test, squared distances against cell²), summed as numpy sums;
    stopping once ``enough``."""
    times = np.unique(tau)
    c2 = cell * cell
    count = 0.0
    for t in times[::-1]:
        rows = np.flatnonzero(tau == t)
        share = np.empty(rows.shape[0])
        for a in range(rows.shape[0]):
            x, y = p[rows[a], 0], p[rows[a], 1]
            near = 0
            for b in range(rows.shape[0]):
                dx, dy = p[rows[b], 0] - x, p[rows[b], 1] - y
                near += dx * dx + dy * dy <= c2
            share[a] = 1.0 / near
        count += pairwise_sum(share)
        if count >= enough:
            break
    return count


@_jit
def _within_plane(p, tau, n, u, d, bound):
    """(m,) bool: |n·p − u·τ − d| ≤ ``bound`` (``registration._MovingPlane.distance``)."""
    near = np.empty(p.shape[0], dtype=np.bool_)
    for r in range(p.shape[0]):
        e = p[r, 0] * n[0] + p[r, 1] * n[1] + p[r, 2] * n[2] - u * tau[r] - d
        near[r] = abs(e) <= bound
    return near


@_jit
def nearest_face(p, tau, normal, offset, count):
    """Each point's distance to its nearest of the first ``count`` moving planes
    (``_MovingPlane.distance``; n (faces, 3), offset (faces, 2): u, d) and that plane's index
    (the first of equals, as ``np.argmin``)."""
    m = p.shape[0]
    dist, which = np.empty(m), np.zeros(m, dtype=np.int64)
    for r in range(m):
        best = np.inf
        for f in range(count):
            n = normal[f]
            e = p[r, 0] * n[0] + p[r, 1] * n[1] + p[r, 2] * n[2]
            e = abs(e - offset[f, 0] * tau[r] - offset[f, 1])
            if e < best:
                best, which[r] = e, f
        dist[r] = best
    return dist, which


@_jit
def moving_faces(p, tau, rng, bound, faces, samples, plane_args):
    """``registration._planes``' search: up to ``faces`` moving planes one after the
    other, each from RANSAC (``ransac_plane``, drawn from ``rng``: a Generator or a
    ``stream``) on the points left, fitted (``moving_plane`` with ``plane_args``) and
    refitted on the points within ``bound`` of it; (count, and per face n (faces, 3),
    u, d, scale, var_u, pings; then each point's nearest face (``nearest_face``) and
    the ``residual_scale`` of their distances). Count −1 if the stream ran out."""
    noise, speed, min_pings, limits, iterations, tolerance, huber_k, mad_to_sigma = plane_args
    min_points = limits[0]
    normal, offset = np.zeros((faces, 3)), np.zeros((faces, 4))  # offset: u, d, scale, var_u
    pings = np.zeros(faces, dtype=np.int64)
    left = np.arange(p.shape[0])
    k = 0
    while k < faces and left.shape[0] >= min_points:
        p_left, tau_left = p[left], tau[left]
        idx = ransac_plane(p_left, tau_left, rng, samples, bound)
        if _exhausted(rng):
            k = -1
            break
        if idx.shape[0] < min_points:
            break
        fit = moving_plane(p_left[idx], tau_left[idx], *plane_args)
        if not fit[0]:
            break
        near = _within_plane(p_left, tau_left, fit[1], fit[2], fit[3], bound)
        refined = np.flatnonzero(near)
        if refined.shape[0] != idx.shape[0] or np.any(refined != idx):  # else the same fit
            again = moving_plane(p_left[near], tau_left[near], *plane_args)
            if again[0]:
                fit = again
            near = _within_plane(p_left, tau_left, fit[1], fit[2], fit[3], bound)
        normal[k] = fit[1]
        offset[k, 0], offset[k, 1], offset[k, 2], offset[k, 3] = fit[2], fit[3], fit[4], fit[5]
        pings[k] = fit[6]
        k += 1
        left = left[~near]
    dist, which = nearest_face(p, tau, normal, offset, max(k, 0))
    scale = residual_scale(dist, noise, mad_to_sigma, limits[4])
    return k, normal, offset, pings, which, scale


@_jit
def _condition(H):
    """``registration._condition``: |λ|max / |λ|min of a symmetric matrix, inf if singular."""
    mu = np.abs(np.linalg.eigvalsh(H))
    return mu.max() / mu.min() if mu.min() > 0.0 else np.inf


@_jit
def ball_gauss_newton(q, tau, x, noise, iterations, huber_k, mad_to_sigma, max_condition):
    """``registration._gauss_newton`` on ``ball_system`` from x: (ok, x, e, H) at its end,
    not ok if a Hessian's condition number exceeds ``max_condition``."""
    for _ in range(iterations):
        e, H, g = ball_system(q, tau, x, noise, huber_k, mad_to_sigma)
        if _condition(H) > max_condition:
            return False, x, e, H
        step = np.linalg.solve(H, g)
        x = x - step
        if math.sqrt(_sum_squares(step)) < 1e-6:
            break
    e, H, g = ball_system(q, tau, x, noise, huber_k, mad_to_sigma)
    return _condition(H) <= max_condition, x, e, H


@_jit
def hull_outline(flat):
    """``outline.outline_directions``' hull of (n, 2) points, n ≥ 3, by Andrew's monotone
    chain (collinear points are not vertices): each point's distance to the nearest
    edge's line, that edge's outward unit normal (n, 2), and the hull's area. All points
    on one line: the two sides of that segment, every point at distance 0."""
    n = flat.shape[0]
    order = np.argsort(flat[:, 1], kind="mergesort")
    order = order[np.argsort(flat[order, 0], kind="mergesort")]  # by x, then y
    hull = np.empty(2 * n, dtype=np.int64)
    m = 0
    for half in range(2):
        start = m
        for t in range(n):
            i = order[t] if half == 0 else order[n - 1 - t]
            while m >= start + 2:
                a, b = hull[m - 2], hull[m - 1]
                cross = (flat[b, 0] - flat[a, 0]) * (flat[i, 1] - flat[a, 1]) - (
                    flat[b, 1] - flat[a, 1]
                ) * (flat[i, 0] - flat[a, 0])
                if cross > 0.0:
                    break
                m -= 1
            hull[m] = i
            m += 1
        m -= 1  # the last point of each half is the first of the other
    vertices = hull[:m]
    k = vertices.shape[0]
    normals = np.zeros((max(k, 2), 2))
    offsets = np.zeros(max(k, 2))
    area = 0.0
    edges = 0
    for e in range(k):
        a, b = vertices[e], vertices[(e + 1) % k]
        dx, dy = flat[b, 0] - flat[a, 0], flat[b, 1] - flat[a, 1]
        length = math.sqrt(dx * dx + dy * dy)
        area += flat[a, 0] * flat[b, 1] - flat[b, 0] * flat[a, 1]
        if length == 0.0:
            continue
        normals[edges, 0], normals[edges, 1] = dy / length, -dx / length  # counter-clockwise
        offsets[edges] = normals[edges, 0] * flat[a, 0] + normals[edges, 1] * flat[a, 1]
        edges += 1
    distance = np.full(n, np.inf)
    outward = np.zeros((n, 2))
    for i in range(n):
        for e in range(edges):
            d = offsets[e] - (normals[e, 0] * flat[i, 0] + normals[e, 1] * flat[i, 1])
            if d < distance[i]:
                distance[i] = d
                outward[i, 0], outward[i, 1] = normals[e, 0], normals[e, 1]
        if distance[i] < 0.0:
            distance[i] = 0.0
    return distance, outward, 0.5 * abs(area)


@_jit
def outline_steps(points, sensor, ranges, ray_spacing, normals, fov_steps, thinned, min_tangent):
    """``outline.outline_directions`` before its field-of-view test, n ≥ 2 points: the
    unit outward directions along the surface (n, 3) (across the image plane where
    ``normals`` has no rows or the surface is nearly normal to it), which points are on
    the outline (n,), and the margin [m] by which each must be in view (n,)."""
    n = points.shape[0]
    directions = np.zeros((n, 3))
    on = np.zeros(n, dtype=np.bool_)
    reach = np.zeros(n)
    centre = np.zeros(3)
    for i in range(n):
        for c in range(3):
            centre[c] += points[i, c] / n
    view = centre - sensor
    length = math.sqrt(view[0] ** 2 + view[1] ** 2 + view[2] ** 2)
    if not length > 0.0:
        return directions, on, reach
    x, y, z = view[0] / length, view[1] / length, view[2] / length
    e1 = np.zeros(3)
    if abs(z) < 0.9:
        h = math.sqrt(x * x + y * y)
        e1[0], e1[1] = y / h, -x / h
    else:
        h = math.sqrt(y * y + z * z)
        e1[1], e1[2] = z / h, -y / h
    e2 = np.array([y * e1[2] - z * e1[1], z * e1[0] - x * e1[2], x * e1[1] - y * e1[0]])
    flat = np.empty((n, 2))
    for i in range(n):
        d0, d1, d2 = points[i, 0] - centre[0], points[i, 1] - centre[1], points[i, 2] - centre[2]
        flat[i, 0] = d0 * e1[0] + d1 * e1[1] + d2 * e1[2]
        flat[i, 1] = d0 * e2[0] + d1 * e2[1] + d2 * e2[2]
    if n == 2:
        sx, sy = flat[1, 0] - flat[0, 0], flat[1, 1] - flat[0, 1]
        step = math.sqrt(sx * sx + sy * sy)
        if not step > 0.0:
            return directions, on, reach
        distance = np.zeros(2)
        outward = np.array([[-sx / step, -sy / step], [sx / step, sy / step]])
        area = 0.0
    else:
        distance, outward, area = hull_outline(flat)
    mean_spacing = math.sqrt(area / n)
    has_normals = normals.shape[0] == n
    for i in range(n):
        beam = ray_spacing * ranges[i]
        spacing = max(beam, mean_spacing)
        if not distance[i] <= 0.5 * spacing:
            continue
        on[i] = True
        a = outward[i, 0] * e1 + outward[i, 1] * e2  # across the image plane
        d = a.copy()
        if has_normals:
            dot = a[0] * normals[i, 0] + a[1] * normals[i, 1] + a[2] * normals[i, 2]
            t = a - dot * normals[i]
            tl = math.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2)
            if tl > min_tangent:
                d = t / tl
        directions[i] = d
        reach[i] = fov_steps * spacing if thinned else beam
    return directions, on, reach


def _warm_up() -> None:
    """Compile (or load from the cache) every kernel for the argument types the perception
    passes, now: segmentation imports this module at the first ping, registration's fits
    follow pings later (a compile there would land in one timed step)."""
    p = np.zeros((4, 3))
    p[:, 0] = np.arange(4.0)
    tau, w, i = np.array([-1.0, -1.0, 0.0, 0.0]), np.ones(4), np.arange(3, dtype=np.int64)
    same_surface(p, p, np.ones(4), i, i + 1, 0.5, 0.1, 5.0, np.empty(3, dtype=np.bool_))
    components(4, i, i + 1)
    beam_clusters(p, p[0], np.arange(4), 2, 2, 0.5, 0.1, 5.0, 0.1, 1.0)
    graph_components(
        np.ones((4, 2)), np.zeros((4, 2), dtype=np.int64), np.ones(4), 0.5, 1.0, 0.1, i, i
    )
    grid_pairs(i, i, np.full(16, -1, dtype=np.int64), np.array([1, 4], dtype=np.int64))
    beam_pairs(np.arange(4), 2, 2)
    in_view(p, 2.0, 1.0, 1.0)
    deep_in_view(p, 2.0, 1.0, 1.0, np.ones(4))
    joined_pairs(p, np.ones(4), 1.5, 0.5, 1.0)
    beam_cells(p, 3.0, 3.0, 4, 4)
    unit_rows(p)
    row_norms(p)
    row_norms(np.ascontiguousarray(p[:, :2]))
    plane_scatter(p, tau, w, np.empty((4, 3)))
    plane_irls(p, tau, 0.05, 10, 1e-4, 1.345, 1.4826)
    huber_weights(np.ones(4), 0.05, 1.345, 1.4826, w)
    ball_system(p, tau, np.zeros(7), 0.05, 1.345, 1.4826)
    ball_system(np.ascontiguousarray(p[:, :2]), tau, np.zeros(5), 0.05, 1.345, 1.4826)
    for k in (3, 2):
        q = np.ascontiguousarray(p[:, :k]) + 1.0
        ball_gauss_newton(q, tau, np.ones(2 * k + 1), 0.05, 10, 1.345, 1.4826, 1e10)
    moving_plane(p, tau, 0.05, 3.0, 2, (6, 3, 0.1, 1e10, 1.645), 10, 1e-4, 1.345, 1.4826)
    residual_scale(np.ones(4), 0.05, 1.4826, 1.645)
    median(np.ones(4))
    H = np.array([[0.0, 1.0, 0.0]])
    nearest(p, p, 2)
    grid_nearest(p, p, 2, np.inf)
    key_groups(np.arange(4), 2)
    pairwise_sum(np.ones(300))
    centred_window(p, np.array([0.0, 1.0]), np.array([2, 2]))
    distinct_xy(p, tau, 0.5, 3.0)
    bools = np.ones(4, dtype=np.bool_)
    overlap = (bools, bools[:2], np.ones((2, 4), dtype=np.bool_), bools[:2])
    ends = np.array([2, 4], dtype=np.int64)
    association_costs(p, ends, p, ends, p, np.ones(2), np.ones(2), overlap, (5.0, 1, 3.0, 2))
    shared_normals(p, p, np.ones(4), np.ones(3), np.ones(4), p.copy(), p, 2)
    moved_clouds(p, np.ones((2, 3)), np.ones(2), np.array([1, 3]))
    joining_radius(np.ones(4), np.arange(4), 0.5, 1.0, 5.0)
    cluster_reach(np.ones(4), np.arange(4), np.array([1, 3]), 0.5, 1.0)
    coarsest_cells(p, 0.5, 2)
    planar_normals(p, np.array([[0, 1, 2]]), np.array([0]), np.zeros((4, 3)), 0.1, 0.05)
    local_normals(p, p, np.ones(3), np.ones(4), 2, 0.1, 0.05)
    velocity_update(np.zeros(3), np.eye(3), np.ones(3), H, np.ones(1), 9.0, 10.8, True, 1e-4, 0.5)
    std_along(p, np.eye(3))
    ransac_inliers(p, tau, np.array([[0, 1, 2, 3]], dtype=np.int64), 0.1)
    ransac_plane(p, tau, np.random.default_rng(0), 2, 0.1)
    plane_args = (0.05, 3.0, 2, (6, 3, 0.1, 1e10, 1.645), 10, 1e-4, 1.345, 1.4826)
    moving_faces(p, tau, np.random.default_rng(0), 0.2, 3, 2, plane_args)
    words, at = np.arange(64, dtype=np.uint32), np.zeros(1, dtype=np.int64)
    words.setflags(write=False)  # as registration._stream's
    moving_faces(p, tau, (words, at), 0.2, 3, 2, plane_args)
    nearest_face(p, tau, np.eye(3), np.zeros((3, 2)), 2)
    hull_outline(np.ascontiguousarray(p[:, :2]))
    for nrm in (p, np.empty((0, 3))):
        outline_steps(p, np.full(3, -5.0), np.ones(4), 0.1, nrm, 2.0, True, 0.1)
    cells = np.arange(4, dtype=np.int64)
    first = nearest_per_beam(cells, np.ones(4), 4)
    occluded(cells[:2], cells, np.ones(4), cells, cells[:1], first, 2, 2, 1)
    times = np.arange(2.0)
    outline_speeds(
        p, ends, p, bools, times, bools[:2], np.eye(3)[:, :2], 0.05, (3, 3.0, 10.8, True)
    )


@_jit
def nearest_per_beam(cells, ranges, size):
    """(size,) int64: per beam cell the index of its nearest point (the first of equals),
    −1 where none (``tracking.Tracker``'s occlusion test)."""
    first = np.full(size, -1, dtype=np.int64)
    for i in range(cells.shape[0]):
        c = cells[i]
        if first[c] < 0 or ranges[i] < ranges[first[c]]:
            first[c] = i
    return first


@_jit
def occluded(rows, cells, ranges, labels, own, first, n_rows, n_cols, reach):
    """(m,) bool: the ping's points ``rows`` that have, on a beam within ``reach`` beams
    of theirs on the ``n_rows`` × ``n_cols`` grid, a nearest point (``first``) nearer
    the sensor of a cluster not in ``own`` (labels)."""
    out = np.zeros(rows.shape[0], dtype=np.bool_)
    for a in range(rows.shape[0]):
        i = rows[a]
        row, col = cells[i] // n_cols, cells[i] % n_cols
        for r in range(max(row - reach, 0), min(row + reach + 1, n_rows)):
            for c in range(max(col - reach, 0), min(col + reach + 1, n_cols)):
                j = first[r * n_cols + c]
                if j >= 0 and ranges[j] < ranges[i] and not np.any(own == labels[j]):
                    out[a] = True
    return out


@_jit
def edge_positions(points, ends, outline, occluded, u, noise):
    """Per cloud c (rows ``ends[c-1]:ends[c]`` of ``points``, ``ends[-1]`` = 0 first) its
    extreme point along u (the first of equals): (m,) its height along u, (m,) its
    variance (its nearest neighbour's distance, at least ``noise``, squared) and (m,)
    bool whether it is the cloud's own edge facing u (on the outline facing u, not
    ``occluded``; clouds of fewer than 2 points: not) (``outline.outline_motion``)."""
    m = ends.shape[0]
    height, variance = np.zeros(m), np.zeros(m)
    edge = np.zeros(m, dtype=np.bool_)
    start = 0
    for c in range(m):
        stop = ends[c]
        if stop - start >= 2:
            best, top = start, -np.inf
            for i in range(start, stop):
                along = points[i, 0] * u[0] + points[i, 1] * u[1] + points[i, 2] * u[2]
                if along > top:
                    best, top = i, along
            facing = outline[best, 0] * u[0] + outline[best, 1] * u[1] + outline[best, 2] * u[2]
            if facing > 0.0 and not occluded[best]:
                gap = np.inf
                for i in range(start, stop):
                    if i != best:
                        d = 0.0
                        for j in range(3):
                            d += (points[i, j] - points[best, j]) ** 2
                        gap = min(gap, d)
                spread = max(np.sqrt(gap), noise)
                height[c], variance[c], edge[c] = top, spread * spread, True
        start = stop
    return height, variance, edge


@_jit
def edge_velocity(points, ends, outline, occluded, times, tested, u, noise, min_pings):
    """(velocity, variance, tested) along u of the clouds' edge facing u
    (``edge_positions``): the weighted least-squares slope of its heights on time over at
    least ``min_pings`` clouds, the variance scaled up by the residuals' reduced χ² where
    above 1; variance −1 with fewer clouds or no spread in time; ``tested``: each of those
    clouds had the occlusion test."""
    height, variance, edge = edge_positions(points, ends, outline, occluded, u, noise)
    if np.count_nonzero(edge) < min_pings:
        return 0.0, -1.0, False
    t, h, w = times[edge], height[edge], 1.0 / variance[edge]
    dt = t - (w @ t) / w.sum()
    dh = h - (w @ h) / w.sum()
    spread = w @ (dt * dt)
    if spread <= 0.0:
        return 0.0, -1.0, False
    v = (w @ (dt * dh)) / spread
    res = dh - v * dt
    chi2 = (w @ (res * res)) / (t.shape[0] - 2)
    return v, max(chi2, 1.0) / spread, bool(tested[edge].all())


@_jit
def outline_speeds(points, ends, outline, occluded, times, tested, free, noise, rules):
    """Per column u of ``free`` (3, k) the outline's velocity along u, its variance and
    whether it is kept (``outline.outline_motion``: both edges agreeing within
    ``agree_sigmas``, fused; one tested edge if ``single``; above ``gate`` χ²(1));
    ``rules`` = (min_pings, agree_sigmas, gate, single)."""
    min_pings, agree_sigmas, gate, single = rules
    k = free.shape[1]
    speeds, variances = np.zeros(k), np.zeros(k)
    kept = np.zeros(k, dtype=np.bool_)
    for j in range(k):
        u = np.ascontiguousarray(free[:, j])
        va, wa, ta = edge_velocity(
            points, ends, outline, occluded, times, tested, u, noise, min_pings
        )
        vb, wb, tb = edge_velocity(
            points, ends, outline, occluded, times, tested, -u, noise, min_pings
        )
        vb = -vb  # along u
        if wa > 0.0 and wb > 0.0:
            if (va - vb) ** 2 > agree_sigmas**2 * (wa + wb):
                continue
            var = 1.0 / (1.0 / wa + 1.0 / wb)
            v = var * (va / wa + vb / wb)
        elif wa > 0.0 and single and ta:
            v, var = va, wa
        elif wb > 0.0 and single and tb:
            v, var = vb, wb
        else:
            continue
        if v * v / var > gate:
            speeds[j], variances[j], kept[j] = v, var, True
    return speeds, variances, kept


_warm_up()
