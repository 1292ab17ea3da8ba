"""Goal seeking, Section 6, Eqs. (18)–(26)."""

from __future__ import annotations

from typing import Literal

import numpy as np

from evade3d.geometry import FloatArray, angle_between, vector_norm


def goal_command(
    position: FloatArray,
    velocity: FloatArray,
    goal: FloatArray,
    desired_speed: float,
    turn_limit: float,
) -> tuple[FloatArray, Literal["goal", "max-turn"]]:
    """The goal-seeking command and which equation made it.

    desired_speed : v_d of Eq. (18), min(‖v‖ + a_max·dt, s_max) (the top of the window).
    Returns v_g of Eq. (20) when A(v, G_q) < α·dt (Eq. 19), else the maximum turn toward
    the goal v_d = v_d,t + v_d,n of Eqs. (22)–(26).
    """
    g_q = goal - position
    dist = vector_norm(g_q)
    speed = vector_norm(velocity)
    if dist == 0.0:
        direction = velocity / speed if speed > 0.0 else np.array([1.0, 0.0, 0.0])
        return desired_speed * direction, "goal"
    if speed == 0.0 or angle_between(velocity, g_q) < turn_limit:  # Eq. (19)
        return desired_speed * g_q / dist, "goal"  # Eq. (20)
    h = velocity / speed
    tangential = desired_speed * np.cos(turn_limit) * h  # Eq. (24)
    normal = g_q - np.dot(g_q, h) * h  # G_q − G_q,pro, Eq. (26)
    norm = vector_norm(normal)
    if norm <= 1e-12 * dist:
        # Goal straight behind: any normal is as good; turn right in the horizontal plane.
        normal = np.array([-h[1], h[0], 0.0])
        norm = vector_norm(normal)
        if norm == 0.0:
            normal, norm = np.array([0.0, 1.0, 0.0]), 1.0
    return tangential + desired_speed * np.sin(turn_limit) * normal / norm, "max-turn"  # (22)
