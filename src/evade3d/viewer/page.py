"""The replay page: a plotly figure with one frame per step, written as offline HTML.

Left, a 3D scene (x east, y north, z depth pointing down); right, the top view (east,
north) and the side view (east, depth). Frame k shows the obstacles at t_k (moving
ones moved), the points sensed at step k, the path q_0 … q_k and the command chosen
at step k as an arrow from q_k to q_k + v_k·dt (a cone at its tip in 3D); the last
frame shows the final position and the outcome. The slider and the play button pick
the frame; so does the page's address: ``view.html#frame=12`` (or ``?frame=12``)
opens at frame 12, ``#frame=end`` at the last one.

The only module that imports plotly (the ``viz`` extra); the page embeds plotly.js,
so it opens without a network.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from evade3d.config import CylinderConfig, SphereConfig
from evade3d.geometry import FloatArray
from evade3d.viewer.run import RunData, read_run

MAX_FRAMES = 400  # longer runs show every n-th step
OBSTACLE_COLOR = "steelblue"
PATH_COLOR = "crimson"
COMMAND_COLOR = "darkorange"
POINT_COLOR = "black"

_FRAME_SCRIPT = """
var gd = document.getElementById('{plot_id}');
var names = (gd._transitionData && gd._transitionData._frames || []).map(function (f) {
  return f.name;
});
window.evade3dShowFrame = function (name) {
  if (name === 'end') { name = names[names.length - 1]; }
  return Plotly.animate(gd, [String(name)], {
    mode: 'immediate', frame: {duration: 0, redraw: true}, transition: {duration: 0}
  });
};
var m = /[?#&]frame=([^&#]+)/.exec(window.location.href);
if (m) { window.evade3dShowFrame(decodeURIComponent(m[1])); }
"""


# -- geometry of the drawing ----------------------------------------------------------


def _sphere_mesh(radius: float, n_lat: int = 12, n_lon: int = 24) -> tuple[FloatArray, ...]:
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat + 1)
    lon = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    verts = radius * np.stack(
        [np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1
    ).reshape(-1, 3)
    tri = []
    for i in range(n_lat):
        for j in range(n_lon):
            a, b = i * n_lon + j, i * n_lon + (j + 1) % n_lon
            c, d = a + n_lon, b + n_lon
            tri += [(a, b, c), (b, d, c)]
    return verts, np.array(tri)


def _cylinder_mesh(radius: float, height: float, n: int = 32) -> tuple[FloatArray, ...]:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    h = height / 2
    verts = np.vstack(
        [
            np.column_stack([ring, np.full(n, -h)]),
            np.column_stack([ring, np.full(n, h)]),
            [[0.0, 0.0, -h], [0.0, 0.0, h]],
        ]
    )
    tri = []
    for j in range(n):
        k = (j + 1) % n
        tri += [(j, k, n + j), (k, n + k, n + j), (2 * n, k, j), (2 * n + 1, n + j, n + k)]
    return verts, np.array(tri)


def _box_mesh(size: tuple[float, float, float]) -> tuple[FloatArray, ...]:
    h = np.asarray(size) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    faces = [  # two triangles per face, corners indexed 4·x + 2·y + z
        (0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
        (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3),
    ]  # fmt: skip
    return corners * h, np.array(faces)


def _mesh(obs) -> tuple[FloatArray, ...]:
    if isinstance(obs, SphereConfig):
        return _sphere_mesh(obs.radius)
    if isinstance(obs, CylinderConfig):
        return _cylinder_mesh(obs.radius, obs.height)
    return _box_mesh(obs.size)


def _outline(obs, axes: tuple[int, int]) -> FloatArray:
    """Closed outline (m, 2) of the obstacle's cross-section through its centre, on two
    inertial axes (0 north, 1 east, 2 depth), relative to the centre."""
    a = np.linspace(0.0, 2 * np.pi, 49)
    circle = np.column_stack([np.cos(a), np.sin(a)])
    if isinstance(obs, SphereConfig):
        return obs.radius * circle
    if isinstance(obs, CylinderConfig) and 2 not in axes:
        return obs.radius * circle
    if isinstance(obs, CylinderConfig):
        half = np.array([obs.radius if ax != 2 else obs.height / 2 for ax in axes])
    else:
        half = np.asarray(obs.size)[list(axes)] / 2
    square = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], dtype=float)
    return square * half


def _center(obs, t: float) -> FloatArray:
    return np.asarray(obs.center) + np.asarray(obs.velocity) * t


def _scene_xyz(p: FloatArray) -> dict[str, FloatArray]:
    """Inertial NED points (n, 3) in the scene's axes: x east, y north, z depth."""
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    return {"x": p[:, 1], "y": p[:, 0], "z": p[:, 2]}


def _frame_steps(steps: int, max_frames: int) -> list[int]:
    stride = max(1, math.ceil(steps / max_frames))
    return [*range(0, steps, stride), steps]  # the final position last


def _bounds(run: RunData) -> tuple[FloatArray, FloatArray]:
    """Axis ranges (NED) fixed over all frames: path, points and goal with a margin,
    widened to the obstacles within sonar range of them."""
    goal = np.asarray(run.scenario.goal.position)[None, :]
    core = np.vstack([run.positions, run.points, goal])
    lo, hi = core.min(axis=0), core.max(axis=0)
    reach = run.scenario.sonar.range
    end = float(run.time[-1])
    for obs in run.scenario.obstacles:
        verts = _mesh(obs)[0]
        for t in (0.0, end):
            c = _center(obs, t)
            lo = np.minimum(lo, np.maximum(c + verts.min(axis=0), core.min(axis=0) - reach))
            hi = np.maximum(hi, np.minimum(c + verts.max(axis=0), core.max(axis=0) + reach))
    margin = np.maximum(0.05 * (hi - lo).max(), 10.0)
    return lo - margin, hi + margin


# -- the figure -------------------------------------------------------------------------


def _title(run: RunData, k: int) -> str:
    sc = run.scenario
    head = f"{sc.name}, seed {run.summary.get('seed', '?')}"
    if k >= run.steps:
        return f"{head}: t = {run.time[k]:.1f} s, end: {run.outcome}"
    return (
        f"{head}: t = {run.time[k]:.1f} s, step {k}, branch {run.branch[k]}, "
        f"speed {run.speed[k]:.2f} m/s, clearance {run.clearance[k]:.1f} m"
    )


def _dynamic(run: RunData, k: int, arrow_len: float) -> dict[str, list]:
    """Per view, the data of the traces that change with the frame, in trace order."""
    sc = run.scenario
    t = float(run.time[k])
    path = run.positions[: k + 1]
    pts = run.points[run.points_step == k] if k < run.steps else np.empty((0, 3))
    if k < run.steps:
        q, v = run.positions[k], run.commands[k]
        arrow = np.vstack([q, q + v * sc.dt])
        unit = v / max(float(np.linalg.norm(v)), 1e-12)
        cone = {
            **_scene_xyz(arrow[1:]),
            **dict(zip("uvw", (unit[[1, 0, 2]] * arrow_len)[:, None], strict=True)),
        }
    else:
        arrow, cone = np.empty((0, 3)), {"x": [], "y": [], "z": [], "u": [], "v": [], "w": []}
    moving = [o for o in sc.obstacles if np.any(np.asarray(o.velocity))]
    scene = [go.Mesh3d(**_scene_xyz(_mesh(o)[0] + _center(o, t))) for o in moving]
    scene += [
        go.Scatter3d(**_scene_xyz(path)),
        go.Scatter3d(**_scene_xyz(pts)),
        go.Scatter3d(**_scene_xyz(arrow)),
        go.Cone(**cone),
    ]
    flat = []
    for axes in ((1, 0), (1, 2)):  # top view (east, north), side view (east, depth)
        flat += [
            go.Scatter(
                x=_outline(o, axes)[:, 0] + _center(o, t)[axes[0]],
                y=_outline(o, axes)[:, 1] + _center(o, t)[axes[1]],
            )
            for o in moving
        ]
        flat += [
            go.Scatter(x=path[:, axes[0]], y=path[:, axes[1]]),
            go.Scatter(x=pts[:, axes[0]], y=pts[:, axes[1]]),
            go.Scatter(x=arrow[:, axes[0]], y=arrow[:, axes[1]]),
        ]
    return {"scene": scene, "flat": flat}


def build_figure(run: RunData, max_frames: int = MAX_FRAMES) -> go.Figure:
    """The replay figure of a run: frames named by step, a slider and a play button."""
    sc = run.scenario
    lo, hi = _bounds(run)
    arrow_len = 0.04 * float((hi - lo).max())
    fig = make_subplots(
        rows=2,
        cols=2,
        column_widths=[0.6, 0.4],
        specs=[[{"type": "scene", "rowspan": 2}, {"type": "xy"}], [None, {"type": "xy"}]],
        subplot_titles=("", "top view", "side view"),
        horizontal_spacing=0.06,
        vertical_spacing=0.08,
    )
    static = [o for o in sc.obstacles if not np.any(np.asarray(o.velocity))]
    moving = [o for o in sc.obstacles if np.any(np.asarray(o.velocity))]
    obstacle_style = dict(color=OBSTACLE_COLOR, opacity=0.35, flatshading=True, hoverinfo="skip")
    for obs in static + moving:
        verts, tri = _mesh(obs)
        fig.add_trace(
            go.Mesh3d(
                **_scene_xyz(verts + _center(obs, 0.0)),
                i=tri[:, 0],
                j=tri[:, 1],
                k=tri[:, 2],
                name=f"{obs.shape}" + (" (moving)" if obs in moving else ""),
                **obstacle_style,
            ),
            row=1,
            col=1,
        )
    first_dynamic = len(fig.data) - len(moving)
    styles = [
        dict(mode="lines+markers", line=dict(color=PATH_COLOR, width=4),
             marker=dict(size=2, color=PATH_COLOR), name="path"),
        dict(mode="markers", marker=dict(size=2.5, color=POINT_COLOR), name="sensed points"),
        dict(mode="lines", line=dict(color=COMMAND_COLOR, width=6), name="command"),
    ]  # fmt: skip
    for style in styles:
        fig.add_trace(go.Scatter3d(x=[], y=[], z=[], **style), row=1, col=1)
    fig.add_trace(
        go.Cone(x=[], y=[], z=[], u=[], v=[], w=[], sizemode="raw", sizeref=1.0, anchor="tip",
                colorscale=[[0, COMMAND_COLOR], [1, COMMAND_COLOR]], showscale=False,
                name="command"),
        row=1,
        col=1,
    )  # fmt: skip
    g = np.asarray(sc.goal.position)
    fig.add_trace(
        go.Scatter3d(**_scene_xyz(g), mode="markers", name="goal",
                     marker=dict(size=6, color="green", symbol="diamond")),
        row=1,
        col=1,
    )  # fmt: skip
    dynamic_idx = list(range(first_dynamic, len(fig.data) - 1))
    for row, axes in ((1, (1, 0)), (2, (1, 2))):
        for obs in static + moving:
            o, c = _outline(obs, axes), _center(obs, 0.0)
            fig.add_trace(
                go.Scatter(x=o[:, 0] + c[axes[0]], y=o[:, 1] + c[axes[1]], mode="lines",
                           fill="toself", line=dict(color=OBSTACLE_COLOR), opacity=0.5,
                           showlegend=False, hoverinfo="skip"),
                row=row,
                col=2,
            )  # fmt: skip
        dynamic_idx += list(range(len(fig.data) - len(moving), len(fig.data)))
        flat_styles = [
            dict(mode="lines+markers", line=dict(color=PATH_COLOR), marker=dict(size=3)),
            dict(mode="markers", marker=dict(size=3, color=POINT_COLOR)),
            dict(mode="lines", line=dict(color=COMMAND_COLOR, width=3)),
        ]
        for style in flat_styles:
            fig.add_trace(go.Scatter(x=[], y=[], showlegend=False, **style), row=row, col=2)
        dynamic_idx += list(range(len(fig.data) - 3, len(fig.data)))
        fig.add_trace(
            go.Scatter(x=[g[axes[0]]], y=[g[axes[1]]], mode="markers", showlegend=False,
                       marker=dict(size=10, color="green", symbol="star")),
            row=row,
            col=2,
        )  # fmt: skip

    steps = _frame_steps(run.steps, max_frames)
    frames = []
    for k in steps:
        dyn = _dynamic(run, k, arrow_len)
        frames.append(
            go.Frame(
                name=str(k),
                data=dyn["scene"] + dyn["flat"],
                traces=dynamic_idx,
                layout=dict(title_text=_title(run, k)),
            )
        )
    fig.frames = frames
    for idx, trace in zip(dynamic_idx, frames[0].data, strict=True):  # the page opens at step 0
        fig.data[idx].update({k: v for k, v in trace.to_plotly_json().items() if k != "type"})

    span = hi - lo
    label_every = math.ceil(len(steps) / 30)  # at most ~30 slider labels
    fig.update_layout(
        title_text=_title(run, steps[0]),
        scene=dict(
            xaxis=dict(title="y east (m)", range=[lo[1], hi[1]]),
            yaxis=dict(title="x north (m)", range=[lo[0], hi[0]]),
            zaxis=dict(title="z depth (m)", range=[hi[2], lo[2]]),  # depth down
            aspectmode="manual",
            aspectratio=dict(x=1.0, y=span[0] / span[1], z=span[2] / span[1]),
            camera=dict(eye=dict(x=-1.4, y=-1.4, z=0.9)),
        ),
        legend=dict(x=0.0, y=1.0, bgcolor="rgba(255,255,255,0.6)"),
        margin=dict(l=10, r=10, t=60, b=70),
        updatemenus=[
            dict(
                type="buttons",
                x=0.0,
                y=-0.05,
                xanchor="left",
                yanchor="top",
                direction="left",
                buttons=[
                    dict(
                        label="play",
                        method="animate",
                        args=[
                            None,
                            dict(
                                frame=dict(duration=150, redraw=True),
                                transition=dict(duration=0),
                                fromcurrent=True,
                            ),
                        ],
                    ),
                    dict(
                        label="pause",
                        method="animate",
                        args=[[None], dict(mode="immediate", frame=dict(duration=0))],
                    ),
                ],
            )  # fmt: skip
        ],
        sliders=[
            dict(
                active=0,
                x=0.12,
                y=-0.05,
                len=0.88,
                currentvalue=dict(visible=False),  # the title shows t
                steps=[
                    dict(
                        label=f"{run.time[k]:g}" if i % label_every == 0 else "",
                        method="animate",
                        args=[
                            [str(k)],
                            dict(
                                mode="immediate",
                                frame=dict(duration=0, redraw=True),
                                transition=dict(duration=0),
                            ),
                        ],
                    )  # fmt: skip
                    for i, k in enumerate(steps)
                ],
            )
        ],
    )
    fig.update_xaxes(range=[lo[1], hi[1]], row=1, col=2)  # its title is the side view's
    fig.update_yaxes(title_text="x north (m)", range=[lo[0], hi[0]], row=1, col=2)
    fig.update_xaxes(title_text="y east (m)", range=[lo[1], hi[1]], row=2, col=2)
    fig.update_yaxes(title_text="z depth (m)", range=[hi[2], lo[2]], row=2, col=2)
    return fig


def write_view(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Write the replay page of ``run_dir`` to ``out`` (default ``run_dir/view.html``)."""
    run = read_run(run_dir)
    path = Path(out) if out is not None else run.path / "view.html"
    fig = build_figure(run)
    fig.write_html(
        path,
        include_plotlyjs=True,
        full_html=True,
        auto_play=False,
        post_script=_FRAME_SCRIPT,
        config={"responsive": True, "displaylogo": False},
    )
    return path
