"""Robust point-to-point ICP (Kim 2022, Section 4, Eqs. (7)–(9)).

Frame rule: the result is ``T_target_source``; it maps source points into the
target frame, ``y ≈ R·x + t``.

Each iteration matches every transformed source point to its nearest target
point (k-D tree, Eq. (8)), weights the matches with Huber's function of the
residual and solves the weighted problem of Eq. (7) in closed form (weighted
Kabsch / Umeyama). The paper defers the weights to its refs. [6, 7]; the choice
made here is

* residual ``e_i = ‖R·x_i + t − y_j(i)‖`` (m);
* robust scale ``σ̂ = 1.4826 · median(e)``, floored at ``MIN_SCALE`` (1e-6 m) so
  that exact matches (identical clouds) do not give a zero threshold;
* Huber threshold ``δ = k · σ̂`` with ``k = 1.345`` (95 % efficiency under
  Gaussian noise);
* weight ``w_i = 1`` if ``e_i ≤ δ`` else ``δ / e_i``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from evade3d.errors import InputError
from evade3d.perception._validate import FloatArray, as_array, as_int, as_points, as_real

HUBER_K = 1.345  # Huber tuning constant, in units of the robust scale
MAD_TO_SIGMA = 1.4826  # median absolute residual -> standard deviation (Gaussian)
MIN_SCALE = 1e-6  # m, floor of the robust scale σ̂


@dataclass(frozen=True, eq=False)
class IcpResult:
    """Outcome of :func:`robust_icp`.

    Attributes
    ----------
    rotation : (3, 3) float
        R of ``T_target_source``.
    translation : (3,) float
        t of ``T_target_source`` (m); a source point x maps to ``R·x + t``.
    converged : bool
        True if the transform changed less than the tolerance before
        ``max_iterations`` was reached.
    iterations : int
        Number of transform updates made.
    num_inliers : int
        Matches with full weight (residual ≤ Huber threshold) at the solution.
    rmse : float
        Weighted RMS residual ``sqrt(Σ w e² / Σ w)`` at the solution (m).
    hessian : (6, 6) float
        Gauss-Newton Hessian ``JᵀWJ`` of ``½ Σ w_i ‖R·x_i + t − y_j(i)‖²`` at the
        solution, w.r.t. a perturbation ``(ω, τ)`` applied in the target frame,
        ``T ← (Exp(ω), τ)·T``: rotation vector ω (rad) about the target origin
        first, then translation τ (m).
    """

    rotation: FloatArray
    translation: FloatArray
    converged: bool
    iterations: int
    num_inliers: int
    rmse: float
    hessian: FloatArray

    @property
    def T_target_source(self) -> FloatArray:  # noqa: N802 - frame naming rule
        """(4, 4) float homogeneous transform mapping source points into the target frame."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.translation
        return T

    def transform(self, points: ArrayLike) -> FloatArray:
        """Map (n, 3) source-frame points into the target frame."""
        return as_points("points", points) @ self.rotation.T + self.translation


def robust_icp(
    source: ArrayLike,
    target: ArrayLike,
    *,
    max_iterations: int = 30,
    tolerance: float = 1e-4,
    initial_rotation: ArrayLike | None = None,
    initial_translation: ArrayLike | None = None,
    target_tree: cKDTree | None = None,
    huber_k: float = HUBER_K,
) -> IcpResult:
    """Register ``source`` onto ``target`` with Huber-weighted point-to-point ICP.

    Parameters
    ----------
    source : (n, 3) float
        Points x_i to be moved, n >= 3.
    target : (m, 3) float
        Points y_j, m >= 3.
    max_iterations : int
        Upper bound on the transform updates.
    tolerance : float
        Stop when both the translation change (m) and the rotation angle change
        (rad) of one update are below it.
    initial_rotation : (3, 3) float, optional
        Start R; the identity if omitted.
    initial_translation : (3,) float, optional
        Start t; ``mean(target) − mean(source)`` if omitted, Eq. (9).
    target_tree : scipy.spatial.cKDTree, optional
        Prebuilt tree over ``target``; built here if omitted.
    huber_k : float
        Huber threshold in robust-scale units; ``math.inf`` gives unweighted ICP.

    Returns
    -------
    IcpResult
        ``T_target_source`` with convergence, inliers, residual and Hessian.

    Raises
    ------
    InputError
        On arrays of the wrong shape, non-finite values, fewer than 3 points, a
        non-rotation ``initial_rotation`` or a tree not built over ``target``.
    """
    x = as_points("source", source, min_points=3)
    y = as_points("target", target, min_points=3)
    max_iterations = as_int("max_iterations", max_iterations, 1)
    tolerance = as_real("tolerance", tolerance, positive=True)
    if huber_k != math.inf:
        huber_k = as_real("huber_k", huber_k, positive=True)
    R = np.eye(3) if initial_rotation is None else _as_rotation(initial_rotation)
    if initial_translation is None:
        t = y.mean(axis=0) - x.mean(axis=0)  # Eq. (9)
    else:
        t = as_array("initial_translation", initial_translation, (3,)).copy()
    tree = cKDTree(y) if target_tree is None else _check_tree(target_tree, y)

    converged = False
    iterations = 0
    while iterations < max_iterations:
        matched, w, _ = _match(x, y, tree, R, t, huber_k)  # Eq. (8)
        R_new, t_new = weighted_kabsch(x, matched, w)  # Eq. (7)
        step_t = float(np.linalg.norm(t_new - t))
        step_r = rotation_angle(R_new @ R.T)
        R, t = R_new, t_new
        iterations += 1
        if step_t < tolerance and step_r < tolerance:
            converged = True
            break

    matched, w, e = _match(x, y, tree, R, t, huber_k)
    return IcpResult(
        rotation=_frozen(R),
        translation=_frozen(t),
        converged=converged,
        iterations=iterations,
        num_inliers=int(np.count_nonzero(w == 1.0)),
        rmse=float(np.sqrt(np.sum(w * e**2) / np.sum(w))),
        hessian=_frozen(point_to_point_hessian(x @ R.T + t, w)),
    )


def huber_weights(residuals: FloatArray, k: float = HUBER_K) -> FloatArray:
    """Huber weights of (n,) residual norms: 1 up to δ = k·σ̂, then δ / e."""
    if math.isinf(k):
        return np.ones_like(residuals)
    scale = max(MAD_TO_SIGMA * float(np.median(residuals)), MIN_SCALE)
    delta = k * scale
    return delta / np.maximum(residuals, delta)


def weighted_kabsch(
    source: FloatArray, target: FloatArray, weights: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """R, t minimising ``Σ w_i ‖R·x_i + t − y_i‖²`` for paired (n, 3) points, weights (n,) > 0."""
    w = weights / weights.sum()
    mx, my = w @ source, w @ target
    cov = (source - mx).T @ (w[:, None] * (target - my))  # Σ w (x − x̄)(y − ȳ)ᵀ
    U, _, Vt = np.linalg.svd(cov)
    d = 1.0 if np.linalg.det(Vt.T @ U.T) >= 0.0 else -1.0  # det correction: no reflections
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, my - R @ mx


def point_to_point_hessian(transformed: FloatArray, weights: FloatArray) -> FloatArray:
    """(6, 6) ``Σ w_i J_iᵀ J_i`` with ``J_i = [−[p_i]×, I]`` for transformed (n, 3) points p_i."""
    p, w = transformed, weights
    sw = w.sum()
    swp = w @ p
    spp = (w[:, None] * p).T @ p  # Σ w p pᵀ
    H = np.empty((6, 6))
    H[:3, :3] = np.trace(spp) * np.eye(3) - spp  # Σ w [p]×ᵀ[p]× = Σ w (‖p‖² I − p pᵀ)
    H[:3, 3:] = _skew(swp)
    H[3:, :3] = -_skew(swp)
    H[3:, 3:] = sw * np.eye(3)
    return H


def rotation_angle(R: FloatArray) -> float:
    """Angle (rad) of a rotation matrix, accurate for small angles."""
    sin2 = np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(np.arctan2(sin2, np.trace(R) - 1.0))


def _match(
    x: FloatArray, y: FloatArray, tree: cKDTree, R: FloatArray, t: FloatArray, huber_k: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Nearest target points of R·x + t, their Huber weights and residual norms."""
    e, j = tree.query(x @ R.T + t)
    return y[j], huber_weights(e, huber_k), e


def _as_rotation(value: ArrayLike) -> FloatArray:
    R = as_array("initial_rotation", value, (3, 3))
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) <= 0.0:
        raise InputError("initial_rotation must be a rotation matrix (orthonormal, det +1)")
    return R


def _check_tree(tree: object, target: FloatArray) -> cKDTree:
    if not isinstance(tree, cKDTree):
        raise InputError(f"target_tree must be a scipy.spatial.cKDTree, got {type(tree).__name__}")
    if tree.data.shape != target.shape or not np.array_equal(tree.data, target):
        raise InputError(
            f"target_tree must be built over target; tree data {tree.data.shape}, "
            f"target {target.shape}"
        )
    return tree


def _skew(v: FloatArray) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _frozen(a: FloatArray) -> FloatArray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a
