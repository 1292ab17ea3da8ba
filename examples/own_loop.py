"""The controller in your own loop: your sensor gives points, your vehicle flies the command.

Here the "sensor" is evade3d's simulated sonar over one sphere and the "vehicle" moves
exactly as commanded; swap in your own. Run: python examples/own_loop.py
"""

import numpy as np

from evade3d import ControllerConfig, Evader, VehicleConfig
from evade3d.config import SonarConfig, SphereConfig
from evade3d.geometry import yaw_pitch
from evade3d.sonar import Sonar
from evade3d.world import World

dt = 1.0
world = World.from_configs([SphereConfig(shape="sphere", center=(0.0, 200.0, 10.0), radius=25.0)])
sonar, rng = Sonar(SonarConfig()), np.random.default_rng(0)
evader = Evader(VehicleConfig(), ControllerConfig(), dt=dt)
q, v, goal = np.array([0.0, 50.0, 10.0]), np.array([0.0, 6.3, 0.0]), np.array([0.0, 400.0, 10.0])

for k in range(120):
    t = k * dt
    points = sonar.ping(world, q, *yaw_pitch(v), t, rng).points  # (n, 3) inertial NED
    command, record = evader.step(t, q, v, points, goal)
    clearance = world.min_distance_along(q, q + command * dt, t, t + dt)[0]
    q, v = q + command * dt, command
    if np.linalg.norm(goal - q) < 10.0:  # arrived
        break
print(  # noqa: T201 (an example script)
    f"t = {t + dt:.0f} s, at {np.round(q, 1)}, last branch {record.branch}, "
    f"clearance {clearance:.1f} m"
)
