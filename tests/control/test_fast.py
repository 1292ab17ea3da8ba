"""The fast and compiled checkers decide exactly as the literal reference; thinning is
conservative."""

import numpy as np
import pytest

from evade3d.config import BoxConfig, ControllerConfig, SonarConfig, SphereConfig, VehicleConfig
from evade3d.control import paper
from evade3d.control.compiled import CompiledChecker
from evade3d.control.controller import CHECKERS, Evader
from evade3d.control.cost_search import CostSearch
from evade3d.control.fast import FastChecker
from evade3d.control.limits import VehicleLimits, speed_window
from evade3d.control.safety import LemmaChecker
from evade3d.control.search import algorithm1_candidates, algorithm2_candidates
from evade3d.control.thinning import thin_cloud
from evade3d.sonar import Sonar
from evade3d.world import World

from ..situations import make_situation

PROBLEMS = 1000
EXACT = pytest.mark.parametrize("checker", [FastChecker, CompiledChecker], ids=["fast", "compiled"])


def _cloud(rng, q, heading, n):
    """Points on a few random surfaces and blobs ahead of the vehicle, 5–110 m away."""
    parts = []
    if rng.random() < 0.4:  # a wide wall across the heading, open above or below
        side = np.cross(heading, [0.0, 0.0, 1.0])
        side /= max(np.linalg.norm(side), 1e-9)
        up = np.cross(side, heading)
        uv = rng.uniform([-150.0, -rng.uniform(5, 40)], [150.0, rng.uniform(5, 40)], (n, 2))
        ahead = q + rng.uniform(15.0, 60.0) * heading
        parts.append(ahead + uv[:, :1] * side + uv[:, 1:] * up)
    for _ in range(int(rng.integers(1, 4))):
        k = max(1, n // 3)
        kind = rng.integers(3)
        dist = rng.uniform(5.0, 110.0)
        centre = q + dist * (heading + 0.6 * rng.normal(size=3))
        if kind == 0:  # a plane patch facing the vehicle
            a, b = np.linalg.qr(rng.normal(size=(3, 3)))[0][:, :2].T
            uv = rng.uniform(-40.0, 40.0, size=(k, 2))
            parts.append(centre + uv[:, :1] * a + uv[:, 1:] * b)
        elif kind == 1:  # a sphere surface
            d = rng.normal(size=(k, 3))
            parts.append(centre + rng.uniform(3, 25) * d / np.linalg.norm(d, axis=1)[:, None])
        else:  # a blob
            parts.append(centre + rng.normal(size=(k, 3)) * rng.uniform(0.5, 15.0))
    pts = np.concatenate(parts)[:n]
    return pts + rng.normal(scale=0.05, size=pts.shape)


def _problem(rng, i):
    """A random decision problem: cloud, per-point velocities and radii, state, limits."""
    vmax = rng.uniform(3.0, 15.0)
    vmin = rng.uniform(0.2, 0.8) * vmax
    limits = VehicleLimits(vmin, vmax, rng.uniform(0.5, 3.0), rng.uniform(0.2, 1.5))
    speed = rng.uniform(0.5 * vmin, 1.2 * vmax)
    d = rng.normal(size=3)
    v = speed * d / np.linalg.norm(d)
    q = rng.normal(size=3) * 100.0
    n = int(rng.integers(0, 400))
    pts = _cloud(rng, q, v / speed, n) if n else np.empty((0, 3))
    kind = i % 4
    if kind == 0:  # the paper's perception: one velocity for the whole cloud
        vel = np.broadcast_to(rng.normal(size=3) * rng.uniform(0, 4), (len(pts), 3))
    elif kind == 1:  # tracks: a few velocities
        vel = (rng.normal(size=(3, 3)) * 3.0)[rng.integers(0, 3, size=len(pts))]
    elif kind == 2:  # static
        vel = np.zeros((len(pts), 3))
    else:  # every point its own velocity (binned groups)
        vel = rng.normal(size=(len(pts), 3))
    radii = np.full(len(pts), rng.uniform(2.0, 12.0))
    if i % 3 == 0:
        radii = radii * rng.uniform(1.0, 1.8, size=len(pts))
    config = ControllerConfig(
        horizon_steps=int(rng.integers(5, 90)),
        grid=int(rng.integers(2, 11)),
        max_collision_count=int(rng.integers(0, 120)),
    )
    goal = q + rng.normal(size=3) * 300.0
    return q, v, pts, vel, radii, limits, config, goal


def _situation(problem, checker_type, dt=1.0):
    q, v, pts, vel, radii, limits, config, goal = problem
    return make_situation(
        q,
        v,
        goal,
        pts,
        vel,
        radii,
        limits,
        config,
        checker_type,
        safety_radius=float(radii.min()) if len(radii) else 10.0,
        dt=dt,
        depth_preference=int(np.sign(q[0])) if q[1] > 0 else 0,
    )


def test_compiled_is_the_default_and_every_checker_is_registered():
    assert CHECKERS["fast"] is FastChecker and CHECKERS["compiled"] is CompiledChecker
    assert ControllerConfig().implementation == "compiled"
    assert Evader().checker_type is CompiledChecker


@EXACT
def test_fast_decides_as_reference_on_random_problems(checker):
    rng = np.random.default_rng(20220815)
    branches = {}
    for i in range(PROBLEMS):
        problem = _problem(rng, i)
        ref = paper.decide(_situation(problem, LemmaChecker))
        fast = paper.decide(_situation(problem, checker))
        assert np.array_equal(fast.command, ref.command), i
        assert (fast.branch, fast.collision_count, fast.candidates_checked) == (
            ref.branch,
            ref.collision_count,
            ref.candidates_checked,
        ), i
        branches[ref.branch] = branches.get(ref.branch, 0) + 1
    # the problems reach every stage of the search, not only the goal command
    assert all(branches.get(b, 0) >= 30 for b in ("goal", "algorithm-1", "algorithm-2"))
    assert branches.get("fallback", 0) >= 30


@EXACT
def test_counts_match_reference_on_every_candidate(checker):
    rng = np.random.default_rng(7)
    for i in range(150):
        problem = _problem(rng, i)
        s = _situation(problem, LemmaChecker)
        cands = algorithm2_candidates(s.psi, s.theta, s.window, s.turn_limit, s.config.grid)
        fast = _situation(problem, checker).checker
        np.testing.assert_array_equal(
            fast.counts(cands.velocities), s.checker.counts(cands.velocities)
        )
        assert fast.first_safe(cands.velocities) == s.checker.first_safe(cands.velocities)
        np.testing.assert_array_equal(
            fast.safe_mask(cands.velocities), s.checker.safe_mask(cands.velocities)
        )


@EXACT
def test_borderline_points_are_decided_bit_for_bit_alike(checker):
    # points placed at distance r (to rounding) from candidate segments
    rng = np.random.default_rng(3)
    r, horizon = 10.0, 80.0
    q = np.array([3.0, -7.0, 40.0])
    window = speed_window(6.0, VehicleLimits(1.2, 12.75, 2.0, 1.2), 1.0)
    cands = algorithm1_candidates(0.3, 0.1, window, 1.2, 10).velocities
    pts = []
    for c in cands[rng.integers(0, len(cands), 300)]:
        d = c * horizon
        side = np.cross(d, rng.normal(size=3))
        side /= np.linalg.norm(side)
        pts.append(q + rng.uniform(0.05, 0.95) * d + r * side)
    pts = np.array(pts)
    vel = np.zeros_like(pts)
    radii = np.full(len(pts), r)
    ref = LemmaChecker(q, pts, vel, radii, horizon, 1000)
    fast = checker(q, pts, vel, radii, horizon, 1000)
    np.testing.assert_array_equal(fast.counts(cands), ref.counts(cands))
    assert fast.first_safe(cands) == ref.first_safe(cands)


@pytest.mark.parametrize(
    "case",
    ["empty", "inside", "zero-displacement", "far", "many-velocities", "max-count-0"],
)
@EXACT
def test_edge_cases_match_reference(case, checker):
    rng = np.random.default_rng(11)
    q = np.zeros(3)
    pts = rng.normal(size=(200, 3)) * 30.0
    vel = np.broadcast_to(np.array([1.0, 0.0, 0.0]), (200, 3))
    cands = rng.normal(size=(300, 3)) * 3.0
    radii, max_count = np.full(200, 10.0), 100
    if case == "empty":
        pts, vel, radii = np.empty((0, 3)), np.empty((0, 3)), np.empty(0)
    elif case == "inside":
        pts = rng.normal(size=(200, 3)) * 3.0
    elif case == "zero-displacement":
        cands[::3] = vel[0]
    elif case == "far":
        pts = pts + np.array([1e6, -3e5, 2e4])
        cands = cands * 1e4
    elif case == "many-velocities":
        vel = rng.normal(size=(200, 3))
    else:
        max_count = 0
    ref = LemmaChecker(q, pts, vel, radii, 80.0, max_count)
    fast = checker(q, pts, vel, radii, 80.0, max_count)
    np.testing.assert_array_equal(fast.counts(cands), ref.counts(cands))
    assert fast.first_safe(cands) == ref.first_safe(cands)
    assert fast.first_safe(cands[:0]) is ref.first_safe(cands[:0]) is None


def test_compiled_implementation_makes_the_same_evade3d_decisions():
    # the compiled cost terms equal numpy's to rounding: the same choice on every problem
    rng = np.random.default_rng(99)
    for i in range(300):
        q, v, pts, vel, radii, limits, config, goal = _problem(rng, i)
        decisions = []
        for impl, checker in (("fast", FastChecker), ("compiled", CompiledChecker)):
            cfg = config.model_copy(update={"implementation": impl, "method": "evade3d"})
            s = _situation((q, v, pts, vel, radii, limits, cfg, goal), checker)
            decisions.append(CostSearch()(s))
        a, b = decisions
        assert np.array_equal(a.command, b.command), i
        assert a.branch == b.branch and a.collision_count == b.collision_count, i
        assert a.details["chosen"]["cost"] == pytest.approx(b.details["chosen"]["cost"], rel=1e-9)


@EXACT
def test_dense_clouds_match_reference(checker):
    # sonar-like clouds of 2,000–6,000 points: the octree paths, several velocity groups
    rng = np.random.default_rng(5)
    for i in range(6):
        q, v, _pts, _vel, _radii, limits, config, goal = _problem(rng, i)
        n = int(rng.integers(2_000, 6_000))
        pts = _cloud(rng, q, v / np.linalg.norm(v), n)
        vel = (rng.normal(size=(4, 3)) * 2.0)[rng.integers(0, 4, size=len(pts))]
        radii = np.full(len(pts), rng.uniform(2.0, 12.0))
        problem = (q, v, pts, vel, radii, limits, config, goal)
        s = _situation(problem, LemmaChecker)
        cands = algorithm2_candidates(s.psi, s.theta, s.window, s.turn_limit, 4).velocities
        fast = _situation(problem, checker).checker
        np.testing.assert_array_equal(fast.counts(cands), s.checker.counts(cands))
        np.testing.assert_array_equal(fast.safe_mask(cands), s.checker.safe_mask(cands))


# -- thinning: the one approximation ------------------------------------------------

SCENE = [
    BoxConfig(shape="box", center=(0.0, 75.0, 30.0), size=(300.0, 50.0, 60.0)),
    BoxConfig(shape="box", center=(-40.0, 25.0, 30.0), size=(20.0, 100.0, 60.0)),
    BoxConfig(shape="box", center=(40.0, 25.0, 30.0), size=(20.0, 100.0, 60.0)),
    BoxConfig(shape="box", center=(0.0, 50.0, 150.0), size=(400.0, 400.0, 20.0)),
    SphereConfig(shape="sphere", center=(12.0, 35.0, 45.0), radius=6.0),
]


def test_small_clouds_pass_through_untouched():
    pts = np.random.default_rng(0).normal(size=(1000, 3))
    out, thinning = thin_cloud(pts, max_points=1000)
    assert out is pts and thinning.inflation == 0.0 and thinning.details == {}


def test_thinning_keeps_every_point_within_the_inflation():
    pts = np.random.default_rng(1).normal(size=(50_000, 3)) * 20.0
    out, thinning = thin_cloud(pts, max_points=5_000)
    assert 0 < len(out) <= 5_000
    assert thinning.details["thinned"]["points_in"] == 50_000
    from scipy.spatial import cKDTree

    nearest, _ = cKDTree(out).query(pts)
    assert nearest.max() <= thinning.inflation


POSES = [(0.0, 10.0, 45.0, 0.0), (5.0, 0.0, 40.0, 0.4)]


def _thinned_vs_full(pose):
    """Accepted candidates with the full cloud and with the cloud thinned 15x (as 10^6
    points are to MAX_POINTS), for a static and a moving v_O. The ping (~90k points,
    0.2° beams) has the density of a 10^6-point ping. The full cloud is checked with
    FastChecker, identical to the reference by the tests above (the reference takes
    minutes here)."""
    x, y, z, yaw_offset = pose
    world = World.from_configs(SCENE)
    sonar = Sonar(
        SonarConfig(
            horizontal_fov_deg=70.0,
            vertical_fov_deg=70.0,
            horizontal_rays=350,
            vertical_rays=350,
        )
    )
    q = np.array([x, y, z])
    psi = np.pi / 2 + yaw_offset
    pts = sonar.ping(world, q, psi, 0.0, 0.0, np.random.default_rng(5)).points
    thin, thinning = thin_cloud(pts, max_points=len(pts) // 15)
    assert thinning.inflation > 0.0
    window = speed_window(4.0, VehicleLimits(1.2, 12.75, 2.0, 1.2), 1.0)
    cands = np.concatenate(
        [
            algorithm1_candidates(psi, 0.0, window, 1.2, 10).velocities,
            algorithm2_candidates(psi, 0.0, window, 1.2, 10).velocities,
        ]
    )
    out = []
    for u in (np.zeros(3), np.array([0.5, -1.0, 0.2])):
        full = FastChecker(
            q, pts, np.broadcast_to(u, pts.shape), np.full(len(pts), 10.0), 80.0, 100
        ).counts(cands)
        radii = np.full(len(thin), 10.0 + thinning.inflation)
        approx = FastChecker(q, thin, np.broadcast_to(u, thin.shape), radii, 80.0, 100).counts(
            cands
        )
        out.append((full == 0, approx == 0))
    return out


@pytest.mark.parametrize("pose", POSES)
def test_thinned_cloud_never_accepts_what_the_full_cloud_rejects(pose):
    for accepted_full, accepted_thin in _thinned_vs_full(pose):
        assert not np.any(accepted_thin & ~accepted_full)
        assert accepted_thin.any()  # not everything rejected


@pytest.mark.xfail(
    strict=True,
    reason="not met: thinning 15x widens r by ~0.8 m and rejects 2-4 % more candidates "
    "(1.1 % even at 2x); only clouds above MAX_POINTS are thinned",
)
@pytest.mark.parametrize("pose", POSES)
def test_thinned_cloud_rejects_at_most_one_percent_more(pose):
    for accepted_full, accepted_thin in _thinned_vs_full(pose):
        assert np.count_nonzero(accepted_full & ~accepted_thin) <= 0.01 * len(accepted_full)


def test_a_million_points_are_thinned_not_refused():
    rng = np.random.default_rng(2)
    d = rng.normal(size=(1_000_000, 3))
    q = np.array([0.0, 50.0, 10.0])
    pts = q + np.array([0.0, 60.0, 0.0]) + 30.0 * d / np.linalg.norm(d, axis=1)[:, None]
    evader = Evader(VehicleConfig(), ControllerConfig(perception="paper"))
    cmd, rec = evader.step(0.0, q, np.array([0.0, 6.3, 0.0]), pts, [0.0, 500.0, 50.0])
    info = rec.details["thinned"]
    assert info["points_in"] == 1_000_000 and info["points_kept"] == rec.points_used
    assert rec.points_used <= 65_536 and info["radius_inflation_m"] > 0.0
    assert np.all(np.isfinite(cmd))


def test_compiled_cell_bounds_are_numpys_to_rounding():
    # numpy's reduceat sums in another order; the traversal's margin (>= 1 mm) covers it
    from evade3d.control import _kernels
    from evade3d.control.fast import cell_stats

    rng = np.random.default_rng(11)
    p = rng.normal(size=(3_000, 3)) * 40.0
    r = rng.uniform(4.0, 9.0, size=3_000)
    v = rng.normal(size=(3_000, 3))
    start = np.r_[0, np.sort(rng.choice(np.arange(1, 3_000), size=400, replace=False))]
    u = v[start] + 0.01
    for ours, numpys in zip(
        _kernels.cell_stats(start, p, r, v, u, 80.0),
        cell_stats(start, p, r, v, u, 80.0),
        strict=True,
    ):
        np.testing.assert_allclose(ours, numpys, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("distinct", [5, 500])
def test_compiled_velocity_groups_are_numpys_renumbered(distinct):
    from evade3d.control.fast import _velocity_groups

    rng = np.random.default_rng(distinct)
    v = rng.normal(size=(distinct, 3))[rng.integers(0, distinct, size=4_000)] * 3.0
    ours, our_v = _velocity_groups(v, compiled=True)
    theirs, their_v = _velocity_groups(v)
    assert len(our_v) == len(their_v)
    # the same partition: a one-to-one map between the labels, and the same velocities
    pairs = np.unique(np.column_stack([ours, theirs]), axis=0)
    assert len(pairs) == len(our_v)
    np.testing.assert_array_equal(our_v[pairs[:, 0]], their_v[pairs[:, 1]])
