"""Reading a run directory back: scenario.toml, trajectory.csv, points.csv, summary.json."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evade3d.config import ScenarioConfig
from evade3d.errors import Evade3dError
from evade3d.geometry import FloatArray
from evade3d.results import read_trajectory
from evade3d.scenario import load_scenario

RUN_FILES = ("scenario.toml", "trajectory.csv", "points.csv")


class RunDirError(Evade3dError):
    """A folder is not a readable run directory: names the folder and the file."""


@dataclass(frozen=True, eq=False)
class RunData:
    """A run as written by ``write_episode``.

    time : (K+1,) s, positions : (K+1, 3) m (the last row is the final position);
    commands : (K, 3) m/s; speed, clearance, sensed_distance : (K,); branch : (K,) str;
    points : (P, 3) m with points_step : (P,), the step that sensed each;
    summary : the contents of summary.json ({} when absent).
    """

    path: Path
    scenario: ScenarioConfig
    time: FloatArray
    positions: FloatArray
    commands: FloatArray
    speed: FloatArray
    clearance: FloatArray
    sensed_distance: FloatArray
    branch: np.ndarray
    points: FloatArray
    points_step: np.ndarray
    summary: dict[str, Any]

    @property
    def steps(self) -> int:
        return len(self.commands)

    @property
    def outcome(self) -> str:
        return str(self.summary.get("outcome", "unknown"))


def read_run(run_dir: str | Path) -> RunData:
    """Read the files ``evade3d run`` wrote into ``run_dir``.

    Raises
    ------
    RunDirError
        If the folder or one of scenario.toml, trajectory.csv, points.csv is missing,
        or a CSV file lacks its columns.
    ScenarioError
        If scenario.toml is invalid.
    """
    path = Path(run_dir)
    if not path.is_dir():
        raise RunDirError(f"{path}: not a folder (expected a run directory of evade3d run)")
    for name in RUN_FILES:
        if not (path / name).is_file():
            raise RunDirError(f"{path}: missing {name} (not a run directory of evade3d run?)")
    scenario = load_scenario(path / "scenario.toml")
    try:
        tr = read_trajectory(path / "trajectory.csv")
    except KeyError as exc:
        raise RunDirError(f"{path / 'trajectory.csv'}: missing column {exc}") from None
    k = len(tr["step"]) - 1  # the last row holds the final position only
    if k < 0:
        raise RunDirError(f"{path / 'trajectory.csv'}: no rows")
    points, steps = _read_points(path / "points.csv")
    summary_file = path / "summary.json"
    summary = json.loads(summary_file.read_text(encoding="utf-8")) if summary_file.is_file() else {}
    return RunData(
        path=path,
        scenario=scenario,
        time=tr["time"],
        positions=np.column_stack([tr["x"], tr["y"], tr["z"]]),
        commands=np.column_stack([tr["vx"], tr["vy"], tr["vz"]])[:k],
        speed=tr["speed"][:k],
        clearance=tr["clearance"][:k],
        sensed_distance=tr["sensed_distance"][:k],
        branch=tr["branch"][:k],
        points=points,
        points_step=steps,
        summary=summary,
    )


def _read_points(path: Path) -> tuple[FloatArray, np.ndarray]:
    with path.open(encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
        want = ["step", "x", "y", "z"]
        if header[:4] != want:
            raise RunDirError(f"{path}: header {header} does not start with {want}")
        rest = fh.read()
    if not rest.strip():  # a run that sensed nothing
        return np.empty((0, 3)), np.empty(0, dtype=np.int64)
    data = np.loadtxt(io.StringIO(rest), delimiter=",", usecols=(0, 1, 2, 3), ndmin=2)
    return data[:, 1:4].copy(), data[:, 0].astype(np.int64)
