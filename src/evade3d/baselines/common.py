"""Helpers the baselines share: steering within the limits and the candidate set."""

from __future__ import annotations

import numpy as np

from evade3d.control.goal import goal_command
from evade3d.control.search import algorithm1_candidates, algorithm2_candidates
from evade3d.control.situation import Situation
from evade3d.geometry import FloatArray, heading

# A turn of exactly α·dt may come out a hair above it after rounding; stay just inside.
_TURN_MARGIN = 1.0 - 1e-12


def current_heading(s: Situation) -> FloatArray:
    """(3,) unit heading of the current velocity (of the controller's (ψ, θ) at zero speed)."""
    return heading(s.psi, s.theta)


def turn_toward(h: FloatArray, direction: FloatArray, max_angle: float) -> FloatArray:
    """Unit vector turned from unit ``h`` toward ``direction`` by at most ``max_angle`` rad.

    Rotation in the plane of h and direction (a great-circle step). When the direction is
    straight behind, turn right in the horizontal plane, as ``control.goal`` does.
    """
    norm = float(np.linalg.norm(direction))
    if norm == 0.0:
        return h.copy()
    d = direction / norm
    cos_a = float(np.clip(h @ d, -1.0, 1.0))
    normal = d - cos_a * h
    n_norm = float(np.linalg.norm(normal))
    angle = float(np.arctan2(n_norm, cos_a))
    limit = max_angle * _TURN_MARGIN
    if angle <= limit:
        return d
    if n_norm <= 1e-12:
        normal = np.array([-h[1], h[0], 0.0])
        n_norm = float(np.linalg.norm(normal))
        if n_norm == 0.0:
            normal, n_norm = np.array([0.0, 1.0, 0.0]), 1.0
    out = np.cos(limit) * h + np.sin(limit) * normal / n_norm
    return out / np.linalg.norm(out)


def steer(s: Situation, direction: FloatArray, speed: float) -> FloatArray:
    """The feasible command closest in spirit to (direction, speed): the heading turned
    toward ``direction`` by at most α·dt and the speed clipped to the window of Eq. (17)."""
    h = current_heading(s)
    u = turn_toward(h, np.asarray(direction, dtype=float), s.turn_limit)
    return float(np.clip(speed, s.window.low, s.window.high)) * u


def lemma_count(s: Situation, command: FloatArray) -> int:
    """col() of one command by the paper's Lemma 1 test (for the decision record)."""
    return int(s.checker.counts(np.asarray(command, dtype=float)[None, :])[0])


def goal_seeking(s: Situation) -> tuple[FloatArray, str]:
    """The goal command of Section 6 (Eqs. 18–26) and its branch, ``goal`` or ``max-turn``."""
    return goal_command(s.position, s.velocity, s.goal, s.window.high, s.turn_limit)


def feasible_candidates(s: Situation) -> FloatArray:
    """(m, 3): the goal command, then the candidates of Algorithms 1 and 2 — the same
    dynamically feasible set the paper's method chooses from."""
    grid = s.config.grid
    goal_cmd, _ = goal_seeking(s)
    a1 = algorithm1_candidates(s.psi, s.theta, s.window, s.turn_limit, grid)
    a2 = algorithm2_candidates(s.psi, s.theta, s.window, s.turn_limit, grid, s.depth_preference)
    return np.concatenate([goal_cmd[None, :], a1.velocities, a2.velocities])
