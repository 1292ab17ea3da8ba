"""The compiled kernels of ``compiled.CompiledChecker`` (numba; imported on first use).

``fails`` is the reference's per-point test in the reference's order of operations;
``brute_counts`` tests the points in the given order, ``tree_counts`` walks a flattened
octree (``compiled.CompiledChecker._flat_tree``) depth first. Both stop a candidate at
``need`` failing points and write min(col(v), need) to ``out``. ``search`` runs the
cost search's loop (``cost_search.CostSearch``) on ``tree_counts`` and ``score``.
"""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, fastmath=False)
_inline = numba.njit(cache=True, nogil=True, fastmath=False, inline="always")


@_jit
def fails(p0, p1, p2, v0, v1, v2, c0, c1, c2, h, r2):
    """The reference's per-point test (``safety.segment_clearance_sq`` <= r²)."""
    d0 = (c0 - v0) * h
    d1 = (c1 - v1) * h
    d2 = (c2 - v2) * h
    pd = p0 * d0 + p1 * d1 + p2 * d2
    dd = d0 * d0 + d1 * d1 + d2 * d2
    s = 0.0
    if dd > 0.0:
        s = min(max(pd / dd, 0.0), 1.0)
    pp = p0 * p0 + p1 * p1 + p2 * p2
    clear = max(pp - 2.0 * s * pd + s * s * dd, 0.0)
    return clear <= r2


@_jit
def brute_counts(cands, rel, vo, r2, h, need, out):
    for i in range(cands.shape[0]):
        c0, c1, c2 = cands[i, 0], cands[i, 1], cands[i, 2]
        count = 0
        for j in range(rel.shape[0]):
            if fails(rel[j, 0], rel[j, 1], rel[j, 2], vo[j, 0], vo[j, 1], vo[j, 2],
                      c0, c1, c2, h, r2[j]):  # fmt: skip
                count += 1
                if count >= need:
                    break
        out[i] = count


@_jit
def tree_counts(
    cands, h, margin, top, centre, velocity, slack, r_min, r_max, size,
    child_first, child_count, leaf_start, leaf_count, rel, vo, r2, need, out,
):  # fmt: skip
    stack = np.empty(len(centre) + 1, dtype=np.int64)
    for i in range(cands.shape[0]):
        c0, c1, c2 = cands[i, 0], cands[i, 1], cands[i, 2]
        count = 0.0
        sp = 0
        for t in top:
            stack[sp] = t
            sp += 1
        while sp > 0 and count < need:
            sp -= 1
            k = stack[sp]
            d0 = (c0 - velocity[k, 0]) * h
            d1 = (c1 - velocity[k, 1]) * h
            d2 = (c2 - velocity[k, 2]) * h
            x0, x1, x2 = centre[k, 0], centre[k, 1], centre[k, 2]
            pd = x0 * d0 + x1 * d1 + x2 * d2
            dd = d0 * d0 + d1 * d1 + d2 * d2
            s = 0.0
            if dd > 0.0:
                s = min(max(pd / dd, 0.0), 1.0)
            dist = np.sqrt(max(x0 * x0 + x1 * x1 + x2 * x2 - 2.0 * s * pd + s * s * dd, 0.0))
            sl = slack[k] + margin
            if dist + sl <= r_min[k]:  # every point of the cell fails
                count += size[k]
            elif dist - sl <= r_max[k]:  # undecided: children, or the points
                if child_count[k] > 0:
                    for q in range(child_first[k], child_first[k] + child_count[k]):
                        stack[sp] = q
                        sp += 1
                else:
                    for j in range(leaf_start[k], leaf_start[k] + leaf_count[k]):
                        if fails(rel[j, 0], rel[j, 1], rel[j, 2], vo[j, 0], vo[j, 1],
                                  vo[j, 2], c0, c1, c2, h, r2[j]):  # fmt: skip
                            count += 1.0
                            if count >= need:
                                break
        out[i] = min(count, need)


@_inline
def _distance_at(pp, pw, ww, free, limit):
    """Distance of a point from the vehicle at the moment of closest approach within
    [0, limit] s: |p − τ·w| with τ = clamp(free, 0, limit), the squares expanded."""
    tau = min(max(free, 0.0), limit)
    return np.sqrt(max(pp - 2.0 * tau * pw + tau * tau * ww, 0.0))


@_jit
def conflict_times(
    position, cands, points, velocities, radii, horizon, escape_time, ttc, margin, intrusion
):
    """``cost_search.conflict_times`` per pair, without (m, n) arrays (same definitions).

    Points outside, candidates inside and no branches in the inner loop, so that it
    runs on SIMD lanes; each candidate's minima and maxima are still taken over the
    points in their order, so the result is the same to the last bit."""
    c0 = np.ascontiguousarray(cands[:, 0])
    c1 = np.ascontiguousarray(cands[:, 1])
    c2 = np.ascontiguousarray(cands[:, 2])
    ttc[:] = np.inf
    margin[:] = np.inf
    intrusion[:] = 0.0
    for j in range(points.shape[0]):
        p0 = points[j, 0] - position[0]
        p1 = points[j, 1] - position[1]
        p2 = points[j, 2] - position[2]
        v0, v1, v2 = velocities[j, 0], velocities[j, 1], velocities[j, 2]
        pp = p0 * p0 + p1 * p1 + p2 * p2
        r = radii[j]
        r2 = r * r
        outside = pp > r2
        for i in range(c0.shape[0]):
            w0 = c0[i] - v0
            w1 = c1[i] - v1
            w2 = c2[i] - v2
            pw = p0 * w0 + p1 * w1 + p2 * w2
            ww = w0 * w0 + w1 * w1 + w2 * w2
            free = pw / ww if ww > 0.0 else 0.0
            margin[i] = min(margin[i], _distance_at(pp, pw, ww, free, horizon) - r)
            intrusion[i] = max(intrusion[i], r - _distance_at(pp, pw, ww, free, escape_time))
            disc = pw * pw - ww * (pp - r2)
            enter = (pw - np.sqrt(max(disc, 0.0))) / ww if ww > 0.0 else np.inf
            hit = outside and disc >= 0.0 and pw > 0.0 and ww > 0.0 and enter <= horizon
            ttc[i] = min(ttc[i], enter) if hit else ttc[i]


@_jit
def cost_bound(weights, terms, skip, out):
    """J without the term ``skip``, per candidate, summed in J's order as numpy sums it."""
    out[:] = 0.0
    for k in range(len(weights)):  # term by term: each candidate's sum in J's order
        if k != skip:
            term = terms[k]
            for i in range(out.shape[0]):
                out[i] += weights[k] * term[i]


@_jit
def score(
    position, vel, rows, points, velocities, radii, horizon, escape_time, r_min, weights,
    terms, clearance_row, ttc, margin, intrusion, cost,
):  # fmt: skip
    """``CostSearch._score`` of the candidates ``rows`` with points: ``conflict_times``,
    then clearance and J as numpy computes them (the terms summed in J's order), in place."""
    cands = _rows_of(vel, rows)
    m = rows.shape[0]
    t = np.empty(m)
    d = np.empty(m)
    q = np.empty(m)
    conflict_times(position, cands, points, velocities, radii, horizon, escape_time, t, d, q)
    for a in range(m):
        ttc[rows[a]], intrusion[rows[a]] = t[a], q[a]
    _clearance_and_cost(rows, d, r_min, weights, terms, clearance_row, margin, cost)


@_jit
def score_margin(
    position, vel, rows, points, velocities, radii, horizon, r_min, weights, terms,
    clearance_row, margin, cost,
):  # fmt: skip
    """``score`` without ttc and intrusion, which J does not need (the same margin,
    clearance and J)."""
    d = np.empty(rows.shape[0])
    clearance_margin(position, _rows_of(vel, rows), points, velocities, radii, horizon, d)
    _clearance_and_cost(rows, d, r_min, weights, terms, clearance_row, margin, cost)


@_inline
def _rows_of(vel, rows):
    cands = np.empty((rows.shape[0], 3))
    for a in range(rows.shape[0]):
        for k in range(3):
            cands[a, k] = vel[rows[a], k]
    return cands


@_inline
def _clearance_and_cost(rows, d, r_min, weights, terms, clearance_row, margin, cost):
    """margin = d, clearance and J of ``rows``, in place (the terms summed in J's order)."""
    clearance = terms[clearance_row]
    for a in range(rows.shape[0]):
        i = rows[a]
        margin[i] = d[a]
        clearance[i] = max(1.0 - d[a] / r_min, 0.0)
        cost[i] = 0.0
    for k in range(len(weights)):  # term by term: each candidate's sum in J's order
        term = terms[k]
        for a in range(rows.shape[0]):
            cost[rows[a]] += weights[k] * term[rows[a]]


@_jit
def intrusion(position, cands, points, velocities, radii, escape_time, out):
    """``conflict_times``'s intrusion alone (the same arithmetic, so the same bits)."""
    c0 = np.ascontiguousarray(cands[:, 0])
    c1 = np.ascontiguousarray(cands[:, 1])
    c2 = np.ascontiguousarray(cands[:, 2])
    out[:] = 0.0
    for j in range(points.shape[0]):
        p0 = points[j, 0] - position[0]
        p1 = points[j, 1] - position[1]
        p2 = points[j, 2] - position[2]
        v0, v1, v2 = velocities[j, 0], velocities[j, 1], velocities[j, 2]
        pp = p0 * p0 + p1 * p1 + p2 * p2
        r = radii[j]
        for i in range(c0.shape[0]):
            w0 = c0[i] - v0
            w1 = c1[i] - v1
            w2 = c2[i] - v2
            pw = p0 * w0 + p1 * w1 + p2 * w2
            ww = w0 * w0 + w1 * w1 + w2 * w2
            free = pw / ww if ww > 0.0 else 0.0
            out[i] = max(out[i], r - _distance_at(pp, pw, ww, free, escape_time))


@_jit
def first_conflict(position, cands, points, velocities, radii, horizon, out):
    """``conflict_times``'s ttc alone (the same arithmetic, so the same bits). A first
    pass without roots or quotients finds the candidates that may enter a sphere at all
    (``_may_enter``); only those are timed, the others keep inf."""
    out[:] = np.inf
    rows = np.flatnonzero(_may_enter(position, cands, points, velocities, radii))
    if rows.shape[0] == 0:
        return
    timed = np.empty(rows.shape[0])
    _entry_times(position, _rows_of(cands, rows), points, velocities, radii, horizon, timed)
    for a in range(rows.shape[0]):
        out[rows[a]] = timed[a]


@_inline
def _may_enter(position, cands, points, velocities, radii):
    """(m,) bool: some point now outside its sphere has disc >= 0, pw > 0 and ww > 0
    with the candidate (``_entry_times``' hit test but for the entry time)."""
    c0 = np.ascontiguousarray(cands[:, 0])
    c1 = np.ascontiguousarray(cands[:, 1])
    c2 = np.ascontiguousarray(cands[:, 2])
    out = np.zeros(c0.shape[0], dtype=np.bool_)
    for j in range(points.shape[0]):
        p0 = points[j, 0] - position[0]
        p1 = points[j, 1] - position[1]
        p2 = points[j, 2] - position[2]
        v0, v1, v2 = velocities[j, 0], velocities[j, 1], velocities[j, 2]
        pp = p0 * p0 + p1 * p1 + p2 * p2
        r = radii[j]
        r2 = r * r
        if not pp > r2:  # inside: never enters
            continue
        for i in range(c0.shape[0]):
            w0 = c0[i] - v0
            w1 = c1[i] - v1
            w2 = c2[i] - v2
            pw = p0 * w0 + p1 * w1 + p2 * w2
            ww = w0 * w0 + w1 * w1 + w2 * w2
            disc = pw * pw - ww * (pp - r2)
            out[i] |= (disc >= 0.0) & (pw > 0.0) & (ww > 0.0)
    return out


@_inline
def _entry_times(position, cands, points, velocities, radii, horizon, out):
    """ttc per candidate, the points outside their spheres only and no branch in the
    inner loop (SIMD lanes; each candidate's minimum over the points in their order)."""
    c0 = np.ascontiguousarray(cands[:, 0])
    c1 = np.ascontiguousarray(cands[:, 1])
    c2 = np.ascontiguousarray(cands[:, 2])
    out[:] = np.inf
    for j in range(points.shape[0]):
        p0 = points[j, 0] - position[0]
        p1 = points[j, 1] - position[1]
        p2 = points[j, 2] - position[2]
        v0, v1, v2 = velocities[j, 0], velocities[j, 1], velocities[j, 2]
        pp = p0 * p0 + p1 * p1 + p2 * p2
        r = radii[j]
        r2 = r * r
        if not pp > r2:  # inside: never enters
            continue
        for i in range(c0.shape[0]):
            w0 = c0[i] - v0
            w1 = c1[i] - v1
            w2 = c2[i] - v2
            pw = p0 * w0 + p1 * w1 + p2 * w2
            ww = w0 * w0 + w1 * w1 + w2 * w2
            disc = pw * pw - ww * (pp - r2)
            enter = (pw - np.sqrt(max(disc, 0.0))) / ww if ww > 0.0 else np.inf
            hit = (disc >= 0.0) & (pw > 0.0) & (ww > 0.0) & (enter <= horizon)
            out[i] = min(out[i], enter) if hit else out[i]


@_jit
def clearance_margin(position, cands, points, velocities, radii, horizon, out):
    """``conflict_times``'s margin alone (the same arithmetic, so the same bits)."""
    c0 = np.ascontiguousarray(cands[:, 0])
    c1 = np.ascontiguousarray(cands[:, 1])
    c2 = np.ascontiguousarray(cands[:, 2])
    out[:] = np.inf
    for j in range(points.shape[0]):
        p0 = points[j, 0] - position[0]
        p1 = points[j, 1] - position[1]
        p2 = points[j, 2] - position[2]
        v0, v1, v2 = velocities[j, 0], velocities[j, 1], velocities[j, 2]
        pp = p0 * p0 + p1 * p1 + p2 * p2
        r = radii[j]
        for i in range(c0.shape[0]):
            w0 = c0[i] - v0
            w1 = c1[i] - v1
            w2 = c2[i] - v2
            pw = p0 * w0 + p1 * w1 + p2 * w2
            ww = w0 * w0 + w1 * w1 + w2 * w2
            free = pw / ww if ww > 0.0 else 0.0
            out[i] = min(out[i], _distance_at(pp, pw, ww, free, horizon) - r)


@_jit
def cost_terms(
    vel, along_heading, along_goal, yaw_off, v_norm, max_speed, turn_scale,
    speed_scale, half_turn, colregs_on, last_turn, depth_on, z0, zd, depth_now, depth_scale,
    dt, g0, g1, last_side, out,
):  # fmt: skip
    """``CostSearch._terms`` per candidate, numpy's arithmetic in numpy's order (the
    products with the heading and the goal direction come from numpy): rows progress,
    turn, speed_change, pace, colregs, reversal, depth, side, _side of ``out``."""
    for i in range(vel.shape[0]):
        x, y, z = vel[i, 0], vel[i, 1], vel[i, 2]
        speed = np.sqrt(x * x + y * y + z * z)
        out[0, i] = 1.0 - along_goal[i] / max_speed
        out[1, i] = min(max(along_heading[i] / max(speed, 1e-12), -1.0), 1.0)  # cos(turn)
        out[2, i] = abs(speed - v_norm) / speed_scale
        out[3, i] = 1.0 - speed / max_speed
        starboard = min(max(yaw_off[i] / half_turn, -1.0), 1.0)
        out[4, i] = 0.5 * (1.0 - starboard) if colregs_on else 0.0
        t = np.sign(np.rint(yaw_off[i] * 1e6) / 1e6)  # _turn_sign: np.round(yaw_off, 6)
        out[5, i] = 1.0 if last_turn != 0 and t != 0 and t != last_turn else 0.0
        out[6, i] = (abs(z0 + z * dt - zd) - depth_now) / depth_scale if depth_on else 0.0
        cross_z = g0 * y - g1 * x
        side = np.sign(cross_z) if abs(cross_z) > 1e-6 * max(speed, 1e-9) else 0.0
        out[7, i] = 1.0 if last_side != 0 and side != 0 and side != last_side else 0.0
        out[8, i] = side
    for i in range(vel.shape[0]):  # apart: the loop above runs on SIMD lanes
        out[1, i] = np.arccos(out[1, i]) / turn_scale


@_jit
def out_of_view(position, cands, dt, points, cos_h, cos_v, out):
    """``cost_search.out_of_view``: per candidate, the share of points ahead of it but
    outside its view (cos_h, cos_v: cosines of the half fields of view) from q + c·dt."""
    k = points.shape[0]
    for i in range(cands.shape[0]):
        c0, c1, c2 = cands[i, 0], cands[i, 1], cands[i, 2]
        psi = np.arctan2(c1, c0)
        theta = np.arctan2(-c2, np.hypot(c0, c1))
        cp, sp, ct, st = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta)
        q0, q1, q2 = position[0] + dt * c0, position[1] + dt * c1, position[2] + dt * c2
        unseen = 0
        for j in range(k):
            r0, r1, r2 = points[j, 0] - q0, points[j, 1] - q1, points[j, 2] - q2
            along = cp * r0 + sp * r1
            x = ct * along - st * r2
            y = -sp * r0 + cp * r1
            z = st * along + ct * r2
            across = np.sqrt(x * x + y * y)
            seen = x >= cos_h * across and across >= cos_v * np.sqrt(across * across + z * z)
            if x > 0.0 and not seen:
                unseen += 1
        out[i] = unseen / k


@_jit
def clear_of_surface(vel, z0, dt, max_turn_rate, top, out):
    """``CostSearch._clear_of_surface`` per candidate, in numpy's order of operations.
    The levelling time lies in [0, arcsin(1)/α], under 2/α: a climb that ends the step
    below ``top`` or stays above it even after 2/α is decided without the arcsin."""
    longest = 2.0 / max_turn_rate
    for i in range(vel.shape[0]):
        x, y, z = vel[i, 0], vel[i, 1], vel[i, 2]
        climb = max(-z, 0.0)
        if climb == 0.0:  # level_time = arcsin(0) = 0
            out[i] = z0 - climb * (dt + 0.0) >= top or z0 < top
        elif z0 - climb * dt < top:
            out[i] = False
        elif z0 - climb * (dt + longest) >= top:
            out[i] = True
        else:
            speed = max(np.sqrt(x * x + y * y + z * z), 1e-12)
            level_time = np.arcsin(min(max(climb / speed, 0.0), 1.0)) / max_turn_rate
            out[i] = z0 - climb * (dt + level_time) >= top


@_inline
def _row_before(keys, a, b):
    """Column a of ``keys`` comes before column b: lexicographic over the rows, NaN after
    every number (two NaN alike), then the column."""
    for r in range(keys.shape[0]):
        x, y = keys[r, a], keys[r, b]
        if x == y or (x != x and y != y):
            continue
        return y != y or x < y
    return a < b


@_jit
def first_two(keys):
    """``cost_search.first_two`` of the rows of ``keys`` (k, n) in one pass."""
    best, runner = 0, -1
    for j in range(1, keys.shape[1]):
        if _row_before(keys, j, best):
            best, runner = j, best
        elif runner < 0 or _row_before(keys, j, runner):
            runner = j
    return best, runner if runner >= 0 else best


@_jit
def among_first_two(keys):
    """``cost_search._among_first_two`` of the rows of ``keys`` (k, n): (n,) bool, the
    columns tied (NaN with NaN) on every row with the first, or on every row with the
    second."""
    best, runner = first_two(keys)
    with_best = np.ones(keys.shape[1], dtype=np.bool_)
    with_runner = np.ones(keys.shape[1], dtype=np.bool_)
    for r in range(keys.shape[0]):
        x, y = keys[r, best], keys[r, runner]
        for j in range(keys.shape[1]):
            z = keys[r, j]
            with_best[j] &= z == x or (z != z and x != x)
            with_runner[j] &= z == y or (z != z and y != y)
    return with_best | with_runner


@_jit
def bounds(points):
    """The (3,) minimum and maximum of (n, 3) points, in one pass."""
    low = points[0].copy()
    high = points[0].copy()
    for i in range(1, points.shape[0]):
        for a in range(3):
            x = points[i, a]
            if x < low[a]:
                low[a] = x
            elif x > high[a]:
                high[a] = x
    return low, high


@_jit
def voxel_ids(points, low, h, ids, limit):
    """Write each point's voxel (side ``h`` from ``low``) to ``ids``, voxels numbered in
    order of first appearance, and return the number of voxels: one pass over a hash
    table. Stops once there are more than ``limit`` (``ids`` then incomplete)."""
    n = points.shape[0]
    size = 2
    while size < 2 * min(n, limit + 1):
        size *= 2
    slot_voxel = np.full(size, -1, dtype=np.int64)
    slot_key = np.empty((size, 3), dtype=np.int64)
    count = 0
    for i in range(n):
        a = np.int64(np.floor((points[i, 0] - low[0]) / h))
        b = np.int64(np.floor((points[i, 1] - low[1]) / h))
        c = np.int64(np.floor((points[i, 2] - low[2]) / h))
        s = ((a * 73856093) ^ (b * 19349663) ^ (c * 83492791)) & (size - 1)
        while True:
            v = slot_voxel[s]
            if v < 0:
                if count == limit:
                    return count + 1
                slot_voxel[s] = count
                slot_key[s, 0], slot_key[s, 1], slot_key[s, 2] = a, b, c
                ids[i] = count
                count += 1
                break
            if slot_key[s, 0] == a and slot_key[s, 1] == b and slot_key[s, 2] == c:
                ids[i] = v
                break
            s = (s + 1) & (size - 1)
    return count


@_jit
def nearest_to_centroid(points, ids, count):
    """(count,) index of the point of each voxel nearest its voxel's centroid (ties: the
    first in input order), and the largest distance from a point to its voxel's."""
    total = np.zeros((count, 3))
    members = np.zeros(count)
    for i in range(points.shape[0]):
        v = ids[i]
        total[v, 0] += points[i, 0]
        total[v, 1] += points[i, 1]
        total[v, 2] += points[i, 2]
        members[v] += 1.0
    for v in range(count):  # the centroids, once (the same quotients)
        total[v, 0] /= members[v]
        total[v, 1] /= members[v]
        total[v, 2] /= members[v]
    best = np.full(count, np.inf)
    keep = np.empty(count, dtype=np.int64)
    for i in range(points.shape[0]):
        v = ids[i]
        d0 = points[i, 0] - total[v, 0]
        d1 = points[i, 1] - total[v, 1]
        d2 = points[i, 2] - total[v, 2]
        off = d0 * d0 + d1 * d1 + d2 * d2
        if off < best[v]:
            best[v] = off
            keep[v] = i
    spread2 = 0.0  # squared: sqrt is monotonic, so one root of the largest is the same
    for i in range(points.shape[0]):
        k = keep[ids[i]]
        d0 = points[i, 0] - points[k, 0]
        d1 = points[i, 1] - points[k, 1]
        d2 = points[i, 2] - points[k, 2]
        spread2 = max(spread2, d0 * d0 + d1 * d1 + d2 * d2)
    return keep, np.sqrt(spread2)


@_jit
def row_ids(keys, ids, limit):
    """``voxel_ids`` for given (n, m) int64 rows: each row's group in ``ids``, groups
    numbered in order of first appearance, and the number of groups (``limit`` + 1 as
    soon as there are more than ``limit``; ``ids`` is then incomplete)."""
    n, m = keys.shape
    size = 2
    while size < 2 * min(n, limit + 1):
        size *= 2
    slot_group = np.full(size, -1, dtype=np.int64)
    slot_row = np.empty(size, dtype=np.int64)  # the first row of the slot's group
    count = 0
    for i in range(n):
        s = np.int64(0)
        for j in range(m):
            s = (s * 1000003) ^ keys[i, j]
        s = (s ^ (s >> 29)) & (size - 1)
        while True:
            g = slot_group[s]
            if g < 0:
                if count == limit:
                    return count + 1
                slot_group[s] = count
                slot_row[s] = i
                ids[i] = count
                count += 1
                break
            first = slot_row[s]
            same = True
            for j in range(m):
                if keys[first, j] != keys[i, j]:
                    same = False
                    break
            if same:
                ids[i] = g
                break
            s = (s + 1) & (size - 1)
    return count


@_jit
def group_spheres(points, velocities, radii, ids, count):
    """Per group: the centroid, the mean velocity and the radius that covers every
    member's sphere (distance to the centroid plus its radius), with numpy's order of
    operations (``np.add.at`` in input order, then the division)."""
    centre = np.zeros((count, 3))
    mean_v = np.zeros((count, 3))
    members = np.zeros(count, dtype=np.int64)
    for i in range(points.shape[0]):
        g = ids[i]
        for a in range(3):
            centre[g, a] += points[i, a]
            mean_v[g, a] += velocities[i, a]
        members[g] += 1
    for g in range(count):
        for a in range(3):
            centre[g, a] /= members[g]
            mean_v[g, a] /= members[g]
    radius = np.zeros(count)
    for i in range(points.shape[0]):
        g = ids[i]
        d0 = points[i, 0] - centre[g, 0]
        d1 = points[i, 1] - centre[g, 1]
        d2 = points[i, 2] - centre[g, 2]
        radius[g] = max(radius[g], np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) + radii[i])
    return centre, mean_v, radius


@_jit
def cell_stats(start, p, r, v, u, horizon):
    """``fast.cell_stats`` in one pass per cell (the same to rounding: numpy's reduceat
    sums in another order, far inside the traversal's margin)."""
    k, n = start.shape[0], p.shape[0]
    centre = np.zeros((k, 3))
    slack = np.empty(k)
    r_min = np.empty(k)
    r_max = np.empty(k)
    for c in range(k):
        a = start[c]
        b = start[c + 1] if c + 1 < k else n
        for i in range(a, b):
            for j in range(3):
                centre[c, j] += p[i, j]
        for j in range(3):
            centre[c, j] /= b - a
        spread, nu = 0.0, 0.0
        lo, hi = r[a], r[a]
        for i in range(a, b):
            d0 = p[i, 0] - centre[c, 0]
            d1 = p[i, 1] - centre[c, 1]
            d2 = p[i, 2] - centre[c, 2]
            spread = max(spread, np.sqrt(d0 * d0 + d1 * d1 + d2 * d2))
            e0 = v[i, 0] - u[c, 0]
            e1 = v[i, 1] - u[c, 1]
            e2 = v[i, 2] - u[c, 2]
            nu = max(nu, np.sqrt(e0 * e0 + e1 * e1 + e2 * e2))
            lo = min(lo, r[i])
            hi = max(hi, r[i])
        slack[c] = spread + nu * horizon
        r_min[c] = lo
        r_max[c] = hi
    return centre, slack, r_min, r_max


@_jit
def buckets(bound, count):
    """The rows grouped into ``count`` buckets of equal width in ``bound`` (NaN in the
    last): (rows bucket by bucket, each bucket's first index into them (count + 1), each
    bucket's least bound, inf if empty). Every row of a bucket has a lower bound than
    those of later buckets (the bucket is monotonic in the bound)."""
    n = bound.shape[0]
    low, high = np.inf, -np.inf
    for x in bound:
        low, high = min(low, x), max(high, x)
    scale = count / (high - low) if high > low else 0.0
    which = np.empty(n, dtype=np.int64)
    starts = np.zeros(count + 1, dtype=np.int64)
    least = np.full(count, np.inf)
    for i in range(n):
        x = bound[i]
        b = count - 1
        at = (x - low) * scale  # >= 0, or NaN
        if at < count - 1:
            b = int(at)
        which[i] = b
        starts[b + 1] += 1
        if x < least[b]:
            least[b] = x
    for b in range(count):
        starts[b + 1] += starts[b]
    rows = np.empty(n, dtype=np.int64)
    fill = starts[:-1].copy()
    for i in range(n):
        rows[fill[which[i]]] = i
        fill[which[i]] += 1
    return rows, starts, least


@_jit
def search(
    bound, under, position, vel, tree, points, velocities, radii, horizon, escape_time,
    r_min, weights, terms, clearance_row, num_buckets, every_term, safe, ttc, margin,
    intrusion, cost,
):  # fmt: skip
    """``CostSearch._search`` in one call, in another order: the candidates bucket by
    bucket of ``bound`` (``buckets``; one bucket checks every row); of a bucket, those
    ``under`` the surface are tested by ``tree_counts`` (``tree``: its arguments from h
    to r2; ``brute_counts`` on a tree of one cell, the same counts) and the safe ones
    scored by ``score``. Once two safe ones are found, a row
    whose bound exceeds the second least cost found by more than 1e-9 is skipped, and
    the search stops at a bucket whose least bound does: such a row can be neither the
    best nor the runner-up (its cost is at least its bound). So ``safe``, ``ttc``,
    ``margin``, ``intrusion`` and ``cost`` are the loop's for every row that can be
    either, and every row is checked when fewer than two are safe. Without
    ``every_term`` the safe rows are scored by ``score_margin``: ttc and intrusion are
    left as they were."""
    rows, starts, least_bound = buckets(bound, num_buckets)
    batch = np.empty(bound.shape[0], dtype=np.int64)
    counts = np.empty(bound.shape[0], dtype=np.int64)
    h, mg, top, centre, u, slack, lo_r, hi_r, cells, first, kids, start, num, rel, vo, r2 = tree
    found, least, second = 0, np.inf, np.inf
    for b in range(num_buckets):
        if found >= 2 and least_bound[b] > second + 1e-9 and starts[b + 1] > starts[b]:
            break  # a bucket, not empty, whose least bound is beyond: so are the rest
        m = 0
        for row in rows[starts[b] : starts[b + 1]]:
            if under[row] and not (found >= 2 and bound[row] > second + 1e-9):
                batch[m] = row
                m += 1
        if num.shape[0] == 1:  # one cell: its points in order, without the traversal
            brute_counts(vel[batch[:m]], rel, vo, r2, h, 1, counts[:m])
        else:
            tree_counts(
                vel[batch[:m]], h, mg, top, centre, u, slack, lo_r, hi_r, cells, first,
                kids, start, num, rel, vo, r2, 1, counts[:m],
            )  # fmt: skip
        ok = batch[:m][counts[:m] == 0]
        safe[ok] = True
        if every_term:
            score(
                position, vel, ok, points, velocities, radii, horizon, escape_time, r_min,
                weights, terms, clearance_row, ttc, margin, intrusion, cost,
            )  # fmt: skip
        else:
            score_margin(
                position, vel, ok, points, velocities, radii, horizon, r_min, weights, terms,
                clearance_row, margin, cost,
            )  # fmt: skip
        for row in ok:  # the two least costs found
            found += 1
            if cost[row] < least:
                least, second = cost[row], least
            elif cost[row] < second:
                second = cost[row]
