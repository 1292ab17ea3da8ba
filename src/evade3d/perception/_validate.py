"""Input checks at the public boundary of the perception package."""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np
from numpy.typing import ArrayLike, NDArray

from evade3d.errors import InputError

FloatArray = NDArray[np.float64]


def as_array(name: str, value: ArrayLike, shape: tuple[int | None, ...]) -> FloatArray:
    """``value`` as a finite float64 array of ``shape`` (``None`` matches any length).

    Raises
    ------
    InputError
        If ``value`` is not real-valued, has another shape or holds NaN or inf.
    """
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        raise InputError(f"{name} must be a real-valued array, got dtype {arr.dtype}")
    want = str(tuple("n" if s is None else s for s in shape)).replace("'", "")
    wrong = arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
    )
    if wrong:
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    arr = arr.astype(np.float64, copy=False)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got NaN or inf")
    return arr


def as_points(name: str, value: ArrayLike, min_points: int = 0) -> FloatArray:
    """``value`` as an (n, 3) finite float64 array with n >= ``min_points``."""
    pts = as_array(name, value, (None, 3))
    if len(pts) < min_points:
        raise InputError(f"{name} must have at least {min_points} points, got {len(pts)}")
    return pts


def as_real(name: str, value: object, *, positive: bool = False) -> float:
    """``value`` as a finite float (strictly positive if asked); bools are rejected."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise InputError(f"{name} must be a real number, got {value!r}")
    x = float(value)
    if not math.isfinite(x) or (positive and x <= 0.0):
        kind = "a positive finite" if positive else "a finite"
        raise InputError(f"{name} must be {kind} number, got {value!r}")
    return x


def as_int(name: str, value: object, minimum: int) -> int:
    """``value`` as an int >= ``minimum``; bools are rejected."""
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
