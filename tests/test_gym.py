import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="the gym extra: pip install 'evade3d[gym]'")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from evade3d import Evader  # noqa: E402
from evade3d.config import ScenarioConfig, SonarConfig, SphereConfig  # noqa: E402
from evade3d.control.limits import VehicleLimits, limit_violations  # noqa: E402
from evade3d.gym import ENV_ID, EvasionEnv, clip_command, range_image  # noqa: E402
from evade3d.sim import simulate  # noqa: E402


def small(**kw) -> ScenarioConfig:
    base = dict(
        name="small",
        max_time=40.0,
        obstacles=[SphereConfig(shape="sphere", center=(0.0, 200.0, 30.0), radius=20.0)],
    )
    base.update(kw)
    return ScenarioConfig(**base)


def rollout(env, seed, actions_seed=0, steps=15):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(actions_seed)
    out = [(obs, 0.0, False, False, info)]
    for _ in range(steps):
        step = env.step(rng.uniform(-12.0, 12.0, 3))
        out.append(step)
        if step[2] or step[3]:
            break
    return out


# check_env's advice, not failures: the action is in m/s (not normalised to [-1, 1]) and
# positions are unbounded
ADVISORY = ("symmetric and normalized", "minimum value is -infinity", "maximum value is infinity")


def test_registered_and_passes_check_env():
    env = gymnasium.make(ENV_ID, scenario=small())
    assert isinstance(env.unwrapped, EvasionEnv)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in ADVISORY)]
    assert unexpected == []


def test_default_scenario_is_bundled_paper_2():
    env = gymnasium.make(ENV_ID)
    assert env.unwrapped.scenario.name == "paper-2"
    obs, _ = env.reset(seed=0)
    assert obs["ranges"].shape == (10, 10)


def test_same_seed_same_rollout_exactly():
    a = rollout(EvasionEnv(small()), seed=4)
    b = rollout(EvasionEnv(small()), seed=4)
    assert len(a) == len(b)
    for (oa, ra, ta, ua, ia), (ob, rb, tb, ub, ib) in zip(a, b, strict=True):
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])
        assert (ra, ta, ua) == (rb, tb, ub)
        np.testing.assert_array_equal(ia["points"], ib["points"])
    c = rollout(EvasionEnv(small()), seed=5)
    assert not np.array_equal(a[3][0]["position"], c[3][0]["position"])


def test_evader_in_the_env_reproduces_simulate():
    sc = small(max_time=120.0)
    ep = simulate(sc, seed=2)
    env = EvasionEnv(sc)
    obs, info = env.reset(seed=2)
    evader = Evader(sc.vehicle, sc.controller, sc.dt, sc.goal.designated_depth)
    evader.use_sonar(sc.sonar)  # as simulate tells it
    positions, clipped, done, k = [obs["position"]], [], False, 0
    while not done:
        cmd, _ = evader.step(
            k * sc.dt, obs["position"], obs["velocity"], info["points"], obs["goal"]
        )
        obs, _, terminated, truncated, info = env.step(cmd)
        positions.append(obs["position"])
        clipped.append(info["clipped"])
        done, k = terminated or truncated, k + 1
    np.testing.assert_array_equal(np.array(positions), ep.positions)
    assert not any(clipped)
    assert terminated == (ep.reached_goal or ep.collided)
    assert info["reached_goal"] == ep.reached_goal


def test_truncated_at_the_time_limit_terminated_on_collision():
    env = EvasionEnv(small(max_time=3.0))
    env.reset(seed=0)
    ends = [env.step(np.array([0.0, 6.3, 0.0]))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))
    crash = small(
        vehicle={"velocity": (0.0, 12.0, 0.0), "process_noise": 0.0},
        obstacles=[SphereConfig(shape="sphere", center=(0.0, 85.0, 10.0), radius=20.0)],
    )
    env = EvasionEnv(crash)
    env.reset(seed=0)
    for _ in range(10):
        _, reward, terminated, truncated, info = env.step(np.array([0.0, 12.0, 0.0]))
        if terminated:
            break
    assert info["collided"] and terminated and not truncated
    assert reward < -5.0


def test_clipped_commands_meet_every_limit():
    sc = small()
    limits = VehicleLimits.from_config(sc.vehicle)
    rng = np.random.default_rng(0)
    n_clipped = 0
    for _ in range(300):
        prev = rng.normal(size=3)
        prev *= rng.uniform(limits.min_speed, limits.max_speed) / np.linalg.norm(prev)
        action = rng.normal(size=3) * rng.uniform(0.0, 20.0) * (rng.random() > 0.05)
        cmd, clipped = clip_command(prev, action, limits, sc.dt)
        assert limit_violations(prev, cmd, limits, sc.dt) == ()
        n_clipped += clipped
        if not clipped:
            assert np.array_equal(cmd, action)
    assert 0 < n_clipped < 300
    ok = np.array([0.0, 6.0, 0.5])
    cmd, clipped = clip_command(np.array([0.0, 6.3, 0.0]), ok, limits, sc.dt)
    assert not clipped and np.array_equal(cmd, ok)


def test_range_image_puts_a_point_in_its_beam_cell():
    cfg = SonarConfig()
    q = np.array([0.0, 0.0, 10.0])
    # straight ahead (north), heading north and level: the cells around azimuth 0
    img = range_image(np.array([[50.0, 0.1, 9.9], [200.0, 0.0, 10.0]]), q, 0.0, 0.0, cfg)
    assert img.shape == (cfg.vertical_rays, cfg.horizontal_rays)
    assert np.count_nonzero(img < cfg.range) == 1
    i, j = np.argwhere(img < cfg.range)[0]
    assert (i, j) == (5, 5)  # just above the horizon, just right of ahead
    assert img[i, j] == pytest.approx(np.hypot(50.0, np.hypot(0.1, 0.1)))
    assert np.all(range_image(np.empty((0, 3)), q, 0.0, 0.0, cfg) == cfg.range)
