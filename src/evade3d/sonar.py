"""Forward-looking 3D sonar fixed to the vehicle heading (Kim 2022, Section 7, Eq. (29)).

Body frame: x forward, y right (starboard), z down. A beam of azimuth a (positive to
the right) and elevation e (positive up) points along (cos e·cos a, cos e·sin a, −sin e);
r(ψ, θ) (``geometry.rot_yaw_pitch``) maps it into the inertial NED frame.

Beams sit at the bin centres of each field of view, a_i = −fov/2 + (i + ½)·fov/n, so
the paper's 10 rays over 180° point at ±81°, ±63°, …, ±9°. Beam ``j`` has elevation
index ``j // horizontal_rays`` and azimuth index ``j % horizontal_rays``.

Each ping casts every beam, keeps a ray with probability ``detection_rate`` and adds
Gaussian noise of standard deviation ``noise_std`` per axis to each hit (Eq. (29)).

Fault model (issue 6, off by default): with ``outlier_rate`` > 0 a beam is an outlier
with that probability, whatever it hit and whether it was detected: it returns a range
drawn uniformly in (0, ``range``] along the beam, no noise, obstacle id −1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from evade3d.config import SonarConfig
from evade3d.errors import InputError
from evade3d.geometry import rot_yaw_pitch
from evade3d.world import World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def bin_centres(fov: float, n: int) -> FloatArray:
    """(n,) float: centres [rad] of n equal bins spanning [−fov/2, fov/2]."""
    return -fov / 2.0 + (np.arange(n) + 0.5) * fov / n


def _position(position: ArrayLike) -> FloatArray:
    q = np.asarray(position, dtype=np.float64)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        raise InputError(f"position must be a finite (3,) vector, got {q.tolist()}")
    return q


def _readonly(a: NDArray) -> NDArray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Ping:
    """The point cloud of one ping, inertial frame, with ground-truth labels.

    Attributes
    ----------
    points : (n, 3) float
        Noisy hit points x_i [m], Eq. (29).
    obstacle_ids : (n,) int64
        Index in ``World.obstacles`` of the obstacle each ray hit (evaluation only);
        −1 for an outlier return.
    ray_ids : (n,) int64
        Beam index of each point, into ``Sonar.directions_body``.
    ranges : (n,) float
        Noise-free range [m] along the beam (an outlier's random range).
    """

    points: FloatArray
    obstacle_ids: IntArray
    ray_ids: IntArray
    ranges: FloatArray

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True, eq=False)
class Sonar:
    """Forward-looking sonar with a fixed beam pattern.

    Parameters
    ----------
    config : SonarConfig
        Range, fields of view, ray counts, noise and detection rate.

    Attributes
    ----------
    azimuths : (horizontal_rays,) float
        Beam azimuths [rad], positive to starboard.
    elevations : (vertical_rays,) float
        Beam elevations [rad], positive up.
    directions_body : (m, 3) float
        Unit beam directions in the body frame, m = vertical_rays × horizontal_rays.
    """

    config: SonarConfig
    azimuths: FloatArray = field(init=False, repr=False)
    elevations: FloatArray = field(init=False, repr=False)
    directions_body: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        cfg = self.config
        az = bin_centres(cfg.horizontal_fov, cfg.horizontal_rays)
        el = bin_centres(cfg.vertical_fov, cfg.vertical_rays)
        ee, aa = np.meshgrid(el, az, indexing="ij")  # (nv, nh), elevation-major
        dirs = np.stack(
            [np.cos(ee) * np.cos(aa), np.cos(ee) * np.sin(aa), -np.sin(ee)], axis=-1
        ).reshape(-1, 3)
        object.__setattr__(self, "azimuths", _readonly(az))
        object.__setattr__(self, "elevations", _readonly(el))
        object.__setattr__(self, "directions_body", _readonly(dirs))

    @property
    def num_rays(self) -> int:
        """m = vertical_rays × horizontal_rays."""
        return int(self.directions_body.shape[0])

    def directions(self, psi: float, theta: float) -> FloatArray:
        """(m, 3) float: beam directions in the inertial frame for yaw ψ and pitch θ [rad]."""
        return self.directions_body @ rot_yaw_pitch(psi, theta).T

    def ping(
        self,
        world: World,
        position: ArrayLike,
        psi: float,
        theta: float,
        t: float,
        rng: np.random.Generator,
    ) -> Ping:
        """Simulate one ping.

        Parameters
        ----------
        world : World
            Obstacles, intersected at time t.
        position : (3,) float
            Sonar position q [m], inertial frame.
        psi, theta : float
            Vehicle yaw and pitch [rad].
        t : float
            Time [s].
        rng : numpy.random.Generator
            Consumed identically on every ping: ``random(m)`` for detection, then
            ``standard_normal((m, 3))`` for noise; only if ``outlier_rate`` > 0, then
            ``random(m)`` for which beams are outliers and ``random(m)`` for their ranges
            (so a nominal sonar draws exactly what it drew before outliers existed).

        Returns
        -------
        Ping
            Hits of the detected rays within range and the outlier returns, in beam
            order; empty (0, 3) arrays if there are none.
        """
        if not isinstance(rng, np.random.Generator):
            raise InputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        q = _position(position)
        cfg = self.config
        dirs = self.directions(psi, theta)
        ranges, ids = world.ray_cast(q, dirs, t, cfg.range)
        m = self.num_rays
        detect = rng.random(m) < cfg.detection_rate  # per ray per ping
        noise = rng.standard_normal((m, 3))
        hit = detect & np.isfinite(ranges)
        ids = ids.astype(np.int64)
        noise *= cfg.noise_std
        if cfg.outlier_rate > 0.0:  # spurious returns replace whatever the beam saw
            outlier = rng.random(m) < cfg.outlier_rate
            spurious = (1.0 - rng.random(m)) * cfg.range  # uniform in (0, range]
            hit |= outlier
            ranges = np.where(outlier, spurious, ranges)
            ids = np.where(outlier, -1, ids)
            noise[outlier] = 0.0
        keep = np.flatnonzero(hit)
        points = q + ranges[keep, None] * dirs[keep] + noise[keep]  # Eq. (29)
        return Ping(
            points=points.reshape(-1, 3),
            obstacle_ids=ids[keep],
            ray_ids=keep.astype(np.int64),
            ranges=ranges[keep],
        )

    def in_field_of_view(
        self, position: ArrayLike, psi: float, theta: float, points: ArrayLike
    ) -> NDArray[np.bool_]:
        """Which points the sonar could see from a pose (ignoring occlusion).

        Parameters
        ----------
        position : (3,) float
            Sonar position [m].
        psi, theta : float
            Vehicle yaw and pitch [rad].
        points : (n, 3) float
            Inertial points [m].

        Returns
        -------
        (n,) bool
            Within range and within both full fields of view, |azimuth| <= fov_h/2
            and |elevation| <= fov_v/2 (the outer half bins included).
        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputError(f"points must have shape (n, 3), got {pts.shape}")
        cfg = self.config
        body = (pts - _position(position)) @ rot_yaw_pitch(psi, theta)  # rows r(ψ, θ)ᵀ·(p − q)
        horiz = np.hypot(body[:, 0], body[:, 1])
        azimuth = np.arctan2(body[:, 1], body[:, 0])
        elevation = np.arctan2(-body[:, 2], horiz)
        return (
            (np.hypot(horiz, body[:, 2]) <= cfg.range)
            & (np.abs(azimuth) <= cfg.horizontal_fov / 2.0)
            & (np.abs(elevation) <= cfg.vertical_fov / 2.0)
        )


__all__ = ["Ping", "Sonar", "bin_centres"]
