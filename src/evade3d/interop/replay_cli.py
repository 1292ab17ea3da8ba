"""``evade3d replay BAG``: run the controller over a recorded ROS bag.

Writes into ``--out``: ``commands.csv`` (the state given to the controller and its
command, one row per cloud), ``decisions.csv`` (the decision record of each step),
``replay.json`` (what was read and how), ``scenario.toml`` (the effective vehicle,
controller and goal settings), the figures (``top_view.png``, ``view_3d.png``,
``state.png``, unless ``--no-figures``) and ``run.mcap`` with ``--mcap``.
Exit status 0 once written; 2 on bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

COMMAND_COLUMNS = (
    "step",
    "stamp_ns",
    "time",
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "points",
    "cmd_x",
    "cmd_y",
    "cmd_z",
    "pose_offset",
)
DECISION_COLUMNS = (
    "step",
    "time",
    "branch",
    "safe",
    "collision_count",
    "candidates_checked",
    "vox",
    "voy",
    "voz",
    "motion_status",
    "points_used",
    "points_dropped",
    "speed_low",
    "speed_high",
    "state_outside_limits",
    "notes",
)


def _f(x: float) -> str:
    return "nan" if math.isnan(x) else format(float(x), ".17g")


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{what} must be {n} finite numbers a,b,..., got {text!r}")
    return vals


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "replay",
        help="run the controller over a ROS 1 / ROS 2 bag",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("bag", type=Path, metavar="BAG", help="ROS 1 .bag file or ROS 2 bag folder")
    p.add_argument("--cloud-topic", required=True, help="sensor_msgs/PointCloud2 topic")
    p.add_argument("--odom-topic", required=True, help="nav_msgs/Odometry topic")
    p.add_argument(
        "--goal",
        type=lambda s: _floats(s, 3, "--goal"),
        metavar="X,Y,Z",
        help="goal in the odometry's world frame (default: the --config goal)",
    )
    p.add_argument(
        "--config",
        type=Path,
        metavar="SCENARIO.toml",
        help="vehicle, controller and goal settings (obstacles are ignored)",
    )
    p.add_argument("--dt", type=float, help="controller sample time, s (default: cloud period)")
    p.add_argument(
        "--enu", action="store_true", help="the bag's world frame is ENU (REP 103): convert to NED"
    )
    p.add_argument(
        "--fixed-frame",
        type=lambda s: _floats(s, 6, "--fixed-frame"),
        metavar="X,Y,Z,ROLL,PITCH,YAW",
        help="clouds are in a fixed frame with this pose in the world frame",
    )
    p.add_argument(
        "--sensor-pose",
        type=lambda s: _floats(s, 6, "--sensor-pose"),
        metavar="X,Y,Z,ROLL,PITCH,YAW",
        help="pose of the cloud's frame in the body frame (default: identity)",
    )
    p.add_argument(
        "--twist-frame",
        choices=("child", "parent"),
        default="child",
        help="frame of the odometry twist (child = body, the Odometry definition)",
    )
    p.add_argument(
        "--pose-tolerance",
        type=float,
        default=0.05,
        help="max time between a cloud and its odometry, s (default 0.05)",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--mcap", action="store_true", help="also write run.mcap for Foxglove")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from evade3d.interop import ros
    from evade3d.interop._deps import require

    require("rosbags", "ros", "evade3d replay")
    if args.mcap:
        from evade3d.interop.mcap_export import require_foxglove

        require_foxglove()  # fail before the replay, not after
    for name in ("dt", "pose_tolerance"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ros.BagError(f"--{name.replace('_', '-')} must be a positive number, got {v}")
    sc = None
    if args.config is not None:
        from evade3d.scenario import load_scenario

        sc = load_scenario(args.config)
    if args.goal is None and sc is None:
        raise ros.BagError("replay needs a goal: give --goal X,Y,Z or --config SCENARIO.toml")
    frames = ros.FrameOptions(
        enu=args.enu,
        fixed_frame=None
        if args.fixed_frame is None
        else ros.RigidTransform.from_xyz_rpy(args.fixed_frame),
        sensor_pose=None
        if args.sensor_pose is None
        else ros.RigidTransform.from_xyz_rpy(args.sensor_pose),
        twist_frame=args.twist_frame,
        pose_tolerance=args.pose_tolerance,
    )
    if args.goal is not None:
        goal = np.array(args.goal)
        goal = ros.ENU_TO_NED @ goal if args.enu else goal
    else:
        goal = np.array(sc.goal.position)
    log = ros.read_bag(args.bag, args.cloud_topic, args.odom_topic)
    dt = args.dt
    if dt is None and ros.cloud_period(log.cloud_stamps) is None:
        dt = sc.dt if sc is not None else None
    rep = ros.replay(
        log,
        goal,
        vehicle=sc.vehicle if sc else None,
        controller=sc.controller if sc else None,
        dt=dt,
        designated_depth=sc.goal.designated_depth if sc else None,
        frames=frames,
        sonar=sc.sonar if sc else None,
    )
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    name = f"replay-{args.bag.stem}"
    eff = ros.replay_scenario(rep, name, sc)
    write_replay(rep, out, eff, args)
    ep = replay_episode(rep, eff)
    if not args.no_figures:
        from evade3d.plots import save_figures

        save_figures(ep, out)
    if args.mcap:
        from evade3d.interop.mcap_export import write_mcap

        write_mcap(ep, out / "run.mcap", records=rep.records, stamps_ns=rep.stamps)
    branches = {
        b: sum(r.branch == b for r in rep.records)
        for b in dict.fromkeys(r.branch for r in rep.records)
    }
    print(
        f"replayed {rep.steps} clouds of {args.bag} at dt = {rep.dt:g} s: "
        + ", ".join(f"{b} {n}" for b, n in branches.items())
    )
    print(f"results in {out}")
    return 0


def write_replay(
    rep: Any, out: Path, scenario: Any, args: argparse.Namespace | None = None
) -> dict[str, Path]:
    """commands.csv, decisions.csv, replay.json and scenario.toml of a replay."""
    from evade3d.scenario import dump_scenario

    files = {n: out / n for n in ("commands.csv", "decisions.csv", "replay.json", "scenario.toml")}
    with files["commands.csv"].open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(COMMAND_COLUMNS)
        for k in range(rep.steps):
            w.writerow(
                [
                    k,
                    int(rep.stamps[k]),
                    _f(rep.time[k]),
                    *map(_f, rep.positions[k]),
                    *map(_f, rep.velocities[k]),
                    len(rep.points[k]),
                    *map(_f, rep.commands[k]),
                    _f(rep.pose_offsets[k]),
                ]
            )
    with files["decisions.csv"].open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(DECISION_COLUMNS)
        for k, r in enumerate(rep.records):
            w.writerow(
                [
                    k,
                    _f(r.time),
                    r.branch,
                    int(r.safe),
                    r.collision_count,
                    r.candidates_checked,
                    *map(_f, r.obstacle_velocity),
                    r.motion_status,
                    r.points_used,
                    r.points_dropped,
                    _f(r.speed_window[0]),
                    _f(r.speed_window[1]),
                    int(r.state_outside_limits),
                    "; ".join(r.notes),
                ]
            )
    fr = rep.frames
    info = {
        "bag": str(rep.log.path),
        "cloud_topic": rep.log.cloud_topic,
        "odom_topic": rep.log.odom_topic,
        "clouds": rep.steps,
        "odometry_messages": int(len(rep.log.odom_stamps)),
        "world_frame": rep.log.world_frame,
        "body_frame": rep.log.body_frame,
        "cloud_frames": sorted(set(rep.log.cloud_frames)),
        "enu_to_ned": fr.enu,
        "fixed_frame": args.fixed_frame if args is not None else None,
        "sensor_pose": args.sensor_pose if args is not None else None,
        "twist_frame": fr.twist_frame,
        "pose_tolerance": fr.pose_tolerance,
        "max_pose_offset": float(np.abs(rep.pose_offsets).max()),
        "dt": rep.dt,
        "goal_ned": [float(x) for x in rep.goal],
        "first_stamp_ns": int(rep.stamps[0]),
        "points_dropped_nan": int(rep.log.cloud_dropped.sum()),
        "branches": {
            b: sum(r.branch == b for r in rep.records)
            for b in sorted({r.branch for r in rep.records})
        },
        "unsafe_steps": sum(not r.safe for r in rep.records),
    }
    files["replay.json"].write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    files["scenario.toml"].write_text(dump_scenario(scenario), encoding="utf-8")
    return files


def replay_episode(rep: Any, scenario: Any) -> Any:
    """An Episode view of a replay, for the figures and the MCAP export. There is no
    ground truth: clearance is NaN, no obstacles, and reached_goal means the last
    position is within the goal tolerance."""
    from evade3d.geometry import yaw_pitch
    from evade3d.sim import Episode

    k = rep.steps
    pts = [p for p in rep.points if len(p)]
    steps = [np.full(len(p), i) for i, p in enumerate(rep.points) if len(p)]
    yp = np.array(
        [yaw_pitch(c) if np.any(c) else (math.nan, math.nan) for c in rep.commands]
    ).reshape(-1, 2)
    sensed = np.array(
        [
            np.linalg.norm(p - q, axis=1).min() if len(p) else math.nan
            for p, q in zip(rep.points, rep.positions, strict=True)
        ]
    )
    positions = np.vstack([rep.positions, rep.final_position[None]])
    reached = bool(np.linalg.norm(positions[-1] - rep.goal) <= scenario.goal.tolerance)
    return Episode(
        scenario=scenario,
        seed=0,
        time=rep.time.copy(),
        positions=positions,
        commands=rep.commands.copy(),
        speed=np.linalg.norm(rep.commands, axis=1),
        yaw=yp[:, 0].copy(),
        pitch=yp[:, 1].copy(),
        sensed_distance=sensed,
        clearance=np.full(k, math.nan),
        branch=np.array([r.branch for r in rep.records], dtype=str),
        collision_count=np.array([r.collision_count for r in rep.records], dtype=np.int64),
        obstacle_velocity=np.array([r.obstacle_velocity for r in rep.records]).reshape(-1, 3),
        limit_violation_count=np.zeros(k, dtype=np.int64),
        points=np.concatenate(pts) if pts else np.empty((0, 3)),
        points_step=np.concatenate(steps) if pts else np.empty(0, dtype=np.int64),
        points_obstacle=np.full(sum(len(p) for p in pts), -1, dtype=np.int64),
        reached_goal=reached,
        collided=False,
        time_to_goal=None,
        wall_time=0.0,
    )
