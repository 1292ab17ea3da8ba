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
EDGE_GAP = 2.0  # s, clouds further apart than this may show another edge of the obstacle


def unobserved(directions: FloatArray) -> FloatArray:
    """(3, k) orthonormal directions no column of ``directions`` (3, r) has a part along."""
    if directions.shape[1] == 0:
        return np.eye(3)
    u, s, _ = np.linalg.svd(directions, full_matrices=True)
    return u[:, int(np.count_nonzero(s > EDGE_RANK)) :]


def newest_run(clouds: list, gap: float) -> list:
    """The newest of ``clouds`` (oldest first) back to the first gap longer than
    ``gap`` seconds."""
    if not clouds:
        return clouds
    start = len(clouds) - 1
    while start > 0 and clouds[start].time - clouds[start - 1].time <= gap:
        start -= 1
    return clouds[start:]


def outline_motion(
    clouds: list, observed: FloatArray, noise: float, single: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The motion of a track's outline along what its fit does not observe (``observed``
    (3, r)), over the newest run of its clouds (``tracking.Cloud``, oldest first) with
    no two more than ``EDGE_GAP`` apart: across a longer gap another part of the
    obstacle may be in view, its extreme another edge (traced, dense `gap` 156 of sweep
    seed 1: a wall's bottom edge at 200 m depth seen at 18–21 s, its window's sill at
    30.5 m at 46–47 s, and the still wall rising at 6.2 m/s). For each such direction
    u, the clouds whose extreme point along +u (or −u) is on their outline facing that
    way and not occluded (the obstacle's own edge: not the field of view's border, not
    where a nearer obstacle hides it) give that edge's position; its velocity is their
    weighted least-squares slope on time, each position's error its cloud's spacing
    there (the extreme's nearest neighbour, at least ``noise``). Both edges: their
    velocities must agree within ``EDGE_AGREE_SIGMAS`` (a rigid motion), fused; one
    (``single``, and only where every cloud it uses had the occlusion test): that
    one. Kept where it exceeds χ²(1) at 99.9 % (a still obstacle is not moved).
    Returns (3, k) those directions, (k,) the velocity along each and (k,) its
    variance; k = 0 if none. In one numba call (``_kernels.outline_speeds``)."""
    from evade3d.perception import _kernels  # numba: imported on first use only
    from evade3d.perception.kalman import GATE_CHI2

    used = newest_run([c for c in clouds if c.outline is not None], EDGE_GAP)
    if len(used) < EDGE_PINGS:  # no edge can have enough pings
        return np.empty((3, 0)), np.empty(0), np.empty(0)
    free = unobserved(observed)
    if not free.shape[1]:
        return free, np.empty(0), np.empty(0)
    speeds, variances, kept = _kernels.outline_speeds(
        np.concatenate([c.points for c in used]),
        np.cumsum([len(c.points) for c in used]),
        np.concatenate([c.outline for c in used]),
        np.concatenate(
            [c.occluded if c.occluded is not None else np.zeros(len(c.points), bool) for c in used]
        ),
        np.array([c.time for c in used], dtype=float),
        np.array([c.occluded is not None for c in used]),
        np.ascontiguousarray(free),
        noise,
        (EDGE_PINGS, EDGE_AGREE_SIGMAS, float(GATE_CHI2[1]), single),
    )
    return free[:, kept], speeds[kept], variances[kept]
