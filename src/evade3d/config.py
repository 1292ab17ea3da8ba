"""Validated configuration models: one per component, nested in a scenario.

Every key is in SI units and radians, except keys whose name ends in ``_deg``.
Defaults are the values of Kim 2022, Section 7. Unknown keys, wrong types,
non-finite numbers and out-of-range values are errors (see ``scenario.py``
for how they are reported with the file and key path).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict, model_validator

Real = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Positive = Annotated[float, Strict(), Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Strict(), Field(ge=0.0, allow_inf_nan=False)]
Probability = Annotated[float, Strict(), Field(ge=0.0, le=1.0, allow_inf_nan=False)]
PositiveInt = Annotated[int, Strict(), Field(ge=1)]
Vec3 = tuple[Real, Real, Real]
Size3 = tuple[Positive, Positive, Positive]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


class Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class VehicleConfig(Model):
    """Initial state and hardware limits, Eqs. (4)–(6), (17), (28)."""

    position: Vec3 = (0.0, 50.0, 10.0)
    velocity: Vec3 = (0.0, 6.3, 0.0)
    min_speed: Positive = 1.2
    max_speed: Positive = 12.75
    max_accel: Positive = 2.0
    max_turn_rate: Positive = 1.2
    safety_radius: Positive = 10.0
    collision_radius: Positive = 5.0
    process_noise: NonNegative = 1.0

    @model_validator(mode="after")
    def _check(self) -> VehicleConfig:
        if self.min_speed > self.max_speed:
            raise ValueError(f"min_speed = {self.min_speed} exceeds max_speed = {self.max_speed}")
        if self.collision_radius > self.safety_radius:
            raise ValueError(
                f"collision_radius = {self.collision_radius} exceeds "
                f"safety_radius = {self.safety_radius}"
            )
        return self


class GoalConfig(Model):
    position: Vec3 = (0.0, 500.0, 50.0)
    tolerance: Positive = 10.0
    designated_depth: Real | None = None


class SonarConfig(Model):
    """Forward-looking 3D sonar, Section 7 and Eq. (29)."""

    range: Positive = 120.0
    horizontal_fov_deg: Annotated[float, Strict(), Field(gt=0.0, le=360.0)] = 180.0
    vertical_fov_deg: Annotated[float, Strict(), Field(gt=0.0, le=180.0)] = 180.0
    horizontal_rays: PositiveInt = 10
    vertical_rays: PositiveInt = 10
    noise_std: NonNegative = 0.05
    detection_rate: Probability = 0.95
    # sensor faults (issue 6; 0 = nominal): sim.py drops pings, sonar.py adds outliers
    ping_dropout_rate: Probability = 0.0  # probability that a ping is missing (starts a dropout)
    ping_dropout_burst: NonNegative = 0.0  # s, a dropout lasts this long; 0 = single pings
    outlier_rate: Probability = 0.0  # fraction of rays returning a uniform random range

    @property
    def horizontal_fov(self) -> float:
        return math.radians(self.horizontal_fov_deg)

    @property
    def vertical_fov(self) -> float:
        return math.radians(self.vertical_fov_deg)


class ControllerConfig(Model):
    """Sections 4–6. ``icp_*`` beyond the paper's Th_ICP and k_d are choices of this project."""

    method: Literal["paper", "evade3d", "none", "apf", "vo", "dwa"] = "evade3d"  # METHODS
    perception: Literal["paper", "tracked"] = "tracked"  # obstacle motion (perception/)
    implementation: Literal["reference", "fast", "compiled"] = "compiled"  # Lemma 1 checker
    horizon_steps: PositiveInt = 80  # k_p
    grid: PositiveInt = 10  # N
    max_collision_count: Annotated[int, Strict(), Field(ge=0)] = 100  # maxColNum
    icp_min_points: Annotated[int, Strict(), Field(ge=3)] = 10  # Th_ICP
    icp_lag_steps: PositiveInt = 2  # k_d
    icp_max_iterations: PositiveInt = 30
    icp_tolerance: Positive = 1e-4  # m, stop when the transform changes less
    max_obstacle_speed: Positive = 6.0  # m/s
    min_depth: Real | None = 0.0  # m; evade3d method: never command above it (None: no floor)
    scan_unseen: bool = True  # evade3d method, nothing seen: look past blind axis, view edges
    # perception = "tracked" (perception/tracked.py): per-obstacle tracks
    track_registration: Literal["surface", "point-to-plane", "point-to-point"] = "surface"
    track_memory_time: NonNegative = 10.0  # s, T: points out of view kept, unseen tracks live
    track_static_memory_time: NonNegative = 60.0  # s, T of a track of known velocity (tracking)
    track_accel_std: Positive = 0.05  # m/s², constant-velocity filter process noise
    track_widen_time: NonNegative = 10.0  # s, radius += min(2σ_v·this, r) per point
    track_outline: bool = True  # on a track's outline σ_v also along it (perception/outline.py)
    track_outline_motion: bool = True  # and its motion fused where fits see none (outline.py)
    track_merge_velocity: bool = True  # a dropped duplicate track's velocity kept (tracking)
    min_obstacle_extent: NonNegative = 0.0  # m, smallest obstacle: isolated returns are noise


class BoxConfig(Model):
    shape: Literal["box"]
    center: Vec3
    size: Size3
    velocity: Vec3 = ZERO3


class CylinderConfig(Model):
    """Vertical cylinder; ``center`` is the middle of its axis."""

    shape: Literal["cylinder"]
    center: Vec3
    radius: Positive
    height: Positive
    velocity: Vec3 = ZERO3


class SphereConfig(Model):
    shape: Literal["sphere"]
    center: Vec3
    radius: Positive
    velocity: Vec3 = ZERO3


ObstacleConfig = Annotated[BoxConfig | CylinderConfig | SphereConfig, Field(discriminator="shape")]


class ScenarioConfig(Model):
    name: Annotated[str, Field(min_length=1)]
    description: str = ""
    dt: Positive = 1.0
    max_time: Positive = 300.0
    seed: Annotated[int, Strict(), Field(ge=0)] = 0
    vehicle: VehicleConfig = VehicleConfig()
    goal: GoalConfig = GoalConfig()
    sonar: SonarConfig = SonarConfig()
    controller: ControllerConfig = ControllerConfig()
    obstacles: list[ObstacleConfig]
