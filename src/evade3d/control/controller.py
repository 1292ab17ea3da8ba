"""The controller a user calls from their own loop: one decision per sonar ping.

``Evader.step`` reads like Sections 4–6 of the paper: estimate the motion of the
objectPoints, check the goal command against Lemma 1, search Algorithm 1 then
Algorithm 2, fall back to the fewest collisions (Algorithm 3).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from evade3d.config import ControllerConfig, VehicleConfig
from evade3d.control.goal import goal_command
from evade3d.control.limits import SpeedWindow, VehicleLimits, speed_window, turn_limit
from evade3d.control.safety import collision_counts
from evade3d.control.search import (
    CandidateSet,
    algorithm1_candidates,
    algorithm2_candidates,
    fewest_collisions,
    first_safe,
)
from evade3d.errors import InputError
from evade3d.geometry import FloatArray, yaw_pitch
from evade3d.perception.paper import PaperVelocityEstimator

Branch = Literal["goal", "max-turn", "algorithm-1", "algorithm-2", "fallback"]
BRANCHES: tuple[Branch, ...] = ("goal", "max-turn", "algorithm-1", "algorithm-2", "fallback")


@dataclass(frozen=True)
class DecisionRecord:
    """Why the controller chose its command at one step."""

    time: float
    branch: Branch
    safe: bool  # the command meets the non-collision requirement for every point
    command: FloatArray  # (3,) m/s
    collision_count: int  # col() of the command (capped at maxColNum + 1)
    candidates_checked: int
    obstacle_velocity: FloatArray  # (3,) m/s, v_O used for every point
    motion_status: str
    points_used: int
    points_dropped: int  # non-finite rows removed from the input
    speed_window: tuple[float, float]
    state_outside_limits: bool  # the current speed is outside [s_min, s_max]
    notes: tuple[str, ...] = field(default=())


def _vector(name: str, value: ArrayLike) -> FloatArray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,):
        raise InputError(f"{name} must have shape (3,), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be finite, got {v.tolist()}")
    return v


def clean_points(points: ArrayLike) -> tuple[FloatArray, int]:
    """(n, 3) floating points with non-finite rows dropped, and how many were dropped."""
    p = np.asarray(points)
    if p.size == 0:
        return np.empty((0, 3)), 0
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points must have shape (n, 3), got {p.shape}")
    if not np.issubdtype(p.dtype, np.floating):
        raise InputError(f"points must be a floating-point array, got dtype {p.dtype}")
    p = p.astype(np.float64, copy=False)
    finite = np.all(np.isfinite(p), axis=1)
    dropped = int(len(p) - finite.sum())
    return (p[finite] if dropped else p), dropped


class Evader:
    """The reactive collision-evasion controller of Kim 2022 (``paper`` method).

    Parameters
    ----------
    vehicle : limits and radii (``min_speed``, ``max_speed``, ``max_accel``,
        ``max_turn_rate``, ``safety_radius``); position and velocity are not used.
    controller : k_p, N, maxColNum and the ICP parameters.
    dt : sample duration in s; one ``step`` per sample.
    designated_depth : m (z, positive down) or None (Section 5.3).
    """

    def __init__(
        self,
        vehicle: VehicleConfig | None = None,
        controller: ControllerConfig | None = None,
        dt: float = 1.0,
        designated_depth: float | None = None,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0.0):
            raise InputError(f"dt must be a positive finite number, got {dt!r}")
        self.vehicle = vehicle or VehicleConfig()
        self.config = controller or ControllerConfig()
        self.dt = float(dt)
        self.designated_depth = designated_depth
        self.limits = VehicleLimits.from_config(self.vehicle)
        self.horizon = self.config.horizon_steps * self.dt  # k_p·dt
        self.turn_limit = turn_limit(self.limits, self.dt)  # α·dt
        self.motion = PaperVelocityEstimator.from_config(self.config)
        self._last_time: float | None = None
        self._last_heading: tuple[float, float] | None = None

    def reset(self) -> None:
        self.motion.reset()
        self._last_time = None
        self._last_heading = None

    def step(
        self,
        time: float,
        position: ArrayLike,
        velocity: ArrayLike,
        points: ArrayLike,
        goal: ArrayLike,
    ) -> tuple[FloatArray, DecisionRecord]:
        """Decide the velocity command for the next sample.

        time : s, strictly increasing between calls. position, velocity, goal : (3,)
        inertial frame (NED). points : (n, 3) objectPoints in the inertial frame.
        Returns the command (3,) m/s and the decision record.
        """
        t = float(time)
        if not np.isfinite(t):
            raise InputError(f"time must be finite, got {time!r}")
        if self._last_time is not None and t <= self._last_time:
            raise InputError(f"time must increase: got {t} after {self._last_time}")
        q = _vector("position", position)
        v = _vector("velocity", velocity)
        g = _vector("goal", goal)
        pts, dropped = clean_points(points)
        self._last_time = t

        motion = self.motion.update(t, pts)  # Section 4
        v_o = motion.velocity
        speed = float(np.linalg.norm(v))
        window = speed_window(speed, self.limits, self.dt)  # Eq. (17)
        psi, theta, notes = self._heading(v, q, g)

        def col(c: FloatArray) -> np.ndarray:  # Algorithm 4
            return collision_counts(
                q,
                c,
                pts,
                v_o,
                self.vehicle.safety_radius,
                self.horizon,
                self.config.max_collision_count,
            )

        def record(cmd: FloatArray, branch: Branch, count: int, checked: int) -> DecisionRecord:
            return DecisionRecord(
                time=t,
                branch=branch,
                safe=count == 0,
                command=cmd,
                collision_count=count,
                candidates_checked=checked,
                obstacle_velocity=v_o,
                motion_status=motion.status,
                points_used=len(pts),
                points_dropped=dropped,
                speed_window=(window.low, window.high),
                state_outside_limits=window.recovering,
                notes=notes,
            )

        # Section 6: the goal command, used when it meets Lemma 1.
        cmd, branch = goal_command(q, v, g, window.high, self.turn_limit)
        count = int(col(cmd[None, :])[0])
        checked = 1
        if count == 0:
            return self._done(cmd, record(cmd, branch, 0, checked))

        # Algorithm 1 (yaw only), then Algorithm 2 (pitch and yaw) with the fallback.
        for stage, cands in (
            (
                "algorithm-1",
                algorithm1_candidates(psi, theta, window, self.turn_limit, self.config.grid),
            ),
            ("algorithm-2", self._algorithm2(psi, theta, window, q)),
        ):
            counts = col(cands.velocities)
            best = first_safe(counts)
            if best is not None:
                cmd = cands.velocities[best]
                return self._done(cmd, record(cmd, stage, 0, checked + best + 1))
            checked += len(cands)
        i = fewest_collisions(counts)  # Algorithm 3, over Algorithm 2's candidates
        cmd = cands.velocities[i]
        return self._done(cmd, record(cmd, "fallback", int(counts[i]), checked))

    def _algorithm2(
        self, psi: float, theta: float, window: SpeedWindow, q: FloatArray
    ) -> CandidateSet:
        pref = 0
        if self.designated_depth is not None and self.designated_depth != q[2]:
            pref = 1 if self.designated_depth > q[2] else -1  # z is depth, positive down
        return algorithm2_candidates(psi, theta, window, self.turn_limit, self.config.grid, pref)

    def _heading(
        self, v: FloatArray, q: FloatArray, g: FloatArray
    ) -> tuple[float, float, tuple[str, ...]]:
        """(ψ, θ) of the current velocity (Eqs. 14–16); at zero speed, the last heading
        or else the direction of the goal."""
        if np.linalg.norm(v) > 0.0:
            psi, theta = yaw_pitch(v)
            self._last_heading = (psi, theta)
            return psi, theta, ()
        if self._last_heading is not None:
            return (*self._last_heading, ("zero velocity: last heading used",))
        if np.linalg.norm(g - q) > 0.0:
            return (*yaw_pitch(g - q), ("zero velocity: heading toward the goal",))
        return 0.0, 0.0, ("zero velocity: heading north",)

    def _done(self, cmd: FloatArray, rec: DecisionRecord) -> tuple[FloatArray, DecisionRecord]:
        self._last_heading = yaw_pitch(cmd) if np.linalg.norm(cmd) > 0 else self._last_heading
        return cmd.copy(), rec
