"""``method = "dwa"``: a 3D dynamic window approach (Fox, Burgard & Thrun 1997).

1. Dynamic window: the velocities reachable in one step — speeds sampled evenly over
   the window of Eq. (17), headings sampled over yaw and pitch offsets in
   [−α·dt, α·dt] from the current heading, kept where the combined turn is within α·dt.
2. Rollout: this vehicle is commanded in velocity (q(k+1) = q(k) + v·dt, Eq. 4), so
   DWA's "hold (v, ω) over the horizon" is "hold the command": a straight path over a
   short horizon T. Sensed points move at their perceived velocities, so the relative
   path is one segment and the clearance along it is exact (segment–point distance).
3. Admissible: clearance along the rollout above each point's radius r.
4. Score, each term normalised to [0, 1] (Fox et al.'s G = α·heading + β·dist + γ·vel,
   with their weights α = 2, β = 0.2, γ = 0.2):
   heading = 1 − (angle at the rollout's end between the heading and the goal)/π,
   dist = min(clearance − r, d_cap)/d_cap, vel = speed/s_max.
   The admissible sample of highest score is commanded; when none is admissible, the
   one of largest clearance (branch ``dwa-fallback``).

Constants, not tuned on the evaluation: T = 10 s, the time to cross the paper's sonar
range (120 m) at s_max (12.75 m/s), i.e. about what the sensor can support (the paper's
Lemma 1 uses k_p·dt = 80 s); d_cap = 4r; 5 speeds × 11 yaw × 11 pitch samples.
"""

from __future__ import annotations

import numpy as np

from evade3d.baselines.common import lemma_count
from evade3d.control.safety import segment_clearance_sq
from evade3d.control.situation import Decision, Situation
from evade3d.geometry import BODY_FORWARD, FloatArray, rot_pitch, rot_yaw, rot_yaw_pitch

HORIZON = 10.0  # s, T
SPEED_SAMPLES = 5
ANGLE_SAMPLES = 11  # per axis, yaw and pitch, over [−α·dt, α·dt]
WEIGHTS = (2.0, 0.2, 0.2)  # heading, clearance, velocity (Fox et al. 1997)
CLEARANCE_CAP_RADII = 4.0  # d_cap in units of r
_CHUNK_ELEMENTS = 2_000_000


def window_samples(s: Situation) -> FloatArray:
    """(m, 3) velocities of the dynamic window, all within the speed window and α·dt."""
    lim = s.turn_limit
    offsets = np.linspace(-lim, lim, ANGLE_SAMPLES)
    body = rot_yaw_pitch(s.psi, s.theta)
    dirs = np.array(
        [
            body @ rot_pitch(t0) @ rot_yaw(p0) @ BODY_FORWARD
            for t0 in offsets
            for p0 in offsets
            if np.arccos(np.clip(np.cos(t0) * np.cos(p0), -1.0, 1.0)) <= lim * (1 - 1e-12)
        ]
    )
    w = s.window
    speeds = np.array([w.low]) if w.width <= 0.0 else np.linspace(w.low, w.high, SPEED_SAMPLES)
    return (speeds[:, None, None] * dirs[None, :, :]).reshape(-1, 3)


def rollout_clearance(s: Situation, samples: FloatArray) -> FloatArray:
    """(m,) min over points of (distance along the held-command rollout − r_i); inf if none."""
    m, n = len(samples), len(s.points)
    if n == 0:
        return np.full(m, np.inf)
    rel = s.points - s.position
    out = np.empty(m)
    step = max(1, _CHUNK_ELEMENTS // n)
    for lo in range(0, m, step):
        disp = (samples[lo : lo + step, None, :] - s.point_velocities[None, :, :]) * HORIZON
        dist = np.sqrt(segment_clearance_sq(rel, disp))
        out[lo : lo + step] = (dist - s.point_radii[None, :]).min(axis=1)
    return out


def scores(s: Situation, samples: FloatArray, clearance: FloatArray) -> FloatArray:
    """(m,) the weighted objective of Fox et al., each term in [0, 1]."""
    end = s.position + samples * HORIZON
    to_goal = s.goal - end
    speed = np.linalg.norm(samples, axis=1)
    cos = (samples * to_goal).sum(axis=1) / np.maximum(
        speed * np.linalg.norm(to_goal, axis=1), 1e-300
    )
    heading_term = 1.0 - np.arccos(np.clip(cos, -1.0, 1.0)) / np.pi
    r = float(s.point_radii.max()) if len(s.point_radii) else 1.0
    cap = CLEARANCE_CAP_RADII * r
    clear_term = np.clip(clearance, 0.0, cap) / cap
    speed_term = speed / s.limits.max_speed
    a, b, c = WEIGHTS
    return a * heading_term + b * clear_term + c * speed_term


def decide(s: Situation) -> Decision:
    samples = window_samples(s)
    clearance = rollout_clearance(s, samples)
    admissible = clearance > 0.0
    if np.any(admissible):
        score = np.where(admissible, scores(s, samples, clearance), -np.inf)
        i, branch = int(np.argmax(score)), "dwa"
    else:
        i, branch = int(np.argmax(clearance)), "dwa-fallback"
    cmd = samples[i]
    return Decision(
        cmd, branch, lemma_count(s, cmd), len(samples), {"dwa_clearance": float(clearance[i])}
    )
