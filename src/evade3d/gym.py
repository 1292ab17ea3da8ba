"""A Gymnasium environment over the simulator: ``evade3d/Evasion-v0``.

Importing this module registers the environment (``pip install 'evade3d[gym]'``)::

    import gymnasium as gym
    import evade3d.gym  # noqa: F401  (registers evade3d/Evasion-v0)

    env = gym.make("evade3d/Evasion-v0", scenario="paper-2")
    obs, info = env.reset(seed=0)

The environment is the closed loop of :func:`evade3d.sim.simulate` with the agent in
the controller's place: the same world, sonar pings (Eq. 29), process noise (Eq. 28),
collision test along each step (``World.min_distance_along``) and goal test, through
the same :func:`evade3d.sim.transition`, and the same random streams
(:func:`evade3d.sim.random_streams`). Driving it with :class:`evade3d.Evader` on
``info["points"]`` reproduces ``simulate(scenario, seed)`` exactly.

Frames and units: inertial NED (x north, y east, z down), metres, seconds, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from evade3d.config import ScenarioConfig, SonarConfig
from evade3d.control.limits import (
    TOLERANCE,
    VehicleLimits,
    speed_window,
    turn_limit,
)
from evade3d.errors import InputError
from evade3d.geometry import FloatArray, angle_between, rot_yaw_pitch, yaw_pitch
from evade3d.scenario import load_scenario
from evade3d.sim import StepParams, random_streams, start_heading, transition
from evade3d.sonar import Sonar

ENV_ID = "evade3d/Evasion-v0"
DEFAULT_SCENARIO = "paper-2"


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward (see :class:`EvasionEnv`)."""

    goal: float = 10.0  # added on reaching the goal
    collision: float = 10.0  # subtracted on a collision
    step_cost: float = 0.01  # subtracted every step


def clip_command(
    previous: ArrayLike, action: ArrayLike, limits: VehicleLimits, dt: float
) -> tuple[FloatArray, bool]:
    """The command nearest in spirit to ``action`` that the vehicle can fly after ``previous``.

    The direction is turned toward ``action`` by at most α·dt from ``previous``
    (Eq. 6), in the plane of the two; the speed is clipped into the window of Eq. (17)
    (``speed_window``). A zero action keeps the previous direction. An action already
    within the limits (with the tolerance of ``limit_violations``) is returned
    unchanged, bit for bit.

    Parameters
    ----------
    previous : (3,) float
        Velocity flown in the last step [m/s].
    action : (3,) float
        Requested velocity [m/s].

    Returns
    -------
    command : (3,) float
        Velocity to fly [m/s].
    clipped : bool
        True if the command differs from the action.
    """
    prev = np.asarray(previous, dtype=np.float64)
    act = np.asarray(action, dtype=np.float64)
    if act.shape != (3,) or not np.all(np.isfinite(act)):
        raise InputError(f"action must be 3 finite numbers, got {act.tolist()}")
    s_prev, s_act = float(np.linalg.norm(prev)), float(np.linalg.norm(act))
    window = speed_window(s_prev, limits, dt)
    slack = TOLERANCE * max(1.0, limits.max_speed)
    alpha = turn_limit(limits, dt)
    speed_ok = window.low - slack <= s_act <= window.high + slack
    turn_ok = s_act > 0.0 and angle_between(prev, act) <= alpha + TOLERANCE
    if speed_ok and turn_ok:
        return act, False
    speed = min(max(s_act, window.low), window.high)
    if s_act == 0.0:
        direction = prev / s_prev if s_prev > 0.0 else np.array([1.0, 0.0, 0.0])
    elif s_prev == 0.0 or angle_between(prev, act) <= alpha + TOLERANCE:
        direction = act / s_act
    else:
        direction = _turn_toward(prev / s_prev, act / s_act, alpha)
    return speed * direction, True


def _turn_toward(u: FloatArray, target: FloatArray, angle: float) -> FloatArray:
    """Unit vector at ``angle`` from unit ``u``, in the plane of ``u`` and unit ``target``."""
    perp = target - (target @ u) * u
    n = float(np.linalg.norm(perp))
    if n < 1e-12:  # target opposite to u: turn in the horizontal plane (or toward north)
        perp = np.cross(np.array([0.0, 0.0, 1.0]), u)
        if np.linalg.norm(perp) < 1e-12:
            perp = np.array([1.0, 0.0, 0.0])
        n = float(np.linalg.norm(perp))
    return math.cos(angle) * u + math.sin(angle) * (perp / n)


def range_image(
    points: ArrayLike, position: ArrayLike, psi: float, theta: float, sonar: SonarConfig
) -> FloatArray:
    """A point cloud as a range image over the sonar's azimuth × elevation grid.

    Each point goes into the cell of its azimuth and elevation in the body frame of
    (ψ, θ) (the sonar's bins: ``horizontal_rays`` equal bins over the horizontal field
    of view, ``vertical_rays`` over the vertical one); a cell holds the smallest range
    of its points, clipped to ``sonar.range``, and ``sonar.range`` where it has none.
    Points outside the field of view are left out.

    Parameters
    ----------
    points : (n, 3) float
        Inertial points [m].
    position : (3,) float
        Sonar position [m].

    Returns
    -------
    (vertical_rays, horizontal_rays) float
        Ranges [m]; row 0 is the lowest elevation, column 0 the leftmost azimuth (port).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    img = np.full((sonar.vertical_rays, sonar.horizontal_rays), float(sonar.range))
    if not len(pts):
        return img
    body = (pts - np.asarray(position, dtype=np.float64)) @ rot_yaw_pitch(psi, theta)
    horiz = np.hypot(body[:, 0], body[:, 1])
    az = np.arctan2(body[:, 1], body[:, 0])
    el = np.arctan2(-body[:, 2], horiz)
    rng = np.minimum(np.hypot(horiz, body[:, 2]), sonar.range)
    i_az = np.floor((az + sonar.horizontal_fov / 2) / (sonar.horizontal_fov / img.shape[1]))
    i_el = np.floor((el + sonar.vertical_fov / 2) / (sonar.vertical_fov / img.shape[0]))
    keep = (i_az >= 0) & (i_az < img.shape[1]) & (i_el >= 0) & (i_el < img.shape[0])
    np.minimum.at(img, (i_el[keep].astype(np.intp), i_az[keep].astype(np.intp)), rng[keep])
    return img


def _resolve(scenario: ScenarioConfig | str | Path | None) -> ScenarioConfig:
    if scenario is None:
        scenario = DEFAULT_SCENARIO
    if isinstance(scenario, ScenarioConfig):
        return scenario
    bundled = Path(str(resources.files("evade3d") / "scenarios" / f"{scenario}.toml"))
    return load_scenario(bundled if bundled.is_file() else scenario)


class EvasionEnv(gymnasium.Env):
    """Reach the goal without collision, seeing obstacles only through the sonar.

    Parameters
    ----------
    scenario : ScenarioConfig, path of a scenario file, or a bundled scenario's name
        (default ``"paper-2"``). Its ``seed`` is not used: ``reset(seed=...)`` seeds.
    reward : RewardWeights
        Weights of the reward terms.

    Observation (``Dict``, float64)
        ``position`` (3,) m and ``velocity`` (3,) m/s, the vehicle state (the velocity
        is the command flown in the last step; the sonar points along it);
        ``goal`` (3,) m; ``ranges`` (vertical_rays, horizontal_rays) m, the current
        ping as a range image over the sonar's beam grid in the body frame
        (:func:`range_image`; ``sonar.range`` where nothing was seen).
    Action (``Box`` (3,), m/s)
        The velocity command. It is clipped to the vehicle's limits before it is
        flown (:func:`clip_command`: speed window of Eq. 17, turn of at most α·dt).
    Reward
        ``(‖g − q_k‖ − ‖g − q_{k+1}‖) / (max_speed·dt)`` (progress toward the goal,
        within [−1, 1] for a flown command, plus process noise) ``− step_cost``,
        ``+ goal`` on reaching the goal, ``− collision`` on a collision.
    Episode end
        ``terminated`` on reaching the goal (the step's segment passes within
        ``goal.tolerance``) or on a collision (true clearance along the step below
        ``vehicle.collision_radius``); ``truncated`` when ``max_time`` is reached.
    Info
        ``time`` s; ``points`` (n, 3) the current ping's points (inertial, what a
        controller such as :class:`evade3d.Evader` takes); after a step also
        ``command`` (3,) the velocity flown, ``clipped``, ``clearance`` m,
        ``collided``, ``reached_goal``.
    Randomness
        ``reset(seed=s)`` draws the sonar and process noise from
        ``random_streams(s)``, exactly as ``simulate(scenario, seed=s)``; ``reset()``
        without a seed draws the next root seed from the environment's generator.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        scenario: ScenarioConfig | str | Path | None = None,
        reward: RewardWeights | None = None,
    ) -> None:
        self.scenario = _resolve(scenario)
        self.reward_weights = reward or RewardWeights()
        sc = self.scenario
        self.params = StepParams.from_scenario(sc)
        self.sonar = Sonar(sc.sonar)
        self.limits = VehicleLimits.from_config(sc.vehicle)
        self.max_steps = math.ceil(sc.max_time / sc.dt - 1e-9)
        vec = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {
                "position": vec,
                "velocity": vec,
                "goal": vec,
                "ranges": spaces.Box(
                    0.0,
                    sc.sonar.range,
                    shape=(sc.sonar.vertical_rays, sc.sonar.horizontal_rays),
                    dtype=np.float64,
                ),
            }
        )
        s = sc.vehicle.max_speed
        self.action_space = spaces.Box(-s, s, shape=(3,), dtype=np.float64)
        self._k = 0
        self._done = True

    # -- gymnasium API -------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, FloatArray], dict[str, Any]]:
        super().reset(seed=seed)
        root = int(seed) if seed is not None else int(self.np_random.integers(2**63))
        self._sonar_rng, self._process_rng = random_streams(root)
        veh = self.scenario.vehicle
        self._q = np.array(veh.position, dtype=float)
        self._v = np.array(veh.velocity, dtype=float)
        self._psi, self._theta = start_heading(self._q, self._v, self.params.goal)
        self._k = 0
        self._done = False
        obs, points = self._sense()
        return obs, {"time": 0.0, "points": points}

    def step(
        self, action: ArrayLike
    ) -> tuple[dict[str, FloatArray], float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("the episode has ended: call reset() first")
        p = self.params
        cmd, clipped = clip_command(self._v, action, self.limits, p.dt)
        t = self._k * p.dt
        moved = transition(self._q, cmd, t, self._process_rng, p)  # Eqs. (4), (28)
        w = self.reward_weights
        reward = (
            float(np.linalg.norm(p.goal - self._q) - np.linalg.norm(p.goal - moved.position))
            / (self.limits.max_speed * p.dt)
            - w.step_cost
            + (w.goal if moved.reached_goal else 0.0)
            - (w.collision if moved.collided else 0.0)
        )
        self._q, self._v, self._k = moved.position, cmd, self._k + 1
        if np.linalg.norm(cmd) > 0:
            self._psi, self._theta = yaw_pitch(cmd)
        terminated = moved.collided or moved.reached_goal
        truncated = not terminated and self._k >= self.max_steps
        self._done = terminated or truncated
        obs, points = self._sense()
        info = {
            "time": self._k * p.dt,
            "points": points,
            "command": cmd.copy(),
            "clipped": clipped,
            "clearance": float(moved.clearance),
            "collided": moved.collided,
            "reached_goal": moved.reached_goal,
        }
        return obs, reward, terminated, truncated, info

    # -- internals -----------------------------------------------------------------

    def _sense(self) -> tuple[dict[str, FloatArray], FloatArray]:
        t = self._k * self.params.dt
        ping = self.sonar.ping(
            self.params.world, self._q, self._psi, self._theta, t, self._sonar_rng
        )
        obs = {
            "position": self._q.copy(),
            "velocity": self._v.copy(),
            "goal": self.params.goal.copy(),
            "ranges": range_image(
                ping.points, self._q, self._psi, self._theta, self.scenario.sonar
            ),
        }
        return obs, ping.points


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="evade3d.gym:EvasionEnv")

__all__ = ["ENV_ID", "EvasionEnv", "RewardWeights", "clip_command", "range_image"]
