"""``method = "apf"``: a 3D artificial potential field (Khatib 1986) on the sonar points.

Force at the vehicle position q (inertial frame):

- attraction to the goal G, a conic well of unit strength: F_a = (G − q)/‖G − q‖;
- repulsion from every sensed point p within the influence distance ρ0 (Khatib's
  FIRAS function): F_r = η·(1/ρ − 1/ρ0)/ρ² · (q − p)/ρ, ρ = ‖q − p‖.

The command heads along F_a + ΣF_r, turned from the current heading by at most α·dt,
at a speed that falls from s_max at ρ0 to s_min at the near-collision radius r, clipped
to the speed window of Eq. (17). Like the classic method it uses obstacle positions
only, not their velocities, and it has the classic failure modes the paper names: local
minima where repulsion balances attraction (a wall facing the goal, the two sides of a
narrow gap) and oscillation in narrow passages.

Constants, not tuned on the evaluation: ρ0 = 4r (the radius inside which a vehicle at
s_max has under 4 s to react), and η such that one point at 2r repels as strongly as
the goal attracts, η = (2r)² / (1/(2r) − 1/ρ0). A cloud of many points repels with
their sum (a wall pushes harder than a post).
"""

from __future__ import annotations

import numpy as np

from evade3d.baselines.common import lemma_count, steer
from evade3d.control.situation import Decision, Situation

INFLUENCE_RADII = 4.0  # ρ0 in units of r
BALANCE_RADII = 2.0  # distance (in r) at which one point's repulsion equals the attraction


def potential_force(
    position: np.ndarray,
    goal: np.ndarray,
    points: np.ndarray,
    radius: float,
) -> tuple[np.ndarray, float]:
    """(3,) total force and the distance to the nearest point (inf when none).

    position, goal : (3,); points : (n, 3); radius : r, m.
    """
    to_goal = goal - position
    dist_goal = float(np.linalg.norm(to_goal))
    force = to_goal / dist_goal if dist_goal > 0.0 else np.zeros(3)
    if len(points) == 0:
        return force, float("inf")
    rho0 = INFLUENCE_RADII * radius
    rho_b = BALANCE_RADII * radius
    eta = rho_b**2 / (1.0 / rho_b - 1.0 / rho0)
    away = position - points
    rho = np.linalg.norm(away, axis=1)
    near = (rho < rho0) & (rho > 0.0)
    if np.any(near):
        rn = rho[near]
        mag = eta * (1.0 / rn - 1.0 / rho0) / rn**2
        force = force + (mag[:, None] * away[near] / rn[:, None]).sum(axis=0)
    return force, float(rho.min())


def decide(s: Situation) -> Decision:
    # r: the largest per-point radius (perception may widen it); unused without points
    r = float(s.point_radii.max()) if len(s.point_radii) else 1.0
    force, nearest = potential_force(s.position, s.goal, s.points, r)
    rho0 = INFLUENCE_RADII * r
    lim = s.limits
    closeness = float(np.clip((nearest - r) / (rho0 - r), 0.0, 1.0))
    speed = lim.min_speed + (lim.max_speed - lim.min_speed) * closeness
    if np.linalg.norm(force) == 0.0:  # at the goal or at an exact balance: keep heading
        force = s.goal - s.position if np.linalg.norm(s.goal - s.position) else s.velocity
    cmd = steer(s, force, speed)
    return Decision(
        cmd,
        "apf",
        lemma_count(s, cmd),
        1,
        {"apf_force": force, "apf_nearest": nearest},
    )
