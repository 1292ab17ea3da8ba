"""Writing an episode to disk: summary.json, trajectory.csv, points.csv, scenario.toml.

Floats are written with 17 significant digits so files round-trip exactly and the
same run gives byte-identical files.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from evade3d.scenario import dump_scenario
from evade3d.sim import Episode

TRAJECTORY_COLUMNS = (
    "step",
    "time",
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "speed",
    "yaw",
    "pitch",
    "sensed_distance",
    "clearance",
    "branch",
    "collision_count",
    "vox",
    "voy",
    "voz",
    "limit_violations",
)


def _f(x: float) -> str:
    return "nan" if math.isnan(x) else format(float(x), ".17g")


def write_trajectory(ep: Episode, path: Path) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(TRAJECTORY_COLUMNS)
        for k in range(ep.steps):
            q, c, vo = ep.positions[k], ep.commands[k], ep.obstacle_velocity[k]
            w.writerow(
                [
                    k,
                    _f(ep.time[k]),
                    *map(_f, q),
                    *map(_f, c),
                    _f(ep.speed[k]),
                    _f(ep.yaw[k]),
                    _f(ep.pitch[k]),
                    _f(ep.sensed_distance[k]),
                    _f(ep.clearance[k]),
                    ep.branch[k],
                    int(ep.collision_count[k]),
                    *map(_f, vo),
                    int(ep.limit_violation_count[k]),
                ]
            )
        q = ep.positions[ep.steps]
        row = [ep.steps, _f(ep.steps * ep.scenario.dt), *map(_f, q)]
        w.writerow(row + [""] * (len(TRAJECTORY_COLUMNS) - len(row)))


def write_points(ep: Episode, path: Path) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(("step", "x", "y", "z", "obstacle"))
        for k, p, o in zip(ep.points_step, ep.points, ep.points_obstacle, strict=True):
            w.writerow([int(k), *map(_f, p), int(o)])


def read_trajectory(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a trajectory.csv as arrays (the final-position row included)."""
    with Path(path).open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for col in TRAJECTORY_COLUMNS:
        vals = [r[col] for r in rows]
        out[col] = (
            np.array(vals)
            if col == "branch"
            else np.array([float(v) if v != "" else math.nan for v in vals])
        )
    return out


def write_episode(ep: Episode, out_dir: str | Path) -> dict[str, Path]:
    """Write the run's files into out_dir (created); return them by name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "summary": out / "summary.json",
        "trajectory": out / "trajectory.csv",
        "points": out / "points.csv",
        "scenario": out / "scenario.toml",
    }
    files["summary"].write_text(json.dumps(ep.summary(), indent=2) + "\n", encoding="utf-8")
    write_trajectory(ep, files["trajectory"])
    write_points(ep, files["points"])
    files["scenario"].write_text(dump_scenario(ep.scenario), encoding="utf-8")
    return files
