"""``method = "none"``: goal seeking only, Section 6 (Eqs. 18–26), no avoidance.

The lower bound of every comparison: it flies the paper's goal command whatever the
sonar sees. Its decision record still reports col() of the command (Lemma 1), so a
reader sees when it flies into danger.
"""

from __future__ import annotations

from evade3d.baselines.common import goal_seeking, lemma_count
from evade3d.control.situation import Decision, Situation


def decide(s: Situation) -> Decision:
    cmd, branch = goal_seeking(s)
    return Decision(cmd, branch, lemma_count(s, cmd), 1)
