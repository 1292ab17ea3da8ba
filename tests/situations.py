"""One builder of a decision method's input, for the tests that call methods directly."""

from __future__ import annotations

import numpy as np

from evade3d.config import ControllerConfig
from evade3d.control.limits import VehicleLimits, speed_window, turn_limit
from evade3d.control.safety import LemmaChecker
from evade3d.control.situation import Situation
from evade3d.geometry import yaw_pitch


def make_situation(
    q,
    v,
    goal,
    pts,
    vel,
    radii,
    limits: VehicleLimits,
    config: ControllerConfig,
    checker_type: type[LemmaChecker] = LemmaChecker,
    *,
    safety_radius: float,
    horizon: float | None = None,
    dt: float = 1.0,
    depth_preference: int = 0,
) -> Situation:
    """The Situation of a vehicle at q moving at v, with the checker built on the same
    points; horizon defaults to the config's k_p·dt."""
    horizon = config.horizon_steps * dt if horizon is None else horizon
    psi, theta = yaw_pitch(v)
    return Situation(
        time=0.0,
        position=q,
        velocity=v,
        goal=goal,
        points=pts,
        point_velocities=vel,
        point_radii=radii,
        psi=psi,
        theta=theta,
        window=speed_window(float(np.linalg.norm(v)), limits, dt),
        turn_limit=turn_limit(limits, dt),
        horizon=horizon,
        depth_preference=depth_preference,
        limits=limits,
        config=config,
        dt=dt,
        checker=checker_type(q, pts, vel, radii, horizon, config.max_collision_count),
        safety_radius=safety_radius,
    )
