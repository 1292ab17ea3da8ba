import numpy as np

from evade3d import ControllerConfig, Evader
from evade3d.baselines.vo import ray_clearance_sq, vo_counts

Q = np.array([0.0, 50.0, 10.0])
V = np.array([0.0, 6.0, 0.0])


def test_ray_distance_matches_brute_force_sampling():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(20, 3)) * 50
    u = rng.normal(size=(7, 20, 3))
    d2 = ray_clearance_sq(p, u)
    t = np.linspace(0.0, 400.0, 400_001)
    for m in range(7):
        for n in range(20):
            brute = np.min(np.sum((t[:, None] * u[m, n] - p[n]) ** 2, axis=1))
            assert d2[m, n] <= brute + 1e-9
            assert d2[m, n] >= brute - 1e-3 * max(1.0, brute)


def test_zero_relative_velocity_is_in_the_vo_only_when_already_within_r():
    pts = np.array([[3.0, 0.0, 0.0], [30.0, 0.0, 0.0]])
    vel = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    counts = vo_counts(np.zeros(3), np.array([[1.0, 0.0, 0.0]]), pts, vel, np.full(2, 10.0))
    assert counts.tolist() == [1]


def test_infinite_horizon_forbids_a_point_beyond_the_papers_horizon():
    far = np.array([[0.0, 50.0 + 2000.0, 10.0]])  # 2 km ahead: > s_max·k_p·dt = 1020 m
    goal = np.array([0.0, 1500.0, 10.0])
    _, paper = Evader().step(0.0, Q, V, far, goal)
    cmd, vo = Evader(controller=ControllerConfig(method="vo")).step(0.0, Q, V, far, goal)
    assert paper.branch == "goal"  # Lemma 1 over 80 s: the goal command is safe
    assert vo.branch == "vo" and vo.details["vo_count"] == 0
    assert abs(cmd[0]) > 0.0 or abs(cmd[2]) > 0.0  # it deviates from the straight line


def test_moving_point_on_collision_course_is_in_the_vo_and_a_slower_one_is_not():
    # a point crossing from the right (x < 0) meets the vehicle at (0, 130) after 10 s
    pts = np.array([[-60.0, 130.0, 10.0]])
    vel = np.array([[6.0, 0.0, 0.0]])
    cands = np.array([[0.0, 8.0, 0.0], [0.0, 4.0, 0.0], [0.0, -8.0, 0.0]])
    assert vo_counts(Q, cands, pts, vel, np.array([10.0])).tolist() == [1, 0, 0]


def test_compiled_counts_equal_numpy_counts_on_random_problems():
    rng = np.random.default_rng(7)
    every = []
    for _ in range(300):
        n, m = int(rng.integers(1, 60)), int(rng.integers(1, 40))
        q = rng.normal(size=3) * 20.0
        pts = q + rng.normal(size=(n, 3)) * rng.uniform(5.0, 80.0)
        vel = rng.normal(size=(n, 3)) * rng.uniform(0.0, 6.0) * (rng.random(n) < 0.6)[:, None]
        cands = rng.normal(size=(m, 3)) * 8.0
        cands[: m // 4] = vel[rng.integers(0, n, m // 4)]  # zero relative velocity rows
        radii = rng.uniform(1.0, 15.0, n)
        numpy_counts = vo_counts(q, cands, pts, vel, radii)
        assert vo_counts(q, cands, pts, vel, radii, compiled=True).tolist() == (
            numpy_counts.tolist()
        )
        every.append(numpy_counts / n)
    share = np.concatenate(every)
    assert 0.1 < np.mean(share == 0.0) < 0.9  # free candidates and blocked ones alike
    assert np.mean((share > 0.0) & (share < 1.0)) > 0.1  # partly blocked ones too


def test_vo_decides_the_same_with_the_compiled_counts():
    pts = np.array([[0.0, 90.0, 10.0], [3.0, 95.0, 12.0], [-60.0, 130.0, 10.0]])
    goal = np.array([0.0, 600.0, 10.0])
    records = []
    for implementation in ("compiled", "reference"):
        config = ControllerConfig(method="vo", implementation=implementation)
        records.append(Evader(controller=config).step(0.0, Q, V, pts, goal))
    (cmd_c, rec_c), (cmd_r, rec_r) = records
    assert rec_c.branch == rec_r.branch and rec_c.branch.startswith("vo")
    assert cmd_c.tolist() == cmd_r.tolist()
    assert rec_c.details["vo_count"] == rec_r.details["vo_count"]
