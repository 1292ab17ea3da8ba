"""The paper's decision rule (``method = "paper"``), Sections 5 and 6 as written.

Check the goal command (Eqs. 18–26) against Lemma 1; if unsafe, Algorithm 1 (yaw only),
then Algorithm 2 (pitch and yaw, ordered by the designated depth); if nothing is safe,
Algorithm 3's candidate with the fewest colliding points.
"""

from __future__ import annotations

from evade3d.control.goal import goal_command
from evade3d.control.search import algorithm1_candidates, algorithm2_candidates, fewest_collisions
from evade3d.control.situation import Decision, Situation


def decide(s: Situation) -> Decision:
    cmd, branch = goal_command(s.position, s.velocity, s.goal, s.window.high, s.turn_limit)
    if s.checker.first_safe(cmd[None, :]) == 0:  # Lemma 1
        return Decision(cmd, branch, 0, 1)
    checked = 1
    grid = s.config.grid
    stages = (
        (
            "algorithm-1",
            lambda: algorithm1_candidates(s.psi, s.theta, s.window, s.turn_limit, grid),
        ),
        (
            "algorithm-2",
            lambda: algorithm2_candidates(
                s.psi, s.theta, s.window, s.turn_limit, grid, s.depth_preference
            ),
        ),
    )
    for stage, build in stages:
        cands = build()
        best = s.checker.first_safe(cands.velocities)
        if best is not None:
            return Decision(cands.velocities[best], stage, 0, checked + best + 1)
        checked += len(cands)
    counts = s.checker.counts(cands.velocities)
    i = fewest_collisions(counts)  # Algorithm 3, over Algorithm 2's candidates
    return Decision(cands.velocities[i], "fallback", int(counts[i]), checked)
