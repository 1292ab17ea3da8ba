"""Tracks of obstacles across pings: association, birth, death, velocity per track.

A track keeps its clouds of the last ``memory_time`` seconds, inertial frame, each with
its time, and a velocity filter (``kalman.VelocityKF``). Where a cloud is *now* is
where it was plus the track's velocity times its age. Per ping (``Tracker.step``):

1. predict every track's filter to the ping time;
2. association cost of cluster c to track k: the median distance from c's points to
   k's newest cloud moved on to now, or from that cloud's points to c if smaller (the
   part of the obstacle both see: an obstacle coming into view shows more of itself
   every ping, and the newly seen parts are no offset; measured with the dense sonar:
   a box first seen as 107 points at the 120 m range, then as 1,645, was 16 m from
   them by the first median and 3.5 m by the second, beyond the 10 m gate, so it was
   born again as a track with no velocity). Only where the clustering distance is at
   most ``segmentation.OBLIQUE_MAX``: a coarser cluster may hold several obstacles
   (the paper's 18° beams join 47 m at 100 m), so a track inside it need not be it
   (measured, paper sonar, 150 gap episodes: static points with a false speed above
   0.2 m/s rose from 6.5 to 9.0 % with the rule at every range). Where those clusters
   are resolved, with a ``field_of_view`` two more, for a face far larger than the
   sonar's footprint, of which a turning or pitching vehicle sees another patch every
   ping (measured on paper-2-dense, the tunnel's 175 × 100 m faces: one new track per
   ping, none reaching the three pings of a fit, every remembered point grown by
   max_speed × age, 2 of 20 seeds timed out):
   - the same medians over the part both pings could see: the track's points inside
     this ping's field of view, the cluster's points inside the track's newest ping's
     (at that ping's pose, moved back by the track's velocity), each if there are at
     least ``MIN_OVERLAP`` (measured before: a patch sharing a 10 m strip with the one
     before was 12.7 m from it by the medians against a 10.1 m gate);
   - the contact cost of an adjacent patch: where at least ``MIN_OVERLAP`` of the
     cluster's points are within ``OBLIQUE_MAX`` of the track's (as far as the
     segmentation joins beams on one surface), the median distance of those points from
     the track's surface along its normals there, if it is within the clustering
     distance (patches meeting along an edge and sharing nothing; measured before, a
     tunnel wall's patches in paper-2-dense were 10.7-16.5 m apart by the medians
     against a 10 m gate).
   Gate: the clustering distance at the cluster's range plus three standard deviations
   of that prediction (velocity std × age); one-to-one assignment by
   ``scipy.optimize.linear_sum_assignment``;
3. a cluster left over that falls within the gate of a matched track is a fragment of
   it (an oblique wall split by the clustering rule) and joins its measurement; a
   track left over that a matched cluster sees again (by the medians, not the contact
   cost: an adjacent patch does not show the track's points) is a duplicate and is
   dropped (merge), its velocity estimate fused into the track of that cluster where
   consistent (``VelocityKF.absorb``; traced, dense `overtaking` 18: two faces' tracks
   of one box, the one that knew its motion along the face dropped, the survivor
   forgotten out of view; docs/evade3d-method.md); every other cluster is born as a
   new track;
4. estimate each matched track's velocity (``registration``: ``surface``,
   ``point-to-plane`` or ``point-to-point``) and fuse it in its filter, unless its
   speed along an observed direction exceeds the known maximum obstacle speed by more
   than three of its standard deviations (then the fit is wrong). A track no model fits
   (a few beams a ping) takes the straight-line velocity of its last ``MODEL_PINGS``
   clouds' centroids (``centroid_fit``, at least ``CENTROID_PINGS``) if that motion is
   significant (χ² over 99.9 %, its variance the centroids' scatter plus a bias of one
   beam spacing at the track's range over the window's span), its variances times the
   clouds it used, like the primitives' (measured, paper sonar, 5 moving classes ×
   1,000: 2 collisions before, 0 since; the three before were boxes and a cylinder
   moving at 5.1-5.7 m/s seen by 1-12 beams a ping, taken as still);
5. tracks not seen for their memory time die: ``memory_time``, or
   ``static_memory_time`` for a track whose velocity is known (``Track.known``: within
   10 % of the prior std along the directions its fits observe), static or moving. Its
   clouds are kept as long, so a wall the vehicle turned away from is remembered
   (measured, dense sonar's 50° view, 100 gap episodes: 60 s for static tracks took the
   goal from 26 to 53 and collisions from 38 to 10; 30 s for every track, 48 and 21),
   and so is an obstacle moving beside it out of view, predicted by its velocity
   (measured with static tracks only, dense sonar, 200 per moving class: a cylinder
   overtaken at 5 m/s, its velocity known, was forgotten 10 s after the 50° view lost
   it and the vehicle turned back into it; collisions in 1,000: 3 before, 1 since;
   timeouts 1 before, 2 since; side flips 4.3 and 3.8 %; the paper sonar's 5,000 moving
   and 1,400 nominal episodes had the same outcomes). The filter's process noise widens an
   unseen track's velocity, so a track stops being known, and dies, before
   ``static_memory_time`` if its velocity was not known well: a wall seen in 8 pings is
   remembered 36 s of 60 (tests/perception/test_tracking.py).

Normals. Each stored cloud has a surface normal per point (the memory and the widening
of ``tracked`` take the velocity uncertainty along it): the fitted primitive's where a
fit explained the cloud — its newest and the earlier ones of its window — else the
cloud's own local geometry (``local_normals``), else the view direction. Measured with
the view direction alone: a static face 40-55° off the sonar's axis, its velocity along
its normal known (σ 0.11 m/s), kept the tangents' prior (σ 2.5 m/s) along the view
direction in the two clouds before its first fit: 5 s after it left the view, the
radius of 10 % of its remembered points was beyond r + 46.6 m (now r + 4.0 m at most).

Dense clouds. A track stores at most ``MAX_TRACK_POINTS`` points of each ping (a fixed
pseudo-random subset, like a sparser sonar: the fits, the association cost and the
memory see those; measured: a moving primitive on a few hundred points per ping is
within the noise of one on all) and at most ``MAX_TRACK_CLOUDS`` clouds: the newest
``MODEL_PINGS`` and older ones at least the track's memory time / (``MAX_TRACK_CLOUDS``
− ``MODEL_PINGS``) apart (a 12 Hz sonar would otherwise hold 120 clouds per track).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment

from evade3d.perception._validate import FloatArray
from evade3d.perception.kalman import GATE_CHI2, VelocityKF
from evade3d.perception.outline import outline_directions, outline_motion
from evade3d.perception.registration import (
    FIT_SIGMAS,
    FIT_SLACK,
    LINEAR_RATIO,
    NORMAL_NEIGHBOURS,
    PLANAR_RATIO,
    VelocityFit,
    fit_surface,
    median,
    point_to_plane,
    point_to_point,
    row_norms,
    unit_rows,
)
from evade3d.perception.segmentation import (
    CLUSTER_FACTOR,
    CLUSTER_FLOOR,
    OBLIQUE_MAX,
    BeamGrid,
    cluster_distance,
)

MODEL_PINGS = 6  # clouds of a track an estimate uses (the newest and five before)
MAX_TRACK_POINTS = 256  # points of one ping a track stores, at most (module docstring)
MAX_TRACK_CLOUDS = 24  # clouds a track stores, at most
KNOWN_UPDATES = 3  # estimates before a track's velocity can be known
KNOWN_CONFIDENCE = 0.9  # and it within 10 % of the prior std
GATE_SIGMAS = 3.0
CENTROID_PINGS = 4  # pings of a track's centroid regression, at least
CENTROID_CHI2 = GATE_CHI2[3]  # χ²(3) at 99.9 %: a centroid motion below it is taken as none
MIN_OVERLAP = 6  # points in the part both pings could see, at least, to compare there
BRUTE_FORCE_PAIRS = 65_536  # query × reference points up to which local normals' k-NN is
# brute force (in the same call as the normals)
EDGE_BEAMS = 2  # beams around an outline point where a nearer cluster occludes its edge
GRID_PAIRS = 16_384  # query × reference points above which ``nearest`` uses the grid
_NO_MATCH = 1e9

FieldOfView = Callable[..., np.ndarray]
"""(position (3,), yaw, pitch, points (n, 3)[, reach (n,) m]) -> (n,) bool: which points
the sonar could see from that pose, ignoring occlusion (``Sonar.in_field_of_view``); with
``reach``, in view by at least that margin (``tracked.FieldOfView``, for the outline)."""


def nearest(ref: FloatArray, query: FloatArray, k: int = 1) -> tuple[FloatArray, np.ndarray]:
    """``cKDTree(ref).query(query, k)``: the distances and indices, (n,) for k = 1, else
    (n, k), of the k points of ``ref`` (m, 3) nearest to each of ``query`` (n, 3), in numba
    (the same distances and, but for equally near points, indices; no tree to build): up
    to n·m = ``GRID_PAIRS`` by brute force (``_kernels.nearest``; measured: 6 against 60
    us at 50 × 50 points), else on a uniform grid (``_kernels.grid_nearest``; measured,
    points on a cylinder: 80 against 165 us brute force at 256 × 256, 72 against 102 at
    128 × 256, 31 against 27 at 100 × 100; 5.1 against cKDTree's 10.8 ms for 29k
    queries in 256 points, 0.9 against 5.8 ms for 256 queries in 29k, k = 10)."""
    from evade3d.perception import _kernels  # numba: imported on first use only

    ref, query = np.ascontiguousarray(ref), np.ascontiguousarray(query)
    if len(ref) * len(query) > GRID_PAIRS:
        d, j = _kernels.grid_nearest(ref, query, k, np.inf)
    else:
        d, j = _kernels.nearest(ref, query, k)
    return (d[:, 0], j[:, 0]) if k == 1 else (d, j)


def local_normals(
    points: FloatArray,
    cluster: FloatArray,
    sensor: FloatArray,
    radius: FloatArray,
    compiled: bool = True,
) -> FloatArray:
    """(n, 3) unit surface normals at ``points`` from their ping's whole ``cluster``: the
    least-variance axis of the ``NORMAL_NEIGHBOURS`` nearest cluster points where all of
    them are within ``radius`` (n,) m and spread as a patch of surface
    (``registration.PLANAR_RATIO``, ``LINEAR_RATIO``); elsewhere (a column of beams, an
    isolated hit, a sparse sonar) the view direction from ``sensor``. ``compiled``: the
    scatter and its eigen-decomposition in numba (``_kernels.planar_normals``: Jacobi
    rotations, equal to rounding; a normal's sign may differ), else numpy's; up to
    ``BRUTE_FORCE_PAIRS`` point pairs with the neighbours in the same call
    (``_kernels.local_normals``)."""
    k = NORMAL_NEIGHBOURS
    brute = len(cluster) * len(points) <= BRUTE_FORCE_PAIRS
    if compiled and brute and len(cluster) >= k and len(points):
        from evade3d.perception import _kernels  # numba: imported on first use only

        ref, query = np.ascontiguousarray(cluster), np.ascontiguousarray(points)
        origin = np.ascontiguousarray(sensor, dtype=np.float64)
        return _kernels.local_normals(ref, query, origin, radius, k, PLANAR_RATIO, LINEAR_RATIO)
    view = unit_rows(points - sensor)
    if len(cluster) < k or not len(points):
        return view
    d, j = nearest(cluster, points, k)
    full = d[:, -1] <= radius
    if not full.any():
        return view
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        rows = np.flatnonzero(full)
        _kernels.planar_normals(cluster, j[rows], rows, view, PLANAR_RATIO, LINEAR_RATIO)
        return view
    nb = cluster[j[full]]
    dev = nb - nb.mean(axis=1, keepdims=True)
    lam, vec = np.linalg.eigh(np.einsum("nki,nkj->nij", dev, dev))  # ascending
    planar = (lam[:, 0] <= PLANAR_RATIO * lam[:, 1]) & (lam[:, 1] >= LINEAR_RATIO * lam[:, 2])
    rows = np.flatnonzero(full)[planar]
    view[rows] = vec[planar, :, 0]
    return view


def thin(idx: np.ndarray, cap: int = MAX_TRACK_POINTS) -> np.ndarray:
    """At most ``cap`` of the indices ``idx``, a fixed pseudo-random subset in order."""
    if len(idx) <= cap:
        return idx
    return idx[_thinned(len(idx), cap)]


@functools.lru_cache(maxsize=256)
def _thinned(n: int, cap: int) -> np.ndarray:
    """``thin``'s positions among n, read-only: drawn once per n (a ping thins each
    cluster up to three times: its costs, its cloud, its ranges)."""
    pick = np.sort(np.random.default_rng(n).choice(n, cap, replace=False))
    pick.setflags(write=False)
    return pick


def pieces(a: np.ndarray, sizes: list[int]) -> list[np.ndarray]:
    """``a`` cut into consecutive views of ``sizes`` rows (``np.split`` at their ends,
    without its overhead)."""
    ends = np.cumsum(sizes).tolist()
    return [a[end - size : end] for size, end in zip(sizes, ends, strict=True)]


@dataclass(eq=False)
class Cloud:
    """One ping's points of a track, inertial frame, the time seen and the sensor position;
    ``normals`` (n, 3) from the velocity fit of that ping, else from the ping's own
    local geometry (``local_normals``), else the view directions;
    ``pose`` the sensor's (yaw, pitch) [rad] at that ping, when known; ``radius`` (n,) m
    the joining distance of its points' neighbourhoods (``Tracker._cloud``); ``outline``
    (n, 3) the outward direction of the cloud's outline at its points on it, else 0
    (``outline.outline_directions``), None when the tracker does not take it."""

    time: float
    points: FloatArray  # (n, 3)
    sensor: FloatArray  # (3,)
    normals: FloatArray | None = None
    pose: tuple[float, float] | None = None
    radius: FloatArray | None = None
    outline: FloatArray | None = None
    occluded: np.ndarray | None = None  # (n,) on the outline, another cluster nearer beside it

    def surface_normals(self) -> FloatArray:
        if self.normals is not None:
            return self.normals
        return unit_rows(self.points - self.sensor)


@dataclass(eq=False)
class Track:
    """One obstacle: its recent clouds and its velocity filter."""

    id: int
    born: float
    kf: VelocityKF
    time: float  # the filter's time
    clouds: deque[Cloud] = field(default_factory=deque)
    last_fit: VelocityFit | None = None
    _confidence: tuple = field(default=(None, None, 0.0), init=False, repr=False)  # P, fit, value

    @property
    def last_seen(self) -> float:
        return self.clouds[-1].time

    @property
    def updates(self) -> int:
        """Velocity estimates fused so far."""
        return self.kf.updates

    @property
    def velocity(self) -> FloatArray:
        return self.kf.v

    @property
    def velocity_covariance(self) -> FloatArray:
        return self.kf.P

    def now(self, cloud: Cloud, time: float) -> FloatArray:
        """(n, 3) the cloud's points moved on to ``time`` with the track's velocity."""
        return cloud.points + self.kf.v * (time - cloud.time)

    def known(self) -> bool:
        """At least ``KNOWN_UPDATES`` estimates and ``confidence`` at least
        ``KNOWN_CONFIDENCE`` (which falls while it is unseen), whatever its speed."""
        return self.updates >= KNOWN_UPDATES and self.confidence() >= KNOWN_CONFIDENCE

    def confidence(self) -> float:
        """1 − (largest velocity std along the last fit's observable directions / prior
        std), in [0, 1]; 0 before any fit. Directions no fit observes are left out:
        motion along a surface does not move it. Kept until the filter's P or the last
        fit is replaced (neither is changed in place; asked ~10 times a ping)."""
        fit, P = self.last_fit, self.kf.P
        cached_P, cached_fit, value = self._confidence
        if P is cached_P and fit is cached_fit:
            return value
        if fit is None or fit.directions.shape[1] == 0:
            value = 0.0
        else:
            std = float(self.kf.std_along(fit.directions.T).max())
            value = min(max(1.0 - std / math.sqrt(self.kf.prior_var), 0.0), 1.0)
        self._confidence = (P, fit, value)
        return value


@dataclass(frozen=True)
class TrackerConfig:
    ray_spacing: float  # rad, Δα of the sonar
    max_speed: float  # m/s, known maximum obstacle speed: prior std = max_speed / 2
    accel_std: float  # m/s², process noise of the velocity filter
    memory_time: float  # s, T: clouds kept, and life of an unseen track
    registration: str  # "surface", "point-to-plane" or "point-to-point"
    lag_steps: int = 2  # k_d of the point-to-point estimator
    noise: float = 0.05  # m, sensor noise: floor of every residual scale
    static_memory_time: float | None = None  # s, T of a known track (None: memory_time)
    outline: bool = True  # store each cloud's outline directions (``outline``)
    outline_motion: bool = True  # and fuse its motion where a fit sees none (``outline``)
    merge_velocity: bool = True  # a dropped duplicate's velocity fused into its survivor


def _joined(clusters: list[np.ndarray], rows: list[int]) -> np.ndarray:
    """The sorted indices of the points of the clusters ``rows`` (each cluster's sorted
    already: one is itself)."""
    if len(rows) == 1:
        return clusters[rows[0]]
    return np.sort(np.concatenate([clusters[r] for r in rows]))


def _loop_costs(
    seen: list[FloatArray],
    moved: list[FloatArray],
    normals: list[FloatArray],
    reach: FloatArray,
    sigma: FloatArray,
    in_now: list[np.ndarray | None],
    in_then: list[np.ndarray | None],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``Tracker._costs``' loop in Python: the clusters' points ``seen``, the tracks'
    newest points ``moved`` on to now with their ``normals``, the clusters' joining
    distances ``reach``, the tracks' prediction std ``sigma`` [m] and ``_overlaps``."""
    m, n = len(seen), len(moved)
    cost = np.full((m, n), np.inf)
    same = np.full((m, n), np.inf)
    gate = np.zeros((m, n))
    every = np.concatenate(seen)
    ends = np.cumsum([len(q) for q in seen])
    for c in range(n):
        ahead_all, near_all = nearest(moved[c], every)  # cluster -> track
        now_enough = in_now[c] is not None and in_now[c].sum() >= MIN_OVERLAP
        for r, q in enumerate(seen):
            rows = slice(ends[r] - len(q), ends[r])
            ahead, near = ahead_all[rows], near_all[rows]
            same[r, c] = median(ahead)
            contact = np.inf
            if reach[r] <= OBLIQUE_MAX:  # a resolved cluster: containment is identity
                back, _ = nearest(q, moved[c])  # track -> cluster
                same[r, c] = min(same[r, c], median(back))
                if now_enough:
                    same[r, c] = min(same[r, c], median(back[in_now[c]]))
                if in_then[c] is not None and in_then[c][rows].sum() >= MIN_OVERLAP:
                    same[r, c] = min(same[r, c], median(ahead[in_then[c][rows]]))
                touch = ahead <= OBLIQUE_MAX  # where the two patches meet
                if touch.sum() >= MIN_OVERLAP:
                    j = near[touch]
                    off = median(np.abs(np.sum(normals[c][j] * (q[touch] - moved[c][j]), axis=1)))
                    if off <= reach[r]:  # on the track's surface
                        contact = off
            cost[r, c] = min(same[r, c], contact)
            gate[r, c] = reach[r] + GATE_SIGMAS * sigma[c]
    return cost, gate, same


def _overlap_masks(
    in_now: list[np.ndarray | None],
    in_then: list[np.ndarray | None],
    moved: list[FloatArray],
    every: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``_overlaps``' masks as ``_kernels.association_costs`` takes them: (in_now over all
    tracks' points, which tracks have one, in_then (tracks, ``every``), which have one);
    a missing mask all False."""
    if all(x is None for x in in_now + in_then):  # nothing compared (not wanted)
        nothing, then = np.zeros(len(in_now), dtype=bool), np.zeros((len(in_now), every), bool)
        return np.zeros(sum(len(p) for p in moved), dtype=bool), nothing, then, nothing
    now_ok = np.array([x is not None for x in in_now])
    then_ok = np.array([x is not None for x in in_then])
    now = [
        x if x is not None else np.zeros(len(p), dtype=bool)
        for x, p in zip(in_now, moved, strict=True)
    ]
    then = np.zeros((len(in_then), every), dtype=bool)
    for c in np.flatnonzero(then_ok):
        then[c] = in_then[c]
    return np.concatenate(now), now_ok, then, then_ok


class _Ping(NamedTuple):
    """One ping as the tracker uses it: ``ranges`` (n,) m from the sensor to each point;
    with the beam grid (``Tracker.step``'s ``beams``), ``labels`` (n,) the clusters and
    ``nearest`` (cells,) each beam's nearest point (``_kernels.nearest_per_beam``)."""

    time: float
    sensor: FloatArray
    pose: tuple[float, float] | None
    points: FloatArray
    ranges: FloatArray
    beams: BeamGrid | None = None
    labels: np.ndarray | None = None
    nearest: np.ndarray | None = None


class Tracker:
    """Multi-obstacle tracker; ``step`` once per ping with its clusters. With a
    ``field_of_view`` (and each ping's pose) the association also compares the part of
    a track and a cluster both pings could see (module docstring)."""

    def __init__(self, config: TrackerConfig, field_of_view: FieldOfView | None = None) -> None:
        self.config = config
        self.field_of_view = field_of_view
        self.tracks: list[Track] = []
        self.seen: list[tuple[Track, np.ndarray]] = []  # the last ping's tracks, their points
        self._next_id = 0

    def reset(self) -> None:
        self.tracks = []
        self.seen = []
        self._next_id = 0

    def step(
        self,
        time: float,
        sensor: FloatArray,
        points: FloatArray,
        labels: np.ndarray,
        k: int,
        pose: tuple[float, float] | None = None,
        beams: BeamGrid | None = None,
    ) -> np.ndarray:
        """Update the tracks with one ping's clusters; returns (n,) each point's track id
        (``seen``: each of those tracks and the indices of its points, sorted).
        ``pose``: the sensor's (yaw, pitch) [rad] at this ping, for ``field_of_view``;
        ``beams``: each point's beam, for the outline's occlusion test (``_cloud``)."""
        cfg = self.config
        # unseen for longer than memory_time: dead before association (measured: a box's
        # track matched again 11 s after it was last seen, fitted across the gap)
        self.tracks = [tr for tr in self.tracks if time - tr.last_seen <= self.memory_time(tr)]
        for tr in self.tracks:
            tr.kf.predict(time - tr.time)
            tr.time = time
        order = np.argsort(labels, kind="stable")
        clusters = pieces(order, np.bincount(labels, minlength=k).tolist())
        ping = _Ping(time, sensor, pose, points, row_norms(points - sensor))
        if beams is not None and cfg.outline and cfg.outline_motion:
            from evade3d.perception import _kernels  # numba: imported on first use only

            size = beams.rows * beams.cols
            nearest_point = _kernels.nearest_per_beam(beams.cell, ping.ranges, size)
            ping = ping._replace(beams=beams, labels=labels, nearest=nearest_point)
        cost, gate, same = self._costs(ping, clusters)
        members: dict[int, list[int]] = {}
        if cost.size:
            rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, _NO_MATCH))
            for r, c in zip(rows, cols, strict=True):
                if cost[r, c] <= gate[r, c]:
                    members[c] = [r]
        matched = {r for rs in members.values() for r in rs}
        for r in range(len(clusters)):  # fragments join the matched track nearest to them
            if r in matched or not members:
                continue
            best = min(members, key=lambda c: cost[r, c])
            if cost[r, best] <= gate[r, best]:
                members[best].append(r)
                matched.add(r)
        dup: dict[int, int] = {}  # a duplicate track: the matched cluster nearest to it
        for c in range(len(self.tracks)):
            if c in members:
                continue
            again = [r for r in matched if same[r, c] <= gate[r, c]]
            if again:
                dup[c] = min(again, key=lambda r: same[r, c])
        track_of_point = np.full(len(points), -1, dtype=np.int64)
        self.seen = []
        for c, rs in members.items():
            idx = _joined(clusters, rs)
            cloud = self._cloud(ping, idx)
            self._update(self.tracks[c], cloud, ping.ranges[thin(idx)])
            track_of_point[idx] = self.tracks[c].id
            self.seen.append((self.tracks[c], idx))
        if cfg.merge_velocity:
            track_of = {r: c for c, rs in members.items() for r in rs}
            for d, r in sorted(dup.items()):  # into the track of the cluster it sees again
                self.tracks[track_of[r]].kf.absorb(self.tracks[d].kf)
        survivors = [
            tr
            for c, tr in enumerate(self.tracks)
            if c not in dup and time - tr.last_seen <= self.memory_time(tr)
        ]
        for r, idx in enumerate(clusters):
            if r not in matched:
                tr = Track(
                    id=self._next_id,
                    born=time,
                    time=time,
                    kf=VelocityKF(prior_std=cfg.max_speed / 2.0, accel_std=cfg.accel_std),
                )
                tr.clouds.append(self._cloud(ping, idx))
                self._next_id += 1
                survivors.append(tr)
                track_of_point[idx] = tr.id
                self.seen.append((tr, idx))
        self.tracks = survivors
        return track_of_point

    def _costs(
        self, ping: _Ping, clusters: list[np.ndarray], compiled: bool = True
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(cost, gate, same), each (clusters, tracks): ``same`` the costs of re-seeing
        (the medians, also over the part both pings could see), ``cost`` the smaller of
        that and the contact cost of an adjacent patch of the track's surface (module
        docstring). A track adjacent to a cluster it is not matched to is no duplicate:
        its points are not seen again, so dropping it would forget them. ``compiled``:
        the loop over tracks and clusters in one numba call
        (``_kernels.association_costs``: the same arithmetic), else in Python; either
        way each cluster's joining distance at its median range and the tracks' newest
        clouds moved on in one call each (``_kernels.cluster_reach``, ``moved_clouds``)."""
        from evade3d.perception import _kernels  # numba: imported on first use only

        time, points, ranges = ping.time, ping.points, ping.ranges
        m, n = len(clusters), len(self.tracks)
        if not m or not n:
            return np.full((m, n), np.inf), np.zeros((m, n)), np.full((m, n), np.inf)
        factor = CLUSTER_FACTOR * self.config.ray_spacing  # as cluster_distance multiplies
        sizes = np.array([len(idx) for idx in clusters])
        reach = _kernels.cluster_reach(
            ranges, np.concatenate(clusters), sizes, factor, CLUSTER_FLOOR
        )
        seen = [points[thin(idx)] for idx in clusters]
        every = np.concatenate(seen)  # every cluster's points: one query per track
        newest = [tr.clouds[-1] for tr in self.tracks]
        age = np.array([time - cloud.time for cloud in newest])
        counts = np.array([len(cloud.points) for cloud in newest])
        moved_all, _ = _kernels.moved_clouds(  # Track.now of each newest cloud
            np.concatenate([cloud.points for cloud in newest]),
            np.array([tr.velocity for tr in self.tracks]),
            age,
            counts,
        )
        moved = pieces(moved_all, counts.tolist())
        sigma = np.sqrt(np.linalg.eigvalsh(np.array([tr.kf.P for tr in self.tracks]))[:, -1]) * age
        # only a resolved cluster compares the part both pings could see
        in_now, in_then = self._overlaps(ping, moved, every, any(reach <= OBLIQUE_MAX))
        normals = [cloud.surface_normals() for cloud in newest]
        if compiled:
            return _kernels.association_costs(
                every,
                np.cumsum([len(q) for q in seen]),
                moved_all,
                np.cumsum(counts),
                np.concatenate(normals),
                reach,
                sigma,
                _overlap_masks(in_now, in_then, moved, len(every)),
                (OBLIQUE_MAX, MIN_OVERLAP, GATE_SIGMAS, GRID_PAIRS),
            )
        return _loop_costs(seen, moved, normals, reach, sigma, in_now, in_then)

    def _overlaps(
        self, ping: _Ping, moved: list[FloatArray], every: FloatArray, wanted: bool = True
    ) -> tuple[list[np.ndarray | None], list[np.ndarray | None]]:
        """Per track: which of its newest points, ``moved`` on to now, this ping could
        see; and which of the clusters' points ``every``, moved back by its velocity, its
        newest ping could have seen (None without a ``field_of_view``, the poses or if not
        ``wanted``). One field-of-view test per pose: tracks last seen at one ping share
        its pose."""
        fov, n = self.field_of_view, len(self.tracks)
        if fov is None or ping.pose is None or not wanted:
            return [None] * n, [None] * n
        in_now = pieces(
            fov(ping.sensor, *ping.pose, np.concatenate(moved)), [len(x) for x in moved]
        )
        in_then: list[np.ndarray | None] = [None] * n
        last_seen: dict[float, list[int]] = {}
        for c, tr in enumerate(self.tracks):
            if tr.clouds[-1].pose is not None:
                last_seen.setdefault(tr.clouds[-1].time, []).append(c)
        for cs in last_seen.values():
            then = self.tracks[cs[0]].clouds[-1]
            back = [every - self.tracks[c].kf.v * (ping.time - then.time) for c in cs]
            tests = np.split(fov(then.sensor, *then.pose, np.concatenate(back)), len(cs))
            for c, test in zip(cs, tests, strict=True):
                in_then[c] = test
        return in_now, in_then

    def _cloud(self, ping: _Ping, idx: np.ndarray) -> Cloud:
        """The stored cloud of a track's points ``idx`` (sorted) of this ping: at most
        ``MAX_TRACK_POINTS`` of them, with normals from all of them (``local_normals``,
        neighbours as far apart as segmentation joins points of one surface: the
        clustering distance at each point's range, or ``OBLIQUE_MAX`` on an oblique one;
        measured with the clustering distance alone, 1 m with the dense sonar: beams 50
        deg off a face's normal 1-2 m apart, most neighbourhoods incomplete); that radius
        in one numba call (``_kernels.joining_radius``: ``cluster_distance``'s arithmetic)."""
        time, sensor, pose = ping.time, ping.sensor, ping.pose
        points, ranges = ping.points, ping.ranges
        from evade3d.perception import _kernels  # numba: imported on first use only

        kept = thin(idx)
        own = points[kept]
        factor = CLUSTER_FACTOR * self.config.ray_spacing  # as cluster_distance multiplies
        radius = _kernels.joining_radius(ranges, kept, factor, CLUSTER_FLOOR, OBLIQUE_MAX)
        normals = local_normals(own, own if kept is idx else points[idx], sensor, radius)
        outline = None
        if self.config.outline:
            fov = self.field_of_view
            in_view = None if fov is None or pose is None else functools.partial(fov, sensor, *pose)
            spacing = self.config.ray_spacing
            outline = outline_directions(
                own, sensor, ranges[kept], spacing, normals, in_view, thinned=kept is not idx
            )
        occluded = None
        if outline is not None and ping.nearest is not None:
            rows = np.flatnonzero(outline.any(axis=1))
            occluded = np.zeros(len(own), dtype=bool)
            occluded[rows] = _kernels.occluded(
                kept[rows],
                ping.beams.cell,
                ranges,
                ping.labels,
                np.unique(ping.labels[idx]),
                ping.nearest,
                ping.beams.rows,
                ping.beams.cols,
                EDGE_BEAMS,
            )
        return Cloud(
            time,
            own,
            sensor,
            normals=normals,
            pose=pose,
            radius=radius,
            outline=outline,
            occluded=occluded,
        )

    def memory_time(self, tr: Track) -> float:
        """T of this track: ``static_memory_time`` while its velocity is known
        (``Track.known``), else ``memory_time``."""
        cfg = self.config
        if cfg.static_memory_time is None or not tr.known():
            return cfg.memory_time
        return cfg.static_memory_time

    def _update(self, tr: Track, cloud: Cloud, ranges: FloatArray) -> None:
        cfg = self.config
        time, pts = cloud.time, cloud.points
        tr.clouds.append(cloud)
        memory = self.memory_time(tr)
        while time - tr.clouds[0].time > memory:
            tr.clouds.popleft()
        if len(tr.clouds) > MAX_TRACK_CLOUDS:
            self._space_out(tr)
        history = list(tr.clouds)[-MODEL_PINGS:-1]  # within memory_time, like the memory
        fit = self._estimate(tr, history, time, pts, ranges)
        if fit is None or fit.scale > FIT_SIGMAS * cfg.noise + FIT_SLACK:
            # no estimate, or one whose residuals say it does not explain the cloud
            self._centroid_update(tr, history + [cloud], ranges)
            return
        if _too_fast(fit, cfg.max_speed):
            return  # faster than any obstacle can move: the fit, not the obstacle, is wrong
        tr.last_fit = fit
        tr.clouds[-1].normals = fit.normals
        primitive = fit.model in ("plane", "planes", "cylinder", "sphere")
        if primitive:
            self._share_normals(tr.clouds[-1], history, fit)
        inflation = len(history) + 1 if primitive else 1
        z, directions, variances = fit.velocity, fit.directions, fit.variances
        if primitive and cfg.outline_motion and directions.shape[1] < 3:
            z, directions, variances = _with_outline_motion(
                fit, list(tr.clouds)[-MODEL_PINGS:], cfg.noise
            )
        tr.kf.update(z, directions, variances * inflation)

    def _centroid_update(self, tr: Track, window: list[Cloud], ranges: FloatArray) -> None:
        """A track no model fits (a few beams a ping): its velocity from the straight-line
        regression of its clouds' centroids on time, if that motion is significant."""
        cfg = self.config
        fit = centroid_fit(window, cfg.ray_spacing * median(ranges), cfg.noise)
        if fit is None or _too_fast(fit, cfg.max_speed):
            return
        tr.last_fit = fit
        tr.kf.update(fit.velocity, fit.directions, fit.variances * len(window))

    def _share_normals(
        self, newest: Cloud, history: list[Cloud], fit: VelocityFit, compiled: bool = True
    ) -> None:
        """The earlier clouds a moving primitive explained take its surface normals: a
        plane's at every point, another's at each point's nearest in the newest cloud (the
        earlier point moved on by the fitted velocity) within the joining distance of
        ``_cloud``; elsewhere they keep their own. Measured before, paper-1-dense: the
        tunnel's inner walls seen at grazing incidence (beams 5-10 m apart along them) had
        no local normal at half the points of the two clouds before their first fit, so
        the view direction, with σ 2.9 m/s along it from the tangents' prior, and
        remembered radii to r + 59 m. ``compiled``: the points moved on, their nearest
        and the normals taken in one numba call (``_kernels.shared_normals``)."""
        if fit.model == "plane":
            for cloud in history:
                cloud.normals = np.repeat(fit.normals[:1], len(cloud.points), axis=0)
            return
        sizes = [len(cloud.points) for cloud in history]
        points = np.concatenate([cloud.points for cloud in history])
        ages = np.repeat([newest.time - cloud.time for cloud in history], sizes)
        radius = np.concatenate([cloud.radius for cloud in history])  # all from _cloud
        normals = np.concatenate([cloud.surface_normals() for cloud in history])
        if compiled:
            from evade3d.perception import _kernels  # numba: imported on first use only

            fitted = np.ascontiguousarray(fit.normals)
            v = np.asarray(fit.velocity, dtype=np.float64)
            _kernels.shared_normals(
                newest.points, points, ages, v, radius, normals, fitted, GRID_PAIRS
            )
        else:
            d, j = nearest(newest.points, points + fit.velocity * ages[:, None])  # moved on
            near = d <= radius
            normals[near] = fit.normals[j[near]]
        for cloud, own in zip(history, pieces(normals, sizes), strict=True):
            cloud.normals = own

    def _space_out(self, tr: Track) -> None:
        """Keep the newest ``MODEL_PINGS`` clouds and older ones evenly spaced in time."""
        clouds = list(tr.clouds)
        spacing = self.memory_time(tr) / (MAX_TRACK_CLOUDS - MODEL_PINGS)
        older, kept = clouds[:-MODEL_PINGS], []
        for cloud in older:
            if not kept or cloud.time - kept[-1].time >= spacing:
                kept.append(cloud)
        kept = kept[-(MAX_TRACK_CLOUDS - MODEL_PINGS) :]
        tr.clouds = deque(kept + clouds[-MODEL_PINGS:])

    def _estimate(
        self,
        tr: Track,
        history: list[Cloud],
        time: float,
        pts: FloatArray,
        ranges: FloatArray,
    ) -> VelocityFit | None:
        cfg = self.config
        v = tr.kf.v
        if cfg.registration == "surface":
            return fit_surface(
                [c.points for c in history] + [pts],
                [c.time for c in history] + [time],
                v,
                cfg.noise,
                cfg.max_speed,
                first=tr.last_fit.model if tr.last_fit is not None else None,
            )
        reach = float(cluster_distance(median(ranges), cfg.ray_spacing))  # of a match
        if cfg.registration == "point-to-point":
            if len(history) < cfg.lag_steps:
                return None
            lagged = history[-cfg.lag_steps]
            age = time - lagged.time
            return point_to_point(pts, tr.now(lagged, time), age, v, reach, cfg.noise)
        if not history:
            return None
        target = np.concatenate([tr.now(c, time) for c in history])
        ages = np.concatenate([np.full(len(c.points), time - c.time) for c in history])
        return point_to_plane(pts, target, ages, v, reach, cfg.noise)


def _with_outline_motion(
    fit: VelocityFit, window: list[Cloud], noise: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The fit's (velocity, directions, variances), completed along the directions it
    does not observe by its clouds' outline motion there, where significant
    (``outline.outline_motion``): one estimate of the track."""
    free, speeds, variances = outline_motion(window, fit.directions, noise)
    if not len(speeds):
        return fit.velocity, fit.directions, fit.variances
    z = fit.velocity - free @ (free.T @ fit.velocity) + free @ speeds
    return z, np.hstack([fit.directions, free]), np.concatenate([fit.variances, variances])


def _too_fast(fit: VelocityFit, max_speed: float) -> bool:
    """Faster along an observed direction than any obstacle moves, by more than
    ``GATE_SIGMAS`` of the fit's standard deviations there."""
    along = np.abs(fit.directions.T @ fit.velocity) - GATE_SIGMAS * np.sqrt(fit.variances)
    return bool((along > max_speed).any())


def centroid_fit(clouds: list[Cloud], sampling: float, noise: float) -> VelocityFit | None:
    """Velocity of the centroids of ``clouds`` (at least ``CENTROID_PINGS``) by least
    squares on time, per axis; variance: the residuals' over the time spread, plus the
    bias of a centroid that samples the surface at other places each ping, ``sampling``
    [m] (the beam spacing there) over the window's span, plus the noise's. None if the
    motion is below ``CENTROID_CHI2`` in those units: a still obstacle is not moved."""
    if len(clouds) < CENTROID_PINGS:
        return None
    t = np.array([c.time for c in clouds])
    centre = np.array([c.points.mean(axis=0) for c in clouds])
    dt = t - t.mean()
    spread = float(dt @ dt)
    span = float(t[-1] - t[0])
    if spread <= 0.0 or span <= 0.0:
        return None
    off = centre - centre.mean(axis=0)
    v = dt @ off / spread
    res = off - np.outer(dt, v)
    s2 = (res * res).sum(axis=0) / (len(t) - 2)
    var = (s2 + noise**2) / spread + (sampling / span) ** 2
    if float(np.sum(v * v / var)) <= CENTROID_CHI2:
        return None
    newest = clouds[-1]
    return VelocityFit(
        velocity=v,
        directions=np.eye(3),
        variances=var,
        model="centroid",
        scale=float(np.sqrt(s2.mean())),
        points=len(t),
        normals=newest.surface_normals(),
    )
