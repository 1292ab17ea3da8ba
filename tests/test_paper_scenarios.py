"""The paper's three scenarios over 20 seeds, with the faithful (``paper``) method.

The method as written does not reach the goal on every seed. Each failure is listed
with its cause, and the test checks the cause, not only the outcome: the paper's
whole-cloud ICP (Sec. 4) gives the obstacles a velocity far from the truth just
before the collision, so Lemma 1 is applied with a wrong v_O.
"""

import numpy as np
import pytest

from evade3d.sim import simulate

SEEDS = range(20)
TRUE_VELOCITY = {1: (0.0, 0.0, 0.0), 2: (-3.0, -3.0, 0.0), 3: (0.0, -3.0, 0.0)}
STATIC_SCENE_SPURIOUS_VELOCITY = (
    "whole-cloud ICP between re-sampled pings of static walls gives a spurious v_O"
)
MOVING_CYLINDER_UNSEEN = (
    "the 10 x 10 sonar returns <= Th_ICP points of the cylinder until it is close; then "
    "whole-cloud ICP about the world origin is rejected as faster than max_obstacle_speed "
    "(v_O stays 0, Eq. 10) or errs along the vertical, unobservable on a vertical cylinder"
)
EXPECTED_FAILURES = {
    1: {9: STATIC_SCENE_SPURIOUS_VELOCITY},
    2: {},
    3: {s: MOVING_CYLINDER_UNSEEN for s in SEEDS if s != 7},
}


def faithful(sc):
    """The scenario with the paper's method and perception (the defaults are "evade3d" and
    "tracked")."""
    return sc.model_copy(
        update={
            "controller": sc.controller.model_copy(
                update={"perception": "paper", "method": "paper"}
            )
        }
    )


@pytest.fixture(scope="module")
def episodes(paper_scenarios):
    return {
        (n, s): simulate(faithful(paper_scenarios[n]), seed=s) for n in (1, 2, 3) for s in SEEDS
    }


@pytest.mark.parametrize("n", [1, 2, 3])
def test_outcomes_over_20_seeds(episodes, n):
    failed = {s for s in SEEDS if not episodes[n, s].reached_goal}
    assert failed == set(EXPECTED_FAILURES[n])
    for s in SEEDS:
        ep = episodes[n, s]
        assert ep.summary()["limit_violations"] == 0
        assert ep.reached_goal != ep.collided  # no timeouts in the paper scenarios


@pytest.mark.parametrize("n", [1, 3])
def test_each_failure_has_its_stated_cause(episodes, n):
    for s, cause in EXPECTED_FAILURES[n].items():
        ep = episodes[n, s]
        err = np.linalg.norm(ep.obstacle_velocity[-10:] - TRUE_VELOCITY[n], axis=1)
        assert err.max() > 2.0, (s, cause)
    if n == 3:  # on most seeds no estimate at all gets through Eq. (10)
        never = [s for s in EXPECTED_FAILURES[3] if not episodes[3, s].obstacle_velocity.any()]
        assert len(never) >= 15


def test_the_goal_is_reached_where_the_estimate_is_not_misleading(episodes):
    # scenario 2's cylinder moves away from the path: every seed reaches the goal
    assert all(episodes[2, s].reached_goal for s in SEEDS)
    assert all(episodes[1, s].min_clearance > 5.0 for s in SEEDS if s != 9)
