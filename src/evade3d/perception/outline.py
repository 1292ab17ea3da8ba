"""The outline of one obstacle's cloud as the sonar sees it, for the aperture problem.

A registration of a face observes its motion along its normal only: a box face seen
head-on that moves along itself looks still (the fits leave that direction at the
prior, ``kalman``). Inside the face that does not matter, as other points of the same
face stand where a point moves to; at the face's outline it does: the obstacle reaches
beyond it by the tangential motion × time. So a point on the outline takes, besides the
velocity uncertainty along its normal, that along its outline's outward direction
(``tracked``). Measured (paper sonar, 1,000 episodes per moving class): 3 of the 5
collisions before were boxes crossing at 5.3–5.6 m/s seen on one face, remembered where
that face was last seen, and flown into; none collides with it (README, Results).

In one numba call (``_kernels.outline_steps``), then the field of view's test.
The outline: the convex hull (``_kernels.hull_outline``, a monotone chain) of the cloud
projected on the image plane (normal to the view direction of its centroid); a point is
on it within half a beam spacing at its range, or half the points' mean spacing over
the hull (a thinned cloud). Its outward direction there is taken along the surface (the
motion a fit cannot observe). Holes (the window of a wall) are not outline. Where the
outline is the field of view's border or range, not the obstacle's, it has no
direction (the obstacle is seen there at the next ping): at a point in view by less
than a beam spacing, or ``FOV_STEPS`` mean spacings of a thinned cloud (its outermost
points' gaps vary). Measured with a step outward instead (the point a spacing on,
across the image plane or along the surface, out of view): a static face seen 55° off
its normal with the dense sonar kept outline points where the range or a corner of the
field of view cut the thinned cloud, remembered 5 s later with radii up to r + 49 m.

The outline also measures that motion (``outline_motion``): along a direction no fit
observes, the cloud's extreme point moves with the obstacle where it is the obstacle's
own edge (on the outline facing that way, not hidden by a nearer cluster in the beams
beside it: ``_kernels.occluded``). Its slope over the pings is fused with the fit in
one Kalman update (``tracking``). Measured (dense sonar, mixed class, 200 episodes ×
seeds 2 and 7): boxes crossing at 4.6–5.9 m/s along their seen face were fitted by a
plane at confidence 1.0 and flown into (episodes 89, 92, 179); with it they are not.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from evade3d.perception._validate import FloatArray

MIN_TANGENT = 0.1  # |outward along the surface| below which the image plane's is kept
FOV_STEPS = 2.0  # mean spacings of a thinned cloud in view, at least, off its border

InView = Callable[[FloatArray, FloatArray], np.ndarray]
"""(points (n, 3), reach (n,) m) -> (n,) bool: which the sonar could see from the
cloud's pose by at least that margin (``tracked.FieldOfView``)."""


def outline_directions(
    points: FloatArray,
    sensor: FloatArray,
    ranges: FloatArray,
    ray_spacing: float,
    normals: FloatArray | None = None,
    in_view: InView | None = None,
    thinned: bool = False,
) -> FloatArray:
    """(n, 3): at each point of one obstacle's cloud on its outline, the unit outward
    direction of the outline there (along the surface with ``normals``, else in the image
    plane); 0 elsewhere (module docstring).
    ``ranges`` (n,) m from the sensor; ``ray_spacing`` rad, the sonar's Δα; ``in_view``
    the field of view's test by a margin, at the cloud's pose; ``normals``
    (n, 3) unit surface normals: the direction is then along the surface; ``thinned``:
    the points are a subset of the cloud's beams (``tracking.thin``)."""
    n = len(points)
    out = np.zeros((n, 3))
    if n < 2:
        return out  # one beam: no outline to take a direction from
    from evade3d.perception import _kernels  # numba: imported on first use only

    directions, on_outline, reach = _kernels.outline_steps(
        np.ascontiguousarray(points, dtype=np.float64),
        np.ascontiguousarray(sensor, dtype=np.float64),
        np.ascontiguousarray(ranges, dtype=np.float64),
        float(ray_spacing),
        np.empty((0, 3)) if normals is None else np.ascontiguousarray(normals, dtype=np.float64),
        FOV_STEPS,
        bool(thinned),
        MIN_TANGENT,
    )
    if in_view is not None and on_outline.any():
        rows = np.flatnonzero(on_outline)
        on_outline[rows] = in_view(points[rows], reach[rows])
    out[on_outline] = directions[on_outline]
    return out


EDGE_PINGS = 3  # clouds with an edge along a direction on the outline, at least
EDGE_AGREE_SIGMAS = 3.0  # the two edges' velocities differ by less: a rigid motion
EDGE_RANK = 1e-6  # singular values of a fit's directions below this: not observed


def unobserved(directions: FloatArray) -> FloatArray:
    """(3, k) orthonormal directions no column of ``directions`` (3, r) has a part along."""
    if directions.shape[1] == 0:
        return np.eye(3)
    u, s, _ = np.linalg.svd(directions, full_matrices=True)
    return u[:, int(np.count_nonzero(s > EDGE_RANK)) :]


def outline_motion(
    clouds: list, observed: FloatArray, noise: float, single: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The motion of a track's outline along what its fit does not observe (``observed``
    (3, r)). For each such direction u, the clouds (``tracking.Cloud``, oldest first)
    whose extreme point along +u (or −u) is on their outline facing that way and not
    occluded (the obstacle's own edge: not the field of view's border, not where a
    nearer obstacle hides it) give that edge's position; its velocity is their
    weighted least-squares slope on time, each position's error its cloud's spacing
    there (the extreme's nearest neighbour, at least ``noise``). Both edges: their
    velocities must agree within ``EDGE_AGREE_SIGMAS`` (a rigid motion), fused; one
    (``single``, and only where every cloud it uses had the occlusion test): that
    one. Kept where it exceeds χ²(1) at 99.9 % (a still obstacle is not moved).
    Returns (3, k) those directions, (k,) the velocity along each and (k,) its
    variance; k = 0 if none. The clouds' extremes in one numba call per direction
    and side (``_kernels.edge_positions``)."""
    from evade3d.perception.kalman import GATE_CHI2

    free = unobserved(observed)
    used = [c for c in clouds if c.outline is not None]
    dirs, speeds, variances = [], [], []
    if not used or not free.shape[1]:
        return np.array(dirs).reshape(-1, 3).T, np.array(speeds), np.array(variances)
    stacked = _Stacked.of(used)
    for u in free.T:
        ahead, behind = stacked.edge_velocity(u, noise), stacked.edge_velocity(-u, noise)
        edges = [(v, w) for v, w, _ in (ahead, behind) if w is not None]
        if len(edges) == 2:
            (va, wa), (vb, wb) = ahead[:2], (-behind[0], behind[1])  # both along u
            if (va - vb) ** 2 > EDGE_AGREE_SIGMAS**2 * (wa + wb):
                continue
            var = 1.0 / (1.0 / wa + 1.0 / wb)
            v = var * (va / wa + vb / wb)
        elif len(edges) == 1 and single and (ahead[2] if ahead[1] is not None else behind[2]):
            v, var = ahead[:2] if ahead[1] is not None else (-behind[0], behind[1])
        else:
            continue
        if v * v / var <= GATE_CHI2[1]:
            continue
        dirs.append(u)
        speeds.append(v)
        variances.append(var)
    return np.array(dirs).reshape(-1, 3).T, np.array(speeds), np.array(variances)


class _Stacked(NamedTuple):
    """Clouds with an outline in one array each: points, outline directions, occluded
    flags (False where a cloud had no occlusion test), and per cloud its end row, time
    and whether it had the test."""

    points: FloatArray
    outline: FloatArray
    occluded: np.ndarray
    ends: np.ndarray
    times: FloatArray
    tested: np.ndarray

    @classmethod
    def of(cls, clouds: list) -> _Stacked:
        return cls(
            np.concatenate([c.points for c in clouds]),
            np.concatenate([c.outline for c in clouds]),
            np.concatenate(
                [
                    c.occluded if c.occluded is not None else np.zeros(len(c.points), bool)
                    for c in clouds
                ]
            ),
            np.cumsum([len(c.points) for c in clouds]),
            np.array([c.time for c in clouds], dtype=float),
            np.array([c.occluded is not None for c in clouds]),
        )

    def edge_velocity(self, u: FloatArray, noise: float) -> tuple[float, float | None, bool]:
        """(velocity, variance, tested) of the clouds' extreme along u where it is their
        own edge facing u (``outline_motion``), by weighted least squares on time over at
        least ``EDGE_PINGS`` of them, the variance scaled up by the residuals' reduced χ²
        where above 1 (None with fewer); ``tested``: each of those clouds had the
        occlusion test."""
        from evade3d.perception import _kernels  # numba: imported on first use only

        h, var, edge = _kernels.edge_positions(
            self.points, self.ends, self.outline, self.occluded, np.ascontiguousarray(u), noise
        )
        if np.count_nonzero(edge) < EDGE_PINGS:
            return 0.0, None, False
        t, h, w = self.times[edge], h[edge], 1.0 / var[edge]
        tm, hm = (w @ t) / w.sum(), (w @ h) / w.sum()
        spread = float(w @ (t - tm) ** 2)
        if spread <= 0.0:
            return 0.0, None, False
        v = float(w @ ((t - tm) * (h - hm))) / spread
        res = h - hm - v * (t - tm)
        chi2 = float(w @ res**2) / (len(t) - 2)
        return v, max(chi2, 1.0) / spread, bool(self.tested[edge].all())
