"""The controller a user calls from their own loop: one decision per sonar ping.

``Evader.step`` reads like Sections 4–6 of the paper: perceive the objectPoints and
their motion (Sec. 4), then let the decision method choose a command that meets
Lemma 1 within the vehicle limits (Secs. 5–6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from evade3d.baselines import BASELINES
from evade3d.config import ControllerConfig, SonarConfig, VehicleConfig
from evade3d.control import paper
from evade3d.control.compiled import CompiledChecker
from evade3d.control.cost_search import CostSearch
from evade3d.control.fast import FastChecker
from evade3d.control.limits import VehicleLimits, speed_window, turn_limit
from evade3d.control.safety import LemmaChecker
from evade3d.control.situation import Decision, Situation
from evade3d.control.thinning import MAX_POINTS, Thinning, thin_cloud
from evade3d.errors import InputError
from evade3d.geometry import FloatArray, heading, yaw_pitch
from evade3d.perception.base import Perceived, Perception
from evade3d.perception.paper import PaperPerception
from evade3d.perception.tracked import LOW_CONFIDENCE_WIDENING, TrackedPerception

BRANCHES = ("goal", "max-turn", "algorithm-1", "algorithm-2", "fallback")
METHODS = {"paper": paper.decide, "evade3d": CostSearch, **BASELINES}
CHECKERS: dict[str, type[LemmaChecker]] = {
    "reference": LemmaChecker,
    "fast": FastChecker,
    "compiled": CompiledChecker,
}
PERCEPTIONS = {"paper": PaperPerception, "tracked": TrackedPerception}


@dataclass(frozen=True, eq=False)
class DecisionRecord:
    """Why the controller chose its command at one step."""

    time: float
    branch: str  # goal / max-turn / algorithm-1 / algorithm-2 / fallback (or a method's own)
    safe: bool  # the command meets the non-collision requirement for every point
    command: FloatArray  # (3,) m/s
    collision_count: int  # col() of the command (capped at maxColNum + 1)
    candidates_checked: int
    obstacle_velocity: FloatArray  # (3,) m/s, the summary v_O of perception
    motion_status: str
    points_used: int
    points_dropped: int  # non-finite rows removed from the input
    speed_window: tuple[float, float]
    state_outside_limits: bool  # the current speed is outside [s_min, s_max]
    ping_missing: bool = False  # no ping this step (points=None): perception aged its last data
    data_age: float = 0.0  # s, age of the newest points used (0 for a fresh ping)
    notes: tuple[str, ...] = ()
    details: dict[str, Any] = field(default_factory=dict)


def _vector(name: str, value: ArrayLike) -> FloatArray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be 3 finite numbers, got {value!r}") from exc
    if v.shape != (3,):
        raise InputError(f"{name} must have shape (3,), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be finite, got {v.tolist()}")
    return v


def _unsure(
    seen: Perceived, safety_radius: float, position: FloatArray, psi: float, theta: float
) -> np.ndarray:
    """(n,) bool: the points of unknown velocity (perception widened them by more than
    ``LOW_CONFIDENCE_WIDENING``) of this ping, and the remembered ones (after the ping's,
    as ``TrackedPerception`` gives them) still ahead of the vehicle: what it has passed,
    it need not look at again."""
    unsure = seen.radii > safety_radius + LOW_CONFIDENCE_WIDENING
    first = len(unsure) - int(seen.details.get("remembered_points", 0))
    unsure[first:] &= (seen.points[first:] - position) @ heading(psi, theta) > 0.0
    return unsure


def _unfitted(seen: Perceived) -> np.ndarray | None:
    """(n,) bool: the points of this ping whose track has no velocity estimate yet (the
    remembered ones after them: False); None where perception does not say."""
    updates = seen.details.get("track_updates")
    first = len(seen.points) - int(seen.details.get("remembered_points", 0))
    if updates is None or len(updates) != first:
        return None
    return np.concatenate([np.asarray(updates) == 0, np.zeros(len(seen.points) - first, bool)])


def clean_points(points: ArrayLike) -> tuple[FloatArray, int]:
    """(n, 3) float64 points with non-finite rows dropped, and how many were dropped."""
    p = np.asarray(points)
    if p.size == 0 and (p.ndim == 1 or (p.ndim == 2 and p.shape[1] in (0, 3))):
        return np.empty((0, 3)), 0
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points must have shape (n, 3), got {p.shape}")
    if not np.issubdtype(p.dtype, np.floating):
        raise InputError(f"points must be a floating-point array, got dtype {p.dtype}")
    p = p.astype(np.float64, copy=False)
    if np.isfinite(p.sum()):  # one reduction: every entry finite (an overflow rechecks)
        return p, 0
    finite = np.all(np.isfinite(p), axis=1)
    dropped = int(len(p) - finite.sum())
    return (p[finite] if dropped else p), dropped


def axis_gap(fov: float, rays: int) -> float:
    """Angle [rad] from the sonar's axis to its nearest beam on one axis: half the beam
    spacing for an even count of rays (no beam on the axis), 0 for an odd count."""
    return 0.5 * fov / rays if rays % 2 == 0 else 0.0


class Evader:
    """The reactive collision-evasion controller.

    Parameters
    ----------
    vehicle : limits and radii (``min_speed``, ``max_speed``, ``max_accel``,
        ``max_turn_rate``, ``safety_radius``); its position and velocity are not used.
    controller : method, perception, k_p, N, maxColNum and the ICP parameters.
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
        self.perception: Perception = PERCEPTIONS[self.config.perception](
            self.config, self.vehicle.safety_radius
        )
        method = METHODS[self.config.method]
        self.decide = method() if isinstance(method, type) else method  # classes keep state
        self.explain = False  # True: methods may put their candidate grid in the record
        self.checker_type = CHECKERS[self.config.implementation]
        self._last_time: float | None = None
        self._last_heading: tuple[float, float] | None = None
        self._voxel_hint: float | None = None  # m, the last thinned ping's voxel side
        self.field_of_view: tuple[float, float] | None = None  # rad, set by use_sonar
        self.axis_gap = (0.0, 0.0)  # rad (yaw, pitch), set by use_sonar (Situation.axis_gap)
        self.view_range: float | None = None  # m, set by use_sonar

    def use_sonar(self, sonar: SonarConfig) -> None:
        """Model this sonar: a perception that models it is handed it (beam spacing, field
        of view; it forgets its tracks), and the decision knows the field of view (with
        nothing seen it turns toward the goal no faster than the sonar can look there),
        the gap at its axis and its range (``CostSearch._scan_offset``)."""
        self.field_of_view = (sonar.horizontal_fov, sonar.vertical_fov)
        self.view_range = sonar.range
        gap = (
            axis_gap(sonar.horizontal_fov, sonar.horizontal_rays),
            axis_gap(sonar.vertical_fov, sonar.vertical_rays),
        )
        off_axis = math.acos(math.cos(gap[0]) * math.cos(gap[1]))  # to the nearest beam
        hides = sonar.range * math.sin(off_axis) > self.vehicle.safety_radius
        self.axis_gap = gap if hides else (0.0, 0.0)  # a sphere of radius r unseen ahead
        use = getattr(self.perception, "use_sonar", None)
        if use is not None:
            use(sonar)

    def warm_up(self) -> None:
        """Compile, or load from numba's cache, every kernel a step of this configuration
        can need, on a throwaway copy (this one is left as it is). Call it before the
        first ping: otherwise the first step after an install compiles them (measured
        here: 12 s, and 0.5 s loading the cache later), and the first cloud of more than
        ``thinning.MAX_POINTS`` points or of more than 256 compiles its own."""
        probe = Evader(self.vehicle, self.config, self.dt, self.designated_depth)
        probe.field_of_view = (0.5 * np.pi, 0.5 * np.pi)  # narrow: new tracks are watched
        speed = 0.5 * (self.limits.min_speed + self.limits.max_speed)
        q, v, goal = np.zeros(3), np.array([speed, 0.0, 0.0]), np.array([1e3, 0.0, 0.0])
        for k, n in enumerate((64, 1_024, MAX_POINTS + 1)):
            side = int(np.ceil(np.sqrt(n)))  # a wall ahead: the search runs past Eq. (20)
            y, z = np.meshgrid(np.linspace(-30.0, 30.0, side), np.linspace(-30.0, 30.0, side))
            wall = np.column_stack([np.full(y.size, 40.0), y.ravel(), z.ravel()])[:n]
            probe.step(k * self.dt, q, v, wall, goal)
        around = 0.5 * self.vehicle.safety_radius * np.vstack([np.eye(3), -np.eye(3)])
        probe.step(3 * self.dt, q, v, around, goal)  # boxed in: no candidate safe, fallback

    def reset(self) -> None:
        self.perception.reset()
        if hasattr(self.decide, "reset"):
            self.decide.reset()
        self._last_time = None
        self._last_heading = None
        self._voxel_hint = None

    def step(
        self,
        time: float,
        position: ArrayLike,
        velocity: ArrayLike,
        points: ArrayLike | None,
        goal: ArrayLike,
    ) -> tuple[FloatArray, DecisionRecord]:
        """Decide the velocity command for the next sample.

        time : s, strictly increasing between calls. position, velocity, goal : (3,)
        inertial frame (NED). points : (n, 3) objectPoints in the inertial frame; an
        empty array is a ping that saw nothing, ``None`` means no ping this sample
        (dropout): perception ages its last data to ``time`` (``coast``) and the record
        says so (``ping_missing``, ``data_age``).
        Returns the command (3,) m/s and the decision record.
        """
        t = self._check_time(time)
        q = _vector("position", position)
        v = _vector("velocity", velocity)
        g = _vector("goal", goal)
        missing = points is None
        if missing:
            dropped, thinned = 0, Thinning()
        else:
            pts, dropped = clean_points(points)
            pts, thinned = thin_cloud(pts, voxel_hint=self._voxel_hint)  # huge clouds
            if "thinned" in thinned.details:  # conservative voxel downsampling
                self._voxel_hint = thinned.details["thinned"]["voxel_m"]
        self._last_time = t

        psi, theta, notes = self._heading(v, q, g)
        if missing:  # Section 4 without a measurement: the last data aged, never as fresh
            seen = self.perception.coast(t, q, psi, theta)
            notes += (
                f"ping missing: last data aged {seen.details['data_age']:.3g} s "
                "by the estimated velocities",
            )
        else:
            seen = self.perception.update(t, q, psi, theta, pts)  # Section 4
        window = speed_window(float(np.linalg.norm(v)), self.limits, self.dt)  # Eq. (17)
        checker = self.checker_type(
            q,
            seen.points,
            seen.velocities,
            seen.radii + thinned.inflation,
            self.horizon,
            self.config.max_collision_count,
        )
        situation = Situation(
            time=t,
            position=q,
            velocity=v,
            goal=g,
            points=seen.points,
            point_velocities=seen.velocities,
            point_radii=checker.radii,
            psi=psi,
            theta=theta,
            window=window,
            turn_limit=self.turn_limit,
            horizon=self.horizon,
            depth_preference=self._depth_preference(q),
            limits=self.limits,
            config=self.config,
            dt=self.dt,
            checker=checker,
            safety_radius=self.vehicle.safety_radius,
            designated_depth=self.designated_depth,
            explain=self.explain,
            field_of_view=self.field_of_view,
            axis_gap=self.axis_gap,
            view_range=self.view_range,
            data_age=float(seen.details.get("data_age", 0.0)) if missing else 0.0,
            point_unsure=None
            if missing or self.field_of_view is None  # only the watch term asks
            else _unsure(seen, self.vehicle.safety_radius, q, psi, theta),
            point_unfitted=None if missing else _unfitted(seen),
        )
        decision: Decision = self.decide(situation)  # Sections 5-6
        cmd = np.array(decision.command, dtype=float)
        if window.recovering:
            notes += ("speed outside [min_speed, max_speed]: moving back at max_accel",)
        record = DecisionRecord(
            time=t,
            branch=decision.branch,
            safe=decision.collision_count == 0,
            command=cmd,
            collision_count=decision.collision_count,
            candidates_checked=decision.candidates_checked,
            obstacle_velocity=seen.velocity,
            motion_status=seen.status,
            points_used=len(seen.points),
            points_dropped=dropped,
            speed_window=(window.low, window.high),
            state_outside_limits=window.recovering,
            ping_missing=missing,
            data_age=float(seen.details.get("data_age", 0.0)) if missing else 0.0,
            notes=notes,
            details={**seen.details, **decision.details, **thinned.details},
        )
        if np.linalg.norm(cmd) > 0:
            self._last_heading = yaw_pitch(cmd)
        return cmd, record

    def _check_time(self, time: float) -> float:
        try:
            t = float(time)
        except (TypeError, ValueError) as exc:
            raise InputError(f"time must be a number, got {time!r}") from exc
        if not np.isfinite(t):
            raise InputError(f"time must be finite, got {time!r}")
        if self._last_time is not None and t <= self._last_time:
            raise InputError(f"time must increase: got {t} after {self._last_time}")
        return t

    def _depth_preference(self, q: FloatArray) -> int:
        if self.designated_depth is None or self.designated_depth == q[2]:
            return 0
        return 1 if self.designated_depth > q[2] else -1  # z is depth, positive down

    def _heading(
        self, v: FloatArray, q: FloatArray, g: FloatArray
    ) -> tuple[float, float, tuple[str, ...]]:
        """(ψ, θ) of the current velocity (Eqs. 14–16); at zero speed, the last heading
        or else the direction of the goal."""
        if np.linalg.norm(v) > 0.0:
            return (*yaw_pitch(v), ())
        if self._last_heading is not None:
            return (*self._last_heading, ("zero velocity: last heading used",))
        if np.linalg.norm(g - q) > 0.0:
            return (*yaw_pitch(g - q), ("zero velocity: heading toward the goal",))
        return 0.0, 0.0, ("zero velocity: heading north",)
