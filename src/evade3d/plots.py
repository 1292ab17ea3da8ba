"""Figures of an episode (the paper's Figures 2–10). The only module that imports
matplotlib; the core never imports it.

Top view: east (y) to the right, north (x) up. 3D view: depth (z) increases downward.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from evade3d.config import BoxConfig, CylinderConfig, SphereConfig  # noqa: E402
from evade3d.sim import Episode  # noqa: E402

SNAPSHOT_PERIOD = 10.0  # s, a moving obstacle is drawn this often (Figs. 5, 8)
PATH_STYLE = dict(color="red", marker="o", markersize=3, linewidth=0.8, label="path")
POINT_STYLE = dict(color="black", s=2, label="objectPoints")


def _snapshot_times(ep: Episode, obstacle) -> np.ndarray:
    end = ep.time[-1] + ep.scenario.dt if ep.steps else 0.0
    if np.allclose(obstacle.velocity, 0.0):
        return np.array([0.0])
    return np.arange(0.0, end + 1e-9, SNAPSHOT_PERIOD)


def _center(obstacle, t: float) -> np.ndarray:
    return np.asarray(obstacle.center) + np.asarray(obstacle.velocity) * t


def plot_top_view(ep: Episode, ax: Axes | None = None) -> Axes:
    """Path, sensed objectPoints, goal and obstacles seen from above."""
    if ax is None:
        ax = plt.figure(figsize=(7, 7)).add_subplot()
    for obs in ep.scenario.obstacles:
        times = _snapshot_times(ep, obs)
        for j, t in enumerate(times):
            c = _center(obs, t)
            alpha = 0.25 + 0.75 * (j + 1) / len(times)
            style = dict(fill=False, edgecolor="tab:blue", alpha=alpha)
            if isinstance(obs, BoxConfig):
                sx, sy = obs.size[0], obs.size[1]
                ax.add_patch(Rectangle((c[1] - sy / 2, c[0] - sx / 2), sy, sx, **style))
            else:
                ax.add_patch(Circle((c[1], c[0]), obs.radius, **style))
    p = ep.positions
    ax.plot(p[:, 1], p[:, 0], **PATH_STYLE)
    if len(ep.points):
        ax.scatter(ep.points[:, 1], ep.points[:, 0], **POINT_STYLE)
    g = ep.scenario.goal.position
    ax.plot(g[1], g[0], "g*", markersize=14, label="goal")
    ax.set_xlabel("y, east (m)")
    ax.set_ylabel("x, north (m)")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title(f"{ep.scenario.name}, seed {ep.seed}: {ep.outcome} (top view)")
    ax.legend(loc="best", fontsize=8)
    return ax


def _box_edges(c: np.ndarray, size) -> list[np.ndarray]:
    h = np.asarray(size) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    pts = c + corners * h
    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            if np.count_nonzero(corners[i] != corners[j]) == 1:
                edges.append(pts[[i, j]])
    return edges


def _circle(c: np.ndarray, radius: float, z: float, n: int = 48) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, n)
    return np.column_stack([c[0] + radius * np.cos(a), c[1] + radius * np.sin(a), np.full(n, z)])


def plot_3d(ep: Episode, ax: Axes | None = None) -> Axes:
    """3D view; cylinders drawn by their top and bottom circles, as in the paper."""
    if ax is None:
        ax = plt.figure(figsize=(8, 7)).add_subplot(projection="3d")
    for obs in ep.scenario.obstacles:
        for t in _snapshot_times(ep, obs):
            c = _center(obs, t)
            lines = []
            if isinstance(obs, BoxConfig):
                lines = _box_edges(c, obs.size)
            elif isinstance(obs, CylinderConfig):
                lines = [_circle(c, obs.radius, c[2] + s * obs.height / 2) for s in (-1, 1)]
            elif isinstance(obs, SphereConfig):
                lines = [_circle(c, obs.radius, c[2])]
                a = np.linspace(0, 2 * np.pi, 48)
                lines.append(
                    np.column_stack(
                        [
                            c[0] + obs.radius * np.cos(a),
                            np.full(48, c[1]),
                            c[2] + obs.radius * np.sin(a),
                        ]
                    )
                )
            for seg in lines:
                ax.plot(seg[:, 1], seg[:, 0], seg[:, 2], color="tab:blue", linewidth=0.7)
    p = ep.positions
    ax.plot(p[:, 1], p[:, 0], p[:, 2], **PATH_STYLE)
    if len(ep.points):
        ax.scatter(ep.points[:, 1], ep.points[:, 0], ep.points[:, 2], color="black", s=1)
    g = ep.scenario.goal.position
    ax.scatter([g[1]], [g[0]], [g[2]], color="green", marker="*", s=120)
    ax.set_xlabel("y, east (m)")
    ax.set_ylabel("x, north (m)")
    ax.set_zlabel("z, depth (m)")
    ax.invert_zaxis()
    ax.set_title(f"{ep.scenario.name}, seed {ep.seed}: {ep.outcome} (3D view)")
    return ax


def plot_state(ep: Episode, fig: Figure | None = None) -> Figure:
    """Speed, yaw, pitch and the distance to the closest sensed point and true surface."""
    if fig is None:
        fig = plt.figure(figsize=(8, 9))
    axes = fig.subplots(4, 1, sharex=True)
    t = ep.time
    veh = ep.scenario.vehicle
    axes[0].plot(t, ep.speed, "r-")
    axes[0].axhline(veh.max_speed, color="gray", linestyle="--", linewidth=0.8)
    axes[0].axhline(veh.min_speed, color="gray", linestyle="--", linewidth=0.8)
    axes[0].set_ylabel("speed (m/s)")
    axes[1].plot(t, np.degrees(ep.yaw), "r-")
    axes[1].set_ylabel("yaw (deg)")
    axes[2].plot(t, np.degrees(ep.pitch), "r-")
    axes[2].set_ylabel("pitch (deg)")
    axes[3].plot(t, ep.sensed_distance, "k.", markersize=3, label="closest sensed point")
    axes[3].plot(t, ep.clearance, "b-", linewidth=0.8, label="true clearance")
    axes[3].axhline(veh.safety_radius, color="orange", linestyle="--", linewidth=0.8, label="r")
    axes[3].axhline(veh.collision_radius, color="red", linestyle="--", linewidth=0.8, label="r_c")
    axes[3].set_ylabel("distance (m)")
    axes[3].set_xlabel("time (s)")
    axes[3].legend(loc="best", fontsize=8)
    axes[0].set_title(f"{ep.scenario.name}, seed {ep.seed}: state over time")
    fig.tight_layout()
    return fig


def save_figures(ep: Episode, out_dir: str | Path, dpi: int = 110) -> list[Path]:
    """Write top_view.png, view_3d.png and state.png; return their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, draw in (
        ("top_view.png", lambda: plot_top_view(ep).figure),
        ("view_3d.png", lambda: plot_3d(ep).figure),
        ("state.png", lambda: plot_state(ep)),
    ):
        fig = draw()
        path = out / name
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_candidate_grid(grid: dict, title: str = "", fig: Figure | None = None) -> Figure:
    """The evade3d method's candidates at one step, speed × yaw offset, each cell
    aggregated over the pitch offsets: the share of safe pitches, the latest time to
    conflict, and the least cost among safe candidates. ★ chosen, ✕ runner-up."""
    if fig is None:
        fig = plt.figure(figsize=(13, 4))
    axes = fig.subplots(1, 3, sharey=True)
    yaw = np.degrees(grid["yaw_offset"])
    speed = grid["speed"]
    yaws, speeds = np.unique(np.round(yaw, 6)), np.unique(np.round(speed, 6))
    shape = (len(speeds), len(yaws))
    iy = np.searchsorted(yaws, np.round(yaw, 6))
    isp = np.searchsorted(speeds, np.round(speed, 6))
    safe_share, ttc_max = np.full(shape, np.nan), np.full(shape, np.nan)
    cost_min = np.full(shape, np.nan)
    horizon = np.nanmax(np.where(np.isfinite(grid["ttc"]), grid["ttc"], np.nan), initial=1.0)
    ttc = np.where(np.isfinite(grid["ttc"]), grid["ttc"], horizon)
    for a, b in set(zip(isp, iy, strict=True)):
        cell = (isp == a) & (iy == b)
        safe_share[a, b] = grid["safe"][cell].mean()
        ttc_max[a, b] = ttc[cell].max()
        ok = cell & grid["safe"]
        if ok.any():
            cost_min[a, b] = grid["cost"][ok].min()
    extent = (
        (yaws[0], yaws[-1], speeds[0], speeds[-1]) if len(yaws) > 1 and len(speeds) > 1 else None
    )
    panels = (
        ("safe share of pitches", safe_share, "RdYlGn"),
        ("latest time to conflict (s)", ttc_max, "viridis"),
        ("least cost (safe only)", cost_min, "magma_r"),
    )
    for ax, (name, data, cmap) in zip(axes, panels, strict=True):
        im = ax.imshow(
            data, origin="lower", aspect="auto", cmap=cmap, extent=extent, interpolation="nearest"
        )
        fig.colorbar(im, ax=ax)
        for key, marker in (("chosen", "*"), ("runner_up", "x")):
            i = grid[key]
            ax.plot(yaw[i], speed[i], marker, color="cyan", markersize=12, markeredgecolor="k")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("yaw offset (deg, + = starboard)")
    axes[0].set_ylabel("speed (m/s)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def save_explained(ep: Episode, out_dir: str | Path, dpi: int = 100) -> list[Path]:
    """explain-K.png for each step K the run kept a candidate grid of (``explain=True``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, grid in sorted(ep.explained.items()):
        title = (
            f"{ep.scenario.name}, seed {ep.seed}, step {k} (t = {ep.time[k]:.0f} s): {ep.branch[k]}"
        )
        fig = plot_candidate_grid(grid, title)
        path = out / f"explain-{k}.png"
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        paths.append(path)
    return paths
