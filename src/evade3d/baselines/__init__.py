"""Baseline decision methods in the same harness as the paper's (``[controller] method``).

Each is a function ``decide(Situation) -> Decision`` like ``control/paper.py``: it sees the
same sonar points, the same perceived point velocities and the same vehicle limits, and
every command it returns satisfies ``control.limits.limit_violations(v, cmd) == ()``.

- ``none``: goal seeking only (Eqs. 18–26), no avoidance — the floor of the comparison.
- ``apf``: 3D artificial potential field (Khatib 1986), obstacle positions only.
- ``vo``: classic velocity obstacle (Fiorini & Shiller 1998), infinite horizon.
- ``dwa``: 3D dynamic window (Fox, Burgard & Thrun 1997), short horizon, weighted score.

A decision's ``collision_count`` is always col() of the command by the paper's Lemma 1
test (``Situation.checker``), so ``DecisionRecord.safe`` means the same for every method.
"""

from __future__ import annotations

from evade3d.baselines import apf, dwa, none, vo

BASELINES = {"none": none.decide, "apf": apf.decide, "vo": vo.decide, "dwa": dwa.decide}

__all__ = ["BASELINES"]
