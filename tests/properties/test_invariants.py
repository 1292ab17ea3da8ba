"""Invariants of the controller, checked on random problems (hypothesis, fixed profile).

The oracle here is independent of the production code: it samples the relative motion
of the vehicle and each point finely in time.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from evade3d.config import ControllerConfig, VehicleConfig
from evade3d.control import controller as ctl
from evade3d.control.controller import Evader
from evade3d.control.limits import VehicleLimits, limit_violations
from evade3d.control.situation import Situation

from ..situations import make_situation

seeds = st.integers(min_value=0, max_value=2**32 - 1)
IMPLEMENTATIONS = sorted(ctl.CHECKERS)
LEMMA1_METHODS = ("paper", "evade3d")  # the methods whose safety test is Lemma 1


def random_limits(rng: np.random.Generator) -> VehicleConfig:
    lo = rng.uniform(0.2, 3.0)
    r = rng.uniform(2.0, 12.0)
    return VehicleConfig(
        min_speed=lo,
        max_speed=lo + rng.uniform(0.5, 12.0),
        max_accel=rng.uniform(0.1, 3.0),
        max_turn_rate=rng.uniform(0.05, 1.5),
        safety_radius=r,
        collision_radius=r / 2,
    )


def random_problem(rng: np.random.Generator, veh: VehicleConfig, absurd: bool = False):
    q = rng.uniform(-500, 500, size=3)
    if absurd:
        speed = rng.choice(
            [0.0, veh.min_speed * rng.uniform(0, 1), veh.max_speed * rng.uniform(1, 4)]
        )
    else:
        speed = rng.uniform(veh.min_speed, veh.max_speed)
    d = rng.normal(size=3)
    v = speed * d / np.linalg.norm(d)
    goal = q + rng.normal(size=3) * rng.uniform(10, 600)
    # half the points scattered, half clustered around the way ahead and to the goal
    n = int(rng.integers(0, 80))
    ahead = np.concatenate([v, goal - q]).reshape(2, 3)[rng.integers(0, 2, size=n // 2)]
    ahead = ahead / np.maximum(np.linalg.norm(ahead, axis=1, keepdims=True), 1e-9)
    spread = ahead + rng.normal(size=ahead.shape) * 0.3
    near = q + spread * rng.uniform(5, 150, size=(len(spread), 1))
    pts = np.concatenate([q + rng.uniform(-120, 120, size=(n - n // 2, 3)), near])
    return q, v, pts, goal


def situation(rng, veh, cfg, q, v, pts, goal, impl) -> Situation:
    n = len(pts)
    vo = rng.normal(size=(n, 3)) * rng.uniform(0, 4)
    radii = np.full(n, veh.safety_radius)
    lim = VehicleLimits.from_config(veh)
    return make_situation(
        q, v, goal, pts, vo, radii, lim, cfg, ctl.CHECKERS[impl], safety_radius=veh.safety_radius
    )


def oracle_min_distance(q, v, pts, vo, horizon, samples=4001) -> np.ndarray:
    t = np.linspace(0.0, horizon, samples)
    rel = (pts - q)[:, None, :] + (vo - v)[:, None, :] * t[None, :, None]
    return np.linalg.norm(rel, axis=-1).min(axis=1)


@given(seed=seeds)
def test_lemma1_a_command_marked_safe_keeps_every_point_beyond_r(seed):
    rng = np.random.default_rng(seed)
    veh = random_limits(rng)
    cfg = ControllerConfig(horizon_steps=int(rng.integers(1, 40)), grid=int(rng.integers(2, 8)))
    q, v, pts, goal = random_problem(rng, veh)
    # start outside every sphere (the premise of Lemma 1)
    pts = pts[np.linalg.norm(pts - q, axis=1) > veh.safety_radius]
    for impl in IMPLEMENTATIONS:
        for name in LEMMA1_METHODS:
            s = situation(np.random.default_rng(seed), veh, cfg, q, v, pts, goal, impl)
            method = ctl.METHODS[name]
            decision = (method() if isinstance(method, type) else method)(s)
            if decision.collision_count == 0 and len(pts):
                d = oracle_min_distance(q, decision.command, pts, s.point_velocities, s.horizon)
                assert d.min() > veh.safety_radius - 1e-9, (impl, name, decision.branch)


@given(seed=seeds, absurd=st.booleans())
def test_limits_hold_from_any_state(seed, absurd):
    rng = np.random.default_rng(seed)
    veh = random_limits(rng)
    q, v, pts, goal = random_problem(rng, veh, absurd=absurd)
    cmd, rec = Evader(veh, ControllerConfig(grid=4)).step(0.0, q, v, pts, goal)
    assert np.all(np.isfinite(cmd))
    lim = VehicleLimits.from_config(veh)
    assert limit_violations(v, cmd, lim, 1.0) == ()
    speed, new = float(np.linalg.norm(v)), float(np.linalg.norm(cmd))
    outside = not veh.min_speed <= speed <= veh.max_speed
    if outside and rec.state_outside_limits:
        # moving back toward [min_speed, max_speed] at the allowed rate
        target = veh.max_speed if speed > veh.max_speed else veh.min_speed
        assert abs(new - target) < abs(speed - target)
        assert any("outside" in n for n in rec.notes)
    if veh.min_speed <= speed <= veh.max_speed:
        assert veh.min_speed - 1e-9 <= new <= veh.max_speed + 1e-9


@given(seed=seeds)
def test_honest_fallback_never_marked_safe(seed):
    rng = np.random.default_rng(seed)
    veh = random_limits(rng)
    q, v, _, goal = random_problem(rng, veh)
    d = rng.normal(size=(50, 3))
    pts = q + 0.5 * veh.safety_radius * d / np.linalg.norm(d, axis=1, keepdims=True)
    _, rec = Evader(veh, ControllerConfig(grid=3)).step(0.0, q, v, pts, goal)
    assert rec.branch == "fallback"
    assert not rec.safe and rec.collision_count > 0


@given(seed=seeds)
def test_shuffling_and_translating_do_not_change_the_command(seed):
    rng = np.random.default_rng(seed)
    veh = random_limits(rng)
    q, v, pts, goal = random_problem(rng, veh)
    cfg = ControllerConfig(grid=4)
    base, _ = Evader(veh, cfg).step(0.0, q, v, pts, goal)
    shuffled, _ = Evader(veh, cfg).step(0.0, q, v, rng.permutation(pts), goal)
    np.testing.assert_allclose(shuffled, base, atol=1e-9)
    # horizontally: the sea surface (min_depth) is an absolute depth, so a vertical
    # shift may rightly change the command; without a floor any shift must not
    shift = rng.uniform(-1000, 1000, size=3) * [1.0, 1.0, 0.0]
    moved, _ = Evader(veh, cfg).step(0.0, q + shift, v, pts + shift, goal + shift)
    np.testing.assert_allclose(moved, base, atol=1e-6)
    free = cfg.model_copy(update={"min_depth": None})
    base, _ = Evader(veh, free).step(0.0, q, v, pts, goal)
    shift = rng.uniform(-1000, 1000, size=3)
    moved, _ = Evader(veh, free).step(0.0, q + shift, v, pts + shift, goal + shift)
    np.testing.assert_allclose(moved, base, atol=1e-6)


@given(seed=seeds)
def test_duplicating_points_does_not_change_a_safe_command(seed):
    rng = np.random.default_rng(seed)
    veh = random_limits(rng)
    q, v, pts, goal = random_problem(rng, veh)
    cfg = ControllerConfig(grid=4)
    base, rec = Evader(veh, cfg).step(0.0, q, v, pts, goal)
    doubled, rec2 = Evader(veh, cfg).step(0.0, q, v, np.concatenate([pts, pts]), goal)
    if rec.safe:
        assert rec2.safe
        np.testing.assert_allclose(doubled, base, atol=1e-9)
