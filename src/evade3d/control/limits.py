"""Vehicle limits, Eqs. (5), (6) and the speed window of Eq. (17)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from evade3d.config import VehicleConfig
from evade3d.geometry import angle_between

TOLERANCE = 1e-9  # relative slack on every limit test (float rounding only)


@dataclass(frozen=True)
class VehicleLimits:
    """s_min, s_max (m/s), a_max (m/s², speed rate) and α (rad/s, combined turn rate)."""

    min_speed: float
    max_speed: float
    max_accel: float
    max_turn_rate: float

    @classmethod
    def from_config(cls, cfg: VehicleConfig) -> VehicleLimits:
        return cls(cfg.min_speed, cfg.max_speed, cfg.max_accel, cfg.max_turn_rate)


@dataclass(frozen=True)
class SpeedWindow:
    """Allowed speeds for the next command. ``recovering`` is True when the current
    speed is outside [s_min, s_max]: the window is then the single speed one step
    of a_max·dt back toward the limits."""

    low: float
    high: float
    recovering: bool

    @property
    def width(self) -> float:
        return self.high - self.low


def speed_window(speed: float, limits: VehicleLimits, dt: float) -> SpeedWindow:
    """Eq. (17): [max(‖v‖ − a·dt, s_min), min(‖v‖ + a·dt, s_max)]."""
    step = limits.max_accel * dt
    low = max(speed - step, limits.min_speed)
    high = min(speed + step, limits.max_speed)
    if low <= high:
        return SpeedWindow(low, high, recovering=False)
    target = speed - step if speed > limits.max_speed else speed + step
    return SpeedWindow(target, target, recovering=True)


def turn_limit(limits: VehicleLimits, dt: float) -> float:
    """α·dt, the largest angle between consecutive commands (Eq. 6)."""
    return limits.max_turn_rate * dt


def limit_violations(
    previous: ArrayLike, command: ArrayLike, limits: VehicleLimits, dt: float
) -> tuple[str, ...]:
    """Names of the limits ``command`` breaks after ``previous``: ``speed`` (outside the
    window of Eq. 17), ``speed_rate`` (Eq. 5), ``turn`` (Eq. 6), ``non_finite``."""
    prev = np.asarray(previous, dtype=float)
    cmd = np.asarray(command, dtype=float)
    if not np.all(np.isfinite(cmd)):
        return ("non_finite",)
    s_prev, s_cmd = float(np.linalg.norm(prev)), float(np.linalg.norm(cmd))
    window = speed_window(s_prev, limits, dt)
    slack = TOLERANCE * max(1.0, limits.max_speed)
    out = []
    if not window.low - slack <= s_cmd <= window.high + slack:
        out.append("speed")
    if abs(s_cmd - s_prev) > limits.max_accel * dt + slack:
        out.append("speed_rate")
    if angle_between(prev, cmd) > turn_limit(limits, dt) + TOLERANCE:
        out.append("turn")
    return tuple(out)
