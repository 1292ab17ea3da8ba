"""One MCAP file per run, with Foxglove's protobuf schemas, for Foxglove's 3D, Plot and Log panels.

Channels (``TOPICS``), all stamped with the run's time (``stamps_ns``; simulated runs
start at 0):

=================  ========================  ==========  ===================================
topic              schema                    messages    what
=================  ========================  ==========  ===================================
/sonar/points      foxglove.PointCloud       K           sensed objectPoints, FLOAT64 x, y, z
/vehicle/pose      foxglove.PoseInFrame      K + 1       position, heading of the velocity
/vehicle/path      foxglove.PosesInFrame     K + 1       the path so far
/tf                foxglove.FrameTransform   K + 1       ``ned`` -> ``vehicle``
/tf_static         foxglove.FrameTransform   1           ``enu`` -> ``ned`` (display z up)
/obstacles         foxglove.SceneUpdate      K + 1       cubes, cylinders, spheres at time t,
                                                         and the goal (a sphere of its
                                                         tolerance)
/command           foxglove.Vector3          K           commanded velocity, m/s, NED
/command/arrow     foxglove.SceneUpdate      K           the command as an arrow (1 s long)
/decision          foxglove.Log              K           branch, safety, collision count
=================  ========================  ==========  ===================================

Frames: ``ned`` is the inertial frame of the run (x north, y east, z down); ``vehicle``
is the body frame (x forward, y right, z down); ``enu`` is ``ned`` turned so that z is
up, which Foxglove's 3D panel expects (``docs/foxglove-layout.json`` displays ``enu``).
The vehicle's orientation is r(ψ, θ) of the command flown from that step (the last
command for the final position), as the simulated sonar uses.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evade3d.geometry import rot_yaw_pitch
from evade3d.interop._deps import require

WORLD, BODY, DISPLAY = "ned", "vehicle", "enu"
TOPICS = {
    "/sonar/points": "foxglove.PointCloud",
    "/vehicle/pose": "foxglove.PoseInFrame",
    "/vehicle/path": "foxglove.PosesInFrame",
    "/tf": "foxglove.FrameTransform",
    "/tf_static": "foxglove.FrameTransform",
    "/obstacles": "foxglove.SceneUpdate",
    "/command": "foxglove.Vector3",
    "/command/arrow": "foxglove.SceneUpdate",
    "/decision": "foxglove.Log",
}
# ENU -> NED is a rotation of 180 degrees about (1, 1, 0)/sqrt(2): quaternion (x, y, z, w)
NED_IN_ENU = (float(np.sqrt(0.5)), float(np.sqrt(0.5)), 0.0, 0.0)
WARNING_BRANCHES = ("fallback",)


def require_foxglove() -> Any:
    """The Foxglove schema module, or MissingExtraError naming the extra to install."""
    require("mcap", "foxglove", "MCAP export")
    require("mcap_protobuf.writer", "foxglove", "MCAP export")
    return require("foxglove_schemas_protobuf", "foxglove", "MCAP export")


def write_mcap(
    ep: Any,
    path: str | Path,
    records: Sequence[Any] | None = None,
    stamps_ns: Sequence[int] | None = None,
) -> Path:
    """Write the episode ``ep`` (a :class:`evade3d.sim.Episode`) as an MCAP file.

    records : the controller's DecisionRecords (one per step), for a richer log line;
    stamps_ns : (K,) int ns of each step (default round(time·1e9)); the final position is
    stamped one dt after the last step.
    """
    require_foxglove()
    from foxglove_schemas_protobuf.Log_pb2 import Log
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
    from mcap_protobuf.writer import Writer

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    k_steps = ep.steps
    dt_ns = round(ep.scenario.dt * 1e9)
    if stamps_ns is None:
        stamps = [round(float(t) * 1e9) for t in ep.time]
    else:
        stamps = [int(s) for s in stamps_ns]
    start = stamps[0] if stamps else 0
    stamps.append(stamps[-1] + dt_ns if stamps else start)  # the final position
    quats = _orientations(ep)
    goal = ep.scenario.goal
    with path.open("wb") as fh:
        w = Writer(fh)
        w.write_message(
            "/tf_static",
            _transform(DISPLAY, WORLD, start, (0, 0, 0), NED_IN_ENU),
            log_time=start,
            publish_time=start,
        )
        for k in range(k_steps + 1):
            t = stamps[k]
            q = ep.positions[k]
            w.write_message("/tf", _transform(WORLD, BODY, t, q, quats[k]), t, t)
            w.write_message("/vehicle/pose", _pose_in_frame(t, q, quats[k]), t, t)
            w.write_message("/vehicle/path", _path(t, ep.positions[: k + 1], quats[: k + 1]), t, t)
            sim_t = k * ep.scenario.dt
            w.write_message("/obstacles", _obstacles(ep.scenario.obstacles, goal, sim_t, t), t, t)
            if k == k_steps:
                break
            pts = ep.points[ep.points_step == k]
            w.write_message("/sonar/points", _point_cloud(t, pts), t, t)
            c = ep.commands[k]
            w.write_message("/command", Vector3(x=c[0], y=c[1], z=c[2]), t, t)
            w.write_message("/command/arrow", _arrow(t, q, c), t, t)
            rec = records[k] if records is not None else None
            level = (
                Log.WARNING
                if ep.branch[k] in WARNING_BRANCHES or (rec is not None and not rec.safe)
                else Log.INFO
            )
            w.write_message(
                "/decision",
                Log(
                    timestamp=_time(t),
                    level=level,
                    name="evade3d.controller",
                    message=_log_line(ep, k, rec),
                ),
                t,
                t,
            )
        w.finish()
    return path


def _log_line(ep: Any, k: int, rec: Any) -> str:
    line = (
        f"step {k} t={ep.time[k]:.3f} s: branch {ep.branch[k]}, "
        f"collision_count {int(ep.collision_count[k])}, speed {ep.speed[k]:.3f} m/s"
    )
    if rec is not None:
        line += (
            f", safe {rec.safe}, candidates {rec.candidates_checked}, "
            f"points {rec.points_used}, motion {rec.motion_status}"
        )
    return line


def _orientations(ep: Any) -> list[tuple[float, float, float, float]]:
    from scipy.spatial.transform import Rotation

    out = []
    for k in range(ep.steps + 1):
        j = min(k, ep.steps - 1)
        r = rot_yaw_pitch(ep.yaw[j], ep.pitch[j]) if ep.steps else np.eye(3)
        out.append(tuple(float(x) for x in Rotation.from_matrix(r).as_quat()))
    return out


def _time(ns: int) -> Any:
    from google.protobuf.timestamp_pb2 import Timestamp

    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _pose(q: Sequence[float], quat: Sequence[float]) -> Any:
    from foxglove_schemas_protobuf.Pose_pb2 import Pose
    from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

    return Pose(
        position=Vector3(x=float(q[0]), y=float(q[1]), z=float(q[2])),
        orientation=Quaternion(x=quat[0], y=quat[1], z=quat[2], w=quat[3]),
    )


def _transform(parent: str, child: str, t: int, q: Sequence[float], quat: Sequence[float]) -> Any:
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

    pose = _pose(q, quat)
    return FrameTransform(
        timestamp=_time(t),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=pose.position,
        rotation=pose.orientation,
    )


def _pose_in_frame(t: int, q: Sequence[float], quat: Sequence[float]) -> Any:
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

    return PoseInFrame(timestamp=_time(t), frame_id=WORLD, pose=_pose(q, quat))


def _path(t: int, positions: np.ndarray, quats: Sequence[Any]) -> Any:
    from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame

    return PosesInFrame(
        timestamp=_time(t),
        frame_id=WORLD,
        poses=[_pose(p, o) for p, o in zip(positions, quats, strict=True)],
    )


def _point_cloud(t: int, pts: np.ndarray) -> Any:
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    f64 = PackedElementField.FLOAT64
    return PointCloud(
        timestamp=_time(t),
        frame_id=WORLD,
        pose=_pose((0, 0, 0), (0, 0, 0, 1)),
        point_stride=24,
        fields=[PackedElementField(name=c, offset=8 * i, type=f64) for i, c in enumerate("xyz")],
        data=np.ascontiguousarray(pts, dtype="<f8").tobytes(),
    )


def _color(r: float, g: float, b: float, a: float) -> Any:
    from foxglove_schemas_protobuf.Color_pb2 import Color

    return Color(r=r, g=g, b=b, a=a)


def _obstacles(obstacles: Sequence[Any], goal: Any, sim_t: float, t: int) -> Any:
    from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
    from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
    from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

    identity = (0.0, 0.0, 0.0, 1.0)
    blue = _color(0.2, 0.5, 0.9, 0.5)
    entities = []
    for i, obs in enumerate(obstacles):
        c = np.asarray(obs.center) + np.asarray(obs.velocity) * sim_t
        pose = _pose(c, identity)
        ent = SceneEntity(
            timestamp=_time(t), frame_id=WORLD, id=f"obstacle-{i}", frame_locked=False
        )
        if obs.shape == "box":
            ent.cubes.append(
                CubePrimitive(
                    pose=pose, size=Vector3(x=obs.size[0], y=obs.size[1], z=obs.size[2]), color=blue
                )
            )
        elif obs.shape == "cylinder":  # vertical axis: the primitive's z, as NED's
            d = 2 * obs.radius
            ent.cylinders.append(
                CylinderPrimitive(
                    pose=pose,
                    size=Vector3(x=d, y=d, z=obs.height),
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=blue,
                )
            )
        else:
            d = 2 * obs.radius
            ent.spheres.append(SpherePrimitive(pose=pose, size=Vector3(x=d, y=d, z=d), color=blue))
        entities.append(ent)
    d = 2 * goal.tolerance
    entities.append(
        SceneEntity(
            timestamp=_time(t),
            frame_id=WORLD,
            id="goal",
            spheres=[
                SpherePrimitive(
                    pose=_pose(goal.position, identity),
                    size=Vector3(x=d, y=d, z=d),
                    color=_color(0.1, 0.8, 0.2, 0.4),
                )
            ],
        )
    )
    return SceneUpdate(entities=entities)


def _arrow(t: int, q: np.ndarray, c: np.ndarray) -> Any:
    from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
    from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from scipy.spatial.transform import Rotation

    speed = float(np.linalg.norm(c))
    if speed > 0:  # the arrow points along its pose's +x
        from evade3d.geometry import yaw_pitch

        quat = Rotation.from_matrix(rot_yaw_pitch(*yaw_pitch(c))).as_quat()
    else:
        quat = (0.0, 0.0, 0.0, 1.0)
    head = min(0.3 * speed, 2.0)
    arrow = ArrowPrimitive(
        pose=_pose(q, quat),
        shaft_length=max(speed - head, 0.0),
        shaft_diameter=0.3,
        head_length=head,
        head_diameter=0.8,
        color=_color(1.0, 0.3, 0.1, 1.0),
    )
    ent = SceneEntity(timestamp=_time(t), frame_id=WORLD, id="command", arrows=[arrow])
    return SceneUpdate(entities=[ent])
