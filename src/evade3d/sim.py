"""The closed loop of Eq. (4) with the process noise of Eq. (28), and its result."""

from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evade3d.config import ScenarioConfig
from evade3d.control.controller import BRANCHES, Evader
from evade3d.control.limits import VehicleLimits, limit_violations
from evade3d.geometry import FloatArray, segment_point_distance, yaw_pitch
from evade3d.sonar import Ping, Sonar
from evade3d.world import World


@dataclass(frozen=True)
class Episode:
    """One simulated run. Per-step arrays have one row per control step k; ``positions``
    has one more row (the final position).

    time : (K,) s; positions : (K+1, 3) m; commands : (K, 3) m/s, the velocity flown
    from step k to k+1, with its speed, yaw and pitch : (K,); sensed_distance : (K,) m to
    the closest sensed point (nan when none); clearance : (K,) m, the true minimum
    distance to an obstacle surface along the step's segment; branch : (K,) str;
    collision_count : (K,); obstacle_velocity : (K, 3), v_O used by the controller;
    points : (P, 3) every sensed objectPoint, with points_step and points_obstacle : (P,);
    points_velocity : (P, 3) the velocity perception gave each point and points_updates : (P,)
    how many estimates it rested on (its track's registrations; for a perception without
    tracks, the accepted whole-cloud estimates so far); ping_missing : (K,) bool, the steps
    whose ping was dropped (``sonar.ping_dropout_rate``; the controller got points=None);
    collider : the index in ``World.obstacles`` (the scenario's order) of the obstacle hit,
    −1 without a collision.
    """

    scenario: ScenarioConfig
    seed: int
    time: FloatArray
    positions: FloatArray
    commands: FloatArray
    speed: FloatArray
    yaw: FloatArray
    pitch: FloatArray
    sensed_distance: FloatArray
    clearance: FloatArray
    branch: np.ndarray
    collision_count: np.ndarray
    obstacle_velocity: FloatArray
    limit_violation_count: np.ndarray
    points: FloatArray
    points_step: np.ndarray
    points_obstacle: np.ndarray
    reached_goal: bool
    collided: bool
    time_to_goal: float | None
    wall_time: float
    step_ms: FloatArray = field(default_factory=lambda: np.empty(0))  # (K,) controller ms/step
    points_velocity: FloatArray = field(default_factory=lambda: np.empty((0, 3)))
    points_updates: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    ping_missing: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=bool))
    explained: dict = field(default_factory=dict)  # step -> candidate grid (explain=True)
    collider: int = -1

    @property
    def steps(self) -> int:
        return len(self.time)

    @property
    def outcome(self) -> str:
        return "collision" if self.collided else "goal" if self.reached_goal else "timeout"

    @property
    def min_clearance(self) -> float:
        return float(self.clearance.min()) if self.steps else math.inf

    @property
    def path_length(self) -> float:
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary; what ``summary.json`` holds."""
        branches = {
            str(b): int(np.count_nonzero(self.branch == b))
            for b in dict.fromkeys([*BRANCHES, *self.branch])
        }
        return {
            "scenario": self.scenario.name,
            "seed": self.seed,
            "outcome": self.outcome,
            "reached_goal": self.reached_goal,
            "collided": self.collided,
            "min_clearance": self.min_clearance if math.isfinite(self.min_clearance) else None,
            "time_to_goal": self.time_to_goal,
            "steps": self.steps,
            "path_length": self.path_length,
            "shallowest_depth": float(self.positions[:, 2].min()),  # m, z (< 0: out of water)
            "limit_violations": int(self.limit_violation_count.sum()),
            "branches": branches,
            **self.side_flips(),
            **self.collider_sightings(),
            "wall_time": self.wall_time,
            **self.velocity_errors(),
        }

    def fallback_steps(self) -> int:
        """Steps at which the method had no command its own test accepts: a branch ending
        in ``fallback`` (Lemma 1 for ``paper`` and ``evade3d``; ``vo-fallback``,
        ``dwa-fallback``); 0 for methods without such a test (``none``, ``apf``)."""
        return sum(str(b).endswith("fallback") for b in self.branch)

    def collider_sightings(self) -> dict[str, int | float | None]:
        """What the sonar had seen of the obstacle hit: ``collider_pings``, the pings with
        a return from it (the colliding step's own included), and ``collider_last_seen_s``,
        the time from the last of them to the colliding step's ping (0: seen at it; None
        if never seen). Both None without a collision. A collision by an obstacle never
        or barely seen is one the sonar, not the decision, left no way out of."""
        if self.collider < 0:
            return {"collider_pings": None, "collider_last_seen_s": None}
        seen = np.unique(self.points_step[self.points_obstacle == self.collider])
        last = float(self.time[-1] - self.time[seen[-1]]) if len(seen) else None
        return {"collider_pings": len(seen), "collider_last_seen_s": last}

    def side_flips(self, min_offset: float = 1e-3) -> dict[str, int | float]:
        """Sign changes of the yaw offset (the command's yaw minus the previous one's, rad)
        on consecutive avoiding steps (any branch but the goal commands of Sec. 6)."""
        veh = self.scenario.vehicle
        psi0, _ = start_heading(
            np.array(veh.position), np.array(veh.velocity), np.array(self.scenario.goal.position)
        )
        yaw = np.concatenate([[psi0], self.yaw])
        offset = np.angle(np.exp(1j * np.diff(yaw)))
        sign = np.where(np.abs(offset) > min_offset, np.sign(offset), 0.0)
        avoiding = ~np.isin(self.branch, ("goal", "max-turn"))
        pairs = avoiding[1:] & avoiding[:-1] & (sign[1:] != 0) & (sign[:-1] != 0)
        flips = int(np.count_nonzero(pairs & (sign[1:] != sign[:-1])))
        n = int(avoiding.sum())
        return {"avoiding_steps": n, "side_flips": flips, "side_flip_rate": flips / n if n else 0.0}

    def velocity_errors(self, settle: int = 3) -> dict[str, dict[str, float] | None]:
        """Perceived velocity against the truth, over the points whose estimate rested on
        more than ``settle`` updates: ‖v̂ − v‖ on moving obstacles, ‖v̂‖ on static ones
        (m/s; median, p95 and the number of points; None without such points)."""
        truth = np.array([o.velocity for o in self.scenario.obstacles]).reshape(-1, 3)
        ok = (self.points_updates > settle) & (self.points_obstacle >= 0)  # no outliers
        v_true = truth[self.points_obstacle[ok]]
        err = np.linalg.norm(self.points_velocity[ok] - v_true, axis=1)
        moving = np.any(v_true != 0.0, axis=1)
        return {"moving_velocity_error": _stats(err[moving]), "static_speed": _stats(err[~moving])}


def _stats(x: FloatArray) -> dict[str, float] | None:
    if not len(x):
        return None
    return {"median": float(np.median(x)), "p95": float(np.quantile(x, 0.95)), "n": len(x)}


def process_noise(rng: np.random.Generator, strength: float) -> FloatArray:
    """Eq. (28): (rand(3) − 0.5)·n_p, uniform in a cube of side n_p."""
    return (rng.random(3) - 0.5) * strength


def random_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """The sonar's and the process noise's generators of a run, from ``SeedSequence(seed)``."""
    sonar_rng, process_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2)
    )
    return sonar_rng, process_rng


def dropout_stream(seed: int) -> np.random.Generator:
    """The ping-dropout generator of a run: a third child of ``SeedSequence(seed)``, so
    the sonar and process streams (the first two) are the same with or without faults."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2])


class Dropout:
    """Which pings are missing: one ``random()`` draw per ping, every ping (so the stream
    does not depend on the outcome); a draw below ``ping_dropout_rate`` starts a dropout
    that covers the pings with time < start + ``ping_dropout_burst`` (just this ping if 0).
    """

    def __init__(self, rate: float, burst: float, rng: np.random.Generator) -> None:
        self.rate, self.burst, self.rng = rate, burst, rng
        self._until = -math.inf

    def missing(self, t: float) -> bool:
        u = self.rng.random()
        if t < self._until - 1e-9:  # pings at start + k·dt, k·dt < burst
            return True
        if u < self.rate:
            self._until = t + self.burst
            return True
        return False


def start_heading(
    position: FloatArray, velocity: FloatArray, goal: FloatArray
) -> tuple[float, float]:
    """(ψ, θ) the sonar points at first: along the velocity, or toward the goal at rest."""
    if np.linalg.norm(velocity) > 0:
        return yaw_pitch(velocity)
    return yaw_pitch(goal - position)


@dataclass(frozen=True, eq=False)
class StepParams:
    """What one step of the closed loop needs besides the state, the command and the rng."""

    world: World
    dt: float  # s
    goal: FloatArray  # (3,) m
    goal_tolerance: float  # m
    collision_radius: float  # r_c, m
    process_noise: float  # n_p, m (Eq. 28)

    @classmethod
    def from_scenario(cls, scenario: ScenarioConfig) -> StepParams:
        return cls(
            world=World.from_configs(scenario.obstacles),
            dt=scenario.dt,
            goal=np.array(scenario.goal.position),
            goal_tolerance=scenario.goal.tolerance,
            collision_radius=scenario.vehicle.collision_radius,
            process_noise=scenario.vehicle.process_noise,
        )


@dataclass(frozen=True, eq=False)
class StepResult:
    """One step's outcome: the next position and what happened on the way to it."""

    position: FloatArray  # (3,) m, q_{k+1}
    clearance: float  # m, true minimum distance to a surface along the segment
    collided: bool  # clearance < r_c
    reached_goal: bool  # not collided, and the segment passes within the goal tolerance
    obstacle: int  # index in World.obstacles of the one nearest along it (-1: none)


def transition(
    position: FloatArray,
    command: FloatArray,
    time: float,
    rng: np.random.Generator,
    params: StepParams,
) -> StepResult:
    """Fly ``command`` (3,) m/s for one step from ``position`` (3,) m at ``time`` s.

    Eq. (4) with the process noise of Eq. (28) (draws ``rng.random(3)``); the collision
    test on the whole segment, moving obstacles moved; then the goal test.
    """
    dt = params.dt
    q_next = position + command * dt + process_noise(rng, params.process_noise)  # Eq. (28)
    clearance, nearest = params.world.min_distance_along(position, q_next, time, time + dt)
    collided = bool(clearance < params.collision_radius)
    reached = not collided and reaches_goal(position, q_next, params.goal, params.goal_tolerance)
    return StepResult(q_next, clearance, collided, reached, int(nearest))


def reaches_goal(a: FloatArray, b: FloatArray, goal: FloatArray, tolerance: float) -> bool:
    """The segment from ``a`` to ``b`` (3,) m passes within ``tolerance`` m of ``goal``
    (``segment_point_distance``). No point of it is nearer the goal than |g − a| − |b − a|:
    beyond the tolerance by a margin far above rounding, the answer is no, without it."""
    ga, ab = math.dist(goal.tolist(), a.tolist()), math.dist(a.tolist(), b.tolist())
    if ga - ab > tolerance + 1e-6 * (ga + ab + tolerance) + 1e-9:
        return False
    return bool(segment_point_distance(a, b, goal[None, :])[0] <= tolerance)


def simulate(scenario: ScenarioConfig, seed: int | None = None, explain: bool = False) -> Episode:
    """Run the scenario in closed loop from its start until goal, collision or max_time.

    seed : root of the run's randomness (defaults to the scenario's ``seed``); the sonar
    and the process noise draw from two generators spawned from ``SeedSequence(seed)``.
    explain : keep the candidate grid of a few telling steps (``Episode.explained``),
    for methods that report one (``evade3d``); the run itself is unchanged.
    """
    seed = scenario.seed if seed is None else int(seed)
    sonar_rng, process_rng = random_streams(seed)
    son = scenario.sonar
    dropout = (
        Dropout(son.ping_dropout_rate, son.ping_dropout_burst, dropout_stream(seed))
        if son.ping_dropout_rate > 0.0
        else None
    )
    params = StepParams.from_scenario(scenario)
    world = params.world
    sonar = Sonar(scenario.sonar)
    veh = scenario.vehicle
    evader = Evader(veh, scenario.controller, scenario.dt, scenario.goal.designated_depth)
    evader.use_sonar(scenario.sonar)
    evader.explain = explain
    grids: dict[int, dict] = {}
    limits = VehicleLimits.from_config(veh)
    dt = scenario.dt
    goal = params.goal
    n_max = math.ceil(scenario.max_time / dt - 1e-9)

    positions = np.empty((n_max + 1, 3))
    commands = np.empty((n_max, 3))
    sensed = np.full(n_max, np.nan)
    clearance = np.empty(n_max)
    branch = np.empty(n_max, dtype=object)
    counts = np.empty(n_max, dtype=np.int64)
    v_obs = np.empty((n_max, 3))
    violations = np.zeros(n_max, dtype=np.int64)
    step_ms = np.empty(n_max)
    missing = np.zeros(n_max, dtype=bool)
    pts, pts_step, pts_obs, pts_vel, pts_upd = [], [], [], [], []
    estimates = 0  # accepted whole-cloud estimates, for a perception without tracks

    q = np.array(veh.position, dtype=float)
    v = np.array(veh.velocity, dtype=float)
    psi, theta = start_heading(q, v, goal)
    positions[0] = q
    reached = collided = False
    time_to_goal = None
    collider = -1
    start = wallclock.perf_counter()
    k = 0
    while k < n_max:
        t = k * dt
        ping = sonar.ping(world, q, psi, theta, t, sonar_rng)  # drawn even if dropped
        if dropout is not None and dropout.missing(t):
            missing[k] = True
            ping = Ping(np.empty((0, 3)), *(np.empty(0, dtype=np.int64),) * 2, np.empty(0))
        tic = wallclock.perf_counter()
        cmd, rec = evader.step(t, q, v, None if missing[k] else ping.points, goal)
        if "grid" in rec.details and rec.branch != "goal":
            grids[k] = rec.details["grid"]
        step_ms[k] = (wallclock.perf_counter() - tic) * 1e3
        moved = transition(q, cmd, t, process_rng, params)  # Eqs. (4), (28)
        q_next = moved.position

        commands[k] = cmd
        branch[k] = rec.branch
        counts[k] = rec.collision_count
        v_obs[k] = rec.obstacle_velocity
        violations[k] = len(limit_violations(v, cmd, limits, dt))
        if len(ping.points):
            sensed[k] = float(np.linalg.norm(ping.points - q, axis=1).min())
            pts.append(ping.points)
            pts_step.append(np.full(len(ping.points), k))
            pts_obs.append(ping.obstacle_ids)
            estimates += rec.motion_status == "estimated"
            n = len(ping.points)
            pts_vel.append(
                rec.details.get("point_velocities", np.tile(rec.obstacle_velocity, (n, 1)))
            )
            pts_upd.append(rec.details.get("point_track_updates", np.full(n, estimates)))
        clearance[k] = moved.clearance
        positions[k + 1] = q_next
        k += 1
        if moved.collided:
            collided, collider = True, moved.obstacle
            break
        if moved.reached_goal:
            reached, time_to_goal = True, k * dt
            break
        q, v = q_next, cmd
        if np.linalg.norm(v) > 0:
            psi, theta = yaw_pitch(v)
    wall = wallclock.perf_counter() - start

    speed = np.linalg.norm(commands[:k], axis=1)
    yp = np.array([yaw_pitch(c) for c in commands[:k]]).reshape(-1, 2)
    return Episode(
        scenario=scenario,
        seed=seed,
        time=np.arange(k) * dt,
        positions=positions[: k + 1].copy(),
        commands=commands[:k].copy(),
        speed=speed,
        yaw=yp[:, 0].copy(),
        pitch=yp[:, 1].copy(),
        sensed_distance=sensed[:k].copy(),
        clearance=clearance[:k].copy(),
        branch=branch[:k].astype(str),
        collision_count=counts[:k].copy(),
        obstacle_velocity=v_obs[:k].copy(),
        limit_violation_count=violations[:k].copy(),
        points=np.concatenate(pts) if pts else np.empty((0, 3)),
        points_step=np.concatenate(pts_step) if pts else np.empty(0, dtype=np.int64),
        points_obstacle=np.concatenate(pts_obs) if pts else np.empty(0, dtype=np.int64),
        reached_goal=reached,
        collided=collided,
        time_to_goal=time_to_goal,
        wall_time=wall,
        step_ms=step_ms[:k].copy(),
        points_velocity=np.concatenate(pts_vel) if pts else np.empty((0, 3)),
        points_updates=np.concatenate(pts_upd) if pts else np.empty(0, dtype=np.int64),
        ping_missing=missing[:k].copy(),
        explained=_telling_steps(grids, branch[:k].astype(str), clearance[:k]),
        collider=collider,
    )


def _telling_steps(grids: dict[int, dict], branch: np.ndarray, clearance: FloatArray) -> dict:
    """The grids of the first and last avoiding steps, the first fallback and the
    step of least clearance (those that have a grid)."""
    if not grids:
        return {}
    steps = sorted(grids)
    fallback = [k for k in steps if branch[k] == "fallback"]
    tight = min(steps, key=lambda k: clearance[k])
    keep = sorted({steps[0], steps[-1], tight, *fallback[:1]})
    return {k: grids[k] for k in keep}
