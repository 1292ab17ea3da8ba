import dataclasses

import numpy as np
import pytest

from evade3d.config import ControllerConfig, SonarConfig, VehicleConfig
from evade3d.control.controller import Evader
from evade3d.control.cost_search import (
    ESCAPE_STEPS,
    FIRST_FIT_PINGS,
    CostSearch,
    CostWeights,
    _among_first_two,
    _first_seen,
    _lowest,
    conflict_term,
    conflict_times,
    first_two,
    goal_speed,
    looked_at,
    near_term_intrusion,
    out_of_view,
    representatives,
    view_edge_gap,
)
from evade3d.control.limits import VehicleLimits, limit_violations
from evade3d.control.safety import LemmaChecker
from evade3d.geometry import yaw_pitch
from evade3d.sonar import Sonar

from ..situations import make_situation

VEH = VehicleConfig()
LIM = VehicleLimits.from_config(VEH)
CFG = ControllerConfig(method="evade3d", grid=6)
Q = np.array([0.0, 50.0, 10.0])
GOAL = np.array([0.0, 500.0, 10.0])


def situation(v, pts, vo, radius=10.0, horizon=80.0, goal=GOAL, cfg=CFG):
    n = len(pts)
    vo = np.broadcast_to(np.asarray(vo, float), (n, 3)).copy()
    return make_situation(
        Q, v, goal, pts, vo, np.full(n, radius), LIM, cfg, safety_radius=radius, horizon=horizon
    )


def _turned(d, v) -> float:
    """The angle [rad] between decision d's command and the velocity v."""
    return float(np.arccos(d.command @ v / np.linalg.norm(d.command) / np.linalg.norm(v)))


def _hold_the_vehicle(rng, radii, k: int) -> None:
    """Grow the first k spheres (points within ±120 m of Q) to 100-250 m, so that some
    hold the vehicle and bound every other point's terms (the fallback's pruning)."""
    radii[:k] = rng.uniform(100.0, 250.0, size=k)


def _config(compiled: bool) -> ControllerConfig:
    return ControllerConfig(
        method="evade3d", grid=6, implementation="compiled" if compiled else "fast"
    )


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_conflict_times_match_a_sampled_oracle(compiled):
    rng = np.random.default_rng(0)
    for _ in range(20):
        pts = Q + rng.uniform(-100, 100, size=(30, 3))
        vo = rng.normal(size=(30, 3)) * 2
        cands = rng.normal(size=(10, 3)) * 5
        radii = rng.uniform(3, 12, size=30)
        ttc, margin, intrusion = conflict_times(
            Q, cands, pts, vo, radii, 60.0, 3.0, compiled=compiled
        )
        t = np.linspace(0, 60.0, 60001)
        for i, c in enumerate(cands):
            rel = (pts - Q)[:, None, :] - (c - vo)[:, None, :] * t[None, :, None]
            d = np.linalg.norm(rel, axis=-1)
            assert margin[i] == pytest.approx((d.min(axis=1) - radii).min(), abs=1e-3)
            short = d[:, t <= 3.0].min(axis=1)
            assert intrusion[i] == pytest.approx(max(0.0, (radii - short).max()), abs=1e-3)
            inside = (d <= radii[:, None]) & (d[:, :1] > radii[:, None])  # entering later
            if inside.any():
                first = t[np.argmax(inside, axis=1)][inside.any(axis=1)].min()
                assert ttc[i] == pytest.approx(first, abs=2e-3)
            else:
                assert ttc[i] == np.inf


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_near_term_intrusion_is_conflict_times_intrusion_exactly(compiled):
    rng = np.random.default_rng(3)
    for trial in range(200):
        n = int(rng.integers(0, 80))
        pts = Q + rng.uniform(-120, 120, size=(n, 3))
        vo = rng.normal(size=(n, 3)) * rng.uniform(0, 3)
        cands = rng.normal(size=(int(rng.integers(1, 40)), 3)) * 6
        radii = rng.uniform(3, 12, size=n)
        if n and trial % 2:  # points just reached at the end of the escape time
            c = cands[0]
            along = c - vo[: n // 2]
            pts[: n // 2] = Q + along * 3.0 + radii[: n // 2, None] * rng.normal(size=(n // 2, 3))
        if trial % 3 == 2:
            _hold_the_vehicle(rng, radii, n // 3)
        want = conflict_times(Q, cands, pts, vo, radii, 80.0, 3.0, compiled=compiled)[2]
        got = near_term_intrusion(Q, cands, pts, vo, radii, 3.0, compiled=compiled)
        np.testing.assert_array_equal(got, want)


def test_compiled_terms_bound_and_surface_test_are_numpys_exactly():
    rng = np.random.default_rng(4)
    for trial in range(300):
        n = int(rng.integers(0, 30))
        q = np.array([0.0, 0.0, rng.uniform(-5.0, 40.0)])
        v = rng.normal(size=3) * rng.uniform(0.0, 12.0)
        v[2] *= 0.3
        goal = q + rng.normal(size=3) * 300.0
        cfg = ControllerConfig(method="evade3d", grid=int(rng.integers(2, 11)))
        cfg = cfg.model_copy(update={"min_depth": None if trial % 5 == 0 else 0.0})
        pts = q + rng.uniform(-80, 80, size=(n, 3))
        vo = rng.normal(size=(n, 3)) * rng.uniform(0, 1)
        s = make_situation(q, v, goal, pts, vo, np.full(n, 10.0), LIM, cfg, safety_radius=10.0)
        if trial % 2:
            s = dataclasses.replace(s, designated_depth=rng.uniform(0.0, 50.0))
        search = CostSearch()
        search._side, search._turn = (int(x) for x in rng.integers(-1, 2, size=2))
        vel, yaw_off, _ = search.candidates(s)
        results = []
        for impl in ("fast", "compiled"):
            si = dataclasses.replace(s, config=cfg.model_copy(update={"implementation": impl}))
            terms = search._terms(si, vel, yaw_off, bool(trial % 3), _first_seen(si))
            bound = search._bound(si, {**terms, "clearance": np.full(len(vel), np.nan)})
            results.append((terms, search._clear_of_surface(si, vel), bound))
        (numpy_terms, numpy_clear, numpy_bound), (compiled_terms, compiled_clear, bound) = results
        # the turn term's arccos: numpy's SIMD one on AVX-512 machines is 1 ulp off libm's
        # (numba's) at some inputs, 2 after the division (seen on one machine, not on another)
        np.testing.assert_allclose(bound, numpy_bound, rtol=0.0, atol=1e-15)
        assert list(compiled_terms) == list(numpy_terms)
        for k in numpy_terms:
            if k == "turn":
                np.testing.assert_array_max_ulp(compiled_terms[k], numpy_terms[k], maxulp=2)
            else:
                np.testing.assert_array_equal(compiled_terms[k], numpy_terms[k], err_msg=k)
        np.testing.assert_array_equal(compiled_clear, numpy_clear)


def test_compiled_score_is_compiled_conflict_times_with_numpys_cost():
    rng = np.random.default_rng(7)
    cfg = CFG.model_copy(update={"implementation": "compiled"})
    for _ in range(100):
        n = int(rng.integers(1, 60))
        pts = Q + rng.uniform(-100, 100, size=(n, 3))
        vo = rng.normal(size=(n, 3)) * rng.uniform(0, 2)
        radii = rng.uniform(5, 12, size=n)
        v = rng.normal(size=3) * 6
        s = make_situation(Q, v, GOAL, pts, vo, radii, LIM, cfg, safety_radius=5.0)
        search = CostSearch()
        vel, yaw_off, _ = search.candidates(s)
        terms = search._terms(s, vel, yaw_off, True, _first_seen(s))
        terms["clearance"] = np.full(len(vel), np.nan)
        rows = np.flatnonzero(rng.random(len(vel)) < 0.3)
        out = tuple(np.full(len(vel), np.nan) for _ in range(3))
        cost = np.full(len(vel), np.nan)
        search._score(s, vel, rows, (pts, vo, radii), terms, cost, out)
        ttc, margin, intrusion = conflict_times(
            Q, vel[rows], pts, vo, radii, s.horizon, 3.0, compiled=True
        )
        clearance = np.clip(1.0 - margin / radii.min(), 0.0, None)
        want = sum(
            wk * (clearance if k == "clearance" else terms[k][rows]) for k, wk in search._weighted
        )
        for got, expected in zip(
            (out[0][rows], out[1][rows], out[2][rows], terms["clearance"][rows], cost[rows]),
            (ttc, margin, intrusion, clearance, want),
            strict=True,
        ):
            np.testing.assert_array_equal(got, expected)


def test_first_two_are_lexsorts_first_two():
    rng = np.random.default_rng(5)
    for _ in range(2000):
        n = int(rng.integers(1, 12))
        keys = [rng.random(n) < 0.5]
        for _ in range(int(rng.integers(0, 4))):
            k = rng.integers(-2, 3, size=n).astype(float)  # ties
            k[rng.random(n) < 0.2] = np.nan
            k[k == 0] *= rng.choice([-1.0, 1.0], size=int((k == 0).sum()))  # -0.0 and 0.0
            keys.append(k)
        order = np.lexsort((np.arange(n), *keys[::-1]))
        want = (order[0], order[1] if n > 1 else order[0])
        assert first_two(tuple(keys)) == want
        assert first_two(tuple(keys), compiled=True) == want


def test_keys_narrowed_to_the_first_two_rank_as_every_row():
    rng = np.random.default_rng(11)
    for _ in range(2000):
        n = int(rng.integers(1, 14))
        keys = [rng.random(n) < 0.3]
        for _ in range(int(rng.integers(1, 5))):
            k = rng.integers(-2, 3, size=n).astype(float)  # ties
            k[rng.random(n) < 0.2] = np.nan
            keys.append(k)
        rows, narrowed = np.arange(n), []
        for key in keys:  # as CostSearch._rank_unsafe computes them, key after key
            narrowed.append(key[rows])
            kept = _among_first_two(tuple(narrowed), compiled=bool(len(rows) % 2))
            rows, narrowed = rows[kept], [k[kept] for k in narrowed]
        best, runner = first_two(tuple(narrowed))
        assert (rows[best], rows[runner]) == first_two(tuple(keys))


def test_the_compiled_rows_among_the_first_two_are_numpys():
    rng = np.random.default_rng(14)
    for _ in range(2000):
        n = int(rng.integers(1, 14))
        keys = [rng.random(n) < 0.3]
        for _ in range(int(rng.integers(0, 5))):
            k = rng.integers(-2, 3, size=n).astype(float)  # ties
            k[rng.random(n) < 0.2] = np.nan
            k[k == 0] *= rng.choice([-1.0, 1.0], size=int((k == 0).sum()))  # -0.0 and 0.0
            keys.append(k)
        want = _among_first_two(tuple(keys))
        np.testing.assert_array_equal(_among_first_two(tuple(keys), compiled=True), want)


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_a_row_tied_with_the_first_two_by_turns_is_dropped(compiled):
    # first (0, 5), second (1, 0); (1, 5) ties the second on one key and the first on
    # the other, but comes after both: only rows tied with one of them on every key stay
    keys = (np.array([0.0, 1.0, 1.0, 1.0]), np.array([5.0, 0.0, 5.0, 0.0]))
    np.testing.assert_array_equal(_among_first_two(keys, compiled), [True, True, False, True])


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_conflict_term_is_that_of_conflict_times_exactly(compiled):
    rng = np.random.default_rng(12)
    for trial in range(200):
        n = int(rng.integers(0, 80))
        pts = Q + rng.uniform(-120, 120, size=(n, 3))
        vo = rng.normal(size=(n, 3)) * rng.uniform(0, 3) * (trial % 3 > 0)  # some static
        cands = rng.normal(size=(int(rng.integers(1, 40)), 3)) * 6
        cands[0] = vo[0] if n else cands[0]  # a candidate moving with a point: w = 0
        radii = rng.uniform(3, 12, size=n)
        if trial % 4 == 3:
            _hold_the_vehicle(rng, radii, n // 4)
        want = conflict_times(Q, cands, pts, vo, radii, 80.0, 3.0, compiled=compiled)
        for term, expected in zip(("ttc", "margin", "intrusion"), want, strict=True):
            got = conflict_term(term, Q, cands, pts, vo, radii, 80.0, 3.0, compiled=compiled)
            np.testing.assert_array_equal(got, expected, err_msg=term)


@pytest.mark.parametrize("impl", ["fast", "compiled"])
def test_the_fallback_ranks_as_when_every_row_is_scored(impl):
    # with explain every key is computed for every candidate; without, each key only
    # for the rows still among the first two: the same choice, the same runner-up
    rng = np.random.default_rng(13)
    cfg = CFG.model_copy(update={"implementation": impl})
    fallbacks = 0
    for _ in range(40):
        n = int(rng.integers(20, 300))
        d = rng.normal(size=(n, 3))
        pts = Q + rng.uniform(8.0, 40.0, size=(n, 1)) * d / np.linalg.norm(d, axis=1)[:, None]
        vo = rng.normal(size=(n, 3)) * rng.uniform(0, 2)
        radii = rng.uniform(5, 12, size=n)
        v = rng.normal(size=3) * 4
        s = make_situation(Q, v, GOAL, pts, vo, radii, LIM, cfg, safety_radius=5.0)
        lazy = CostSearch()(s)
        full = CostSearch()(dataclasses.replace(s, explain=True))
        np.testing.assert_array_equal(lazy.command, full.command)
        assert lazy.branch == full.branch
        for pick in ("chosen", "runner_up"):
            assert lazy.details[pick] == full.details[pick]
        fallbacks += lazy.branch == "fallback"
    assert fallbacks >= 20  # the trials test the fallback's ranking


def test_first_two_of_the_safe_rows_are_first_two():
    from evade3d.control.cost_search import _first_two_safe

    rng = np.random.default_rng(10)
    for _ in range(2000):
        n = int(rng.integers(1, 12))
        safe = rng.random(n) < rng.uniform(0.0, 1.0)
        cost = rng.integers(-2, 3, size=n).astype(float)  # ties
        cost[rng.random(n) < 0.2] = np.nan
        for compiled in (False, True):
            assert _first_two_safe(safe, cost, compiled) == first_two((~safe, cost))


def test_lowest_are_the_first_rows_of_a_stable_sort():
    rng = np.random.default_rng(6)
    for _ in range(500):
        n = int(rng.integers(1, 40))
        values = rng.integers(-3, 4, size=n).astype(float)  # ties
        k = int(rng.integers(1, n + 2))
        want = np.zeros(n, dtype=bool)
        want[np.argsort(values, kind="stable")[:k]] = True
        np.testing.assert_array_equal(_lowest(values, k), want)


def test_buckets_order_the_rows_by_their_bound():
    from evade3d.control import _kernels

    rng = np.random.default_rng(8)
    for _ in range(500):
        n = int(rng.integers(1, 80))
        bound = rng.integers(-3, 4, size=n) * rng.uniform(0.1, 10.0)  # ties
        bound[rng.random(n) < 0.05] = np.nan
        count = int(rng.integers(1, 12))
        rows, starts, least = _kernels.buckets(bound, count)
        assert sorted(rows) == list(range(n)) and starts[0] == 0 and starts[-1] == n
        which = np.repeat(np.arange(count), np.diff(starts))[np.argsort(rows)]
        finite = ~np.isnan(bound)
        assert np.all(which[~finite] == count - 1)
        for b in range(count):
            mine = bound[rows[starts[b] : starts[b + 1]]]
            mine = mine[~np.isnan(mine)]
            assert least[b] == (mine.min() if len(mine) else np.inf)
            assert np.all(mine < bound[finite & (which > b)].min(initial=np.inf))


@pytest.mark.parametrize("n", [40, 300], ids=["points", "octree"])
def test_compiled_search_chooses_as_the_search_loop(n, monkeypatch):
    from evade3d.control.compiled import CompiledChecker

    rng = np.random.default_rng(9)
    cfg = ControllerConfig(method="evade3d", implementation="compiled")  # the default grid
    for trial in range(40):
        blob = Q + [0.0, 60.0, 0.0] + rng.normal(size=(n // 2, 3)) * rng.uniform(2, 20)
        y, z = rng.uniform(-40, 40, size=(2, n - n // 2))
        wall = Q + np.column_stack([rng.uniform(-60, 60) + 0.3 * y, 90.0 + 0 * y, z])
        pts = np.vstack([blob, wall])
        vo = rng.normal(size=(n, 3)) * rng.uniform(0, 2) * (trial % 2)
        v = np.array([0.0, 6.0, 0.0]) + rng.normal(size=3)
        goal = Q + rng.normal(size=3) * 400.0
        s = make_situation(
            Q, v, goal, pts, vo, rng.uniform(5, 12, size=n), LIM, cfg, CompiledChecker,
            safety_radius=5.0,
        )  # fmt: skip
        state = tuple(int(x) for x in rng.integers(-1, 2, size=2))
        fused, loop = CostSearch(), CostSearch()
        (fused._side, fused._turn), (loop._side, loop._turn) = state, state
        fused_d = fused(s)
        monkeypatch.setattr(CostSearch, "_compiled_search", staticmethod(lambda s: False))
        loop_d = loop(s)
        monkeypatch.undo()
        np.testing.assert_array_equal(fused_d.command, loop_d.command)
        assert fused_d.branch == loop_d.branch
        assert fused_d.details == loop_d.details


@pytest.mark.parametrize("kind", ["static-field", "gap", "crossing-right"])
def test_compiled_search_chooses_as_the_search_loop_in_episodes(kind, monkeypatch):
    from evade3d.evaluation.sweep import Task, episode_scenario
    from evade3d.sim import simulate

    fused_search = CostSearch._search_compiled
    steps = []

    def both(self, s, vel, under, bound, reps, terms, out):
        loop_out = tuple(a.copy() for a in out)
        self._search(
            s, vel, under, bound, reps, {**terms, "clearance": terms["clearance"].copy()}, loop_out
        )
        fused_search(self, s, vel, under, bound, reps, terms, out)
        rows = [first_two((~o[0], o[4])) for o in (out, loop_out)]
        assert rows[0] == rows[1]
        # safe, margin and cost (ttc and intrusion, which J does not need, are the
        # caller's for the two chosen: test_compiled_search_chooses_as_the_search_loop)
        for k in (0, 2, 4):
            np.testing.assert_array_equal(out[k][list(rows[0])], loop_out[k][list(rows[1])])
        assert out[0].any() == loop_out[0].any()
        steps.append(rows[0])

    monkeypatch.setattr(CostSearch, "_search_compiled", both)
    sc = episode_scenario(Task("nominal", "evade3d", kind, 0), 0)
    simulate(sc, seed=sc.seed)
    assert len(steps) > 10


def test_free_water_takes_the_goal_command():
    d = CostSearch()(situation(np.array([0.0, 6.0, 0.0]), np.empty((0, 3)), np.zeros(3)))
    assert d.branch == "goal" and d.collision_count == 0
    np.testing.assert_allclose(d.command, [0.0, 8.0, 0.0])


def test_head_on_moving_obstacle_is_passed_to_starboard():
    # a blob approaching head-on along the path
    rng = np.random.default_rng(1)
    pts = Q + [0.0, 100.0, 0.0] + rng.normal(size=(40, 3)) * 3
    d = CostSearch()(situation(np.array([0.0, 6.0, 0.0]), pts, [0.0, -3.0, 0.0]))
    assert d.collision_count == 0
    assert d.command[0] < 0  # heading east, starboard is south (x < 0)
    assert d.details["chosen"]["colregs"] < 0.5  # a starboard turn, not straight or port
    assert set(d.details["runner_up"]) >= {"cost", "ttc", "progress", "clearance"}


def test_speeding_up_is_considered_as_an_escape():
    # an obstacle crossing from the left that a slow vehicle would meet head on
    pts = Q + np.array([[60.0, 60.0, 0.0]]) + np.random.default_rng(2).normal(size=(30, 3))
    vo = np.array([-2.0, 0.0, 0.0])
    v = np.array([0.0, 10.0, 0.0])
    cfg = ControllerConfig(method="evade3d", grid=6)
    d = CostSearch()(situation(v, pts, vo, horizon=40.0, cfg=cfg))
    assert d.collision_count == 0
    assert limit_violations(v, d.command, LIM, 1.0) == ()


def test_no_safe_candidate_buys_the_most_time():
    k = np.arange(400) + 0.5  # a Fibonacci sphere of points 15 m around the vehicle
    polar, azim = np.arccos(1 - 2 * k / 400), np.pi * (1 + 5**0.5) * k
    pts = Q + 15.0 * np.column_stack(
        [np.cos(azim) * np.sin(polar), np.sin(azim) * np.sin(polar), np.cos(polar)]
    )
    v = np.array([0.0, 6.0, 0.0])
    s = situation(v, pts, np.zeros(3))
    d = CostSearch(max_representatives=10**6)(s)
    assert d.branch == "fallback" and d.collision_count > 0
    vel, _, _ = CostSearch().candidates(s)
    ttc, _, intr = conflict_times(Q, vel, pts, s.point_velocities, s.point_radii, s.horizon, 3.0)
    chosen = d.details["chosen"]
    assert chosen["intrusion"] == pytest.approx(intr.min(), abs=1e-3)
    least = np.round(intr, 3) == np.round(intr.min(), 3)
    assert chosen["ttc"] == pytest.approx(ttc[least].max(), abs=1e-6)


def test_inside_a_sphere_it_recedes_rather_than_pushes_on_to_the_goal():
    # a wall 8 m ahead (within r = 10) between the vehicle and the goal
    a = np.arange(-60.0, 61.0, 2.0)
    yy, zz = np.meshgrid(a, a)
    wall = np.column_stack([np.full(yy.size, 8.0), 50.0 + yy.ravel(), 10.0 + zz.ravel()])
    v = np.array([6.0, 0.0, 0.0])
    s = situation(v, wall, np.zeros(3), goal=np.array([300.0, 50.0, 10.0]))
    d = CostSearch(max_representatives=10**6)(s)
    assert d.branch == "fallback"
    # no candidate can turn away by more than α·dt: it takes the slowest approach
    vel, _, _ = CostSearch().candidates(s)
    assert d.command[0] == pytest.approx(vel[:, 0].min(), abs=1e-9)
    assert 2.0 <= d.details["chosen"]["intrusion"] <= 2.0 + 3.0 * d.command[0] + 1e-9


def test_side_hysteresis_keeps_the_chosen_side():
    rng = np.random.default_rng(3)
    pts = Q + [0.0, 80.0, 0.0] + rng.normal(size=(60, 3)) * [8.0, 1.0, 8.0]
    method = CostSearch()
    first = method(situation(np.array([0.0, 6.0, 0.0]), pts, np.zeros(3)))
    side = first.details["side"]
    assert side != 0
    # the same, mirrored: without memory it would pick the other side at no extra cost
    mirrored = pts.copy()
    mirrored[:, 0] *= -1
    again = method(situation(np.array([0.0, 6.0, 0.0]), mirrored, np.zeros(3)))
    assert again.details["side"] == side


@pytest.mark.parametrize("reversal", [0.0, CostWeights().reversal])
def test_turn_hysteresis_keeps_turning_the_same_way(reversal):
    # the side term off: only the reversal term remembers; the obstacle mirrored between
    # the two steps, so that without memory the second turn is the mirror of the first
    rng = np.random.default_rng(3)
    pts = Q + [0.0, 80.0, 0.0] + rng.normal(size=(60, 3)) * [8.0, 1.0, 8.0]
    mirrored = pts * [-1.0, 1.0, 1.0] + [2.0 * Q[0], 0.0, 0.0]
    v = np.array([0.0, 6.0, 0.0])
    psi = yaw_pitch(v)[0]
    method = CostSearch(CostWeights(side=0.0, reversal=reversal))
    first = yaw_pitch(method(situation(v, pts, np.zeros(3))).command)[0] - psi
    second = yaw_pitch(method(situation(v, mirrored, np.zeros(3))).command)[0] - psi
    assert abs(first) > 0.05 and abs(second) > 0.05
    if reversal:
        assert np.sign(second) == np.sign(first)
    else:
        assert second == pytest.approx(-first)


def test_evader_with_evade3d_method_keeps_limits_and_explains():
    ev = Evader(VEH, CFG)
    ev.explain = True
    pts = Q + [0.0, 60.0, 0.0] + np.random.default_rng(4).normal(size=(50, 3)) * 4
    v = np.array([0.0, 6.0, 0.0])
    cmd, rec = ev.step(0.0, Q, v, pts, GOAL)
    assert limit_violations(v, cmd, LIM, 1.0) == ()
    grid = rec.details["grid"]
    assert len(grid["velocities"]) == len(grid["safe"]) == len(grid["cost"])
    assert rec.safe == (rec.collision_count == 0)


def test_representatives_cover_every_point():
    rng = np.random.default_rng(5)
    pts = rng.uniform(-100, 100, size=(3000, 3))
    vel = np.repeat(rng.normal(size=(3, 3)), 1000, axis=0)
    radii = np.full(3000, 10.0)
    c, v, r = representatives(pts, vel, radii, max_points=200)
    assert len(c) <= 200
    # every point's sphere lies inside some representative's sphere with its velocity
    for i in range(0, 3000, 37):
        same = np.all(np.isclose(v, vel[i], atol=0.051), axis=1)
        assert np.any(np.linalg.norm(c[same] - pts[i], axis=1) + radii[i] <= r[same] + 1e-9)


def test_representatives_of_points_that_all_move_differently_are_bounded():
    # every point its own velocity: more velocity bins than stand-ins (a hang, once)
    rng = np.random.default_rng(6)
    pts = rng.uniform(-100, 100, size=(2000, 3))
    vel = rng.normal(size=(2000, 3)) * 3.0
    c, v, r = representatives(pts, vel, np.full(2000, 10.0), max_points=100)
    assert 0 < len(c) <= 100
    assert np.all(r >= 10.0)


def test_never_chooses_a_command_that_leaves_the_water():
    # near the surface, with a wall ahead that is open only above the surface
    q = np.array([0.0, 50.0, 3.0])
    a = np.arange(-60.0, 61.0, 3.0)
    xx, zz = np.meshgrid(a, np.arange(0.0, 80.0, 3.0))
    wall = np.column_stack([xx.ravel(), np.full(xx.size, 90.0), zz.ravel()])
    v = np.array([0.0, 8.0, 0.0])
    s = situation(v, wall, np.zeros(3))
    s = dataclasses.replace(
        s,
        position=q,
        checker=LemmaChecker(q, wall, s.point_velocities, s.point_radii, s.horizon, 100),
    )
    d = CostSearch()(s)
    assert q[2] + d.command[2] * s.dt >= 0.0
    free = CostSearch()(
        dataclasses.replace(s, config=s.config.model_copy(update={"min_depth": None}))
    )
    assert q[2] + free.command[2] * s.dt < 0.0  # without the floor it would climb out


def test_a_climb_is_taken_only_if_the_vehicle_can_level_off_r_below_the_surface():
    s = situation(np.array([0.0, 6.0, 0.0]), np.empty((0, 3)), np.zeros(3))
    level, steep, gentle = [0.0, 6.0, 0.0], [0.0, 3.0, -5.0], [0.0, 6.0, -0.5]
    vel = np.array([level, steep, gentle])
    at = lambda z: dataclasses.replace(s, position=np.array([0.0, 50.0, z]))  # noqa: E731
    # from 50 m: rising 5 m/s for 1 s plus arcsin(5/5.83)/1.2 s to level off ends ~44 m
    assert CostSearch._clear_of_surface(at(50.0), vel).tolist() == [True, True, True]
    # from 16 m the steep climb would end within r = 10 m of the surface
    assert CostSearch._clear_of_surface(at(16.0), vel).tolist() == [True, False, True]
    # already within r of it: only what does not climb
    assert CostSearch._clear_of_surface(at(5.0), vel).tolist() == [True, False, False]


def test_without_a_safe_candidate_it_still_levels_off_below_the_surface():
    # a point 4 m ahead: every candidate is unsafe; the goal lies up near the surface,
    # so progress alone would climb through the surface band
    q = np.array([0.0, 50.0, 14.0])
    v = np.array([0.0, 6.0, 0.0])
    pts = q + np.array([[0.0, 4.0, 0.0]])
    s = situation(v, pts, np.zeros(3), goal=np.array([0.0, 150.0, 1.0]))
    s = dataclasses.replace(
        s, position=q, checker=LemmaChecker(q, pts, s.point_velocities, s.point_radii, 80.0, 100)
    )
    d = CostSearch()(s)
    assert d.branch == "fallback"
    assert CostSearch._clear_of_surface(s, d.command[None, :])[0]


def test_along_a_wall_that_blocks_the_goal_it_keeps_its_pace():
    # a deep wall 15 m to port along the path, the goal abeam behind it: no candidate
    # gains on the goal, so without the pace term the vehicle slows down step by step
    # (turning away to starboard, the slowest regresses least) and crawls at min_speed
    a = np.arange(-100.0, 1500.0, 4.0)
    yy, zz = np.meshgrid(a, np.arange(-10.0, 200.0, 4.0))
    wall = np.column_stack([np.full(yy.size, 15.0), yy.ravel(), zz.ravel()])
    n = len(wall)

    def fly(method, steps=8):
        q, v = Q.copy(), np.array([0.0, 6.0, 0.0])
        for _ in range(steps):
            s = make_situation(
                q, v, Q + [300.0, 0.0, 0.0], wall, np.zeros((n, 3)), np.full(n, 10.0), LIM,
                CFG, safety_radius=10.0,
            )  # fmt: skip
            d = method(s)
            assert d.collision_count == 0
            q, v = q + d.command, d.command
        return np.linalg.norm(v)

    assert fly(CostSearch(dataclasses.replace(CostWeights(), pace=0.0))) == pytest.approx(
        VEH.min_speed
    )
    assert fly(CostSearch()) >= 6.0


def test_without_a_safe_candidate_it_first_keeps_out_of_the_r_spheres():
    # surrounded: to port (x > 0) points 15 m off with radius r, to starboard points 25 m
    # off with uncertain velocities and radii widened to 2r. The fallback first minimises
    # the intrusion into the spheres of radius r itself, then into the widened ones
    k = np.arange(400) + 0.5
    polar, azim = np.arccos(1 - 2 * k / 400), np.pi * (1 + 5**0.5) * k
    unit = np.column_stack(
        [np.cos(azim) * np.sin(polar), np.sin(azim) * np.sin(polar), np.cos(polar)]
    )
    starboard = unit[:, 0] < 0.0
    pts = Q + np.where(starboard, 25.0, 15.0)[:, None] * unit
    radii = np.where(starboard, 20.0, 10.0)
    v = np.array([0.0, 6.0, 0.0])
    s = make_situation(
        Q, v, GOAL, pts, np.zeros_like(pts), radii, LIM, CFG, safety_radius=10.0, horizon=80.0
    )
    d = CostSearch(max_representatives=10**6)(s)
    assert d.branch == "fallback"
    vel, _, _ = CostSearch().candidates(s)
    _, _, hard = conflict_times(Q, vel, pts, s.point_velocities, np.full(400, 10.0), 80.0, 3.0)
    _, _, widened = conflict_times(Q, vel, pts, s.point_velocities, radii, 80.0, 3.0)
    best = np.flatnonzero(np.all(vel == d.command, axis=1))[0]
    assert hard[best] == pytest.approx(hard.min(), abs=1e-3)
    # ranking by the widened radii alone would have chosen deeper into an r-sphere
    assert hard[np.argmin(widened)] > hard.min() + 0.5


def test_with_nothing_seen_heading_away_from_the_goal_it_turns_back():
    # the trap of the test below with no point at all: the goal-seeking law, as the paper
    v = np.array([0.0, -1.2, 0.0])  # slow, the goal is at +y
    d = CostSearch()(situation(v, np.empty((0, 3)), np.zeros(3)))
    assert d.branch == "goal"
    turned = _turned(d, v)
    assert turned == pytest.approx(LIM.max_turn_rate * 1.0)
    assert d.details["chosen"]["safe"] and np.isfinite(d.details["chosen"]["cost"])


def test_with_nothing_seen_it_turns_no_faster_than_a_narrow_sonar_can_look():
    v = np.array([0.0, -1.2, 0.0])  # heading away from the goal
    fov = np.radians(50.0)  # an Echoscope-like view, narrower than twice the turn limit
    s = dataclasses.replace(situation(v, np.empty((0, 3)), np.zeros(3)), field_of_view=(fov, fov))
    d = CostSearch()(s)
    assert d.branch == "goal"
    turned = _turned(d, v)
    assert turned == pytest.approx(fov / 2) and turned < LIM.max_turn_rate
    wide = dataclasses.replace(s, field_of_view=(np.pi, np.pi))  # the paper's 180 deg
    d = CostSearch()(wide)
    turned = _turned(d, v)
    assert turned == pytest.approx(LIM.max_turn_rate * 1.0)


@pytest.mark.xfail(
    strict=True,
    reason="not met (a known trap, found in dense-sonar runs): slow and heading away from "
    "the goal, one grid step of turn costs 0.01 and gains ~0.006 of progress (~cos of the "
    "heading error), so the cost search holds its course. Taking the goal command in free "
    "water (safe, 2r clear) fixed it and cut paper-sonar collisions 8 -> 4 in 1,400, but "
    "with the dense sonar's 50 deg view its max-rate turns into unseen water made 5 of 5 "
    "checked paper-*-dense seeds collide (measured at 26eba6a); reverted. Retried on "
    "08529f3 with the goal command's turn held to half the view and no point of unknown "
    "velocity: it passed this test, but sweeps (seed 0) had the same outcomes (paper "
    "1,400 of 1,400; dense moving 1,000 of 1,000; dense gap 75 goals against 76) and more "
    "side flips (3.80 -> 4.59 % paper, 2.71 -> 3.00 % dense, head-on 5.4 %); not kept. "
    "Third try on 2c84064 (also clear of unknown points, watch 0): dense moving seeds 0-8, 6 "
    "collisions against 3; with the view-edge scan too, seeds 0-9, 8 against 4; "
    "only when heading away from the goal, 7 against 4 (docs/evade3d-method.md, 'Near "
    "the goal')",
)
def test_in_free_water_heading_away_from_the_goal_it_turns_back():
    # slow and heading away from the goal, a few points far off to one side (with none at
    # all it turns back: the test above): turning one
    # grid step costs more (turn) than it gains (progress ~ cos of the heading error), so
    # without the free-water rule the cost search holds its course for good
    far = Q + np.array([[300.0, 0.0, 0.0], [300.0, 5.0, 0.0]])
    v = np.array([0.0, -1.2, 0.0])  # the goal is at +y
    d = CostSearch()(situation(v, far, np.zeros(3)))
    assert d.branch == "goal"  # Eq. (22): the largest turn toward the goal
    turned = _turned(d, v)
    assert turned == pytest.approx(LIM.max_turn_rate * 1.0)


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_out_of_view_is_the_sonars_field_of_view_from_the_next_ping(compiled):
    rng = np.random.default_rng(5)
    cfg = SonarConfig(horizontal_fov_deg=50.0, vertical_fov_deg=30.0, range=1e6)
    fov = (cfg.horizontal_fov, cfg.vertical_fov)
    q, pts = rng.normal(size=3) * 10.0, rng.normal(size=(60, 3)) * 50.0
    cands = rng.normal(size=(200, 3)) * 5.0
    share = out_of_view(q, cands, 2.0, pts, fov, compiled=compiled)
    sonar = Sonar(cfg)
    expected = [
        np.mean(
            ~sonar.in_field_of_view(q + 2.0 * c, *yaw_pitch(c), pts) & ((pts - q - 2.0 * c) @ c > 0)
        )
        for c in cands
    ]
    np.testing.assert_allclose(share, expected, atol=1e-12)
    assert share.min() < share.max()
    wide = out_of_view(q, cands, 2.0, pts, (np.pi, np.pi), compiled=compiled)
    assert not wide.any()  # a 180 deg view loses only what falls behind


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_it_keeps_an_obstacle_of_unknown_velocity_in_view(compiled):
    # a blob 110 m off, 22 deg to starboard, velocity unknown (radius 2r): without the
    # flag the static clearance turns the vehicle to port, out of a 50 deg view
    rng = np.random.default_rng(4)
    bearing = np.radians(22.0)
    pts = Q + 110.0 * np.array([-np.sin(bearing), np.cos(bearing), 0.0])
    pts = pts + rng.normal(size=(40, 3)) * 4.0
    fov = (np.radians(50.0), np.radians(50.0))
    cfg = _config(compiled)
    s = situation(np.array([0.0, 10.0, 0.0]), pts, np.zeros(3), radius=20.0, cfg=cfg)
    s = dataclasses.replace(s, field_of_view=fov, safety_radius=10.0)
    unseen = {}
    for flagged in (False, True):
        unsure = np.full(len(pts), flagged)
        d = CostSearch()(dataclasses.replace(s, point_unsure=unsure))
        unseen[flagged] = out_of_view(Q, d.command[None], 1.0, pts, fov)[0]
        assert d.branch == "cost"
        assert d.details["chosen"]["watch"] == pytest.approx(unseen[flagged] if flagged else 0.0)
    assert unseen[True] < unseen[False]
    # first seen (its track not fitted yet): its clearance counts over the pings until
    # the fit only (110 m off: none), so it is kept in view more (Lemma 1 still holds
    # the vehicle off heading at it)
    first = np.ones(len(pts), dtype=bool)
    d = CostSearch()(dataclasses.replace(s, point_unsure=first, point_unfitted=first))
    assert d.details["chosen"]["unknown_clearance"] == 0.0
    assert d.details["chosen"]["clearance"] == 0.0 < unseen[True] - d.details["chosen"]["watch"]


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_unknown_clearance_is_the_clearance_until_a_first_fit(compiled):
    # points of tracks not fitted yet, in a narrow view: the clearance term's formula
    # over the next FIRST_FIT_PINGS + ESCAPE_STEPS steps (a sampled oracle), whatever
    # their distance (the far ones, left out, give 0 too)
    rng = np.random.default_rng(11)
    n, r = 40, 10.0
    pts = Q + [0.0, 60.0, 0.0] + rng.normal(size=(n, 3)) * 40.0
    vo = rng.normal(size=(n, 3)) * 2.0
    s = situation(np.array([0.0, 10.0, 0.0]), pts, vo, radius=r, cfg=_config(compiled))
    flags = np.ones(n, dtype=bool)
    narrow = (np.radians(50.0), np.radians(50.0))
    s = dataclasses.replace(s, field_of_view=narrow, point_unsure=flags, point_unfitted=flags)
    cands = rng.normal(size=(300, 3)) * 6.0
    got = CostSearch._unknown_clearance(s, cands, _first_seen(s))
    tau = np.linspace(0.0, (FIRST_FIT_PINGS + ESCAPE_STEPS) * s.dt, 2001)
    rel = (pts - Q)[None, :, None, :] - (cands[:, None, :] - vo[None])[:, :, None, :] * tau[
        None, None, :, None
    ]
    margin = (np.linalg.norm(rel, axis=-1).min(axis=2) - r).min(axis=1)
    np.testing.assert_allclose(got, np.clip(1.0 - margin / r, 0.0, None), atol=2e-3)
    assert 0 < np.count_nonzero(got) < len(got)
    # not first seen, or the view 180 deg both ways: no points of that term
    fitted = dataclasses.replace(s, point_unfitted=np.zeros(n, dtype=bool))
    wide = dataclasses.replace(s, field_of_view=(np.pi, np.pi))
    unknown = dataclasses.replace(s, point_unfitted=None)
    assert not any(len(_first_seen(x)) for x in (fitted, wide, unknown))


def test_looked_at_is_the_sonars_field_of_view_of_this_step():
    rng = np.random.default_rng(8)
    cfg = SonarConfig(horizontal_fov_deg=50.0, vertical_fov_deg=30.0, range=1e6)
    v = rng.normal(size=3) * 5.0
    cands = rng.normal(size=(400, 3)) * 5.0
    s = dataclasses.replace(
        situation(v, np.empty((0, 3)), np.zeros(3)),
        field_of_view=(cfg.horizontal_fov, cfg.vertical_fov),
    )
    got = looked_at(s, cands)
    expected = Sonar(cfg).in_field_of_view(Q, *yaw_pitch(v), Q + 100.0 * cands)
    np.testing.assert_array_equal(got, expected)
    assert 0 < got.sum() < len(cands)
    assert looked_at(dataclasses.replace(s, field_of_view=None), cands).all()
    # a view reaching the turn limit each way holds every command within it (Eq. 6)
    wide = SonarConfig(horizontal_fov_deg=140.0, vertical_fov_deg=140.0, range=1e6)
    off = np.arccos(cands @ v / np.linalg.norm(cands, axis=1) / np.linalg.norm(v))
    within = cands[off <= s.turn_limit]
    s = dataclasses.replace(s, field_of_view=(wide.horizontal_fov, wide.vertical_fov))
    assert 2 * s.turn_limit <= wide.horizontal_fov and len(within) > 10
    assert looked_at(s, within).all()
    assert Sonar(wide).in_field_of_view(Q, *yaw_pitch(v), Q + 100.0 * within).all()


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_it_turns_where_the_sonar_looked_while_that_is_safe(compiled):
    # the goal 90 deg to one side, one far point seen: the cheapest safe command turns at
    # the limit (69 deg), out of a 50 deg view into water no ping has shown
    cfg = _config(compiled)
    v = np.array([0.0, 10.0, 0.0])
    far = Q + np.array([[-300.0, 0.0, 0.0]])
    s = situation(v, far, np.zeros(3), goal=Q + np.array([400.0, 0.0, 0.0]), cfg=cfg)
    fov = np.radians(50.0)
    blind = CostSearch()(s)
    assert blind.details["chosen"]["safe"] and _turned(blind, v) > fov
    narrow = CostSearch()(dataclasses.replace(s, field_of_view=(fov, fov)))
    assert narrow.branch == "cost" and narrow.details["chosen"]["safe"]
    assert _turned(narrow, v) <= fov / 2 + 1e-9
    wide = CostSearch()(dataclasses.replace(s, field_of_view=(np.pi, np.pi)))
    np.testing.assert_array_equal(wide.command, blind.command)  # the paper's 180 deg view


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_with_nothing_safe_in_view_it_turns_out_of_it_rather_than_fall_back(compiled):
    # a disc of radius 40 m, 40 m ahead, fills the 50 deg view: every command the ping
    # looked along meets it, one turned further passes it
    cfg = _config(compiled)
    rng = np.random.default_rng(9)
    a, rho = rng.uniform(0.0, 2.0 * np.pi, 2000), 40.0 * np.sqrt(rng.uniform(size=2000))
    disc = Q + np.column_stack([rho * np.cos(a), np.full(2000, 40.0), rho * np.sin(a)])
    v = np.array([0.0, 10.0, 0.0])
    fov = np.radians(50.0)
    s = dataclasses.replace(situation(v, disc, np.zeros(3), cfg=cfg), field_of_view=(fov, fov))
    assert not s.checker.safe_mask(np.array([v])).any()
    d = CostSearch()(s)
    assert d.branch == "cost" and d.details["chosen"]["safe"]
    assert not looked_at(s, d.command[None])[0]


def _closest_to_goal(
    monkeypatch, slow: bool, steps: int = 60, view_range=None, abeam=25.0
) -> float:
    """Fly the evade3d goal command with nothing seen and a 50 deg view, from full speed
    with the goal ``abeam`` m to starboard (25: inside the 29 m circle of a 25 deg turn
    per step); ``view_range``: the sonar's range, known (so the view's edge is scanned)."""
    import evade3d.control.cost_search as cs

    if not slow:
        monkeypatch.setattr(cs, "goal_speed", lambda s, window, turn: window.high)
    fov = np.radians(50.0)
    q, v = Q + [0.0, 0.0, 40.0], np.array([0.0, LIM.max_speed, 0.0])  # scan: room to climb
    goal = q + np.array([abeam, 0.0, 0.0])
    search, closest = CostSearch(), np.inf
    for _ in range(steps):
        s = make_situation(
            q, v, goal, np.empty((0, 3)), np.empty((0, 3)), np.empty(0), LIM, CFG,
            safety_radius=10.0,
        )  # fmt: skip
        d = search(dataclasses.replace(s, field_of_view=(fov, fov), view_range=view_range))
        assert d.branch == "goal" and not limit_violations(v, d.command, LIM, 1.0)
        q, v = q + d.command, d.command
        closest = min(closest, float(np.linalg.norm(goal - q)))
    return closest


def test_the_goal_command_slows_to_reach_a_goal_inside_its_turning_circle(monkeypatch):
    assert _closest_to_goal(monkeypatch, slow=True) < 10.0  # the goal's tolerance
    assert _closest_to_goal(monkeypatch, slow=False) > 10.0  # measured before: it circled


def test_the_goal_command_slows_for_the_turn_its_scan_leaves_it(monkeypatch):
    # the dense sonar's view-edge scan (6.25 deg in yaw and pitch, to either side in
    # turn) leaves the goal command 12.5 of its 25 deg to steer by; the speed of a
    # 25 deg circle circled the goal (dense sweeps: `mixed` 79 of seed 9, 27-41 m off
    # it for the last 60 s)
    import evade3d.control.cost_search as cs

    scanned = {"view_range": 120.0, "abeam": 30.0}
    assert _closest_to_goal(monkeypatch, slow=True, **scanned) < 10.0
    whole_turn = cs.goal_speed

    def for_the_whole_turn(s, window, turn):
        return whole_turn(s, window, cs.CostSearch._goal_turn_limit(s))

    monkeypatch.setattr(cs, "goal_speed", for_the_whole_turn)
    assert _closest_to_goal(monkeypatch, slow=True, **scanned) > 20.0


def test_goal_speed_is_the_top_of_the_window_outside_the_circle():
    v = np.array([0.0, 10.0, 0.0])
    far = situation(v, np.empty((0, 3)), np.zeros(3), goal=Q + np.array([400.0, 0.0, 0.0]))
    near = dataclasses.replace(far, goal=Q + np.array([20.0, 0.0, 0.0]))
    ahead = dataclasses.replace(far, goal=Q + np.array([0.0, 30.0, 0.0]))
    turn = np.radians(25.0)
    assert goal_speed(far, far.window, turn) == far.window.high
    assert goal_speed(ahead, ahead.window, turn) == ahead.window.high
    # 20 m abeam: the circle of radius 20/2 m, 10·0.436/1 = 4.4 m/s, below the window
    assert goal_speed(near, near.window, turn) == near.window.low < near.window.high


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_with_nothing_safe_it_falls_back_where_the_sonar_looked(compiled):
    # a point 60 m abeam, widened to 150 m: every command is inside its sphere (unsafe),
    # none comes within r of the point itself; the goal 90 deg to the other side, so the
    # cost turns at the limit, out of a 50 deg view
    cfg = _config(compiled)
    v = np.array([0.0, 10.0, 0.0])
    abeam = Q + np.array([[-60.0, 0.0, 0.0]])
    side_goal = Q + np.array([400.0, 0.0, 0.0])
    s = situation(v, abeam, np.zeros(3), radius=150.0, goal=side_goal, cfg=cfg)
    s = dataclasses.replace(s, safety_radius=10.0)
    blind = CostSearch()(s)
    assert blind.branch == "fallback" and _turned(blind, v) > np.radians(25.0)
    fov = np.radians(50.0)
    narrow = CostSearch()(dataclasses.replace(s, field_of_view=(fov, fov)))
    assert narrow.branch == "fallback" and _turned(narrow, v) <= fov / 2 + 1e-9


def test_with_nothing_seen_the_goal_command_looks_along_the_goal_past_a_blind_axis():
    # the paper's sonar has no beam on its axis (10 rays: the nearest at ±9° in yaw and
    # pitch): the goal command is turned by that gap to either side in turn, so that a
    # beam looks along the goal direction at every ping; a sonar with a beam on
    # its axis (an odd count) flies straight at the goal
    v = np.array([0.0, 10.0, 0.0])  # heading at the goal
    paper = SonarConfig()
    gap = (paper.horizontal_fov / 20, paper.vertical_fov / 20)
    assert Evader(VEH).axis_gap == (0.0, 0.0)  # not told the sonar: no gap assumed
    told = Evader(VEH)
    told.use_sonar(paper)
    assert told.axis_gap == pytest.approx(gap)
    odd = Evader(VEH)
    odd.use_sonar(SonarConfig(horizontal_rays=11, vertical_rays=9))
    assert odd.axis_gap == (0.0, 0.0)
    dense = Evader(VEH)  # 128 x 128 beams over 50°: 0.2° gaps, a sphere of r seen ahead
    dense.use_sonar(SonarConfig(horizontal_fov_deg=50.0, vertical_fov_deg=50.0,
                                horizontal_rays=128, vertical_rays=128))  # fmt: skip
    assert dense.axis_gap == (0.0, 0.0)
    short = Evader(VEH)  # the paper's beams, a 40 m range: 40 m x sin 12.7° < 10 m
    short.use_sonar(SonarConfig(range=40.0))
    assert short.axis_gap == (0.0, 0.0)
    deep, goal = Q + [0.0, 0.0, 40.0], GOAL + [0.0, 0.0, 40.0]  # room to climb by 9°
    none = np.empty((0, 3))
    free = make_situation(deep, v, goal, none, none, np.empty(0), LIM, CFG, safety_radius=10.0)
    s = dataclasses.replace(free, axis_gap=gap, field_of_view=(np.pi, np.pi))
    goal_yaw, goal_pitch = yaw_pitch(goal - deep)
    search = CostSearch()
    turns = []
    for _ in range(4):
        d = search(s)
        assert d.branch == "goal"
        yaw, pitch = yaw_pitch(d.command)
        turns.append((yaw - goal_yaw, pitch - goal_pitch))
        assert not limit_violations(v, d.command, LIM, 1.0)
    assert np.allclose(turns, [gap, (-gap[0], -gap[1])] * 2)
    straight = CostSearch()(dataclasses.replace(s, axis_gap=(0.0, 0.0)))
    assert yaw_pitch(straight.command) == pytest.approx((goal_yaw, goal_pitch))
    far = np.array([[300.0, 50.0, 50.0]])  # something seen, far off the path
    seen = make_situation(
        deep, v, goal, far, np.zeros((1, 3)), np.full(1, 10.0), LIM, CFG, safety_radius=10.0
    )
    d = CostSearch()(dataclasses.replace(seen, axis_gap=gap))
    assert d.branch == "goal" and yaw_pitch(d.command) == pytest.approx((goal_yaw, goal_pitch))


def test_a_view_narrower_than_the_collision_cone_is_turned_past_its_edge():
    # an obstacle no faster than V on a collision course lies within asin(V / u) of the
    # heading, its surface asin(r / range) more at the range: the dense sonar's 25°
    # half-view misses 28° + 5° at full speed; turned by that gap (at most a quarter of
    # the goal command's turn), to either side in turn. The paper's 180° view needs none
    none = np.empty((0, 3))
    deep, goal = Q + [0.0, 0.0, 40.0], GOAL + [0.0, 0.0, 40.0]
    u, v_max, r, rng = VEH.max_speed, CFG.max_obstacle_speed, 10.0, 120.0
    free = make_situation(deep, np.array([0.0, u, 0.0]), goal, none, none, np.empty(0), LIM,
                          CFG, safety_radius=r)  # fmt: skip
    view = np.radians(60.0)  # a 30° half-view: 28.1° + 4.8° - 30° = 2.9° each way
    s = dataclasses.replace(free, field_of_view=(view, view), view_range=rng)
    want = np.arcsin(v_max / u) + np.arcsin(r / rng) - 0.5 * view
    assert 0.0 < want < 0.25 * 0.5 * view  # below the cap
    assert view_edge_gap(s, 0.5 * view) == pytest.approx((want, want))
    assert view_edge_gap(dataclasses.replace(s, view_range=None), 0.5 * view) == (0.0, 0.0)
    paper = dataclasses.replace(s, field_of_view=(np.pi, np.pi))
    assert view_edge_gap(paper, LIM.max_turn_rate) == (0.0, 0.0)
    slow = dataclasses.replace(s, velocity=np.array([0.0, 0.5 * v_max, 0.0]))
    assert view_edge_gap(slow, 0.5 * view) == pytest.approx((0.125 * view,) * 2)  # capped
    goal_yaw, goal_pitch = yaw_pitch(goal - deep)
    search, turns = CostSearch(), []
    for _ in range(4):
        d = search(s)
        assert d.branch == "goal" and not limit_violations(s.velocity, d.command, LIM, 1.0)
        yaw, pitch = yaw_pitch(d.command)
        turns.append((yaw - goal_yaw, pitch - goal_pitch))
    assert np.allclose(turns, [(want, want), (-want, -want)] * 2)
    off = dataclasses.replace(s, config=CFG.model_copy(update={"scan_unseen": False}))
    for plain in (paper, off):
        straight = CostSearch()(plain)
        assert yaw_pitch(straight.command) == pytest.approx((goal_yaw, goal_pitch))


@pytest.mark.parametrize("episode", [5, 137])
def test_an_obstacle_forgotten_behind_the_dense_sonars_view_is_seen_again(episode):
    # overtaking 5 and 137 of the dense sweep, seed 1: a cylinder left behind the 50°
    # view and forgotten came back at a constant 26-30° off the heading, outside the
    # 25° half-view, and hit the vehicle unseen (measured before view_edge_gap)
    from evade3d.evaluation.encounters import EncounterParams
    from evade3d.evaluation.sweep import Task, episode_scenario
    from evade3d.sim import simulate

    task = Task("nominal", "evade3d", "overtaking", episode)
    sc = episode_scenario(task, 1, EncounterParams(sonar="dense"))
    ep = simulate(sc, seed=sc.seed)
    assert ep.reached_goal and ep.min_clearance > sc.vehicle.safety_radius


def test_a_sphere_hidden_on_the_paper_sonars_axis_is_seen_and_passed():
    # head-on 335 of the sweep (seed 0, paper sonar): a 5 m sphere on the course, closing
    # at 14.4 m/s, between the beams 12.7° off the axis; flown straight at the goal it was
    # never hit before the collision (measured at 8e2886a; paper, vo, apf and none too)
    from evade3d.evaluation.sweep import Task, episode_scenario
    from evade3d.sim import simulate

    sc = episode_scenario(Task("nominal", "evade3d", "head-on", 335), 0)
    assert sc.obstacles[0].shape == "sphere" and sc.obstacles[0].radius < 5.1
    ep = simulate(sc, seed=sc.seed)
    seen = np.flatnonzero(np.isfinite(ep.sensed_distance))
    assert len(seen) and ep.sensed_distance[seen[0]] > 60.0  # seen far enough to turn
    assert ep.reached_goal and ep.min_clearance > sc.vehicle.safety_radius
