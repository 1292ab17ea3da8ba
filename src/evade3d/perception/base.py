"""What perception hands the controller each ping."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from evade3d.geometry import FloatArray


@dataclass(frozen=True, eq=False)
class Perceived:
    """The points the non-collision check uses, each with its assumed velocity and radius.

    points : (n, 3) inertial frame; velocities : (n, 3) m/s; radii : (n,) m, the
    near-collision radius r, widened where the velocity is uncertain.
    velocity : (3,) a summary v_O for records (the paper's single estimate).
    """

    points: FloatArray
    velocities: FloatArray
    radii: FloatArray
    velocity: FloatArray
    status: str
    details: dict[str, Any] = field(default_factory=dict)


class Perception(Protocol):
    def update(
        self, time: float, position: FloatArray, psi: float, theta: float, points: FloatArray
    ) -> Perceived: ...

    def reset(self) -> None: ...
