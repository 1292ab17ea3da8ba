"""Point clouds sampled on surfaces, for the perception tests."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

# A fixed lumpy sphere: six Gaussian bumps, so no rotation maps it onto itself.
_BUMPS = np.random.default_rng(12345)
_BUMP_DIRS = _BUMPS.normal(size=(6, 3))
_BUMP_DIRS /= np.linalg.norm(_BUMP_DIRS, axis=1, keepdims=True)
_BUMP_HEIGHTS = _BUMPS.uniform(0.3, 0.6, 6)


def box_surface(rng: np.random.Generator, n: int, size=(4.0, 2.5, 1.5)) -> np.ndarray:
    """(n, 3) points uniform by area on the surface of an axis-aligned box centred at 0."""
    size = np.asarray(size, dtype=float)
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
    face_axis = rng.choice(3, size=n, p=areas / areas.sum())
    p = (rng.random((n, 3)) - 0.5) * size
    p[np.arange(n), face_axis] = rng.choice([-0.5, 0.5], size=n) * size[face_axis]
    return p


def bumpy_surface(rng: np.random.Generator, n: int, radius: float = 2.0) -> np.ndarray:
    """(n, 3) points on a non-symmetric blob: a sphere with six bumps, centred near 0."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    bumps = np.exp(-np.sum((d[:, None] - _BUMP_DIRS) ** 2, axis=2) / 0.3) @ _BUMP_HEIGHTS
    return d * (radius * (1.0 + bumps))[:, None]


SURFACES = {"box": box_surface, "bumpy": bumpy_surface}


def random_motion(
    rng: np.random.Generator, max_deg: float = 10.0, max_shift: float = 3.0
) -> tuple[np.ndarray, np.ndarray]:
    """Random rotation of 2°..max_deg about a random axis, translation up to max_shift per axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    rot = Rotation.from_rotvec(axis * np.deg2rad(rng.uniform(2.0, max_deg)))
    return rot.as_matrix(), rng.uniform(-max_shift, max_shift, 3)


@pytest.fixture(params=sorted(SURFACES))
def surface(request):
    """Each surface sampler in turn."""
    return SURFACES[request.param]


@pytest.fixture
def motion():
    """The random rigid-motion sampler."""
    return random_motion


@pytest.fixture
def box():
    return box_surface


@pytest.fixture
def bumpy():
    return bumpy_surface
