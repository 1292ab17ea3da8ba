"""Constant-velocity Kalman filter of one track's velocity v [m/s].

Process: v ← v + a·Δt, a white with standard deviation σ_a (the obstacle holds its
velocity up to small accelerations): P ← P + σ_a²·Δt²·I. Positions are not filtered:
the track keeps its clouds with their times and moves them with v.

Measurement: a ``registration.VelocityFit`` gives v only along its observable
directions u_k, each with a variance from the fit's Hessian. A direction no estimator
observes (along a wall, the vertical of a vertical cylinder) gets no measurement: its
velocity stays at the prior (zero, variance ``prior_std²``, growing), so there is no
false motion and the covariance says honestly that the motion there is unknown.

Leaks. A measurement along a direction n that is slightly off a never-observed one
(a wall's fitted normal tilted 0.002 rad towards the vertical) moves the state there by
K = P·n / S, large because P is at the prior: measured, 20 plane fits of a static wall
walked its vertical speed to 0.1 m/s (its σ still 3 m/s). So the update leaves at the
prior (Schmidt / "consider" update: their variance is in S, their state is not changed)
every direction that is still near the prior (P ≥ ``NEAR_PRIOR`` × prior) and about
which the measurement alone tells less than the prior does (information × prior variance
< 1, i.e. the measurement's σ there exceeds the prior σ). That information is only as
good as the fitted normal's direction: a normal off by an angle ε adds ε·(v along the
surface) to n·v, so for that test each measurement's variance gains ``NORMAL_ANGLE_STD``²
× the second moment of the velocity off its direction (tr(P + v vᵀ) − nᵀ(P + v vᵀ)n);
the gain along the directions it does update keeps the fit's variance (measured with
the noise in the gain too: dense-sonar runs whose moving cylinder converged later, 3
of 60 failing that had passed). Measured before
(``gap`` episode 16): a static wall's fit with its normal 0.01 rad towards the unobserved
x and a 0.16 m/s error along it walked v_x to −2.9 and then −5.3 m/s (the consider rule
did not hold x: the fit's σ of 0.008 m/s made the 0.01 component look informative), and
its remembered points ran into the vehicle's path.

Consecutive fits share most of their clouds (a window of the track's last pings), so
their errors are not independent; each fit's variances are multiplied by the number
of clouds it used, so that one cloud's information is counted about once.
"""

from __future__ import annotations

import numpy as np

from evade3d.perception._validate import FloatArray

GATE_CHI2 = {1: 10.83, 2: 13.82, 3: 16.27}  # χ²(r) at 99.9 %: larger innovations are outliers
RESTART_AFTER = 3  # consecutive outliers: the filter, not the fits, is wrong; back to the prior
NORMAL_ANGLE_STD = 0.01  # rad, error of a fitted normal (measured: a static wall's, 0.01)
NEAR_PRIOR = 0.5  # P / prior variance at least this along a direction: never observed


class VelocityKF:
    """Velocity filter; ``prior_std`` [m/s] per axis at birth, ``accel_std`` [m/s²];
    ``compiled``: ``update`` in one numba call (``_kernels.velocity_update``: equal to
    rounding), else the numpy steps."""

    def __init__(self, prior_std: float, accel_std: float, compiled: bool = True) -> None:
        self.prior_var = prior_std**2
        self.v = np.zeros(3)
        self.P = self.prior_var * np.eye(3)
        self.accel_var = accel_std**2
        self.compiled = compiled
        self.updates = 0
        self.rejected = 0
        self._streak = 0

    def predict(self, dt: float) -> None:
        """P + σ_a²·Δt²·I, each variance at most the prior's: the sum of P and that
        diagonal matrix (its zeros added too), its diagonal then clipped entry by entry
        (three scalars: a tenth of the time of ``np.minimum(..., where=)``)."""
        grow = self.accel_var * dt * dt
        P = self.P + 0.0
        for i in range(3):
            P[i, i] = min(P[i, i] + grow, self.prior_var)
        self.P = P

    def std_along(self, directions: FloatArray) -> FloatArray:
        """(n,) velocity standard deviation [m/s] along (n, 3) unit directions; compiled:
        ``_kernels.std_along``, the sums in einsum's order for a C-ordered P (the only
        one the filter makes; another takes numpy's)."""
        if self.compiled and self.P.flags.c_contiguous:
            from evade3d.perception import _kernels  # numba: imported on first use only

            return _kernels.std_along(np.ascontiguousarray(directions, dtype=float), self.P)
        q = np.einsum("ni,ij,nj->n", directions, self.P, directions)
        return np.sqrt(np.maximum(q, 0.0))

    def update(self, z: FloatArray, directions: FloatArray, variances: FloatArray) -> bool:
        """Fuse velocity z (3,) along (3, r) unit ``directions`` with (r,) variances.

        Returns False (state unchanged) when r = 0 or the innovation fails the χ² gate;
        the ``RESTART_AFTER``-th outlier in a row resets P to the prior and is fused.
        """
        r = directions.shape[1]
        if r == 0:
            return False
        restart = self._streak + 1 >= RESTART_AFTER  # if this one is an outlier too
        step = self._compiled_step if self.compiled else self._step
        outlier, fused, v, P = step(z, directions.T, variances, restart)
        if outlier:
            self.rejected += 1
            self._streak += 1
        if not fused:
            return False
        self._streak = 0
        self.v, self.P = v, P
        self.updates += 1
        return True

    def absorb(self, other: VelocityKF) -> bool:
        """Fuse another filter's estimate of the same velocity (a duplicate track's, from
        other points): along the directions it has observed (P below ``NEAR_PRIOR`` ×
        its prior), gated like a measurement; an outlier is left out and does not count
        toward a restart. If fused, its estimates count as fused here too (``updates``)."""
        lam, vec = np.linalg.eigh(other.P)
        seen = lam < NEAR_PRIOR * other.prior_var
        if not seen.any():
            return False
        step = self._compiled_step if self.compiled else self._step
        _, fused, v, P = step(other.v, vec[:, seen].T, lam[seen], False)
        if not fused:
            return False
        self.v, self.P = v, P
        self.updates += other.updates
        return True

    def _compiled_step(self, z, H, variances, restart):
        from evade3d.perception import _kernels  # numba: imported on first use only

        return _kernels.velocity_update(
            self.v,
            self.P,
            np.asarray(z, dtype=float),
            np.ascontiguousarray(H, dtype=float),
            np.asarray(variances, dtype=float),
            self.prior_var,
            GATE_CHI2[H.shape[0]],
            restart,
            NORMAL_ANGLE_STD**2,
            NEAR_PRIOR,
        )

    def _step(
        self, z: FloatArray, H: FloatArray, variances: FloatArray, restart: bool
    ) -> tuple[bool, bool, FloatArray, FloatArray]:
        """(outlier, fused, v, P) of one measurement z along the rows of H (r, 3); an
        outlier is fused, from the prior, only if ``restart``."""
        P = self.P
        y = H @ (z - self.v)
        # a fitted normal is off by ~NORMAL_ANGLE_STD: the velocity along the surface
        # then enters n·v as noise (its second moment P + v vᵀ, off n)
        M = P + np.outer(self.v, self.v)
        tangential = np.trace(M) - np.einsum("ki,ij,kj->k", H, M, H)
        R = np.diag(variances)
        R_angle = np.diag(variances + NORMAL_ANGLE_STD**2 * tangential)
        S = H @ P @ H.T + R
        outlier = float(y @ np.linalg.solve(S, y)) > GATE_CHI2[len(y)]
        if outlier and not restart:
            return True, False, self.v, P
        if outlier:
            P = self.prior_var * np.eye(3)  # the estimate itself is wrong: restart
            S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        N = self._unobserved(P, H, R_angle)  # with the normal's error: what it cannot tell
        K = K - N @ (N.T @ K)  # no state change along them (module docstring: leaks)
        IKH = np.eye(3) - K @ H
        return outlier, True, self.v + K @ y, IKH @ P @ IKH.T + K @ R @ K.T  # Joseph form

    def _unobserved(self, P: FloatArray, H: FloatArray, R: FloatArray) -> FloatArray:
        """(3, m) orthonormal directions left at the prior (covariance P) by a
        measurement (H, R)."""
        lam, vec = np.linalg.eigh(P)
        U = vec[:, lam >= NEAR_PRIOR * self.prior_var]
        if not U.shape[1]:
            return U
        A = H @ U
        mu, w = np.linalg.eigh(A.T @ np.linalg.solve(R, A))  # its information within U
        return U @ w[:, mu * self.prior_var < 1.0]
