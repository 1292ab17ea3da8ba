"""What a decision method sees at one step, and what it returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evade3d.config import ControllerConfig
from evade3d.control.limits import SpeedWindow, VehicleLimits
from evade3d.control.safety import LemmaChecker
from evade3d.geometry import FloatArray


@dataclass(frozen=True)
class Situation:
    """One step's inputs to a decision method (all inertial frame, SI units).

    points : (n, 3), point_velocities : (n, 3) the assumed v_O of each point,
    point_radii : (n,) r per point. psi, theta : heading of the current velocity.
    depth_preference : +1 dive first, −1 climb first, 0 none (Sec. 5.3).
    """

    time: float
    position: FloatArray
    velocity: FloatArray
    goal: FloatArray
    points: FloatArray
    point_velocities: FloatArray
    point_radii: FloatArray
    psi: float
    theta: float
    window: SpeedWindow
    turn_limit: float  # α·dt
    horizon: float  # k_p·dt
    depth_preference: int
    limits: VehicleLimits
    config: ControllerConfig
    dt: float
    checker: LemmaChecker
    safety_radius: float  # m, r (before any widening for uncertain velocities)
    designated_depth: float | None = None  # m, Sec. 5.3
    explain: bool = False  # a method may return its whole candidate grid in details
    field_of_view: tuple[float, float] | None = None  # rad (horizontal, vertical), if known
    data_age: float = 0.0  # s: > 0 when no ping came and the points are aged data
    point_unsure: np.ndarray | None = None  # (n,) bool: velocity not known (low confidence)
    point_unfitted: np.ndarray | None = None  # (n,) bool: of this ping, its track not yet fitted
    axis_gap: tuple[float, float] = (0.0, 0.0)  # rad (yaw, pitch): from the sonar's axis to
    # its nearest beams where they straddle it (an even count of rays) so far apart that a
    # sphere of radius r on the axis can go unseen within the sonar's range, else 0
    view_range: float | None = None  # m, the sonar's range, if known (with field_of_view)


@dataclass(frozen=True)
class Decision:
    """A method's command and why. ``collision_count`` is col() of the command."""

    command: FloatArray
    branch: str
    collision_count: int
    candidates_checked: int
    details: dict[str, Any] = field(default_factory=dict)
