"""Velocity of one track from its recent clouds: three estimators, one result type.

A track holds the clouds of its last pings, each in the inertial frame with its time.
Every estimator works in a frame centred on the track's points, never about the
inertial origin: there a rotation error of ε rad at 200 m reads as 200·ε m of
translation (the bias of the paper's whole-cloud ICP). Each returns a
:class:`VelocityFit`: the velocity along the directions it can observe, and for each
of those directions a variance from its Gauss–Newton Hessian; the directions it cannot
observe get no value at all (``kalman`` then leaves them at the prior).

``point-to-point`` — the paper's Huber ICP (``icp.robust_icp``, Eqs. 7–9), 6 DoF,
    between the newest cloud and the one k_d updates earlier moved on by the current
    velocity estimate. Its translation information (Schur complement of the 6 × 6
    Hessian) is positive in every direction, so it reports the re-sampling of a surface
    by the moving sonar (points sliding along it) as motion: the vertical of a vertical
    cylinder, any direction along a wall.
``point-to-plane`` — Huber residuals along the surface normals of the previous clouds
    (moved on by the current estimate), translation only. Sliding along a surface is
    not seen; only normals of planar neighbourhoods are used (a line of beams down a
    cylinder or an isolated hit has no known normal and contributes nothing).
``surface`` (default) — a *moving primitive* fitted to all of the track's recent
    clouds at once, with no point correspondences: a plane n·p − u·τ = d (u = n·v), a
    vertical cylinder ‖(p − c − v·τ)_xy‖ = R or a sphere ‖p − c − v·τ‖ = R, τ the
    cloud's time relative to the newest. Re-sampling a surface at other places leaves
    such a fit unbiased; its Jacobian has no column for motion along the surface (a
    plane's tangents, a cylinder's axis), so that motion is unobservable by
    construction. The primitive with the fewest parameters whose robust residual is
    within ``FIT_SIGMAS`` of the noise is used. If none fits (a box seen at a corner,
    the faces of a tunnel wall), up to ``MAX_PLANES`` moving planes are found one after
    the other by RANSAC on (p, τ) (four points fix n, u, d of n·p − u·τ = d) and refined
    like the single plane (five: a tunnel seen from its mouth shows the mouth's face and
    four walls; measured with three, a gap episode's tunnel whose walls then fitted no
    set kept their motion across the tunnel at the prior, the walls were widened to 2r
    and remembered growing by 6 m/s, and the vehicle took 242 s to the goal, 63 s with
    five); each gives n_i·v = u_i with its variance, and the stacked
    information Σ n_i n_iᵀ / σ_i² gives v along the span of the normals (two faces of a
    box: the horizontal; the vertical stays unobserved until a top or bottom is seen).
    A face whose normal adds no direction to the earlier faces' (``OBSERVABLE_FRACTION``
    of Σ n nᵀ, each normal counted once: within about 26°) is not another face of the
    body and gives no constraint; a set left with one face is no set (the single plane
    was tried). Measured before: paper-2 seed 11, 7 points of a tunnel's corner in 3
    pings made a second face 23° off the front face's (u = −2.7 m/s, σ 0.02 m/s), whose
    tilted stacked normal put 4.2 m/s into the filter's never-observed v_x, and the
    inner wall's face (σ 0.04 m/s) stayed under ``OBSERVABLE_FRACTION`` of the front
    face's information for 11 pings: a false 5.3 m/s on the static walls. Counting
    each normal once for the observable directions too let bogus faces in (a window
    jamb's σ 0.04 m/s face at 2.1 m/s: a collision in 200 ``gap`` episodes).
    The set is accepted by the same residual rule as one primitive (the distance of
    every point to its nearest plane, ``_scale``: at least 90 % must fit). One face of
    the set must span ``MIN_CLOUDS`` pings; the others need ``FACE_PINGS`` (2) pings of
    ``MIN_PLANE_POINTS`` points each. Measured with the dense sonar: a crossing box first
    seen as a 9–13-point patch of one face at the 120 m range, then on two faces, had
    its second face in two pings only, so no set and no velocity in the three pings
    before it left the field of view (the single-face rule's stray point cannot happen
    with six points in each ping).

A fit needs ``POINTS_PER_PARAMETER`` residuals per parameter: with fewer a wrong shape
fits within the noise (measured on moving-crossing-box: a box corner taken for a
5-parameter cylinder from 8 points and for a 7-parameter sphere from 12, both with
velocities 6 m/s off and standard deviations under 0.1 m/s). The cylinder's residual
ignores z, so points of one ping within the fit bound horizontally count once: measured
before, a sphere seen by two beams of one azimuth per ping (12 points, 6 independent)
taken for a cylinder with a velocity 1.4 m/s off and a standard deviation of 0.05 m/s.

Compiled steps. The search of ``_planes`` (RANSAC's draws and hypotheses, each face's
moving-plane IRLS, Hessian and residual scale, and its refit), the single moving plane
and a moving ball's Gauss–Newton loop run in numba (``_kernels``); numpy keeps the
ball's covariance and the stacking of the faces. They add in another order than numpy's
BLAS: equal to rounding (measured: per-point velocities within 1.3e-13 m/s, trajectories
of the 12 bundled scenarios bit-identical, paired sweeps of 210 episodes with either
sonar identical; with the whole moving plane compiled, the scenarios' recorded obstacle
velocities within 4e-17 m/s and their vehicle trajectories bit-identical). RANSAC draws
what the same numpy Generator draws (numba's ``integers`` is numpy's stream; the search
of ``_planes`` takes its words from a fixed array, ``_stream``); its null vectors
come from 4 × 4 minors, not an SVD: the same inlier sets but at the bound's rounding.
``compiled=False`` runs the literal numpy steps (the tests compare both).
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from evade3d.perception._validate import FloatArray
from evade3d.perception.icp import HUBER_K, MAD_TO_SIGMA, robust_icp

OBSERVABLE_FRACTION = 0.05  # eigenvalue / trace of the information below which: unobservable
NORMAL_NEIGHBOURS = 6  # k of the k-NN neighbourhood of a normal
PLANAR_RATIO = 0.1  # λ_min / λ_mid at most: the neighbourhood is a patch of surface
LINEAR_RATIO = 0.05  # λ_mid / λ_max below it: a line, no normal
FIT_SIGMAS = 3.0  # a primitive fits when its robust residual scale ≤ this × noise
FIT_SLACK = 0.05  # m added to that bound (beam-footprint effects, rounding)
MAX_RADIUS = 60.0  # m, larger cylinders / spheres are left to the plane
MIN_CLOUDS = 3  # pings a moving primitive is fitted to, at least
GN_ITERATIONS = 10
WEIGHT_TOLERANCE = 1e-4  # IRLS stops when no Huber weight moves more (measured: <= 1e-6 m/s)
MAX_PLANES = 5  # faces seen at once, at most: a box shows 3, a tunnel its mouth and 4 walls
RANSAC_SAMPLES = 64  # four-point hypotheses per plane
MIN_PLANE_POINTS = 6
FACE_PINGS = 2  # pings (of MIN_PLANE_POINTS points each) a further face of a set needs
POINTS_PER_PARAMETER = 2  # a fit needs at least this many residuals per parameter
PARAMETERS = {"plane": 4, "cylinder": 5, "sphere": 7}  # (n, u, d); (c, v, R) in 2-D; in 3-D
P90_TO_SIGMA = 1.645  # 90th percentile of |e| over σ, Gaussian
MAX_CONDITION = 1e10  # of a Hessian: above it, singular
STREAM_WORDS = 1 << 13  # 32-bit draws handed to a compiled fit (measured: a search uses <= 1,216)


@dataclass(frozen=True, eq=False)
class VelocityFit:
    """Velocity measured by one estimator.

    velocity : (3,) m/s — meaningful along ``directions`` only.
    directions : (3, r) unit observable directions, r = 0..3.
    variances : (r,) (m/s)² along each of them, σ² / λ from the Hessian.
    model : "plane" / "planes" / "cylinder" / "sphere" / "point-to-plane" / "point-to-point"
    / "centroid" (``tracking.centroid_fit``).
    scale : m, robust residual scale σ; points : residuals used.
    normals : (n, 3) unit surface normals at the newest cloud's points (for widening).
    """

    velocity: FloatArray
    directions: FloatArray
    variances: FloatArray
    model: str
    scale: float
    points: int
    normals: FloatArray


def row_norms(v: FloatArray, compiled: bool = True) -> FloatArray:
    """(n,) the Euclidean norm of each row of ``v`` (n, k). ``compiled``: in one numba
    call (``_kernels.row_norms``: numpy's sums), else ``np.linalg.norm(v, axis=1)``."""
    if not compiled:
        return np.linalg.norm(v, axis=1)
    from evade3d.perception import _kernels  # numba: imported on first use only

    return _kernels.row_norms(np.ascontiguousarray(v, dtype=np.float64))


def unit_rows(v: FloatArray, compiled: bool = True) -> FloatArray:
    """(n, 3) the rows of ``v`` over their norms, at least 1e-9 (a zero row stays zero).
    ``compiled``: in one numba call (``_kernels.unit_rows``: the same arithmetic), else
    numpy's."""
    if not compiled:
        return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)
    from evade3d.perception import _kernels  # numba: imported on first use only

    return _kernels.unit_rows(np.ascontiguousarray(v, dtype=np.float64))


def surface_normals(
    points: FloatArray, cloud: FloatArray, radius: FloatArray
) -> tuple[FloatArray, np.ndarray]:
    """(n, 3) unit normals of ``points`` from their k-NN in ``cloud`` and which are planar.

    The normal is the least-variance axis of the neighbourhood (k = ``NORMAL_NEIGHBOURS``
    within ``radius`` (n,) m); ``planar`` (n,) bool is True only for a neighbourhood of at
    least 3 points whose smallest spread is well below the middle one.
    """
    k = min(NORMAL_NEIGHBOURS, len(cloud))
    d, j = cKDTree(cloud).query(points, k=k)
    d, j = d.reshape(len(points), k), j.reshape(len(points), k)
    near = d <= radius[:, None]
    count = near.sum(axis=1)
    w = near[:, :, None].astype(float)
    nb = cloud[j]
    mean = (nb * w).sum(axis=1) / np.maximum(count, 1)[:, None]
    dev = (nb - mean[:, None, :]) * w
    lam, vec = np.linalg.eigh(np.einsum("nki,nkj->nij", dev, dev))  # ascending
    planar = (
        (count >= 3)
        & (lam[:, 0] <= PLANAR_RATIO * lam[:, 1])
        & (lam[:, 1] >= LINEAR_RATIO * lam[:, 2])
    )
    return vec[:, :, 0].copy(), planar


def fit_surface(
    clouds: list[FloatArray],
    times: list[float],
    prior: FloatArray,
    noise: float,
    max_speed: float = 0.0,
    first: str | None = None,
    compiled: bool = True,
) -> VelocityFit | None:
    """Moving plane(s), vertical cylinder or sphere fitted to the clouds (module doc);
    ``max_speed`` [m/s] bounds the speed along a plane (its normal's error times it).
    ``first``: the model tried before the others (a track's last accepted one: an
    obstacle keeps its shape, and one fit instead of up to four is most of the time).
    ``compiled``: the window (``_window``) in one numba call, else in numpy."""
    if len(clouds) < MIN_CLOUDS:
        return None
    p, tau = _window(np.concatenate(clouds), times, [len(c) for c in clouds], compiled)
    newest = p[len(p) - len(clouds[-1]) :]
    bound = FIT_SIGMAS * noise + FIT_SLACK
    for name in _TRIAL_ORDER.get(first, _TRIAL_ORDER[None]):
        need = POINTS_PER_PARAMETER * PARAMETERS.get(name, 8)
        if len(p) < need or (name == "cylinder" and _distinct_xy(p, tau, bound, need) < need):
            continue  # too few points: a wrong shape would fit within the noise
        fit = _FITS[name]
        planar = name in ("plane", "planes")
        res = (
            fit(p, tau, prior, noise, newest, max_speed)
            if planar
            else fit(p, tau, prior, noise, newest)
        )
        if res is not None and res.scale <= bound:
            return res
    return None


def _window(
    pts: FloatArray, times: list[float], sizes: list[int], compiled: bool = True
) -> tuple[FloatArray, FloatArray]:
    """A track's window of clouds ``pts`` (each of ``sizes`` points, seen at ``times``
    [s]): (p, τ), the points about their centroid and each one's time relative to the
    newest cloud's. ``compiled``: in one numba call (``_kernels.centred_window``: the
    mean's column sums in numpy's row order), else in numpy."""
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        t, n = np.array(times, dtype=np.float64), np.array(sizes, dtype=np.int64)
        return _kernels.centred_window(np.ascontiguousarray(pts), t, n)
    tau = np.repeat(np.subtract(times, times[-1]), sizes)
    centre = pts.sum(axis=0) / len(pts)  # pts.mean(axis=0), without its overhead
    return pts - centre, tau


def point_to_plane(
    source: FloatArray,
    target: FloatArray,
    ages: FloatArray,
    prior: FloatArray,
    max_distance: float,
    noise: float,
    max_iterations: int = 20,
    tolerance: float = 1e-4,
) -> VelocityFit | None:
    """Velocity from the offset δ of the newest cloud ``source`` against earlier points.

    target : (m, 3) earlier points already moved on to the newest time by ``prior``
    (m/s), ``ages`` (m,) s how far. Minimises Σ w ((x − δ − y)·n)² over the matches
    whose target normal is planar; the velocity is prior + δ / age (age the weighted
    mean age of the matches), variance σ² / (λ·age²).
    """
    normals, planar = surface_normals(target, target, np.full(len(target), max_distance))
    if planar.sum() < 3:
        return None
    tgt, nrm, age = target[planar], normals[planar], ages[planar]
    tree = cKDTree(tgt)
    delta = np.zeros(3)
    for _ in range(max_iterations):
        step = _plane_step(source - delta, tgt, nrm, tree, max_distance, noise)
        if step is None:
            return None
        delta = delta + step[0]
        if np.linalg.norm(step[0]) < tolerance:
            break
    step = _plane_step(source - delta, tgt, nrm, tree, max_distance, noise)
    if step is None:
        return None
    _, info, scale, idx, w = step
    mean_age = float(np.sum(w * age[idx]) / np.sum(w))
    lam, vec = _observable(info)
    src_normals = nrm[tree.query(source - delta)[1]]
    return VelocityFit(
        velocity=prior + delta / mean_age,
        directions=vec,
        variances=scale**2 / (lam * mean_age**2),
        model="point-to-plane",
        scale=scale,
        points=len(idx),
        normals=src_normals,
    )


def point_to_point(
    source: FloatArray,
    target: FloatArray,
    age: float,
    prior: FloatArray,
    max_distance: float,
    noise: float,
    max_iterations: int = 30,
    tolerance: float = 1e-4,
) -> VelocityFit | None:
    """The paper's Huber ICP (6 DoF) between ``source`` (newest) and ``target`` (earlier,
    moved on by ``prior`` over ``age`` s), in a frame centred on ``source``.

    ``robust_icp`` maps source to target, y ≈ R·x + t; with x centred at 0 the centre
    moved by δ = −t since the target, so the velocity is prior + δ / age. Information:
    the Schur complement H_tt − H_tr·H_rr⁻¹·H_rt of its Hessian.
    """
    if len(source) < 3 or len(target) < 3:
        return None
    centre = source.mean(axis=0)
    res = robust_icp(
        source - centre,
        target - centre,
        initial_translation=np.zeros(3),
        max_iterations=max_iterations,
        tolerance=tolerance,
    )
    e, _ = cKDTree(target - centre).query(res.transform(source - centre))
    ok = e <= max_distance
    if ok.sum() < 3:
        return None
    H = np.asarray(res.hessian)
    info = H[3:, 3:] - H[3:, :3] @ np.linalg.solve(H[:3, :3] + 1e-9 * np.eye(3), H[:3, 3:])
    scale = _scale(e[ok], noise)
    lam, vec = _observable(info)
    view = source - source.mean(axis=0)
    return VelocityFit(
        velocity=prior - np.asarray(res.translation) / age,
        directions=vec,
        variances=scale**2 / (lam * age**2),
        model="point-to-point",
        scale=scale,
        points=int(ok.sum()),
        normals=unit_rows(view),
    )


# --- moving primitives --------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _MovingPlane:
    """n·p − u·τ = d, fitted with Huber weights: u = n·v with variance ``var_u``."""

    n: FloatArray
    u: float
    d: float
    scale: float
    var_u: float
    pings: int  # distinct ping times of its points

    def distance(self, p: FloatArray, tau: FloatArray) -> FloatArray:
        return np.abs(p @ self.n - self.u * tau - self.d)


def _moving_plane(
    p: FloatArray,
    tau: FloatArray,
    noise: float,
    speed: float,
    min_pings: int = MIN_CLOUDS,
    compiled: bool = True,
) -> _MovingPlane | None:
    """n the least-variance axis of p after regressing out [τ, 1]; None if not planar or
    the points are of fewer than ``MIN_CLOUDS`` pings (measured: a box's bottom face seen
    in one ping plus one point of its side 13 s earlier gave u = 1.56 m/s, σ 0.04 m/s).

    ``var_u`` is the marginal of the full 4 × 4 Hessian over (tilt of n along its two
    tangents, u, d), Jacobian rows (t₁·p, t₂·p, −τ, −1): on a wall seen by one column of
    beams per ping the tilt of n and u are nearly interchangeable (the beams slide along
    the wall as the vehicle moves), and holding n fixed would report u about an order of
    magnitude too precisely (measured: 0.016 m/s stated, 0.36 m/s off). The filter takes
    n as exact, so the tilt's error δ (rad) times the speed along the tangents, at most
    ``speed`` (the known maximum obstacle speed), is added to it: σ_u² + σ_δ²·speed²
    (measured without it: a plane fitted to a column of beams on a moving cylinder, its
    normal 0.01 rad off the horizontal, put 0.25 m/s of false vertical speed in the
    filter once later fits fixed the horizontal velocity).

    ``min_pings`` below ``MIN_CLOUDS`` (``_planes``, faces after the first): that many
    pings of at least ``MIN_PLANE_POINTS`` points each are enough (no stray point).
    ``compiled``: all of it in numba (``_kernels.moving_plane``: equal to rounding),
    else in numpy."""
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        ok, n, u, d, scale, var_u, pings = _kernels.moving_plane(
            np.ascontiguousarray(p),
            np.ascontiguousarray(tau),
            noise,
            speed,
            min_pings,
            *_plane_limits(),
        )
        return _MovingPlane(n, u, d, scale, var_u, pings) if ok else None
    times, counts = np.unique(tau, return_counts=True)
    if len(p) < MIN_PLANE_POINTS:
        return None
    if len(times) < MIN_CLOUDS and np.count_nonzero(counts >= MIN_PLANE_POINTS) < min_pings:
        return None  # u from fewer pings: one stray point of another ping would set it
    a, b, lam, vec, e, w = _plane_irls(p, tau, noise, compiled=False)
    n = vec[:, 0]
    if lam[0] > PLANAR_RATIO**2 * lam[1]:
        return None
    J = np.column_stack([p @ vec[:, 1], p @ vec[:, 2], -tau, -np.ones_like(tau)])
    H = (J * w[:, None]).T @ J
    if _condition(H) > MAX_CONDITION:
        return None
    scale = _scale(np.abs(e), noise, compiled=False)
    cov = scale**2 * np.linalg.inv(H)
    var_u = float(cov[2, 2] + (cov[0, 0] + cov[1, 1]) * speed**2)
    return _MovingPlane(n, float(a @ n), float(b @ n), scale, var_u, len(times))


def _plane_limits() -> tuple:
    """The fixed arguments of ``_kernels.moving_plane`` after (noise, speed, min_pings)."""
    limits = (MIN_PLANE_POINTS, MIN_CLOUDS, PLANAR_RATIO, MAX_CONDITION, P90_TO_SIGMA)
    return limits, GN_ITERATIONS, WEIGHT_TOLERANCE, HUBER_K, MAD_TO_SIGMA


def _plane_irls(p: FloatArray, tau: FloatArray, noise: float, compiled: bool = True):
    """Huber-IRLS of n·(p − τ·a − b) = 0: (a, b, eigenvalues and eigenvectors of the
    weighted residual scatter, the residuals e along n = vec[:, 0] (absolute values when
    ``compiled``), the weights). ``compiled``: the whole loop in numba
    (``_kernels.plane_irls``: the same arithmetic in another order, equal to rounding),
    else the literal numpy steps."""
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        pc, tc = np.ascontiguousarray(p), np.ascontiguousarray(tau)
        return _kernels.plane_irls(
            pc, tc, noise, GN_ITERATIONS, WEIGHT_TOLERANCE, HUBER_K, MAD_TO_SIGMA
        )
    w = np.ones(len(p))
    for _ in range(GN_ITERATIONS):
        a, b = _weighted_line(p, tau, w)  # p ≈ τ·a + b
        resid = p - tau[:, None] * a - b
        lam, vec = np.linalg.eigh((resid * w[:, None]).T @ resid)
        e = resid @ vec[:, 0]
        w, previous = _huber(np.abs(e), noise), w
        if np.max(np.abs(w - previous)) < WEIGHT_TOLERANCE:
            break  # the next iteration would repeat this one
    return a, b, lam, vec, e, w


def _weighted_line(p: FloatArray, tau: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Weighted least squares p ≈ τ·a + b (closed form of the 2-parameter regression)."""
    sw = w.sum()
    t_bar = (w @ tau) / sw
    p_bar = (w @ p) / sw
    dt = tau - t_bar
    a = ((w * dt) @ (p - p_bar)) / max(float((w * dt) @ dt), 1e-300)
    return a, p_bar - a * t_bar


def _plane(
    p: FloatArray,
    tau: FloatArray,
    prior: FloatArray,
    noise: float,
    newest: FloatArray,
    speed: float = 0.0,
) -> VelocityFit | None:
    """n·p − u·τ − d = 0: n the least-variance axis of p after regressing out [τ, 1]."""
    pl = _moving_plane(p, tau, noise, speed)
    if pl is None:
        return None
    n = pl.n
    return VelocityFit(
        velocity=prior + (pl.u - float(prior @ n)) * n,
        directions=n[:, None],
        variances=np.array([pl.var_u]),
        model="plane",
        scale=pl.scale,
        points=len(p),
        normals=np.repeat(n[None, :], len(newest), axis=0),
    )


def _ransac_plane(
    p: FloatArray, tau: FloatArray, bound: float, rng: np.random.Generator, compiled: bool = True
) -> np.ndarray | None:
    """Indices of the largest set of points within ``bound`` of one moving plane, from
    ``RANSAC_SAMPLES`` four-point hypotheses (the null vector of [p, −τ, −1]).
    ``compiled``: drawn and scored in numba (``_kernels.ransac_plane``: the same draws;
    null vectors from minors, not an SVD: the same sets but at the bound's rounding),
    else in numpy."""
    m = len(p)
    if m < MIN_PLANE_POINTS:
        return None
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        idx = _kernels.ransac_plane(p, tau, rng, RANSAC_SAMPLES, bound)
        return idx if len(idx) >= MIN_PLANE_POINTS else None
    picks = _four_point_samples(m, rng)
    A = np.column_stack([p, -tau, -np.ones(m)])  # (m, 5): A·(n, u, d) = 0 on the plane
    _, sv, vt = np.linalg.svd(A[picks])  # (S, 4, 5)
    x = vt[:, -1, :]  # (S, 5)
    norm = np.linalg.norm(x[:, :3], axis=1)
    ok = (norm > 1e-6) & (sv[:, -1] > 1e-9 * sv[:, 0])  # rank 4: a unique plane
    if not ok.any():
        return None
    x = x[ok] / norm[ok, None]
    inliers = np.abs(A @ x.T) <= bound  # (m, S')
    best = int(np.argmax(inliers.sum(axis=0)))
    idx = np.flatnonzero(inliers[:, best])
    return idx if len(idx) >= MIN_PLANE_POINTS else None


def _four_point_samples(m: int, rng: np.random.Generator) -> np.ndarray:
    """(``RANSAC_SAMPLES``, 4) indices of four distinct points of m each: a sample with a
    repeated point is drawn again (uniform over 4-point subsets)."""
    picks = rng.integers(0, m, (RANSAC_SAMPLES, 4))
    while True:
        s = np.sort(picks, axis=1)
        again = np.flatnonzero((s[:, 1:] == s[:, :-1]).any(axis=1))
        if not len(again):
            return picks
        picks[again] = rng.integers(0, m, (len(again), 4))


def _moving_faces(
    p: FloatArray, tau: FloatArray, noise: float, speed: float, bound: float, rng
) -> list[_MovingPlane]:
    """Up to ``MAX_PLANES`` moving planes, one after the other: RANSAC on the points left,
    the plane fitted to its inliers and again to the points within ``bound`` of it."""
    left = np.arange(len(p))
    planes: list[_MovingPlane] = []
    while len(planes) < MAX_PLANES and len(left) >= MIN_PLANE_POINTS:
        p_left, tau_left = p[left], tau[left]
        idx = _ransac_plane(p_left, tau_left, bound, rng, compiled=False)
        if idx is None:
            break
        pl = _moving_plane(p_left[idx], tau_left[idx], noise, speed, FACE_PINGS, False)
        if pl is None:
            break
        near = pl.distance(p_left, tau_left) <= bound  # refit on the refined inliers
        if not np.array_equal(np.flatnonzero(near), idx):  # else the same fit again
            refit = _moving_plane(p_left[near], tau_left[near], noise, speed, FACE_PINGS, False)
            pl = refit or pl
            near = pl.distance(p_left, tau_left) <= bound
        planes.append(pl)
        left = left[~near]
    return planes


def _compiled_faces(
    p: FloatArray, tau: FloatArray, noise: float, speed: float, bound: float
) -> tuple[list[_MovingPlane], float, np.ndarray]:
    """``_moving_faces`` in numba (``_kernels.moving_faces``), drawing from the words of
    ``_seeded()``'s stream (``_stream``: no Generator to hand to numba, ~25 us a call),
    more of them if those ran out; the planes, the residual scale of each point's
    distance to its nearest one (``_nearest_face``, ``_scale``) and that plane's index."""
    from evade3d.perception import _kernels  # numba: imported on first use only

    words = STREAM_WORDS
    while True:
        count, normal, offset, pings, which, scale = _kernels.moving_faces(
            np.ascontiguousarray(p),
            np.ascontiguousarray(tau),
            (_stream(words), np.zeros(1, dtype=np.int64)),
            bound,
            MAX_PLANES,
            RANSAC_SAMPLES,
            (noise, speed, FACE_PINGS, *_plane_limits()),
        )
        if count >= 0:
            break
        words *= 4
    planes = [_MovingPlane(normal[i], *offset[i].tolist(), int(pings[i])) for i in range(count)]
    return planes, scale, which


@functools.lru_cache(maxsize=4)
def _stream(words: int) -> np.ndarray:
    """The first ``words`` 32-bit outputs of ``np.random.default_rng(0)``, in the order its
    ``integers`` takes them (each 64-bit output's low half, then its high half), read-only."""
    raw = np.random.PCG64(0).random_raw((words + 1) // 2).astype("<u8")  # little-endian
    out = raw.view("<u4").astype(np.uint32)[:words]  # each output's low half first
    out.setflags(write=False)
    return out


def _nearest_face(
    planes: list[_MovingPlane], p: FloatArray, tau: FloatArray, compiled: bool = True
) -> tuple[FloatArray, np.ndarray]:
    """(m,) each point's distance to its nearest plane, and (m,) that plane's index.
    ``compiled``: one numba pass (``_kernels.nearest_face``), else a column per plane."""
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        normal = np.array([pl.n for pl in planes])
        offset = np.array([(pl.u, pl.d) for pl in planes])
        pc, tc = np.ascontiguousarray(p), np.ascontiguousarray(tau)
        return _kernels.nearest_face(pc, tc, normal, offset, len(planes))
    dist = np.column_stack([pl.distance(p, tau) for pl in planes])
    return dist.min(axis=1), np.argmin(dist, axis=1)


_SEED_STATE = np.random.PCG64(0).state
_PER_THREAD = threading.local()  # threads (a Dask worker's) must not share a stream


def _seeded() -> np.random.Generator:
    """``np.random.default_rng(0)``'s stream from its start: this thread's Generator,
    its state set back (a tenth of the time of seeding a new one)."""
    rng = getattr(_PER_THREAD, "rng", None)
    if rng is None:
        rng = _PER_THREAD.rng = np.random.Generator(np.random.PCG64(0))
    rng.bit_generator.state = _SEED_STATE
    return rng


def _planes(
    p: FloatArray,
    tau: FloatArray,
    prior: FloatArray,
    noise: float,
    newest: FloatArray,
    speed: float = 0.0,
    compiled: bool = True,
) -> VelocityFit | None:
    """Up to ``MAX_PLANES`` moving planes (module docstring), their constraints stacked.
    ``compiled``: the search for them and each point's nearest in one numba call
    (``_kernels.moving_faces``: the steps of ``_moving_faces`` and ``_nearest_face``,
    compiled), else those steps."""
    bound = FIT_SIGMAS * noise + FIT_SLACK
    if compiled:  # drawn from the start of a fixed stream: the same clouds, the same fit
        planes, scale, which = _compiled_faces(p, tau, noise, speed, bound)
    else:
        planes = _moving_faces(p, tau, noise, speed, bound, _seeded())
    if len(planes) < 2 or max(pl.pings for pl in planes) < MIN_CLOUDS:
        return None  # one plane is ``_plane``'s, already tried; one face spans MIN_CLOUDS
    if len(p) < POINTS_PER_PARAMETER * PARAMETERS["plane"] * len(planes):
        return None
    if not compiled:
        dist, which = _nearest_face(planes, p, tau, compiled=False)
        scale = _scale(dist, noise)
    faces = _distinct_faces(planes)
    if len(faces) < 2:
        return None  # one face in the end: ``_plane``'s, already tried
    normals = np.array([pl.n for pl in faces])  # (k, 3)
    weight = np.array([1.0 / pl.var_u for pl in faces])
    info = (normals * weight[:, None]).T @ normals
    b = (normals * (weight * np.array([pl.u for pl in faces]))[:, None]).sum(axis=0)
    lam, vec = _observable(info)
    if not len(lam):
        return None
    velocity = prior + vec @ ((vec.T @ (b - info @ prior)) / lam)
    which = which[len(p) - len(newest) :]
    return VelocityFit(
        velocity=velocity,
        directions=vec,
        variances=1.0 / lam,
        model="planes",
        scale=scale,
        points=len(p),
        normals=np.array([pl.n for pl in planes])[which],
    )


def _moving_ball(
    q: FloatArray,
    tau: FloatArray,
    v0: FloatArray,
    c0: FloatArray,
    noise: float,
    compiled: bool = True,
) -> tuple[FloatArray, FloatArray, float] | None:
    """‖q − c − v·τ‖ = R in k = len(c0) dimensions (2: a vertical cylinder's section, 3: a
    sphere), from centre c0 and velocity v0: x = (c, v, R), its covariance and scale;
    None when the fit fails or R is not in (0, MAX_RADIUS]. ``compiled``: the Gauss–Newton
    loop in numba (``_kernels.ball_gauss_newton``, its residuals and normal equations
    ``ball_system``: equal to rounding), else numpy's."""
    k = len(c0)
    x = np.concatenate([c0, v0, [0.0]])
    x[-1] = median(row_norms(q - c0 - v0 * tau[:, None]))

    def system(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        d = q - x[:k] - x[k : 2 * k] * tau[:, None]
        rho = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        u = d / rho[:, None]
        J = np.column_stack([-u, -u * tau[:, None], -np.ones(len(d))])
        e = rho - x[-1]
        w = _huber(np.abs(e), noise)
        return e, (J * w[:, None]).T @ J, (J * (w * e)[:, None]).sum(axis=0)

    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        qc, tc = np.ascontiguousarray(q), np.ascontiguousarray(tau)
        ok, x, e, H = _kernels.ball_gauss_newton(
            qc, tc, x, noise, GN_ITERATIONS, HUBER_K, MAD_TO_SIGMA, MAX_CONDITION
        )
        sol = _solution(x, e, H, noise) if ok else None
    else:
        sol = _gauss_newton(system, x, noise)
    if sol is None or not 0.0 < sol[0][-1] <= MAX_RADIUS:
        return None
    return sol


def _cylinder(
    p: FloatArray, tau: FloatArray, prior: FloatArray, noise: float, newest: FloatArray
) -> VelocityFit | None:
    """‖(p − c − v·τ)_xy‖ = R, vertical axis: x = (c_x, c_y, v_x, v_y, R)."""
    xy = p[:, :2]
    c0 = _circle_centre(xy - prior[:2] * tau[:, None])
    fit = None if c0 is None else _moving_ball(xy, tau, prior[:2], c0, noise)
    if fit is None:
        return None
    x, cov, scale = fit
    lam, vec = _observable_cov(cov[2:4, 2:4])
    dirs = np.concatenate([vec, np.zeros((1, vec.shape[1]))])
    v = np.array([x[2], x[3], prior[2]])
    d = newest[:, :2] - x[:2]
    nrm = np.column_stack([d, np.zeros(len(d))])
    return VelocityFit(
        velocity=v,
        directions=dirs,
        variances=lam,
        model="cylinder",
        scale=scale,
        points=len(p),
        normals=unit_rows(nrm),
    )


def _sphere(
    p: FloatArray, tau: FloatArray, prior: FloatArray, noise: float, newest: FloatArray
) -> VelocityFit | None:
    """‖p − c − v·τ‖ = R: x = (c, v, R)."""
    if len(p) < 8:
        return None
    c0 = _sphere_centre(p - prior * tau[:, None])
    fit = None if c0 is None else _moving_ball(p, tau, prior, c0, noise)
    if fit is None:
        return None
    x, cov, scale = fit
    lam, vec = _observable_cov(cov[3:6, 3:6])
    d = newest - x[:3]
    return VelocityFit(
        velocity=x[3:6].copy(),
        directions=vec,
        variances=lam,
        model="sphere",
        scale=scale,
        points=len(p),
        normals=unit_rows(d),
    )


def _gauss_newton(system, x: FloatArray, noise: float):
    """Huber-IRLS Gauss–Newton on ``system(x)`` = (residuals e, JᵀWJ, JᵀWe), W the Huber
    weights of e; (x, covariance σ²·(JᵀWJ)⁻¹, σ) or None if singular."""
    for _ in range(GN_ITERATIONS):
        e, H, g = system(x)
        if _condition(H) > MAX_CONDITION:
            return None
        step = np.linalg.solve(H, g)
        x = x - step
        if np.linalg.norm(step) < 1e-6:
            break
    e, H, _ = system(x)
    if _condition(H) > MAX_CONDITION:
        return None
    return _solution(x, e, H, noise)


def _solution(x: FloatArray, e: FloatArray, H: FloatArray, noise: float):
    """(x, covariance σ²·H⁻¹, σ) of a Gauss–Newton fit ending at x, residuals e."""
    scale = _scale(np.abs(e), noise)
    return x, scale**2 * np.linalg.inv(H), scale


def _circle_centre(xy: FloatArray) -> FloatArray | None:
    """Algebraic (Kåsa) circle fit; None if the points are (nearly) collinear."""
    A = np.column_stack([2.0 * xy, np.ones(len(xy))])
    if len(xy) < 3 or np.linalg.cond(A) > 1e6:
        return None
    sol, *_ = np.linalg.lstsq(A, (xy**2).sum(axis=1), rcond=None)
    return sol[:2]


def _sphere_centre(p: FloatArray) -> FloatArray | None:
    A = np.column_stack([2.0 * p, np.ones(len(p))])
    if np.linalg.cond(A) > 1e6:
        return None
    sol, *_ = np.linalg.lstsq(A, (p**2).sum(axis=1), rcond=None)
    return sol[:3]


# --- shared ---------------------------------------------------------------------------


def _plane_step(moved, target, normals, tree, max_distance, noise):
    d, j = tree.query(moved, distance_upper_bound=max_distance)
    ok = np.isfinite(d)
    if ok.sum() < 3:
        return None
    idx = j[ok]
    n = normals[idx]
    e = ((moved[ok] - target[idx]) * n).sum(axis=1)  # signed distance to the plane
    w = _huber(np.abs(e), noise)
    info = (n * w[:, None]).T @ n  # Σ w n nᵀ
    grad = (n * (w * e)[:, None]).sum(axis=0)  # Σ w e n
    lam, vec = _observable(info)
    step = vec @ ((vec.T @ grad) / lam) if len(lam) else np.zeros(3)
    return step, info, _scale(np.abs(e), noise), idx, w


def _distinct_xy(
    p: FloatArray, tau: FloatArray, cell: float, enough: float, compiled: bool = True
) -> float:
    """Effective number of constraints a vertical cylinder gets: its residual ignores z, so
    points of one ping within ``cell`` m of each other horizontally (a column of beams at
    one azimuth) count as one: Σ 1 / (points of its ping within ``cell`` of each point).
    Counted ping by ping from the newest, stopping once ``enough``. ``compiled``: by
    brute force in numba (``_kernels.distinct_xy``: cKDTree's test and numpy's sum, the
    same count but at the cell's rounding; measured: 220 against 5 us per call at 10 to
    230 points in 6 pings), else with a k-d tree per ping."""
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        pc, tc = np.ascontiguousarray(p), np.ascontiguousarray(tau)
        return _kernels.distinct_xy(pc, tc, float(cell), float(enough))
    count = 0.0
    for t in np.unique(tau)[::-1]:
        xy = p[tau == t, :2]
        count += float(np.sum(1.0 / cKDTree(xy).query_ball_point(xy, cell, return_length=True)))
        if count >= enough:
            break
    return count


def _condition(H: FloatArray) -> float:
    """2-norm condition number of a symmetric matrix (``np.linalg.cond`` without an SVD)."""
    lam = np.abs(np.linalg.eigvalsh(H))
    return float(lam.max() / lam.min()) if lam.min() > 0.0 else math.inf


def median(e: FloatArray, compiled: bool = True) -> float:
    """``np.median`` of a 1-D array, by partition (a tenth of its overhead on small ones).
    ``compiled``: numba's (``_kernels.median``: the same order statistics, the two middle
    ones' mean as half their sum), else numpy's partition."""
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        return _kernels.median(np.ascontiguousarray(e, dtype=np.float64))
    m = len(e)
    h = m // 2
    if m % 2:
        return float(np.partition(e, h)[h])
    part = np.partition(e, (h - 1, h))
    return 0.5 * float(part[h - 1] + part[h])


def _quantile(e: FloatArray, q: float) -> float:
    """``np.quantile(e, q)`` (linear) of a 1-D array, by partition."""
    h = (len(e) - 1) * q
    lo = int(math.floor(h))
    hi = min(lo + 1, len(e) - 1)
    part = np.partition(e, (lo, hi))
    return float(part[lo] + (h - lo) * (part[hi] - part[lo]))


def _huber(e: FloatArray, noise: float) -> FloatArray:
    delta = HUBER_K * max(MAD_TO_SIGMA * median(e), noise)
    return delta / np.maximum(e, delta)


def _scale(e: FloatArray, noise: float, compiled: bool = True) -> float:
    """Residual scale σ: the larger of 1.4826·median|e| and p90|e| / 1.645 (both σ under
    Gaussian noise), at least the sensor noise. The p90 term keeps a model from being
    accepted when a large minority of points (a second face of a box) does not fit it.
    ``compiled``: ``_kernels.residual_scale`` (the same order statistics), else numpy."""
    if compiled:
        from evade3d.perception import _kernels  # numba: imported on first use only

        e = np.ascontiguousarray(e, dtype=np.float64)
        return _kernels.residual_scale(e, noise, MAD_TO_SIGMA, P90_TO_SIGMA)
    if not len(e):
        return math.inf
    s = max(MAD_TO_SIGMA * median(e), _quantile(e, 0.9) / P90_TO_SIGMA)
    return max(s, noise)


def _observable(info: FloatArray) -> tuple[FloatArray, FloatArray]:
    lam, vec = np.linalg.eigh(info)
    keep = lam > OBSERVABLE_FRACTION * max(float(np.trace(info)), 1e-12)
    return lam[keep], vec[:, keep]


def _distinct_faces(planes: list[_MovingPlane]) -> list[_MovingPlane]:
    """The faces, in the order found, that each add a direction to the earlier ones'
    normals (``_observable``); the others lie too close to them to be another face, or
    come after three that span every direction (a tunnel's opposite walls)."""
    kept = planes[:1]
    for pl in planes[1:]:
        if len(kept) < 3 and _independent([*(f.n for f in kept), pl.n]):
            kept.append(pl)
    return kept


def _independent(normals: list[FloatArray]) -> bool:
    """Whether the k ≤ 3 normals give k directions (``_observable`` of Σ n nᵀ keeps k):
    every eigenvalue of their Gram matrix G (the same nonzero ones as Σ n nᵀ, the same
    trace) above t = ``OBSERVABLE_FRACTION``·trace, i.e. G − t·I positive definite: its
    leading principal minors (Sylvester's criterion) positive, without an eigensolver."""
    n = np.array(normals)
    m = (n @ n.T).tolist()
    t = OBSERVABLE_FRACTION * max(sum(m[i][i] for i in range(len(m))), 1e-12)
    for i in range(len(m)):
        m[i][i] -= t
    if m[0][0] <= 0.0 or len(m) < 2:
        return m[0][0] > 0.0
    minor2 = m[0][0] * m[1][1] - m[0][1] * m[1][0]
    if minor2 <= 0.0 or len(m) < 3:
        return minor2 > 0.0
    (a, b, c), (_, e, f), (_, _, i) = m  # symmetric
    return a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c) > 0.0


def _observable_cov(cov: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eigen-variances and directions of a (k, k) covariance (all finite ones)."""
    lam, vec = np.linalg.eigh(cov)
    keep = np.isfinite(lam) & (lam > 0.0)
    return lam[keep], vec[:, keep]


_FITS = {"cylinder": _cylinder, "sphere": _sphere, "plane": _plane, "planes": _planes}
_TRIAL_ORDER = {  # fit_surface's models: ``first`` before the others, those in order
    first: sorted(_FITS, key=lambda m, first=first: m != first) for first in (None, *_FITS)
}
