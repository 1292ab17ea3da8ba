"""One episode of evade3d/Evasion-v0 with a naive policy: head for the goal at 8 m/s.

The environment clips the command to the vehicle's limits (info["clipped"]).
Needs the gym extra: pip install 'evade3d[gym]'. Run: python examples/gym_rollout.py
"""

import gymnasium as gym
import numpy as np

import evade3d.gym  # noqa: F401  (registers evade3d/Evasion-v0)

env = gym.make("evade3d/Evasion-v0", scenario="paper-1")
obs, info = env.reset(seed=0)
total, done = 0.0, False
while not done:
    to_goal = obs["goal"] - obs["position"]
    action = 8.0 * to_goal / np.linalg.norm(to_goal)
    obs, reward, terminated, truncated, info = env.step(action)
    total, done = total + reward, terminated or truncated
nearest = obs["ranges"].min()
print(  # noqa: T201 (an example script)
    f"t = {info['time']:.0f} s, reward {total:.2f}, collided {info['collided']}, "
    f"goal {info['reached_goal']}, nearest echo {nearest:.1f} m"
)
