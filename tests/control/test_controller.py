import dataclasses

import numpy as np
import pytest

from evade3d import ControllerConfig, Evader, InputError, VehicleConfig
from evade3d.control.limits import VehicleLimits, limit_violations

# These tests pin the paper's method and perception (Secs. 4-6 as written); the default
# method is tested in test_cost_search.py and tests/properties/.
PAPER = ControllerConfig(method="paper", perception="paper")
GOAL = np.array([0.0, 500.0, 10.0])
Q = np.array([0.0, 50.0, 10.0])
V = np.array([0.0, 6.0, 0.0])


def test_goal_branch_in_free_water():
    cmd, rec = Evader(controller=PAPER).step(0.0, Q, V, np.empty((0, 3)), GOAL)
    assert rec.branch == "goal" and rec.safe
    np.testing.assert_allclose(cmd, [0.0, 8.0, 0.0])
    assert rec.candidates_checked == 1


def test_obstacle_ahead_turns_right_first():
    # a small cluster dead ahead: Algorithm 1 finds a yaw-only detour, to the right
    pts = np.array([[0.0, 120.0, 10.0], [1.0, 120.0, 10.0], [-1.0, 120.0, 10.0]])
    cmd, rec = Evader(controller=PAPER).step(0.0, Q, V, pts, GOAL)
    assert rec.branch == "algorithm-1" and rec.safe
    assert cmd[0] < 0  # heading east, a right turn points south (x < 0)
    assert cmd[2] == pytest.approx(0.0, abs=1e-12)  # no pitch change
    assert np.linalg.norm(cmd) == pytest.approx(4.0)  # slowest speed first


def test_wide_wall_needs_pitch_algorithm2():
    # a wall spanning every yaw-only direction but open below
    ring = []
    for ang in np.linspace(-1.3, 1.3, 80):  # points on a horizontal ring ahead, 30 m
        ring.append([30 * np.sin(-ang), 50 + 30 * np.cos(ang), 10.0])
    pts = np.array(ring)
    ev = Evader(controller=PAPER)
    cmd, rec = ev.step(0.0, Q, V, pts, GOAL)
    assert rec.branch == "algorithm-2" and rec.safe
    assert cmd[2] != pytest.approx(0.0)


def test_designated_depth_orders_the_pitch():
    ring = np.array(
        [[30 * np.sin(-a), 50 + 30 * np.cos(a), 10.0] for a in np.linspace(-1.3, 1.3, 80)]
    )
    deeper = Evader(controller=PAPER, designated_depth=100.0).step(0.0, Q, V, ring, GOAL)[0]
    shallower = Evader(controller=PAPER, designated_depth=0.0).step(0.0, Q, V, ring, GOAL)[0]
    assert deeper[2] > 0 > shallower[2]


def test_no_safe_command_falls_back_and_says_so():
    # points all around the vehicle within r: nothing is safe
    rng = np.random.default_rng(0)
    d = rng.normal(size=(200, 3))
    pts = Q + 5.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
    cmd, rec = Evader(controller=PAPER).step(0.0, Q, V, pts, GOAL)
    assert rec.branch == "fallback"
    assert not rec.safe and rec.collision_count > 0
    assert limit_violations(V, cmd, VehicleLimits.from_config(VehicleConfig()), 1.0) == ()


def test_commands_always_within_limits_on_random_problems():
    rng = np.random.default_rng(1)
    veh = VehicleConfig()
    lim = VehicleLimits.from_config(veh)
    for _ in range(40):
        ev = Evader(veh, PAPER.model_copy(update={"grid": 4}))
        speed = rng.uniform(veh.min_speed, veh.max_speed)
        d = rng.normal(size=3)
        v = speed * d / np.linalg.norm(d)
        pts = Q + rng.uniform(-80, 80, size=(rng.integers(0, 60), 3))
        cmd, rec = ev.step(0.0, Q, v, pts, Q + rng.normal(size=3) * 300)
        assert limit_violations(v, cmd, lim, 1.0) == (), rec


def test_nan_rows_dropped_and_counted():
    pts = np.array([[0.0, 120.0, 10.0], [np.nan, 1.0, 2.0], [np.inf, 0, 0]])
    _, rec = Evader(controller=PAPER).step(0.0, Q, V, pts, GOAL)
    assert rec.points_dropped == 2 and rec.points_used == 1


@pytest.mark.parametrize(
    "points",
    [np.zeros((4, 2)), np.zeros((4, 3), dtype=int), np.zeros(3), np.array([["a", "b", "c"]])],
)
def test_bad_point_clouds_raise(points):
    with pytest.raises(InputError, match="points"):
        Evader(controller=PAPER).step(0.0, Q, V, points, GOAL)


def test_time_must_increase():
    ev = Evader(controller=PAPER)
    ev.step(1.0, Q, V, np.empty((0, 3)), GOAL)
    with pytest.raises(InputError, match="time must increase"):
        ev.step(1.0, Q, V, np.empty((0, 3)), GOAL)
    with pytest.raises(InputError, match="time must increase"):
        ev.step(0.5, Q, V, np.empty((0, 3)), GOAL)


@pytest.mark.parametrize("name", ["position", "velocity", "goal"])
def test_non_finite_state_raises(name):
    args = {"position": Q, "velocity": V, "goal": GOAL}
    args[name] = np.array([np.nan, 0.0, 0.0])
    with pytest.raises(InputError, match=name):
        Evader(controller=PAPER).step(
            0.0, args["position"], args["velocity"], np.empty((0, 3)), args["goal"]
        )


def test_zero_velocity_uses_goal_direction_and_says_so():
    cmd, rec = Evader(controller=PAPER).step(0.0, Q, np.zeros(3), np.empty((0, 3)), GOAL)
    assert cmd[1] > 0
    pts = np.array([[0.0, 60.0, 10.0]])
    cmd, rec = Evader(controller=PAPER).step(0.0, Q, np.zeros(3), pts, GOAL)
    assert any("zero velocity" in n for n in rec.notes)


def test_state_above_max_speed_slows_at_max_rate_and_record_says_so():
    v = np.array([0.0, 20.0, 0.0])
    cmd, rec = Evader(controller=PAPER).step(0.0, Q, v, np.empty((0, 3)), GOAL)
    assert rec.state_outside_limits
    assert np.linalg.norm(cmd) == pytest.approx(18.0)


def test_obstacle_velocity_reported_from_icp():
    # the paper's whole-cloud ICP (Section 4) on a random blob, not a surface
    ev = Evader(controller=ControllerConfig(perception="paper"))
    rng = np.random.default_rng(2)
    blob = rng.uniform(-10, 10, size=(60, 3)) + [0.0, 150.0, 10.0]
    for k in range(4):
        _, rec = ev.step(float(k), Q, V, blob + [0.0, -1.0 * k, 0.0], GOAL)
    np.testing.assert_allclose(rec.obstacle_velocity, [0.0, -1.0, 0.0], atol=0.05)
    assert rec.motion_status == "estimated"


def test_use_sonar_tells_the_perception_and_the_decision_the_field_of_view():
    from evade3d.config import SonarConfig

    # without the scan of an unseen goal direction (scan_unseen; test_cost_search: blind
    # axis, view edge), the turn alone: held to half the narrower view
    narrow = SonarConfig(
        horizontal_fov_deg=50.0, vertical_fov_deg=40.0, horizontal_rays=11, vertical_rays=11
    )
    ev = Evader(controller=ControllerConfig(scan_unseen=False))
    ev.use_sonar(narrow)
    assert ev.perception.sonar.config == narrow  # the tracked perception models it
    assert ev.field_of_view == pytest.approx((np.radians(50.0), np.radians(40.0)))
    away = np.array([0.0, -1.2, 0.0])  # heading away from the goal, nothing seen
    cmd, rec = ev.step(0.0, Q, away, np.empty((0, 3)), GOAL)
    turned = np.arccos(cmd @ away / np.linalg.norm(cmd) / np.linalg.norm(away))
    assert rec.branch == "goal" and turned == pytest.approx(np.radians(20.0))
    paper = Evader(controller=PAPER)
    paper.use_sonar(narrow)  # a perception that does not model the sonar: no error
    assert paper.field_of_view == pytest.approx((np.radians(50.0), np.radians(40.0)))


def _blob_ahead():
    """A tracked perception, r, a 4 x 4 blob 60 m ahead of q and q."""
    from evade3d.perception.tracked import TrackedPerception

    r = VehicleConfig().safety_radius
    y, z = np.meshgrid(np.linspace(-5.0, 5.0, 4), np.linspace(-5.0, 5.0, 4))
    blob = np.column_stack([np.full(y.size, 60.0), y.ravel(), 10.0 + z.ravel()])
    return TrackedPerception(ControllerConfig(), r), r, blob, np.array([0.0, 0.0, 10.0])


def test_unsure_points_are_of_unknown_velocity_and_ahead_or_in_this_ping():
    from evade3d.control.controller import _unsure

    perception, r, blob, q = _blob_ahead()
    first = perception.update(0.0, q, 0.0, 0.0, blob)
    assert _unsure(first, r, q, 0.0, 0.0).all()  # a new track: no velocity yet
    turned = perception.update(1.0, q, np.pi, 0.0, np.empty((0, 3)))
    assert turned.details["remembered_points"] > 0  # out of view, behind the vehicle now
    assert (turned.radii > r + 1.0).all()  # widened, but passed: not to be kept in view
    assert not _unsure(turned, r, q, np.pi, 0.0).any()
    assert _unsure(turned, r, q, 0.4 * np.pi, 0.0).all()  # ahead of another heading


def test_unfitted_points_are_of_this_ping_and_of_tracks_not_yet_fitted():
    from evade3d.control.controller import _unfitted

    perception, _, blob, q = _blob_ahead()
    flags = [_unfitted(perception.update(float(k), q, 0.0, 0.0, blob)) for k in range(3)]
    assert flags[0].all() and flags[1].all()  # one and two clouds: no velocity yet
    assert not flags[2].any()  # three: the first fit (a still blob)
    turned = perception.update(3.0, q, np.pi, 0.0, np.empty((0, 3)))
    assert turned.details["remembered_points"] > 0 and not _unfitted(turned).any()
    assert _unfitted(dataclasses.replace(turned, details={})) is None
    # lone returns dropped as noise (``min_obstacle_extent``): the flags still line up
    from evade3d.perception.tracked import TrackedPerception

    from ..perception.test_noise_returns import DENSE, EAST, Q, R, _grid_points

    block = [(60 + i, 60 + j) for i in range(3) for j in range(3)]
    points = _grid_points([*block, (10, 10)], [100.0] * len(block) + [40.0])
    noisy = TrackedPerception(ControllerConfig(min_obstacle_extent=1.0), R, DENSE)
    seen = noisy.update(0.0, Q, EAST, 0.0, points)
    assert seen.details["noise_returns"] == 1
    assert _unfitted(seen).tolist() == [True] * len(block)
