"""Velocity of the objectPoints by ICP, as written in Kim 2022, Section 4.

One velocity for the whole ping. S(k) is the current cloud, S(k − k_d) the cloud
k_d updates earlier, both in the inertial frame. If both have more than Th_ICP
points, ``robust_icp(source=S(k), target=S(k − k_d))`` maps the current cloud
onto the earlier one, so an obstacle translating at v_O gives t ≈ −v_O·Δt and

    v_O = −t / Δt,   Δt = time(k) − time(k − k_d)   (k_d·dt at a uniform rate).

The paper's "t indicates the velocity" leaves out this sign and scale. An
estimate faster than the known maximum obstacle speed is discarded and the
previous one kept, Eq. (10); so it is when there are too few points or no
history yet. The velocity before any estimate is zero.

Limits, kept as in the paper: a ping mixing static and moving obstacles gets one
velocity, and t holds the rotation about the inertial origin, so a small rotation
error of a cloud far from the origin shows up as a velocity error.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike

from evade3d.config import ControllerConfig
from evade3d.errors import InputError
from evade3d.perception._validate import FloatArray, as_int, as_points, as_real
from evade3d.perception.base import Perceived
from evade3d.perception.icp import IcpResult, robust_icp


class MotionStatus(StrEnum):
    """How a :class:`MotionEstimate` was obtained."""

    ESTIMATED = "estimated"  # new ICP estimate accepted
    NO_HISTORY = "no-history"  # fewer than k_d earlier clouds; previous kept
    TOO_FEW_POINTS = "too-few-points"  # S(k) or S(k − k_d) has ≤ Th_ICP points; previous kept
    REJECTED_TOO_FAST = "rejected-too-fast"  # ‖v_O‖ > max speed, Eq. (10); previous kept


@dataclass(frozen=True, eq=False)
class MotionEstimate:
    """Velocity of the objectPoints after one update.

    Attributes
    ----------
    velocity : (3,) float
        v_O in the inertial frame (m/s): the new estimate if ``status`` is
        ``"estimated"``, otherwise the previous one (zero before any estimate).
    status : MotionStatus
        Why this velocity was returned (compares equal to its string value).
    icp : IcpResult or None
        The registration of S(k) onto S(k − k_d) if ICP ran (also when rejected).
    """

    velocity: FloatArray
    status: MotionStatus
    icp: IcpResult | None = None


class PaperVelocityEstimator:
    """Section 4 estimator: ICP between the current cloud and the one k_d updates earlier.

    Parameters
    ----------
    min_points : int
        Th_ICP; ICP runs only if both clouds have more than this many points (>= 2).
    lag_steps : int
        k_d >= 1, the lag in updates between the registered clouds.
    max_speed : float
        Known maximum obstacle speed (m/s); faster estimates are discarded, Eq. (10).
    max_iterations, tolerance
        Passed to :func:`~evade3d.perception.icp.robust_icp`.
    """

    def __init__(
        self,
        min_points: int = 10,
        lag_steps: int = 2,
        max_speed: float = 6.0,
        max_iterations: int = 30,
        tolerance: float = 1e-4,
    ) -> None:
        self.min_points = as_int("min_points", min_points, 2)
        self.lag_steps = as_int("lag_steps", lag_steps, 1)
        self.max_speed = as_real("max_speed", max_speed, positive=True)
        self.max_iterations = as_int("max_iterations", max_iterations, 1)
        self.tolerance = as_real("tolerance", tolerance, positive=True)
        self._history: deque[tuple[float, FloatArray]] = deque(maxlen=self.lag_steps)
        self._velocity = _frozen(np.zeros(3))

    @classmethod
    def from_config(cls, config: ControllerConfig) -> PaperVelocityEstimator:
        """Estimator with Th_ICP, k_d, ICP limits and maximum speed from ``config``."""
        return cls(
            min_points=config.icp_min_points,
            lag_steps=config.icp_lag_steps,
            max_speed=config.max_obstacle_speed,
            max_iterations=config.icp_max_iterations,
            tolerance=config.icp_tolerance,
        )

    @property
    def velocity(self) -> FloatArray:
        """(3,) float current estimate v_O (m/s)."""
        return self._velocity

    def reset(self) -> None:
        """Forget the history and the estimate (velocity back to zero)."""
        self._history.clear()
        self._velocity = _frozen(np.zeros(3))

    def update(self, time: float, points: ArrayLike) -> MotionEstimate:
        """Add the cloud S(k) measured at ``time`` and estimate v_O.

        Parameters
        ----------
        time : float
            Measurement time (s), strictly greater than that of the previous update.
        points : (n, 3) float
            objectPoints in the inertial frame; n may be 0.

        Returns
        -------
        MotionEstimate

        Raises
        ------
        InputError
            If ``time`` is not finite or does not increase, or ``points`` is not (n, 3) finite.
        """
        time = as_real("time", time)
        if self._history and time <= self._history[-1][0]:
            raise InputError(
                f"time must increase strictly: got {time} after {self._history[-1][0]}"
            )
        cloud = as_points("points", points).copy()
        cloud.setflags(write=False)
        estimate = self._estimate(time, cloud)
        self._history.append((time, cloud))  # the oldest entry is now S(k + 1 − k_d)
        self._velocity = estimate.velocity
        return estimate

    def _estimate(self, time: float, cloud: FloatArray) -> MotionEstimate:
        keep = self._velocity
        if len(self._history) < self.lag_steps:
            return MotionEstimate(keep, MotionStatus.NO_HISTORY)
        lag_time, lag_cloud = self._history[0]  # S(k − k_d)
        if len(cloud) <= self.min_points or len(lag_cloud) <= self.min_points:
            return MotionEstimate(keep, MotionStatus.TOO_FEW_POINTS)
        icp = robust_icp(
            cloud, lag_cloud, max_iterations=self.max_iterations, tolerance=self.tolerance
        )  # Eqs. (7)–(9)
        velocity = _frozen(-icp.translation / (time - lag_time))
        if np.linalg.norm(velocity) > self.max_speed:  # Eq. (10)
            return MotionEstimate(keep, MotionStatus.REJECTED_TOO_FAST, icp)
        return MotionEstimate(velocity, MotionStatus.ESTIMATED, icp)


def _frozen(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


class PaperPerception:
    """``perception = "paper"``: every point moves at the one whole-cloud v_O, radius r."""

    def __init__(self, config: ControllerConfig, safety_radius: float) -> None:
        self.estimator = PaperVelocityEstimator.from_config(config)
        self.safety_radius = float(safety_radius)
        self._last: tuple[float, FloatArray] | None = None  # (time, cloud) of the last ping

    def reset(self) -> None:
        self.estimator.reset()
        self._last = None

    def update(
        self, time: float, position: FloatArray, psi: float, theta: float, points: FloatArray
    ) -> Perceived:
        est = self.estimator.update(time, points)
        self._last = (float(time), points)
        n = len(points)
        return Perceived(
            points=points,
            velocities=np.broadcast_to(est.velocity, (n, 3)),
            radii=np.full(n, self.safety_radius),
            velocity=est.velocity,
            status=str(est.status),
        )

    def coast(self, time: float, position: FloatArray, psi: float, theta: float) -> Perceived:
        """No ping at ``time``: the last cloud moved on by v_O·Δt (Δt its age); the ICP
        estimator is not updated (a missing ping is not an empty one)."""
        v = self.estimator.velocity
        if self._last is None:
            points, age = np.empty((0, 3)), 0.0
        else:
            seen, points = self._last
            age = float(time) - seen
            points = points + v * age
        n = len(points)
        return Perceived(
            points=points,
            velocities=np.broadcast_to(v, (n, 3)),
            radii=np.full(n, self.safety_radius),
            velocity=v,
            status="coasted",
            details={"data_age": age},
        )
