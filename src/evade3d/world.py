"""Obstacle shapes, constant-velocity motion, exact ray intersection and signed distance.

Inertial frame: NED (x north, y east, z down), metres and seconds. Every shape is
convex and translates at a constant velocity: its centre at time t is
``center + velocity * t``. Three queries serve the simulator:

- ``signed_distance``: exact Euclidean distance to the surface, negative inside;
- ``ray_distance`` / ``World.ray_cast``: the sonar's ray-surface intersection,
  the noise-free x_i^p of Eq. (29);
- ``min_distance_along``: the smallest true distance along one simulation step, the
  collision test "distance below r_c" of Section 7 checked on the whole segment.

``min_distance_along`` is exact. In an obstacle's own frame the vehicle's relative
path over a step is again a segment x(s) = p + s·d, s in [0, 1], and the signed
distance of a convex set is a convex function of s. Its minimiser is an end point,
a point where the formula of the distance changes, or a stationary point of one of
the formula's pieces; all are listed in closed form (for the cylinder's rims, the
roots of a quartic) and the distance is evaluated at each of them.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from evade3d.config import BoxConfig, CylinderConfig, SphereConfig
from evade3d.errors import InputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_UNIT_TOL = 1e-6  # accepted deviation of a ray direction's norm from 1
_CULL_MARGIN = 1e-6  # m added to the bounds that skip shapes and rays, over rounding


# ---------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------


def _vec3(value: ArrayLike, name: str) -> FloatArray:
    """A finite (3,) float64 read-only copy of ``value``."""
    arr = np.array(value, dtype=np.float64)
    if arr.shape != (3,):
        raise InputError(f"{name} must have shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _positive(value: float, name: str) -> float:
    x = float(value)
    if not (np.isfinite(x) and x > 0.0):
        raise InputError(f"{name} must be a finite positive number, got {value!r}")
    return x


def _finite(value: float, name: str) -> float:
    x = float(value)
    if not np.isfinite(x):
        raise InputError(f"{name} must be finite, got {value!r}")
    return x


def _points(points: ArrayLike, name: str = "points") -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"{name} must have shape (n, 3), got {arr.shape}")
    return arr


def _directions(directions: ArrayLike) -> FloatArray:
    arr = _points(directions, "directions")
    if arr.size and not np.all(np.abs(np.einsum("ij,ij->i", arr, arr) - 1.0) <= _UNIT_TOL):
        raise InputError("directions must be unit vectors")
    return arr


# ---------------------------------------------------------------------------
# Kernels on coordinates relative to the shape's centre (broadcasting)
# ---------------------------------------------------------------------------


def _norm(x: FloatArray) -> FloatArray:
    return np.sqrt(np.einsum("...i,...i->...", x, x))


def _box_sdf(rel: FloatArray, half: FloatArray) -> FloatArray:
    """Box signed distance; rel (..., 3) m, half (..., 3) half extents."""
    q = np.abs(rel) - half
    return _norm(np.maximum(q, 0.0)) + np.minimum(q.max(axis=-1), 0.0)


def _cylinder_sdf(rel: FloatArray, radius: FloatArray, half_height: FloatArray) -> FloatArray:
    """Capped vertical cylinder signed distance; rel (..., 3), radius and half_height (...)."""
    d_rad = np.hypot(rel[..., 0], rel[..., 1]) - radius
    d_ax = np.abs(rel[..., 2]) - half_height
    return np.minimum(np.maximum(d_rad, d_ax), 0.0) + np.hypot(
        np.maximum(d_rad, 0.0), np.maximum(d_ax, 0.0)
    )


def _sphere_sdf(rel: FloatArray, radius: FloatArray) -> FloatArray:
    return _norm(rel) - radius


def _quadratic_roots(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
    """Real roots of a·s² + 2b·s + c = 0, shape (..., 2), ascending; nan where none.

    Numerically stable form (no cancellation); a = 0 gives the linear root twice.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        q = -(b + np.copysign(np.sqrt(b * b - a * c), b))  # nan if no real root
        quadratic = a != 0.0
        r1 = np.where(quadratic, q / a, -c / (2.0 * b))
        r2 = np.where(quadratic, np.where(q != 0.0, c / q, 0.0), r1)
    return np.stack([np.minimum(r1, r2), np.maximum(r1, r2)], axis=-1)


def _slab(o: FloatArray, d: FloatArray, half: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Parameter interval of the rays o + t·d inside the slabs |x| <= half.

    o (k,) origin, d (m, k) directions, half (k,) half widths -> lo, hi (m, k); or all
    scalar per ray for one slab. A ray parallel to a slab is inside it for all t or
    none (never nan).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    parallel = d == 0.0
    inside = np.abs(o) <= half
    lo = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return lo, hi


def _sphere_interval(o: FloatArray, d: FloatArray, radius: float) -> tuple[FloatArray, FloatArray]:
    """Interval of t with |o + t·d| <= radius; o (3,), d (m, 3)."""
    a = np.einsum("ij,ij->i", d, d)
    b = d @ o
    c = np.full_like(a, o @ o - radius * radius)
    return _interval_from_roots(_quadratic_roots(a, b, c))


def _interval_from_roots(roots: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(lo, hi) from (m, 2) roots of a convex quadratic; empty (inf, -inf) where nan."""
    empty = np.isnan(roots[:, 0])
    return np.where(empty, np.inf, roots[:, 0]), np.where(empty, -np.inf, roots[:, 1])


def _first_crossing(t_in: FloatArray, t_out: FloatArray) -> FloatArray:
    """First surface crossing with parameter > 0 of a ray inside a convex set on [t_in, t_out].

    Entry if it lies ahead, else the exit (origin inside), else inf.
    """
    hit = t_in <= t_out
    return np.where(hit & (t_in > 0.0), t_in, np.where(hit & (t_out > 0.0), t_out, np.inf))


def _clip_unit(s: FloatArray) -> FloatArray:
    """Candidate parameters clipped to [0, 1]; nan and +inf go to 1, -inf to 0.

    Any value in [0, 1] is a valid candidate: the distance is evaluated there, so a
    spurious candidate can only fail to be the minimum.
    """
    return np.fmax(np.fmin(s, 1.0), 0.0)


def _on_segment(p: FloatArray, d: FloatArray, s: FloatArray) -> FloatArray:
    """Points p + s·d; p, d (k, 3), s (k, c) -> (k, c, 3)."""
    return p[:, None, :] + s[..., None] * d[:, None, :]


def _box_candidate_matrices() -> tuple[FloatArray, FloatArray, FloatArray]:
    """Constant matrices giving the box candidates as ratios of linear forms.

    Linear candidates s = ([p, h] @ LIN_NUM) / (d @ LIN_DEN), 21 columns: the face
    planes x_i = ±h_i, the centre planes x_i = 0 and the crossings
    σ_i·x_i − h_i = σ_j·x_j − h_j (kinks of max_i(|x_i| − h_i)). Quadratic-piece
    minimisers s = −(N @ PIECES) / (M @ PIECES), 26 columns, one per clamping pattern
    (each axis below −h_i, free or above +h_i, not all free), with
    N = [d·(p + h), d·(p − h)] and M = [d², d²].
    """
    num, den = [], []
    for sign in (-1.0, 1.0, 0.0):
        for i in range(3):
            a, b = np.zeros(6), np.zeros(3)
            a[i], a[3 + i], b[i] = -1.0, sign, 1.0
            num.append(a)
            den.append(b)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        for si, sj in itertools.product((1.0, -1.0), repeat=2):
            a, b = np.zeros(6), np.zeros(3)
            a[i], a[j], a[3 + i], a[3 + j] = -si, sj, 1.0, -1.0
            b[i], b[j] = si, -sj
            num.append(a)
            den.append(b)
    pieces = []
    for states in itertools.product((-1, 0, 1), repeat=3):
        if any(states):
            col = np.zeros(6)
            for i, state in enumerate(states):
                if state:
                    col[i if state < 0 else 3 + i] = 1.0
            pieces.append(col)
    return np.array(num).T, np.array(den).T, np.array(pieces).T


_BOX_LIN_NUM, _BOX_LIN_DEN, _BOX_PIECES = _box_candidate_matrices()


def _box_min_along(p: FloatArray, d: FloatArray, half: FloatArray) -> FloatArray:
    """Exact min over s in [0, 1] of the box SDF at p + s·d; p, d, half (k, 3) -> (k,).

    Outside, the squared distance Σ max(|x_i| − h_i, 0)² is quadratic between face
    crossings; inside, the SDF max_i(|x_i| − h_i) is piecewise linear. The minimiser is
    an end, a face crossing, a piece's stationary point or a kink (see
    ``_box_candidate_matrices``).
    """
    k = p.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        lin = (np.concatenate([p, half], axis=1) @ _BOX_LIN_NUM) / (d @ _BOX_LIN_DEN)
        dd = d * d
        pieces = -(np.concatenate([d * (p + half), d * (p - half)], axis=1) @ _BOX_PIECES) / (
            np.concatenate([dd, dd], axis=1) @ _BOX_PIECES
        )
    s = _clip_unit(np.concatenate([np.zeros((k, 1)), np.ones((k, 1)), lin, pieces], axis=1))
    return _box_sdf(_on_segment(p, d, s), half[:, None, :]).min(axis=1)


_COMPANION = np.eye(4, k=-1)  # sub-diagonal ones of a 4 × 4 companion matrix


def _quartic_roots(coef: FloatArray) -> FloatArray:
    """Real parts of the roots of quartics, coef (n, 5) ascending -> (n, 4).

    Eigenvalues of the companion matrix, as ``np.roots``. A row whose leading
    coefficient is zero gives arbitrary values (callers use them only as candidates).
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        monic = coef[:, 3::-1] / coef[:, 4:]
    monic[~np.isfinite(monic)] = 0.0
    comp = np.repeat(_COMPANION[None], coef.shape[0], axis=0)
    comp[:, 0, :] = -monic
    return np.linalg.eigvals(comp).real


_SIGMA = np.array([1.0, -1.0])  # top and bottom (z = ±h/2)
_Z_PLANES = np.array([-1.0, 0.0, 1.0])  # z = -h/2, 0, h/2


def _cylinder_min_along(
    p: FloatArray, d: FloatArray, radius: FloatArray, half_height: FloatArray
) -> FloatArray:
    """Exact min over s in [0, 1] of the capped-cylinder SDF at p + s·d.

    p, d (k, 3); radius, half_height (k,) -> (k,). With ρ(s) the distance to the axis,
    ρ² = a s² + 2b s + c, and z(s) the axial coordinate, the candidates are: ends;
    min of ρ; ρ = r; z = 0, ±h/2; inside, ρ − r = ±z − h/2; at a rim (ρ > r,
    |z| > h/2) the stationary points of (ρ − r)² + (z ∓ h/2)², i.e. ρ·L1 = r·L2 with
    L2 = b + a s and L1 = L2 + d_z·(z ∓ h/2), squared into a quartic.
    """
    k = p.shape[0]
    r, hh = radius[:, None], half_height[:, None]  # (k, 1)
    pz, dz = p[:, 2:], d[:, 2:]
    a = np.einsum("ij,ij->i", d[:, :2], d[:, :2])[:, None]
    b = np.einsum("ij,ij->i", p[:, :2], d[:, :2])[:, None]
    c = np.einsum("ij,ij->i", p[:, :2], p[:, :2])[:, None]
    # ρ = r, and inside ρ = l0 + l1 s squared
    l0, l1 = _SIGMA * pz - hh + r, _SIGMA * dz  # (k, 2)
    quad = _quadratic_roots(
        np.concatenate([a, a - l1 * l1], axis=1),
        np.concatenate([b, b - l0 * l1], axis=1),
        np.concatenate([c - r * r, c - l0 * l0], axis=1),
    ).reshape(k, 6)
    with np.errstate(divide="ignore", invalid="ignore"):
        lin = np.concatenate([-b / a, (_Z_PLANES * hh - pz) / dz], axis=1)
    cands = [np.zeros((k, 1)), np.ones((k, 1)), quad, lin]
    # rims, only where the segment leaves both the radius and the slab (z linear, ρ convex:
    # checking the ends suffices)
    rr = r * r
    rim = (np.maximum(np.abs(pz), np.abs(pz + dz)) > hh) & (np.maximum(c, c + 2 * b + a) > rr)
    if rim.any():
        # ρ²·L1² − r²·L2² = 0 with L1 = e0 + e1 s
        e0 = b + dz * (pz - _SIGMA * hh)  # (k, 2)
        e1 = a + dz * dz
        coef = np.empty((k, 2, 5))
        coef[..., 0] = c * e0 * e0 - rr * b * b
        coef[..., 1] = 2.0 * (c * e0 * e1 + b * e0 * e0 - rr * a * b)
        coef[..., 2] = c * e1 * e1 + 4.0 * b * e0 * e1 + a * e0 * e0 - rr * a * a
        coef[..., 3] = 2.0 * (b * e1 * e1 + a * e0 * e1)
        coef[..., 4] = a * e1 * e1
        cands.append(_quartic_roots(coef.reshape(2 * k, 5)).reshape(k, 8))
    s = _clip_unit(np.concatenate(cands, axis=1))
    return _cylinder_sdf(_on_segment(p, d, s), r, hh).min(axis=1)


def _sphere_min_along(p: FloatArray, d: FloatArray, radius: FloatArray) -> FloatArray:
    """Segment-to-centre distance minus radius; p, d (k, 3), radius (k,) -> (k,)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -np.einsum("ij,ij->i", p, d) / np.einsum("ij,ij->i", d, d)
    s = _clip_unit(s)  # d = 0: any s
    return _norm(p + s[:, None] * d) - radius


# ---------------------------------------------------------------------------
# Shapes
# ---------------------------------------------------------------------------


class _Moving:
    """Shared behaviour of a convex shape translating at constant velocity.

    Subclasses define ``center``, ``velocity``, ``_params``, ``_sdf``, ``_interval``
    and ``_min_along``.
    """

    center: FloatArray
    velocity: FloatArray
    _min_along: ClassVar[Callable[..., FloatArray]]

    @property
    def is_static(self) -> bool:
        """True if the velocity is zero."""
        return not np.any(self.velocity)

    def center_at(self, t: float) -> FloatArray:
        """(3,) float: centre at time t [s], ``center + velocity * t``."""
        return self.center + self.velocity * _finite(t, "t")

    def _params(self) -> tuple[FloatArray, ...]:
        raise NotImplementedError

    def _radii(self) -> tuple[float, float]:
        """(outer, inner) m: the shape lies in the ball of ``outer`` about its centre and
        holds the ball of ``inner``."""
        raise NotImplementedError

    def _sdf(self, rel: FloatArray) -> FloatArray:
        raise NotImplementedError

    def _interval(self, o: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
        raise NotImplementedError

    def signed_distance(self, points: ArrayLike, t: float = 0.0) -> FloatArray:
        """Exact signed distance from points to the surface at time t.

        Parameters
        ----------
        points : (n, 3) float
            Inertial positions [m].
        t : float
            Time [s].

        Returns
        -------
        (n,) float
            Distance [m], negative inside.
        """
        return self._sdf(_points(points) - self.center_at(t))

    def ray_distance(self, origin: ArrayLike, directions: ArrayLike, t: float = 0.0) -> FloatArray:
        """Distance along each ray to its first surface crossing ahead of the origin.

        Parameters
        ----------
        origin : (3,) float
            Ray origin [m], inertial frame.
        directions : (m, 3) float
            Unit ray directions.
        t : float
            Time [s] at which the shape is intersected.

        Returns
        -------
        (m,) float
            Distance [m] to the first crossing with parameter > 0 (the exit if the
            origin is inside); inf where the ray misses.
        """
        return self._ray(_vec3(origin, "origin"), _directions(directions), _finite(t, "t"))

    def _ray(self, origin: FloatArray, d: FloatArray, t: float) -> FloatArray:
        """``ray_distance`` on validated input."""
        return _first_crossing(*self._interval(origin - self.center - self.velocity * t, d))

    def min_distance_along(self, a: ArrayLike, b: ArrayLike, t0: float, t1: float) -> float:
        """Exact minimum of the signed distance at a + s(b − a), time t0 + s(t1 − t0), s in [0, 1].

        See ``World.min_distance_along``.
        """
        p, d = _relative_segment(
            _vec3(a, "a"),
            _vec3(b, "b"),
            _finite(t0, "t0"),
            _finite(t1, "t1"),
            self.center[None],
            self.velocity[None],
        )
        params = tuple(np.asarray(x)[None] for x in self._params())
        return float(type(self)._min_along(p, d, *params)[0])


def _relative_segment(
    a: FloatArray, b: FloatArray, t0: float, t1: float, centers: FloatArray, velocities: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Start p (k, 3) and displacement d (k, 3) of the path relative to each shape's centre.

    The vehicle at a + s(b − a) and the centre at c + v(t0 + s(t1 − t0)) give
    p = a − c − v·t0 and d = (b − a) − v·(t1 − t0).
    """
    p = a - centers - velocities * t0
    d = (b - a) - velocities * (t1 - t0)
    return p, d


@dataclass(frozen=True, eq=False)
class Box(_Moving):
    """Axis-aligned box.

    Parameters
    ----------
    center : (3,) float
        Centre at t = 0 [m].
    size : (3,) float
        Full extents along x, y, z [m], positive.
    velocity : (3,) float
        Constant velocity [m/s]; zero for a static box.
    """

    center: FloatArray
    size: FloatArray
    velocity: FloatArray = field(default_factory=lambda: np.zeros(3))
    _min_along: ClassVar = staticmethod(_box_min_along)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "Box.center"))
        object.__setattr__(self, "size", _vec3(self.size, "Box.size"))
        object.__setattr__(self, "velocity", _vec3(self.velocity, "Box.velocity"))
        if not np.all(self.size > 0.0):
            raise InputError(f"Box.size must be positive, got {self.size.tolist()}")

    @property
    def half_size(self) -> FloatArray:
        """(3,) float: half extents [m]."""
        return self.size / 2.0

    @classmethod
    def from_config(cls, cfg: BoxConfig) -> Box:
        return cls(center=cfg.center, size=cfg.size, velocity=cfg.velocity)

    def to_config(self) -> BoxConfig:
        return BoxConfig(
            shape="box",
            center=_tuple3(self.center),
            size=_tuple3(self.size),
            velocity=_tuple3(self.velocity),
        )

    def _params(self) -> tuple[FloatArray, ...]:
        return (self.half_size,)

    def _radii(self) -> tuple[float, float]:
        return float(np.linalg.norm(self.half_size)), float(self.half_size.min())

    def _sdf(self, rel: FloatArray) -> FloatArray:
        return _box_sdf(rel, self.half_size)

    def _interval(self, o: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
        lo, hi = _slab(o, d, self.half_size)  # slab method
        return lo.max(axis=1), hi.min(axis=1)


@dataclass(frozen=True, eq=False)
class Cylinder(_Moving):
    """Vertical capped cylinder, axis along z.

    Parameters
    ----------
    center : (3,) float
        Middle of the axis at t = 0 [m].
    radius, height : float
        Radius and full height [m], positive.
    velocity : (3,) float
        Constant velocity [m/s].
    """

    center: FloatArray
    radius: float
    height: float
    velocity: FloatArray = field(default_factory=lambda: np.zeros(3))
    _min_along: ClassVar = staticmethod(_cylinder_min_along)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "Cylinder.center"))
        object.__setattr__(self, "radius", _positive(self.radius, "Cylinder.radius"))
        object.__setattr__(self, "height", _positive(self.height, "Cylinder.height"))
        object.__setattr__(self, "velocity", _vec3(self.velocity, "Cylinder.velocity"))

    @classmethod
    def from_config(cls, cfg: CylinderConfig) -> Cylinder:
        return cls(center=cfg.center, radius=cfg.radius, height=cfg.height, velocity=cfg.velocity)

    def to_config(self) -> CylinderConfig:
        return CylinderConfig(
            shape="cylinder",
            center=_tuple3(self.center),
            radius=self.radius,
            height=self.height,
            velocity=_tuple3(self.velocity),
        )

    def _params(self) -> tuple[FloatArray, ...]:
        return (np.float64(self.radius), np.float64(self.height / 2.0))

    def _radii(self) -> tuple[float, float]:
        return float(np.hypot(self.radius, self.height / 2.0)), min(self.radius, self.height / 2.0)

    def _sdf(self, rel: FloatArray) -> FloatArray:
        return _cylinder_sdf(rel, self.radius, self.height / 2.0)

    def _interval(self, o: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
        # radial: |o_xy + t d_xy|² <= r²; axial: slab |z| <= h/2
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = d[:, :2] @ o[:2]
        c = o[0] ** 2 + o[1] ** 2 - self.radius**2
        rad_lo, rad_hi = _interval_from_roots(_quadratic_roots(a, b, np.full_like(a, c)))
        # a ray parallel to the axis is inside the radius for all t or none
        vertical = a == 0.0
        rad_lo = np.where(vertical, -np.inf if c <= 0.0 else np.inf, rad_lo)
        rad_hi = np.where(vertical, np.inf if c <= 0.0 else -np.inf, rad_hi)
        z_lo, z_hi = _slab(o[2], d[:, 2], self.height / 2.0)
        return np.maximum(rad_lo, z_lo), np.minimum(rad_hi, z_hi)


@dataclass(frozen=True, eq=False)
class Sphere(_Moving):
    """Sphere.

    Parameters
    ----------
    center : (3,) float
        Centre at t = 0 [m].
    radius : float
        Radius [m], positive.
    velocity : (3,) float
        Constant velocity [m/s].
    """

    center: FloatArray
    radius: float
    velocity: FloatArray = field(default_factory=lambda: np.zeros(3))
    _min_along: ClassVar = staticmethod(_sphere_min_along)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "Sphere.center"))
        object.__setattr__(self, "radius", _positive(self.radius, "Sphere.radius"))
        object.__setattr__(self, "velocity", _vec3(self.velocity, "Sphere.velocity"))

    @classmethod
    def from_config(cls, cfg: SphereConfig) -> Sphere:
        return cls(center=cfg.center, radius=cfg.radius, velocity=cfg.velocity)

    def to_config(self) -> SphereConfig:
        return SphereConfig(
            shape="sphere",
            center=_tuple3(self.center),
            radius=self.radius,
            velocity=_tuple3(self.velocity),
        )

    def _params(self) -> tuple[FloatArray, ...]:
        return (np.float64(self.radius),)

    def _radii(self) -> tuple[float, float]:
        return self.radius, self.radius

    def _sdf(self, rel: FloatArray) -> FloatArray:
        return _sphere_sdf(rel, self.radius)

    def _interval(self, o: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
        return _sphere_interval(o, d, self.radius)


Obstacle = Box | Cylinder | Sphere
ObstacleConfig = BoxConfig | CylinderConfig | SphereConfig

_FROM_CONFIG: dict[type, type[Obstacle]] = {
    BoxConfig: Box,
    CylinderConfig: Cylinder,
    SphereConfig: Sphere,
}


def _tuple3(x: FloatArray) -> tuple[float, float, float]:
    return (float(x[0]), float(x[1]), float(x[2]))


def obstacle_from_config(cfg: ObstacleConfig) -> Obstacle:
    """The obstacle described by a validated config model."""
    cls = _FROM_CONFIG.get(type(cfg))
    if cls is None:
        raise InputError(f"not an obstacle config: {type(cfg).__name__}")
    return cls.from_config(cfg)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------
# World
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Group:
    """Obstacles of one shape stacked for the vectorised segment test."""

    kernel: Callable[..., FloatArray]  # the shape's _min_along
    index: IntArray  # (k,) positions in World.obstacles
    centers: FloatArray  # (k, 3)
    velocities: FloatArray  # (k, 3)
    params: tuple[FloatArray, ...]  # each (k, ...)
    outer: FloatArray  # (k,) m, radius of a ball about the centre holding the shape
    inner: FloatArray  # (k,) m, radius of a ball about the centre inside the shape


@dataclass(frozen=True, eq=False)
class World:
    """A set of obstacles moving at constant velocities.

    Parameters
    ----------
    obstacles : sequence of Box, Cylinder, Sphere
        Stored as a tuple; an obstacle's position in it is its id.
    """

    obstacles: tuple[Obstacle, ...] = ()
    _groups: tuple[_Group, ...] = field(init=False, repr=False)
    _outer: FloatArray = field(init=False, repr=False)  # (k,) m, see _Group.outer

    def __post_init__(self) -> None:
        obstacles = tuple(self.obstacles)
        for i, obs in enumerate(obstacles):
            if not isinstance(obs, Box | Cylinder | Sphere):
                raise InputError(f"obstacles[{i}] is not an obstacle: {type(obs).__name__}")
        object.__setattr__(self, "obstacles", obstacles)
        groups = []
        for cls in (Box, Cylinder, Sphere):
            index = np.array([i for i, o in enumerate(obstacles) if type(o) is cls], np.int64)
            if index.size == 0:
                continue
            members = [obstacles[i] for i in index]
            params = tuple(np.stack(p) for p in zip(*(o._params() for o in members), strict=True))
            groups.append(
                _Group(
                    kernel=cls._min_along,
                    index=index,
                    centers=np.stack([o.center for o in members]),
                    velocities=np.stack([o.velocity for o in members]),
                    params=params,
                    outer=np.array([o._radii()[0] for o in members]),
                    inner=np.array([o._radii()[1] for o in members]),
                )
            )
        object.__setattr__(self, "_groups", tuple(groups))
        object.__setattr__(self, "_outer", np.array([o._radii()[0] for o in obstacles]))

    @classmethod
    def from_configs(cls, configs: Iterable[ObstacleConfig]) -> World:
        """World from obstacle config models (``ScenarioConfig.obstacles``)."""
        return cls(tuple(obstacle_from_config(c) for c in configs))

    @property
    def velocities(self) -> FloatArray:
        """(k, 3) float: obstacle velocities [m/s]."""
        return np.array([o.velocity for o in self.obstacles], dtype=np.float64).reshape(-1, 3)

    def signed_distance(self, points: ArrayLike, t: float = 0.0) -> FloatArray:
        """Signed distance to the nearest obstacle surface at time t.

        Parameters
        ----------
        points : (n, 3) float
            Inertial positions [m].
        t : float
            Time [s].

        Returns
        -------
        (n,) float
            Min over obstacles [m], negative inside one; +inf without obstacles.
        """
        pts = _points(points)
        out = np.full(pts.shape[0], np.inf)
        for obs in self.obstacles:
            np.minimum(out, obs.signed_distance(pts, t), out=out)
        return out

    def ray_cast(
        self, origin: ArrayLike, directions: ArrayLike, t: float, max_range: float
    ) -> tuple[FloatArray, IntArray]:
        """Nearest surface hit of each ray over all obstacles.

        Parameters
        ----------
        origin : (3,) float
            Ray origin [m].
        directions : (m, 3) float
            Unit directions, inertial frame.
        t : float
            Time [s].
        max_range : float
            Hits farther than this [m] are discarded.

        Returns
        -------
        distances : (m,) float
            Distance [m] to the hit; inf where none within max_range.
        obstacle_index : (m,) int64
            Position in ``obstacles`` of the obstacle hit; -1 where none.
        """
        origin, d = _vec3(origin, "origin"), _directions(directions)
        t, max_range = _finite(t, "t"), _positive(max_range, "max_range")
        if not self.obstacles:
            return np.full(d.shape[0], np.inf), np.full(d.shape[0], -1, np.int64)
        dist = np.full((len(self.obstacles), d.shape[0]), np.inf)  # (k, m)
        for k in self._in_reach(origin, d, t, max_range):
            dist[k] = self.obstacles[k]._ray(origin, d, t)
        index = np.argmin(dist, axis=0).astype(np.int64)
        best = np.take_along_axis(dist, index[None], axis=0)[0]
        miss = ~(best <= max_range)
        return np.where(miss, np.inf, best), np.where(miss, -1, index)

    def _in_reach(
        self, origin: FloatArray, d: FloatArray, t: float, max_range: float
    ) -> Iterator[int]:
        """The obstacles some ray can meet within max_range: its outer ball holds the
        origin, or lies within max_range and some ray passes through it. The others give
        inf or a hit beyond max_range, so skipping them changes no result."""
        for k, obs in enumerate(self.obstacles):
            w = obs.center + obs.velocity * t - origin
            ww = float(w @ w)
            reach = self._outer[k] + _CULL_MARGIN
            if ww <= reach * reach:
                yield k
            elif np.sqrt(ww) - reach <= max_range:
                along = d @ w
                if ((along > 0.0) & (ww - along * along <= reach * reach)).any():
                    yield k

    def min_distance_along(
        self, a: ArrayLike, b: ArrayLike, t0: float, t1: float
    ) -> tuple[float, int]:
        """Minimum true signed distance along a straight step, moving obstacles included.

        The vehicle moves from a at time t0 to b at time t1 at constant velocity; the
        result is min over s in [0, 1] of the distance of a + s(b − a) at time
        t0 + s(t1 − t0), exact up to rounding (see the module docstring), so a grazing
        contact between the end points is not missed.

        Parameters
        ----------
        a, b : (3,) float
            Start and end positions [m].
        t0, t1 : float
            Start and end times [s].

        Returns
        -------
        distance : float
            Minimum signed distance [m]; inf without obstacles.
        index : int
            Obstacle attaining it; -1 without obstacles.
        """
        a, b = _vec3(a, "a"), _vec3(b, "b")
        t0, t1 = _finite(t0, "t0"), _finite(t1, "t1")
        if not self._groups:
            return np.inf, -1
        moved = [_relative_segment(a, b, t0, t1, g.centers, g.velocities) for g in self._groups]
        # |p| − inner bounds each shape's distance at s = 0 above, |p| − |d| − outer its
        # distance along the whole segment below: shapes whose lower bound exceeds the
        # least upper bound cannot attain the minimum and are not evaluated
        start = [_norm(p) for p, _ in moved]
        upper = min(float((r - g.inner).min()) for r, g in zip(start, self._groups, strict=True))
        values, index = [], []
        for g, (p, d), r in zip(self._groups, moved, start, strict=True):
            near = r - _norm(d) - g.outer <= upper + _CULL_MARGIN
            if near.all():
                values.append(g.kernel(p, d, *g.params))
                index.append(g.index)
            elif near.any():
                values.append(g.kernel(p[near], d[near], *(x[near] for x in g.params)))
                index.append(g.index[near])
        vals = np.concatenate(values)
        best = int(np.argmin(vals))
        return float(vals[best]), int(np.concatenate(index)[best])


__all__ = [
    "Box",
    "Cylinder",
    "Obstacle",
    "ObstacleConfig",
    "Sphere",
    "World",
    "obstacle_from_config",
]
