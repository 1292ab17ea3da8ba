"""Randomized encounter scenarios by class, valid by construction.

Every encounter shares one layout: the vehicle starts at (0, 0, depth) heading east
(+y) at the paper's 6.3 m/s; the goal is ``course_length`` metres east at the same
depth. Classes:

- ``static-field``: boxes, vertical cylinders and spheres scattered around the straight
  line from start to goal (``density`` obstacles per 100 m of course).
- ``gap``: a wall across the course (±``wall_half_width`` wide, from the surface to
  ``wall_depth``) with one rectangular window, ``window`` (thin wall) or ``tunnel``
  (a thick wall: the window is a passage 60–150 m long); the window is offset from the
  straight line at random, so the straight line is often blocked.
- ``head-on``, ``crossing-right``, ``crossing-left``, ``overtaking``: one moving obstacle
  (sphere, cylinder or box, at a speed up to ``max_obstacle_speed``) on a collision
  course: it reaches the point where a vehicle flying straight at ``nominal_speed``
  would be after ``meeting_time`` seconds, give or take a miss distance smaller than
  its own half size. ``crossing-right`` comes from the vehicle's starboard side (−x
  when heading east in NED), ``crossing-left`` from port; the crossing angle is 60–120°.
  In ``overtaking`` the vehicle overtakes a slower obstacle ahead going its way, on a
  course converging at 10–30° (a course parallel to the vehicle's would run over the
  goal later, which the validity rule below forbids).
- ``mixed``: a static field at half density and one moving encounter of a random type.
  Obstacles do not meet one another: the moving one may pass through a still one (in
  about half of the episodes, somewhere in ``max_time``, mostly far from the vehicle).

Valid by construction: obstacles are drawn again (rejection sampling, same stream)
until the start is at least ``start_clearance`` from every surface at t = 0 and a
moving obstacle does not come within it during the first ``start_guard_time``
seconds, and the goal stays at least ``goal_clearance`` from every obstacle over the
whole run (``min_distance_along`` of a point that does not move), so a goal is
never swallowed by an obstacle passing over it; then ``check_scenario_geometry`` runs.

Randomness: episode i of a class draws from ``SeedSequence(root).spawn(len(CLASSES))[c]
.spawn(n)[i]`` (c the class's index in :data:`CLASSES`, whatever classes a sweep
selects), so an episode's scenario does not depend on the other classes or methods
of the sweep. The simulation seed is the first 32-bit word of that child's state;
it is written as the scenario's ``seed`` so ``evade3d run FILE`` replays the episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from evade3d.config import (
    BoxConfig,
    ControllerConfig,
    CylinderConfig,
    ScenarioConfig,
    SonarConfig,
    SphereConfig,
    VehicleConfig,
)
from evade3d.errors import InputError
from evade3d.scenario import check_scenario_geometry, controller_config
from evade3d.world import World, obstacle_from_config

CLASSES = (
    "static-field",
    "gap",
    "head-on",
    "crossing-right",
    "crossing-left",
    "overtaking",
    "mixed",
)
MOVING_CLASSES = ("head-on", "crossing-right", "crossing-left", "overtaking")
_MAX_DRAWS = 1000  # rejection sampling gives up past this many tries per obstacle


# sonar presets: the paper's (10 x 10 beams over 180 x 180 deg) and a dense one like a
# Coda Octopus Echoscope (128 x 128 over 50 x 50 deg, as scenarios/paper-*-dense.toml)
SONARS: dict[str, dict[str, float | int]] = {
    "paper": {},
    "dense": {
        "horizontal_rays": 128,
        "vertical_rays": 128,
        "horizontal_fov_deg": 50.0,
        "vertical_fov_deg": 50.0,
    },
}


@dataclass(frozen=True)
class EncounterParams:
    """Knobs of the generator (SI units). Defaults are the paper's vehicle and sonar."""

    course_length: float = 450.0  # m, start to goal (the paper's is 452 m)
    depth: float = 50.0  # m, start and goal depth
    density: float = 1.5  # static obstacles per 100 m of course
    size_range: tuple[float, float] = (10.0, 40.0)  # m, obstacle sizes (radius ×2, edges)
    max_obstacle_speed: float = ControllerConfig().max_obstacle_speed  # m/s
    min_obstacle_speed: float = 1.0  # m/s
    min_obstacle_extent: float = 0.0  # m, told the controller (0: nothing dropped as noise)
    controller: tuple[tuple[str, Any], ...] = ()  # more [controller] keys of every episode
    detection_range: float = SonarConfig().range  # m, the sonar's range
    sonar: str = "paper"  # a key of SONARS: the beams and field of view
    nominal_speed: float = VehicleConfig().max_speed  # m/s, for the collision course
    meeting_time: tuple[float, float] = (15.0, 30.0)  # s, when the courses would meet
    window_size: tuple[float, float] = (30.0, 60.0)  # m, side of the gap's window
    window_offset: float = 40.0  # m, largest offset of the window from the straight line
    tunnel_length: tuple[float, float] = (60.0, 150.0)  # m
    wall_half_width: float = 250.0  # m
    wall_depth: float = 200.0  # m
    start_clearance: float = 30.0  # m, 3r: nothing this close to the start
    start_guard_time: float = 5.0  # s
    goal_clearance: float = 20.0  # m, r + goal tolerance
    max_time: float = 300.0  # s

    def __post_init__(self) -> None:
        for name in ("course_length", "detection_range", "nominal_speed", "max_time"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                raise InputError(f"{name} must be a positive finite number")
        if not 0.0 < self.min_obstacle_speed <= self.max_obstacle_speed:
            raise InputError("need 0 < min_obstacle_speed <= max_obstacle_speed")
        if self.sonar not in SONARS:
            raise InputError(f"unknown sonar {self.sonar!r}; known: {', '.join(SONARS)}")
        if self.density < 0.0:
            raise InputError("density must be >= 0")
        if not 0.0 <= self.min_obstacle_extent <= self.size_range[0]:
            raise InputError(
                f"min_obstacle_extent = {self.min_obstacle_extent} m: need 0 <= it <= the "
                f"smallest obstacle size, size_range[0] = {self.size_range[0]} m"
            )
        keys = dict(self.controller)  # pairs or a mapping, kept as sorted pairs (hashable)
        object.__setattr__(self, "controller", tuple(sorted(keys.items())))
        for key, owner in _SET_ELSEWHERE.items():
            if key in keys:
                raise InputError(f"controller key {key!r}: set by {owner}")
        controller_config(keys, "EncounterParams.controller")


_SET_ELSEWHERE = {  # [controller] keys an episode takes from elsewhere
    "method": "the method flown (evade3d sweep --methods)",
    "max_obstacle_speed": "EncounterParams.max_obstacle_speed (the obstacles' top speed too)",
    "min_obstacle_extent": "EncounterParams.min_obstacle_extent (--min-obstacle-extent)",
}


def episode_seeds(root: int, cls: str, n: int) -> list[np.random.SeedSequence]:
    """The n child seed sequences of class ``cls`` under ``root``."""
    c = class_index(cls)
    return np.random.SeedSequence(root).spawn(len(CLASSES))[c].spawn(n)


def class_index(cls: str) -> int:
    try:
        return CLASSES.index(cls)
    except ValueError:
        raise InputError(f"unknown encounter class {cls!r}; known: {', '.join(CLASSES)}") from None


def simulation_seed(seq: np.random.SeedSequence) -> int:
    """The episode's simulation seed: the first 32-bit word of the sequence's state."""
    return int(seq.generate_state(1, np.uint32)[0])


def generate(
    cls: str,
    seq: np.random.SeedSequence,
    params: EncounterParams | None = None,
    method: str = "paper",
    name: str | None = None,
) -> ScenarioConfig:
    """The scenario of one episode: class ``cls``, drawn from ``seq``, flown by ``method``.

    The obstacles depend on (cls, seq, params) only, never on the method.
    """
    p = params or EncounterParams()
    class_index(cls)
    rng = np.random.default_rng(seq)
    start = np.array([0.0, 0.0, p.depth])
    goal = np.array([0.0, p.course_length, p.depth])
    obstacles: list = []
    if cls in ("static-field", "mixed"):
        density = p.density if cls == "static-field" else p.density / 2.0
        count = int(rng.poisson(density * p.course_length / 100.0))
        for _ in range(count):
            obstacles.append(_draw(lambda: _static(rng, p), start, goal, p))
    if cls == "gap":
        obstacles.extend(_gap(rng, p))
    if cls in MOVING_CLASSES or cls == "mixed":
        kind = cls if cls != "mixed" else MOVING_CLASSES[int(rng.integers(len(MOVING_CLASSES)))]
        obstacles.append(_draw(lambda: _moving(rng, p, kind), start, goal, p))
    seed = simulation_seed(seq)
    spawn = "-".join(str(k) for k in seq.spawn_key)
    cfg = ScenarioConfig(
        name=name or f"{cls}-{spawn}",
        description=(
            f"evade3d.evaluation.encounters class {cls!r}, SeedSequence(entropy={seq.entropy}, "
            f"spawn_key={tuple(seq.spawn_key)}), simulation seed {seed}"
        ),
        max_time=p.max_time,
        seed=seed,
        vehicle=VehicleConfig(position=tuple(start), velocity=(0.0, 6.3, 0.0)),
        goal={"position": tuple(goal)},
        sonar=SonarConfig(range=p.detection_range, **SONARS[p.sonar]),
        controller=ControllerConfig(
            method=method,
            max_obstacle_speed=p.max_obstacle_speed,
            min_obstacle_extent=p.min_obstacle_extent,
            **dict(p.controller),
        ),
        obstacles=obstacles,
    )
    check_scenario_geometry(cfg, cfg.name)
    return cfg


# ---------------------------------------------------------------------------
# Drawing obstacles
# ---------------------------------------------------------------------------


def _f(x) -> float:
    return float(x)


def _vec(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _shape(rng: np.random.Generator, p: EncounterParams, center, velocity=(0.0, 0.0, 0.0)):
    """A random box, vertical cylinder or sphere of size in ``size_range``."""
    lo, hi = p.size_range
    kind = int(rng.integers(3))
    if kind == 0:
        return BoxConfig(
            shape="box", center=_vec(center), size=_vec(rng.uniform(lo, hi, 3)), velocity=velocity
        )
    if kind == 1:
        return CylinderConfig(
            shape="cylinder",
            center=_vec(center),
            radius=_f(rng.uniform(lo, hi) / 2.0),
            height=_f(rng.uniform(lo, 3.0 * hi)),
            velocity=velocity,
        )
    return SphereConfig(
        shape="sphere", center=_vec(center), radius=_f(rng.uniform(lo, hi) / 2.0), velocity=velocity
    )


def _static(rng: np.random.Generator, p: EncounterParams):
    """A static obstacle near the straight line: lateral and vertical spread ~ one size."""
    spread = p.size_range[1]
    center = (
        rng.normal(0.0, spread),
        rng.uniform(0.1, 0.95) * p.course_length,
        p.depth + rng.normal(0.0, spread / 2.0),
    )
    return _shape(rng, p, center)


def _moving(rng: np.random.Generator, p: EncounterParams, kind: str):
    """One obstacle on a collision course with a vehicle flying straight at nominal speed."""
    t_meet = rng.uniform(*p.meeting_time)
    meet_y = min(p.nominal_speed * t_meet, 0.8 * p.course_length)
    t_meet = meet_y / p.nominal_speed
    if kind == "overtaking":  # slower than the vehicle, going its way
        top = min(p.max_obstacle_speed, 0.5 * p.nominal_speed)
        speed = rng.uniform(min(p.min_obstacle_speed, top), top)
        angle = math.radians(rng.uniform(10.0, 30.0)) * (1.0 if rng.integers(2) else -1.0)
        direction = np.array([math.sin(angle), math.cos(angle), 0.0])
    else:
        speed = rng.uniform(p.min_obstacle_speed, p.max_obstacle_speed)
        if kind == "head-on":
            angle = math.pi
        else:
            angle = math.radians(rng.uniform(60.0, 120.0))  # from the vehicle's heading
        # port (+x, north) is to the left of a vehicle heading east
        side = -1.0 if kind == "crossing-left" else 1.0  # +1: comes from starboard, moves north
        direction = np.array([side * math.sin(angle), math.cos(angle), 0.0])
    velocity = speed * direction
    shape = _shape(rng, p, (0.0, 0.0, 0.0), _vec(velocity))
    half = _half_size(shape)
    miss = rng.uniform(-0.5, 0.5, 2) * half  # lateral and vertical miss, inside its size
    meet = np.array([miss[0], meet_y, p.depth + miss[1]])
    center = meet - velocity * t_meet
    return shape.model_copy(update={"center": _vec(center)})


def _half_size(shape) -> float:
    if shape.shape == "box":
        return float(min(shape.size)) / 2.0
    return float(shape.radius)


def _gap(rng: np.random.Generator, p: EncounterParams) -> list:
    """Four boxes framing one window: a thin wall, or a tunnel (a thick one)."""
    tunnel = bool(rng.integers(2))
    thickness = rng.uniform(*p.tunnel_length) if tunnel else rng.uniform(5.0, 20.0)
    y = rng.uniform(0.35, 0.65) * p.course_length
    y = min(y, p.course_length - thickness / 2.0 - p.goal_clearance - 10.0)
    w, h = rng.uniform(*p.window_size), rng.uniform(*p.window_size)
    cx = rng.uniform(-p.window_offset, p.window_offset)
    cz = p.depth + rng.uniform(-p.window_offset, p.window_offset) / 2.0
    cz = float(np.clip(cz, h / 2.0 + 5.0, p.wall_depth - h / 2.0 - 5.0))
    X, Z = p.wall_half_width, p.wall_depth
    x0, x1, z0, z1 = cx - w / 2.0, cx + w / 2.0, cz - h / 2.0, cz + h / 2.0

    def box(xa, xb, za, zb):
        return BoxConfig(
            shape="box",
            center=(_f((xa + xb) / 2.0), _f(y), _f((za + zb) / 2.0)),
            size=(_f(xb - xa), _f(thickness), _f(zb - za)),
        )

    return [box(-X, x0, 0.0, Z), box(x1, X, 0.0, Z), box(x0, x1, 0.0, z0), box(x0, x1, z1, Z)]


def _draw(make, start, goal, p: EncounterParams):
    """``make()`` again until the obstacle keeps clear of the start and the goal."""
    for _ in range(_MAX_DRAWS):
        cfg = make()
        if _clear(cfg, start, goal, p):
            return cfg
    raise InputError("could not draw an obstacle clear of the start and goal; loosen the params")


def _clear(cfg, start, goal, p: EncounterParams) -> bool:
    world = World((obstacle_from_config(cfg),))
    if world.signed_distance(start[None, :], 0.0)[0] < p.start_clearance:
        return False
    if world.min_distance_along(start, start, 0.0, p.start_guard_time)[0] < p.start_clearance:
        return False
    return world.min_distance_along(goal, goal, 0.0, p.max_time)[0] >= p.goal_clearance
