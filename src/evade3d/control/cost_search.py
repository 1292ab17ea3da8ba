"""``method = "evade3d"``: Lemma 1 as the safety test, a documented cost as the choice.

The paper returns the first safe candidate in a fixed order (slow first, yaw before
pitch) and, when none is safe, the one touching the fewest points. This method
evaluates one candidate set — every speed of the window (speeding up included), yaw
and pitch together, and the goal command — and chooses:

1. among the candidates safe over the full horizon (Lemma 1, the same checker as the
   paper), the one of least cost ``J`` (terms below, each about 0..1); the candidates
   heading into this step's field of view (``looked_at``; all of them for the paper's
   180° view) first, the others only when none of those is safe;
2. when none is safe, the one that buys the most time (``CostSearch._rank_unsafe``):
   among those after which the vehicle can still level off below the surface (if any),
   first the least intrusion within the next ``ESCAPE_STEPS`` steps into the spheres of
   radius r itself, then heading where the sonar looked, then the intrusion into the
   spheres perception widened for velocity uncertainty (already inside a sphere,
   receding beats approaching), then the latest first predicted conflict (time to
   enter a widened sphere), then the largest margin, then J.

Cost terms (weights in :class:`CostWeights`):

- ``progress``: 1 − (c · ĝ)/s_max, ĝ the unit direction to the goal;
- ``clearance``: max over points of max(0, 1 − (d_min − r)/r), d_min the closest
  predicted approach within the horizon (0 beyond 2r); over the points but those of
  ``unknown_clearance``;
- ``unknown_clearance``: the same over the points of tracks not fitted yet
  (``Situation.point_unfitted``) that the ``watch`` term watches, within the next
  ``FIRST_FIT_PINGS`` + ``ESCAPE_STEPS`` steps only (until their first velocity, and
  the steps to act on it): taken as still over the whole horizon, a crossing obstacle
  first seen at the view's edge 100 m off was passed on the side away from it, lost
  from the view and forgotten before any fit, and met later;
- ``turn``, ``speed_change``: the change from the current command over its limit;
- ``colregs``: while a moving obstacle conflicts with the goal command, 0 for a
  starboard turn of at least α·dt/2, 1/2 for straight on or a pitch only, 1 for a
  port turn (head-on and crossing traffic is passed by turning starboard);
- ``depth``: moving away from the designated depth (Sec. 5.3), when one is set;
- ``side``: passing on the other side than at the previous avoiding step (hysteresis);
- ``reversal``: turning the other way than at the previous avoiding step (hysteresis on
  the turn, where the best heading lies between two grid steps); its weight is the
  turn term's, a reversal costing one more turn at the limit;
- ``watch``: the share of the points of unknown velocity (``Situation.point_unsure``)
  that the candidate leaves ahead of it but outside the sonar's field of view at the
  next ping, when the view is known (``Evader.use_sonar``); 0 for the paper's 180° view;
- ``pace``: 1 − s/s_max, the candidate's speed s: where no candidate gains on the goal
  (along a wall between the vehicle and the goal), progress alone prefers the slowest.

With no point seen or remembered and the goal command clear of the surface, the goal
command is taken (the paper's goal-seeking law, Eq. 22), turning at most half the
sonar's narrower field of view when the controller knows it, so that it does not fly
into water the sonar has not looked at; where the goal lies inside the circle that turn
flies at the top of the window, the goal command slows to the speed whose circle
reaches it (``goal_speed``); where the sonar has no beam on its axis (the paper's: the
nearest 9° off in yaw and pitch, blind to a 5 m sphere beyond 23 m straight ahead), it
is turned by that gap to either side in turn (``_scan_offset``), so that a beam looks
along the goal direction at every ping (the one on the other side of the axis each time;
turning to one side only would curve the path); a view narrower than the cone of
collision courses is turned likewise by the part of the cone outside it
(``view_edge_gap``; ``scan_unseen = false``: neither). Without a ping (``Situation.data_age`` >
0) only the slowest speed of the window is a candidate: the vehicle slows at the max
rate while it flies on aged data. A candidate that would end the step above ``min_depth`` (the sea
surface, z = 0 by default) is never taken while another exists, and one is safe only if
the vehicle can still level off r below the surface after it. Ties keep the candidate
order of Algorithms 1-2 (right before left).

Why each rule is there, and what it was measured against (paired sweeps, the variants
not kept): docs/evade3d-method.md.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from evade3d.control.compiled import CompiledChecker
from evade3d.control.goal import goal_command
from evade3d.control.limits import SpeedWindow
from evade3d.control.search import (
    DirectionGrid,
    direction_grid,
    grid_velocities,
    speeds,
    yaw_offsets,
)
from evade3d.control.situation import Decision, Situation
from evade3d.geometry import (
    FloatArray,
    angle_between,
    heading,
    rot_yaw_pitch,
    vector_norm,
    yaw_pitch,
)

# the per-candidate terms in the order ``CostSearch._command_terms`` returns them
_TERMS = tuple("progress turn speed_change pace colregs reversal depth side _side".split())
_CHUNK_ELEMENTS = 32_768  # candidate-point pairs per numpy batch: small enough for the cache
MOVING_SPEED = 0.3  # m/s, a point faster than this is on a moving obstacle
ESCAPE_STEPS = 3  # steps ahead in which an unsafe candidate's intrusion is weighed first
FIRST_FIT_PINGS = 2  # pings more until a track seen once has a velocity (3 clouds)
WATCHED = 64  # points of unknown velocity standing in for them in the watch term
REPRESENTATIVES = 256  # points standing in for the cloud in the cost terms (x4 if none safe)
_FIRST_BATCH = 64  # candidates checked first, in order of their cost bound (then doubling)
_MAX_BATCH = 1024
_BUCKET_ROWS = 64  # compiled: candidates per bucket of the bound, on average


@dataclass(frozen=True)
class CostWeights:
    progress: float = 1.0
    clearance: float = 0.5
    turn: float = 0.1
    speed_change: float = 0.05
    colregs: float = 0.3
    depth: float = 0.2
    side: float = 0.3
    pace: float = 0.2
    reversal: float = 0.1
    watch: float = 0.3
    unknown_clearance: float = 0.5


def conflict_times(
    position: FloatArray,
    candidates: FloatArray,
    points: FloatArray,
    velocities: FloatArray,
    radii: FloatArray,
    horizon: float,
    escape_time: float = 0.0,
    compiled: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Time of the first predicted conflict, clearance margin and near-term intrusion.

    For a point p (relative to the vehicle) moving at v_O and a candidate c, the
    relative position at τ is p − (c − v_O)τ. Returns, per candidate (m,):
    ttc, the smallest τ in [0, horizon] where a point now outside its sphere enters
    it (inf if none); margin, min over points of (closest approach within the
    horizon − radius); intrusion, max over points of (radius − closest approach
    within [0, escape_time]), floored at 0 (how deep it is, or gets, in the next
    seconds: for a point already inside, receding keeps it at today's depth).
    ``compiled``: the same in a numba kernel (``_kernels.py``), equal to rounding.
    """
    m, n = len(candidates), len(points)
    ttc = np.full(m, np.inf)
    margin = np.full(m, np.inf)
    intrusion = np.zeros(m)
    if n == 0:
        return ttc, margin, intrusion
    if compiled:
        from evade3d.control import _kernels

        _kernels.conflict_times(
            *(np.ascontiguousarray(a, dtype=float) for a in (position, candidates, points)),
            *(np.ascontiguousarray(a, dtype=float) for a in (velocities, radii)),
            float(horizon),
            float(escape_time),
            ttc,
            margin,
            intrusion,
        )
        return ttc, margin, intrusion
    p = points - position
    pp = np.einsum("nk,nk->n", p, p)
    r2 = radii * radii
    step = max(1, _CHUNK_ELEMENTS // n)
    for lo in range(0, m, step):
        w = candidates[lo : lo + step, None, :] - velocities[None, :, :]  # (b, n, 3)
        ww = np.einsum("bnk,bnk->bn", w, w)
        pw = np.einsum("nk,bnk->bn", p, w)
        with np.errstate(invalid="ignore", divide="ignore"):
            tau = np.where(ww > 0, np.clip(pw / ww, 0.0, horizon), 0.0)
            d2 = np.maximum(pp - 2 * tau * pw + tau * tau * ww, 0.0)
            disc = pw * pw - ww * (pp - r2)
            enter = np.where(ww > 0, (pw - np.sqrt(np.maximum(disc, 0.0))) / ww, np.inf)
            tau_s = np.where(ww > 0, np.clip(pw / ww, 0.0, escape_time), 0.0)
            d2_s = np.maximum(pp - 2 * tau_s * pw + tau_s * tau_s * ww, 0.0)
        hits = (pp > r2) & (disc >= 0) & (pw > 0) & (enter <= horizon)
        ttc[lo : lo + step] = np.where(hits, enter, np.inf).min(axis=1)
        margin[lo : lo + step] = (np.sqrt(d2) - radii).min(axis=1)
        intrusion[lo : lo + step] = np.maximum(radii - np.sqrt(d2_s), 0.0).max(axis=1)
    return ttc, margin, intrusion


_CONFLICT_TERMS = ("ttc", "margin", "intrusion")  # conflict_times' results, in order


def conflict_term(
    term: str,
    position: FloatArray,
    candidates: FloatArray,
    points: FloatArray,
    velocities: FloatArray,
    radii: FloatArray,
    horizon: float,
    escape_time: float = 0.0,
    compiled: bool = False,
) -> FloatArray:
    """One of ``conflict_times``' results (``term``: "ttc", "margin" or "intrusion"), the
    same values; ``compiled``: from a kernel that computes that one alone."""
    which = _CONFLICT_TERMS.index(term)
    if term == "margin" and len(points):
        keep = _may_bound_margin(position, points, radii)
        points, velocities, radii = points[keep], velocities[keep], radii[keep]
    if not compiled or not len(points) or not len(candidates):
        args = (position, candidates, points, velocities, radii, horizon, escape_time)
        return conflict_times(*args, compiled=compiled)[which]
    from evade3d.control import _kernels

    kernel = (_kernels.first_conflict, _kernels.clearance_margin, _kernels.intrusion)[which]
    out = np.empty(len(candidates))
    kernel(
        *(np.ascontiguousarray(a, dtype=float) for a in (position, candidates, points)),
        *(np.ascontiguousarray(a, dtype=float) for a in (velocities, radii)),
        float(escape_time if term == "intrusion" else horizon),
        out,
    )
    return out


def _may_bound_margin(position: FloatArray, points: FloatArray, radii: FloatArray) -> np.ndarray:
    """(n,) bool: the points that may give some candidate its margin. A point's term is
    at least −r_j (a distance is never negative), and every candidate's margin is at most
    min_k (|p_k − q| − r_k), its terms at t = 0: a point whose −r_j is above that (by
    more than rounding) never is the minimum, so leaving it out changes no margin."""
    rel = points - position
    top = float((np.sqrt(np.einsum("nk,nk->n", rel, rel)) - radii).min())
    return -radii <= top + 1e-9 * (abs(top) + float(radii.max()) + 1.0)


def out_of_view(
    position: FloatArray,
    candidates: FloatArray,
    dt: float,
    points: FloatArray,
    field_of_view: tuple[float, float],
    compiled: bool = False,
) -> FloatArray:
    """(m,) share of ``points`` ahead of each candidate (x > 0 in its body frame) but
    outside the sonar's field of view (horizontal, vertical full angles, rad) at the
    next ping, from q + c·dt looking along c (``Sonar.in_field_of_view`` without its
    range): those it is about to lose sight of; what falls behind it has passed (so the
    share is 0 for a view of 180° both ways). |azimuth| <= a is tested as x >= cos(a)·
    hypot(x, y), |elevation| <= b as hypot(x, y) >= cos(b)·‖(x, y, z)‖."""
    cos_h, cos_v = np.cos(0.5 * field_of_view[0]), np.cos(0.5 * field_of_view[1])
    if compiled:
        from evade3d.control import _kernels

        out = np.empty(len(candidates))
        _kernels.out_of_view(position, candidates, float(dt), points, cos_h, cos_v, out)
        return out
    psi = np.arctan2(candidates[:, 1], candidates[:, 0])
    theta = np.arctan2(-candidates[:, 2], np.hypot(candidates[:, 0], candidates[:, 1]))
    cp, sp, ct, st = (f(a)[None, :] for a in (psi, theta) for f in (np.cos, np.sin))
    rel = points[:, None, :] - (position + dt * candidates)[None, :, :]  # (k, m, 3)
    along = cp * rel[..., 0] + sp * rel[..., 1]
    x = ct * along - st * rel[..., 2]  # the body frame of yaw ψ, pitch θ (z down)
    y = -sp * rel[..., 0] + cp * rel[..., 1]
    z = st * along + ct * rel[..., 2]
    across = np.sqrt(x * x + y * y)
    seen = _in_view(x, across, np.sqrt(across * across + z * z), cos_h, cos_v)
    return np.count_nonzero((x > 0.0) & ~seen, axis=0) / len(points)


def _in_view(x, across, length, cos_h: float, cos_v: float, tol=0.0) -> np.ndarray:
    """|azimuth| <= a as x >= cos(a)·across, |elevation| <= b as across >= cos(b)·length
    (body frame: across = hypot(x, y), length = ‖(x, y, z)‖); ``tol`` widens both."""
    return (x >= cos_h * across - tol) & (across >= cos_v * length - tol)


def goal_speed(s: Situation, window: SpeedWindow, turn: float) -> float:
    """The goal command's speed: the top of the window, or, where the goal lies inside
    the circle the vehicle flies turning ``turn`` per step (radius s·dt/turn; the turn
    it steers by, its scan's offsets taken off), the speed whose circle reaches it,
    d·turn / (2·dt·sin β) (β the goal's angle off the heading), within the window.
    Measured without it (dense sonar, the turn held to half the 50° view, radius 29 m
    at full speed): vehicles circled the goal, 10 m away, until the time ran out; with
    the turn before the offsets, 27-62 m away (dense 5 moving × 200, `mixed` 79 of
    sweep seed 9, 162 of seed 4: both reach the goal with it)."""
    g = s.goal - s.position
    beta = angle_between(s.velocity, g)
    sin_beta = float(np.sin(beta))
    if beta < turn or sin_beta <= 1e-12:  # Eq. (19): straight at it; or behind
        return window.high
    reach = vector_norm(g) * turn / (2.0 * s.dt * sin_beta)
    return float(np.clip(reach, window.low, window.high))


def view_edge_gap(s: Situation, turn: float) -> tuple[float, float]:
    """(yaw, pitch) [rad] by which a view narrower than the cone of collision courses
    must be turned to see its edge, at most a quarter of the goal command's ``turn`` each
    (the command keeps half of it). An obstacle no faster than V = ``max_obstacle_speed``
    on a collision course with the vehicle (speed u) lies within asin(V / u) of its
    heading (90° if u <= V), its surface within asin(r / range) more at the sonar's range:
    the part of that cone outside half the field of view, on each axis. Traced, dense
    sonar (50°), sweep seed 1, overtaking 5 and 137: a cylinder left behind the view and
    forgotten came back at a constant 26-30° off the heading (the cone: 28° + 5°) and hit
    the vehicle unseen. (0, 0) where the view or the range is not known."""
    if s.field_of_view is None or s.view_range is None:
        return 0.0, 0.0
    u, v_max = vector_norm(s.velocity), s.config.max_obstacle_speed
    course = math.asin(v_max / u) if u > v_max else 0.5 * math.pi
    cone = min(course + math.asin(min(s.safety_radius / s.view_range, 1.0)), 0.5 * math.pi)
    yaw, pitch = (min(max(cone - 0.5 * fov, 0.0), 0.25 * turn) for fov in s.field_of_view)
    return yaw, pitch


def looked_at(s: Situation, vel: FloatArray) -> np.ndarray:
    """(m,) bool: the candidates heading into the sonar's field of view of this step (the
    ping looked along the current heading ψ, θ); all when the view is not known, or when
    it reaches α·dt each way (the paper's 180°): a candidate's azimuth and elevation are
    at most its angle off the heading, at most α·dt (Eq. 6)."""
    if s.field_of_view is None or 0.5 * min(s.field_of_view) >= s.turn_limit:
        return np.ones(len(vel), dtype=bool)
    body = vel @ rot_yaw_pitch(s.psi, s.theta)  # each row Rᵀc
    x, across, length = body[:, 0], np.hypot(body[:, 0], body[:, 1]), np.linalg.norm(body, axis=1)
    cos_h, cos_v = np.cos(0.5 * s.field_of_view[0]), np.cos(0.5 * s.field_of_view[1])
    return _in_view(x, across, length, cos_h, cos_v, 1e-9 * length)  # its edge is in it


def near_term_intrusion(
    position: FloatArray,
    candidates: FloatArray,
    points: FloatArray,
    velocities: FloatArray,
    radii: FloatArray,
    escape_time: float,
    compiled: bool = False,
) -> FloatArray:
    """``conflict_times``'s intrusion alone, the same values from fewer points: within
    [0, escape_time] a point is no nearer than |p| − (max|c| + |v_O|)·escape_time, so it
    intrudes by at most r minus that; every candidate intrudes by at least max(0, r_k −
    |p_k|) (at t = 0), so a point that cannot reach that by more than a slack far above
    the rounding of either is skipped (with the vehicle outside every sphere: those
    farther than their radius)."""
    p = points - position
    dist = np.sqrt(np.einsum("nk,nk->n", p, p))
    fastest = float(np.sqrt(np.einsum("mk,mk->m", candidates, candidates)).max(initial=0.0))
    reach = (fastest + np.sqrt(np.einsum("nk,nk->n", velocities, velocities))) * escape_time
    least = float((radii - dist).max(initial=0.0))  # every candidate's intrusion, at least
    slack = 1e-6 * (dist + reach + radii) + 1e-9
    near = radii - np.maximum(dist - reach, 0.0) >= least - slack
    points, velocities, radii = points[near], velocities[near], radii[near]
    if not compiled:
        return conflict_times(
            position, candidates, points, velocities, radii, escape_time, escape_time
        )[2]
    from evade3d.control import _kernels

    out = np.zeros(len(candidates))
    _kernels.intrusion(
        *(np.ascontiguousarray(a, dtype=float) for a in (position, candidates, points)),
        *(np.ascontiguousarray(a, dtype=float) for a in (velocities, radii)),
        float(escape_time),
        out,
    )
    return out


def representatives(
    points: FloatArray,
    velocities: FloatArray,
    radii: FloatArray,
    max_points: int = REPRESENTATIVES,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """At most ``max_points`` stand-ins for the cost terms: one per voxel and velocity
    bin (0.1 m/s, doubled while more bins than that are occupied), at the centroid,
    moving at the mean velocity, its radius widened by the farthest member. The voxel
    side starts at the smallest radius / 2 and doubles until few enough remain. Safety
    is still decided on every point by the checker."""
    n = len(points)
    if n <= max_points:
        return points, velocities, radii
    from evade3d.control import _kernels  # numba: imported on first use only

    ids = np.empty(n, dtype=np.int64)
    side = float(radii.min()) / 2.0
    v_bin = 0.1
    vkey = np.round(velocities / v_bin).astype(np.int64)
    while _kernels.row_ids(vkey, ids, max_points) > max_points:  # many velocities: coarser
        v_bin *= 2.0
        vkey = np.round(velocities / v_bin).astype(np.int64)
    while True:
        key = np.column_stack([np.floor(points / side).astype(np.int64), vkey])
        k = _kernels.row_ids(key, ids, max_points)
        if k <= max_points:
            break
        side *= 2.0
    return _kernels.group_spheres(
        points, np.ascontiguousarray(velocities, dtype=float), radii, ids, k
    )


@lru_cache(maxsize=8)
def _directions(turn_limit: float, grid: int) -> DirectionGrid:
    """The (θ0, ψ0) grid of the search: yaw and pitch offsets 0, +, −, ... alike."""
    offsets = yaw_offsets(turn_limit, grid)
    return direction_grid(offsets, offsets, turn_limit)


@lru_cache(maxsize=16)
def _offsets(turn_limit: float, grid: int, num_speeds: int) -> tuple[FloatArray, FloatArray]:
    """(yaw, pitch) offsets of the candidates at ``num_speeds`` speeds, the goal
    command's first (0 here): grid_candidates' tiles, the same every step."""
    d = _directions(turn_limit, grid)
    out = tuple(
        np.concatenate([[0.0], np.tile(a, num_speeds)]) for a in (d.yaw_offset, d.pitch_offset)
    )
    for a in out:
        a.setflags(write=False)  # shared: copied before use
    return out


def _lowest(values: FloatArray, k: int) -> np.ndarray:
    """(n,) bool: the k rows first in order of ``values``, ties by the row index."""
    if k >= len(values):
        return np.ones(len(values), dtype=bool)
    kth = np.partition(values, k - 1)[k - 1]
    out = values < kth
    out[np.flatnonzero(values == kth)[: k - np.count_nonzero(out)]] = True
    return out


def first_two(keys: tuple[np.ndarray, ...], compiled: bool = False) -> tuple[int, int]:
    """The first two rows in lexicographic order of ``keys`` (most significant first, then
    the row index; NaN after every number), as ``np.lexsort`` ranks them, without sorting
    every row. One row: that row twice. ``compiled``: the same in one pass of a numba
    kernel (``_kernels.first_two``)."""
    if compiled:
        from evade3d.control import _kernels

        return _kernels.first_two(np.vstack(keys).astype(float, copy=False))
    rows = np.arange(len(keys[0]))
    first = _first(keys, rows)
    rest = rows[rows != first]
    return first, _first(keys, rest) if len(rest) else first


def _first_two_safe(safe: np.ndarray, cost: FloatArray, compiled: bool) -> tuple[int, int]:
    """``first_two((~safe, cost))``: with two or more safe rows, the first two of those
    by cost alone (the safe rows keep their order)."""
    rows = np.flatnonzero(safe)
    if len(rows) < 2:
        return first_two((~safe, cost), compiled)
    best, runner = first_two((cost[rows],), compiled)
    return int(rows[best]), int(rows[runner])


def _among_first_two(keys: tuple[np.ndarray, ...], compiled: bool = False) -> np.ndarray:
    """Rows that can still come first or second when more keys follow: those tied on
    ``keys`` (NaN with NaN) with the first or the second row by them. Any other row
    ranks after both, whatever the keys after. ``compiled``: the same in one numba
    kernel (``_kernels.among_first_two``)."""
    if compiled:
        from evade3d.control import _kernels

        return _kernels.among_first_two(np.vstack(keys).astype(float, copy=False))
    best, runner = first_two(keys, compiled)
    with_best, with_runner = np.ones(len(keys[0]), dtype=bool), np.ones(len(keys[0]), dtype=bool)
    for key in keys:
        k = key.astype(float, copy=False)
        for tied, i in ((with_best, best), (with_runner, runner)):
            tied &= k == k[i] if k[i] == k[i] else np.isnan(k)
    return with_best | with_runner


def _store(into: FloatArray, rows: np.ndarray, values: FloatArray) -> FloatArray:
    into[rows] = values
    return values


def _first(keys: tuple[np.ndarray, ...], rows: np.ndarray) -> int:
    for key in keys:
        if len(rows) == 1:
            break
        values = key if len(rows) == len(key) else key[rows]
        least = np.fmin.reduce(values)  # NaN only if all are
        if least == least:
            rows = rows[values == least]
    return int(rows[0])


def _watched(s: Situation) -> np.ndarray:
    """Rows of the points of unknown velocity (``Situation.point_unsure``) where the
    field of view is known and narrower than 180° both ways; none otherwise."""
    unsure, view = s.point_unsure, s.field_of_view
    if view is None or min(view) >= np.pi or unsure is None:
        return np.empty(0, dtype=np.int64)  # (180° both ways: nothing ahead is out of view)
    return np.flatnonzero(unsure)


def _first_seen(s: Situation) -> np.ndarray:
    """Rows of the watched points (``_watched``) whose track is not yet fitted
    (``Situation.point_unfitted``)."""
    rows = _watched(s)
    if s.point_unfitted is None:
        return rows[:0]
    return rows[s.point_unfitted[rows]]


def _turn_sign(yaw_offset: FloatArray | float) -> FloatArray:
    """+1 right, −1 left, 0 for a yaw offset within 1e-6 rad of none."""
    return np.sign(np.round(yaw_offset, 6))


class CostSearch:
    """The ``evade3d`` decision method (stateful: it remembers the side it passes on)."""

    def __init__(
        self, weights: CostWeights | None = None, max_representatives: int = REPRESENTATIVES
    ) -> None:
        self.weights = weights or CostWeights()
        self._weighted = tuple(asdict(self.weights).items())  # (term, weight), J's order
        self._weights = np.array([wk for _, wk in self._weighted], dtype=float)
        self._clearance_row = [k for k, _ in self._weighted].index("clearance")
        self.max_representatives = max_representatives
        self._side = 0  # +1 starboard, −1 port, 0 none
        self._turn = 0  # sign of the last avoiding step's yaw offset: +1 right, −1 left
        self._scan = 1  # side of the sonar's axis the next scanned goal command looks to

    def reset(self) -> None:
        self._side = 0
        self._turn = 0
        self._scan = 1

    def candidates(
        self, s: Situation, offset: tuple[float, float] | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(velocities, yaw offsets, pitch offsets): the goal command first, then the
        speed × pitch × yaw grid in the paper's order (θ0 = 0 first, then ±). ``offset``:
        the goal command's scan (``_scan_offset``), when the caller has it already."""
        window = s.window
        if s.data_age > 0.0:  # no ping: slow down at the max rate while blind
            window = SpeedWindow(window.low, window.low, window.recovering)
        directions = _directions(s.turn_limit, s.config.grid)
        speed_values = speeds(window, s.config.grid)
        rot = rot_yaw_pitch(s.psi, s.theta)
        turn = self._goal_turn_limit(s)
        if offset is None:
            offset = self._scan_offset(s, turn)
        steer = turn - sum(offset)  # the scan's offsets alternate: this turn is left
        goal_cmd, _ = goal_command(
            s.position, s.velocity, s.goal, goal_speed(s, window, steer), steer
        )
        if offset != (0.0, 0.0):
            psi, theta = yaw_pitch(goal_cmd)
            goal_cmd = vector_norm(goal_cmd) * heading(
                psi + self._scan * offset[0], theta + self._scan * offset[1]
            )
        vel = np.empty((1 + len(speed_values) * len(directions.rows), 3))
        vel[0] = goal_cmd
        grid_velocities(rot, speed_values, directions, out=vel[1:])  # grid_candidates' rows
        body = rot.T @ goal_cmd
        yaw, pitch = (a.copy() for a in _offsets(s.turn_limit, s.config.grid, len(speed_values)))
        yaw[0] = np.arctan2(body[1], body[0])
        return vel, yaw, pitch

    @staticmethod
    def _scan_offset(s: Situation, turn: float) -> tuple[float, float]:
        """(yaw, pitch) [rad] by which the goal command is turned off the goal, to either
        side in turn, with nothing seen: a sonar with no beam on its axis (the paper's: its
        nearest beams 9° off in yaw and pitch) is blind straight ahead, where the vehicle
        goes; turned by that gap, one of its beams looks along the goal direction at the
        next ping (either side in turn: the mean course stays on the goal). A view
        narrower than the cone of collision courses is turned by ``view_edge_gap`` (the
        larger of the two on each axis). (0, 0) with something seen, no ping, neither gap,
        where the turn leaves no room for it, or ``scan_unseen = false``."""
        if len(s.points) or s.data_age > 0.0 or not s.config.scan_unseen:
            return 0.0, 0.0
        edge = view_edge_gap(s, turn)
        gap = (max(s.axis_gap[0], edge[0]), max(s.axis_gap[1], edge[1]))
        if gap == (0.0, 0.0) or sum(gap) >= turn:
            return 0.0, 0.0
        return gap

    @staticmethod
    def _goal_turn_limit(s: Situation) -> float:
        """The goal command's turn: α·dt; with nothing seen, at most half the narrower
        field of view (the sonar looks where the vehicle is about to go)."""
        if len(s.points) or s.field_of_view is None:
            return s.turn_limit
        return min(s.turn_limit, 0.5 * min(s.field_of_view))

    def __call__(self, s: Situation) -> Decision:
        scan = self._scan_offset(s, self._goal_turn_limit(s))
        vel, yaw_off, pitch_off = self.candidates(s, scan)
        n = len(vel)
        compiled = s.config.implementation == "compiled"
        wet = self._below_surface(s, vel)
        under = wet & self._clear_of_surface(s, vel)  # the surface as a boundary (Lemma 1)
        goal_safe = bool(under[0] and s.checker.safe_mask(vel[:1])[0])
        first = _first_seen(s)  # their clearance is ``unknown_clearance``
        terms = self._terms(s, vel, yaw_off, not goal_safe, first)
        # every term but clearance is known before any point is looked at, and
        # clearance >= 0: candidates are checked in order of that lower bound on J, and
        # the search stops once the bound exceeds the runner-up's cost
        terms["clearance"] = np.full(n, np.nan)
        bound = self._bound(s, terms)
        safe = np.zeros(n, dtype=bool)
        ttc, margin, intrusion = (np.full(n, np.nan) for _ in range(3))
        cost = np.full(n, np.nan)
        pts, pvel, prad = self._known(s, first)
        search = self._search_compiled if self._compiled_search(s) else self._search
        looked = looked_at(s, vel)
        for allowed in (under & looked, under & ~looked):  # where the sonar looked first
            if allowed.any() and not safe.any():
                search(
                    s, vel, allowed, bound, (pts, pvel, prad), terms,
                    (safe, ttc, margin, intrusion, cost),
                )  # fmt: skip
        nothing_seen = goal_safe and not len(s.points)
        if nothing_seen:  # the goal-seeking law (Eq. 22), as in the paper
            safe[0] = True
            self._score(
                s, vel, np.array([0]), (pts, pvel, prad), terms, cost, (ttc, margin, intrusion)
            )
        if safe.any():
            best, runner = _first_two_safe(safe, cost, compiled)
            if nothing_seen:  # the goal command first
                best, runner = 0, best if best != 0 else runner
            branch = "goal" if safe[0] and best == 0 else "cost"
            unset = [i for i in dict.fromkeys((best, runner)) if np.isnan(ttc[i])]  # J: margin only
            if unset and len(s.points):  # against every point, the first-seen ones too
                every = (pts, pvel, prad)
                if len(first):
                    every = representatives(
                        s.points, s.point_velocities, s.point_radii, self.max_representatives
                    )
                ttc[unset], _, intrusion[unset] = self._conflicts(s, vel[unset], every)
        else:  # least intrusion in the next steps, then the most time, then the cost
            # without a safe candidate the ranking decides where the vehicle goes: every
            # candidate, against a four times finer cloud
            best, runner = self._rank_unsafe(
                s, vel, (wet, under, looked), terms, cost, (ttc, margin, intrusion)
            )
            branch = "fallback"
        side = int(terms["_side"][best])
        if branch == "goal":
            self._side = 0  # not avoiding: forget the side
            self._turn = 0
            if scan != (0.0, 0.0):
                self._scan = -self._scan  # the other side of the axis at the next ping
        else:
            if side != 0:
                self._side = side  # avoiding: keep passing on this side
            self._turn = int(_turn_sign(yaw_off[best]))  # 0 holds the heading

        def explain(i: int) -> dict:
            return {
                "cost": float(cost[i]),
                "ttc": float(ttc[i]),
                "margin": float(margin[i]),
                "intrusion": float(intrusion[i]),
                "safe": bool(safe[i]),
                **{k: float(v[i]) for k, v in terms.items() if not k.startswith("_")},
            }

        details = {
            "chosen": explain(best),
            "runner_up": explain(runner),
            "weights": dict(self._weighted),
            "side": self._side,
        }
        if s.explain:  # the unsafe candidates' scores too, for the figure only
            g_ttc, g_cost = ttc.copy(), cost.copy()
            unscored = np.flatnonzero(np.isnan(cost))
            self._score(
                s,
                vel,
                unscored,
                (pts, pvel, prad),
                {**terms, "clearance": terms["clearance"].copy()},
                g_cost,
                (g_ttc, margin.copy(), intrusion.copy()),
            )
            details["grid"] = {
                "velocities": vel,
                "speed": np.linalg.norm(vel, axis=1),
                "yaw_offset": yaw_off,
                "pitch_offset": pitch_off,
                "safe": safe,
                "ttc": g_ttc,
                "cost": g_cost,
                "chosen": best,
                "runner_up": runner,
            }
        count = 0 if safe[best] else int(s.checker.counts(vel[best : best + 1])[0])
        return Decision(vel[best], branch, count, n, details)

    def _known(self, s: Situation, first: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``representatives`` of the points but the first-seen ones (``first``, rows of
        ``_first_seen``), whose clearance is ``unknown_clearance``."""
        points, velocities, radii = s.points, s.point_velocities, s.point_radii
        if len(first):
            known = np.ones(len(points), dtype=bool)
            known[first] = False
            points, velocities, radii = points[known], velocities[known], radii[known]
        return representatives(points, velocities, radii, self.max_representatives)

    def _rank_unsafe(
        self,
        s: Situation,
        vel: FloatArray,
        masks: tuple[np.ndarray, np.ndarray, np.ndarray],
        terms: dict[str, FloatArray],
        cost: FloatArray,
        out: tuple[FloatArray, FloatArray, FloatArray],
    ) -> tuple[int, int]:
        """The first two candidates by: below the surface, clear of it (``masks`` =
        wet, under, looked), the intrusion into the spheres of radius r itself (the
        widening for uncertain velocities must not outrank the surfaces the vehicle is
        about to touch), heading where the sonar looked (``looked_at``), then the
        intrusion into the widened spheres, the most time, the largest margin, J; all
        against a four times finer cloud. Each key is computed only for the rows still
        among the first two (ties kept) by the keys before it, so the result is that of
        ``first_two`` over every row; with ``s.explain`` every row keeps every key.
        ``out`` = (ttc, margin, intrusion), in place, for those rows."""
        ttc, margin, intrusion = out
        compiled = s.config.implementation == "compiled"
        reps = representatives(
            s.points, s.point_velocities, s.point_radii, 4 * self.max_representatives
        )
        hard = representatives(
            s.points,
            s.point_velocities,
            np.full(len(s.points), s.safety_radius),
            4 * self.max_representatives,
        )
        escape = ESCAPE_STEPS * s.dt

        def conflict(term: str, r: np.ndarray) -> FloatArray:
            return conflict_term(
                term, s.position, vel[r], *reps, s.horizon, escape, compiled=compiled
            )

        def near(stand_ins: tuple[FloatArray, ...], r: np.ndarray) -> FloatArray:
            return near_term_intrusion(s.position, vel[r], *stand_ins, escape, compiled=compiled)

        def scored(r: np.ndarray) -> FloatArray:
            self._cost(s, r, terms, margin, cost)
            return cost[r]

        wet, under, looked = masks
        stages = (
            lambda r: ~wet[r],
            lambda r: ~under[r],
            lambda r: np.round(near(hard, r), 3),
            lambda r: ~looked[r],
            lambda r: np.round(_store(intrusion, r, near(reps, r)), 3),
            lambda r: -np.round(np.minimum(_store(ttc, r, conflict("ttc", r)), s.horizon), 6),
            lambda r: -np.round(_store(margin, r, conflict("margin", r)), 6),
            scored,
        )
        rows = np.arange(len(vel))
        keys: list[np.ndarray] = []
        for key in stages:
            keys.append(key(rows))
            if not s.explain:  # with it, every key of every row: the figure shows them
                kept = _among_first_two(tuple(keys), compiled)
                rows, keys = rows[kept], [k[kept] for k in keys]
        best, runner = first_two(tuple(keys), compiled)
        return int(rows[best]), int(rows[runner])

    def _search(
        self,
        s: Situation,
        vel: FloatArray,
        under: np.ndarray,
        bound: FloatArray,
        reps: tuple[FloatArray, FloatArray, FloatArray],
        terms: dict[str, FloatArray],
        out: tuple[np.ndarray, FloatArray, FloatArray, FloatArray, FloatArray],
    ) -> None:
        """Check and score the candidates in order of ``bound``, in growing batches, until
        the bound left exceeds the runner-up's cost; ``out`` = (safe, ttc, margin,
        intrusion, cost), in place."""
        safe, ttc, margin, intrusion, cost = out
        n = len(vel)
        taken = np.zeros(n, dtype=bool)
        lo, batch = 0, n if s.explain else _FIRST_BATCH
        while lo < n:
            rows = np.flatnonzero(_lowest(bound, lo + batch) & ~taken)  # the next batch
            taken[rows] = True
            rows = rows[under[rows]]
            safe[rows] = s.checker.safe_mask(vel[rows])
            self._score(s, vel, rows[safe[rows]], reps, terms, cost, (ttc, margin, intrusion))
            lo, batch = lo + batch, min(2 * batch, _MAX_BATCH)
            found = cost[safe]
            if lo < n and len(found) >= 2:
                runner_cost = np.partition(found, 1)[1]
                if bound[~taken].min() > runner_cost + 1e-9:
                    break

    @staticmethod
    def _compiled_search(s: Situation) -> bool:
        """The whole search in one kernel: the compiled implementation, with points."""
        compiled = s.config.implementation == "compiled"
        return compiled and isinstance(s.checker, CompiledChecker) and len(s.points) > 0

    def _search_compiled(
        self,
        s: Situation,
        vel: FloatArray,
        under: np.ndarray,
        bound: FloatArray,
        reps: tuple[FloatArray, FloatArray, FloatArray],
        terms: dict[str, FloatArray],
        out: tuple[np.ndarray, FloatArray, FloatArray, FloatArray, FloatArray],
    ) -> None:
        """``_search`` in one call of ``_kernels.search``: the candidates in buckets of
        their bound, the rows that can be neither the best nor the runner-up skipped."""
        from evade3d.control import _kernels

        _kernels.search(
            bound, under, *(np.ascontiguousarray(a, dtype=float) for a in (s.position, vel)),
            s.checker.traversal(), *(np.ascontiguousarray(a, dtype=float) for a in reps),
            float(s.horizon), float(ESCAPE_STEPS * s.dt), float(s.point_radii.min()),
            self._weights, tuple(terms[k] for k, _ in self._weighted), self._clearance_row,
            1 if s.explain else max(1, len(vel) // _BUCKET_ROWS), s.explain, *out,
        )  # fmt: skip

    @staticmethod
    def _conflicts(
        s: Situation, vel: FloatArray, reps: tuple[FloatArray, FloatArray, FloatArray]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``conflict_times`` of candidates ``vel`` against the stand-ins ``reps``."""
        compiled = s.config.implementation == "compiled"
        return conflict_times(
            s.position, vel, *reps, s.horizon, ESCAPE_STEPS * s.dt, compiled=compiled
        )

    def _bound(self, s: Situation, terms: dict[str, FloatArray]) -> FloatArray:
        """J without its clearance term, per candidate (a lower bound on J)."""
        if s.config.implementation == "compiled":
            from evade3d.control import _kernels

            out = np.empty(len(terms["clearance"]))
            weighted = tuple(terms[k] for k, _ in self._weighted)
            _kernels.cost_bound(self._weights, weighted, self._clearance_row, out)
            return out
        return sum(wk * terms[k] for k, wk in self._weighted if k != "clearance")

    def _cost(
        self,
        s: Situation,
        rows: np.ndarray,
        terms: dict[str, FloatArray],
        margin: FloatArray,
        cost: FloatArray,
    ) -> None:
        """Clearance and J of the candidates ``rows`` from their ``margin``, in place."""
        if len(s.points):
            terms["clearance"][rows] = np.clip(1.0 - margin[rows] / s.point_radii.min(), 0, None)
        else:
            terms["clearance"][rows] = 0.0
        cost[rows] = sum(wk * terms[k][rows] for k, wk in self._weighted)

    def _score(
        self,
        s: Situation,
        vel: FloatArray,
        rows: np.ndarray,
        reps: tuple[FloatArray, FloatArray, FloatArray],
        terms: dict[str, FloatArray],
        cost: FloatArray,
        out: tuple[FloatArray, FloatArray, FloatArray],
    ) -> None:
        """Conflict times, clearance and cost J of the candidates ``rows``, in place."""
        if len(rows) == 0:
            return
        ttc, margin, intrusion = out
        if s.config.implementation == "compiled" and len(s.points):
            from evade3d.control import _kernels

            _kernels.score(
                *(np.ascontiguousarray(a, dtype=float) for a in (s.position, vel)),
                rows,
                *(np.ascontiguousarray(a, dtype=float) for a in reps),
                float(s.horizon),
                float(ESCAPE_STEPS * s.dt),
                float(s.point_radii.min()),
                self._weights,
                tuple(terms[k] for k, _ in self._weighted),
                self._clearance_row,
                ttc,
                margin,
                intrusion,
                cost,
            )
            return
        ttc[rows], margin[rows], intrusion[rows] = self._conflicts(s, vel[rows], reps)
        self._cost(s, rows, terms, margin, cost)

    @staticmethod
    def _moving(s: Situation) -> bool:
        """Some point is faster than ``MOVING_SPEED`` (on a moving obstacle)."""
        if not len(s.points):
            return False
        return bool((np.linalg.norm(s.point_velocities, axis=1) > MOVING_SPEED).any())

    @staticmethod
    def _clear_of_surface(s: Situation, vel: FloatArray) -> np.ndarray:
        """Candidates after which the vehicle can still level off r below ``min_depth``:
        climbing at v_z for this step and then while the pitch comes back to level at the
        turn-rate limit (|θ|/α), it must not rise above min_depth + r. Where the vehicle
        is already shallower than that, the candidates that do not climb pass."""
        floor = s.config.min_depth
        if floor is None:
            return np.ones(len(vel), dtype=bool)
        top = floor + s.safety_radius
        if s.config.implementation == "compiled":
            from evade3d.control import _kernels

            out = np.empty(len(vel), dtype=bool)
            z0, rate = float(s.position[2]), float(s.limits.max_turn_rate)
            _kernels.clear_of_surface(vel, z0, float(s.dt), rate, float(top), out)
            return out
        speed = np.maximum(np.linalg.norm(vel, axis=1), 1e-12)
        climb = np.maximum(-vel[:, 2], 0.0)  # m/s upward (z down)
        level_time = np.arcsin(np.clip(climb / speed, 0.0, 1.0)) / s.limits.max_turn_rate
        z_end = s.position[2] - climb * (s.dt + level_time)
        return (z_end >= top) | ((climb == 0.0) & (s.position[2] < top))

    @staticmethod
    def _below_surface(s: Situation, vel: FloatArray) -> np.ndarray:
        """Candidates that end the step at or below ``min_depth`` (z down). If the vehicle
        is already above it, those that descend the most are kept as well."""
        floor = s.config.min_depth
        if floor is None:
            return np.ones(len(vel), dtype=bool)
        ok = s.position[2] + vel[:, 2] * s.dt >= floor
        return ok | (vel[:, 2] >= vel[:, 2].max() - 1e-9) if not ok.any() else ok

    def _terms(
        self,
        s: Situation,
        vel: FloatArray,
        yaw_off: FloatArray,
        goal_conflicts: bool,
        first: np.ndarray,
    ) -> dict[str, FloatArray]:
        """Every cost term but clearance (which needs the points' motion), per candidate;
        ``first``: the rows of ``_first_seen``."""
        terms = self._command_terms(s, vel, yaw_off, goal_conflicts)
        terms["watch"] = self._watch(s, vel)
        terms["unknown_clearance"] = self._unknown_clearance(s, vel, first)
        return terms

    def _command_terms(
        self,
        s: Situation,
        vel: FloatArray,
        yaw_off: FloatArray,
        goal_conflicts: bool,
    ) -> dict[str, FloatArray]:
        """The terms of the command and the goal alone (``_TERMS``), per candidate."""
        lim = s.limits
        g = s.goal - s.position
        g_hat = g / max(vector_norm(g), 1e-9)
        v_norm = vector_norm(s.velocity)
        h = s.velocity / v_norm if v_norm > 0 else g_hat
        colregs = goal_conflicts and self._moving(s)
        if s.config.implementation == "compiled":
            from evade3d.control import _kernels

            out = np.empty((len(_TERMS), len(vel)))
            z0, zd = float(s.position[2]), s.designated_depth
            _kernels.cost_terms(
                vel, vel @ h, vel @ g_hat, yaw_off, v_norm, float(lim.max_speed),
                max(s.turn_limit, 1e-12), max(lim.max_accel * s.dt, 1e-12),
                0.5 * s.turn_limit, colregs, float(self._turn),
                zd is not None, z0, float(zd or 0.0), abs(z0 - (zd or 0.0)),
                float(lim.max_speed * s.dt), float(s.dt), float(g_hat[0]), float(g_hat[1]),
                float(self._side), out,
            )  # fmt: skip
            return dict(zip(_TERMS, out, strict=True))
        turn_sign = _turn_sign(yaw_off)
        speed = np.linalg.norm(vel, axis=1)
        cos_turn = np.clip(vel @ h / np.maximum(speed, 1e-12), -1.0, 1.0)
        terms = {
            "progress": 1.0 - vel @ g_hat / lim.max_speed,
            "turn": np.arccos(cos_turn) / max(s.turn_limit, 1e-12),
            "speed_change": np.abs(speed - v_norm) / max(lim.max_accel * s.dt, 1e-12),
            "pace": 1.0 - speed / lim.max_speed,
        }
        # 0 for a starboard turn of at least α·dt/2, 1/2 straight or pitch only, 1 port
        starboard = np.clip(yaw_off / (0.5 * s.turn_limit), -1.0, 1.0)
        terms["colregs"] = 0.5 * (1.0 - starboard) if colregs else np.zeros(len(vel))
        terms["reversal"] = (
            ((turn_sign != 0) & (turn_sign != self._turn)).astype(float)
            if self._turn
            else np.zeros(len(vel))
        )
        if s.designated_depth is not None:
            z0 = s.position[2]
            zd = s.designated_depth
            terms["depth"] = (np.abs(z0 + vel[:, 2] * s.dt - zd) - abs(z0 - zd)) / (
                lim.max_speed * s.dt
            )
        else:
            terms["depth"] = np.zeros(len(vel))
        g_h = np.array([g_hat[0], g_hat[1], 0.0])
        cross_z = g_h[0] * vel[:, 1] - g_h[1] * vel[:, 0]  # > 0: starboard of the goal line
        side = np.where(np.abs(cross_z) > 1e-6 * np.maximum(speed, 1e-9), np.sign(cross_z), 0)
        terms["side"] = (
            ((side != 0) & (side != self._side)).astype(float)
            if self._side
            else (np.zeros(len(vel)))
        )
        terms["_side"] = side
        return terms

    @staticmethod
    def _unknown_clearance(s: Situation, vel: FloatArray, rows: np.ndarray) -> FloatArray:
        """The clearance term of the first-seen points (``rows``, ``_first_seen``) over
        the next ``FIRST_FIT_PINGS`` + ``ESCAPE_STEPS`` steps only (their velocity is
        learnt while they stay in view); those that no candidate can come within 2r of
        in that time left out (their term is 0)."""
        if not len(rows):
            return np.zeros(len(vel))
        escape = (FIRST_FIT_PINGS + ESCAPE_STEPS) * s.dt
        r_min = float(s.point_radii.min())
        rel = s.points[rows] - s.position
        reach = (s.limits.max_speed + np.linalg.norm(s.point_velocities[rows], axis=1)) * escape
        near = np.sqrt(np.einsum("nk,nk->n", rel, rel)) - s.point_radii[rows] - reach < r_min
        if not near.any():
            return np.zeros(len(vel))
        rows = rows[near]
        reps = representatives(
            s.points[rows], s.point_velocities[rows], s.point_radii[rows], WATCHED
        )
        compiled = s.config.implementation == "compiled"
        margin = conflict_term("margin", s.position, vel, *reps, escape, compiled=compiled)
        return np.clip(1.0 - margin / r_min, 0.0, None)

    @staticmethod
    def _watch(s: Situation, vel: FloatArray) -> FloatArray:
        """The ``watch`` term: ``out_of_view`` of the points of unknown velocity
        (perception's low confidence, at most ``WATCHED`` of them); 0 where the field
        of view is not known or every velocity is."""
        rows = _watched(s)
        if not len(rows):
            return np.zeros(len(vel))
        rows = rows[:: max(1, -(-len(rows) // WATCHED))]  # at most WATCHED, evenly spread
        compiled = s.config.implementation == "compiled"
        pts = np.ascontiguousarray(s.points[rows])
        return out_of_view(s.position, vel, s.dt, pts, s.field_of_view, compiled=compiled)
