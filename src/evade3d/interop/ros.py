"""ROS 1 and ROS 2 bags in and out, with the pure-Python ``rosbags`` library (no ROS install).

Reading (:func:`read_bag`) takes ``sensor_msgs/PointCloud2`` and ``nav_msgs/Odometry``
from a ROS 1 ``.bag`` or a ROS 2 bag directory (sqlite3 or MCAP storage);
:func:`replay` runs :class:`evade3d.Evader` once per cloud. Writing
(:func:`write_episode_bag`) turns a simulated :class:`evade3d.sim.Episode` into a bag of
the same two topics, so a ROS stack (or :func:`replay`) can be fed from the simulator.

Frames and conventions
----------------------
The controller works in NED (x north, y east, z down) with a body frame x forward,
y right, z down (FRD). A bag is read in its own world frame (the odometry's
``header.frame_id``) and, with ``enu=True``, converted from REP 103's ENU world frame to
NED at the end: ``p_ned = M p_enu`` with ``M = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]``, exact
in floating point. Body-frame quantities only pass through the odometry orientation
``R_world_body``, so no body-axis convention (FLU or FRD) has to be assumed.

Points: a cloud whose ``header.frame_id`` equals the odometry's ``header.frame_id`` is
already in the world frame and is used as it is. Any other cloud is taken to be in the
body frame (the odometry's ``child_frame_id``), or in a sensor frame mounted at
``sensor_pose`` (``T_body_sensor``) on it: ``p_world = R_wb (R_bs p + t_bs) + t_wb`` with
the odometry pose nearest in time to the cloud's ``header.stamp``. ``fixed_frame``
(``T_world_cloud``) overrides both: every cloud is mapped by that one transform.

Velocity: ``nav_msgs/Odometry`` defines its twist in ``child_frame_id`` (the body), so
``v_world = R_wb v_body`` (``twist_frame="child"``, the default). Some drivers publish the
twist in the world frame instead; ``twist_frame="parent"`` uses it as it is.

Time: each cloud's ``header.stamp``; the controller sees the time since the first cloud,
``(stamp_ns − stamp0_ns) / 1e9`` (exact for whole-nanosecond periods such as 1 s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from evade3d.config import (
    ControllerConfig,
    ScenarioConfig,
    SonarConfig,
    VehicleConfig,
)
from evade3d.control.controller import DecisionRecord, Evader
from evade3d.errors import Evade3dError
from evade3d.geometry import FloatArray, rot_yaw_pitch, yaw_pitch
from evade3d.interop._deps import require

CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
ODOM_TYPE = "nav_msgs/msg/Odometry"
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # its own inverse
FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])
# sensor_msgs/PointField datatypes
POINTFIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
POINTFIELD_NAMES = {
    1: "INT8",
    2: "UINT8",
    3: "INT16",
    4: "UINT16",
    5: "INT32",
    6: "UINT32",
    7: "FLOAT32",
    8: "FLOAT64",
}
NS = 1_000_000_000


class BagError(Evade3dError):
    """A bag cannot be read or replayed: missing topic, wrong message type, bad stamps."""


class PointCloudLayoutError(BagError):
    """A PointCloud2 whose x, y, z layout this reader does not support."""


class NoPoseError(BagError):
    """A cloud has no odometry message within the pose tolerance of its timestamp."""


# --------------------------------------------------------------------------- transforms


@dataclass(frozen=True)
class RigidTransform:
    """``T_a_b``: maps points of frame b into frame a, ``p_a = rotation @ p_b + translation``."""

    rotation: FloatArray = field(default_factory=lambda: np.eye(3))  # (3, 3)
    translation: FloatArray = field(default_factory=lambda: np.zeros(3))  # (3,) m

    @classmethod
    def from_xyz_rpy(cls, values: Sequence[float]) -> RigidTransform:
        """From ``x, y, z`` [m] and ``roll, pitch, yaw`` [rad], R = Rz(yaw) Ry(pitch) Rx(roll)."""
        from scipy.spatial.transform import Rotation

        v = np.asarray(values, dtype=float)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise BagError(f"a pose needs 6 finite numbers x,y,z,roll,pitch,yaw; got {values!r}")
        rot = Rotation.from_euler("ZYX", [v[5], v[4], v[3]]).as_matrix()
        return cls(rot, v[:3].copy())

    def apply(self, points: FloatArray) -> FloatArray:
        """(n, 3) points of frame b -> frame a."""
        return points @ self.rotation.T + self.translation


def quaternion_matrix(q: ArrayLike) -> FloatArray:
    """(3, 3) rotation of a quaternion ``(x, y, z, w)`` (normalised; error if near zero)."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(q, dtype=float)
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n < 1e-6:
        raise BagError(f"odometry orientation is not a valid quaternion: {q.tolist()}")
    return Rotation.from_quat(q / n).as_matrix()


def matrix_quaternion(r: ArrayLike) -> FloatArray:
    """Quaternion ``(x, y, z, w)`` of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(r, dtype=float)).as_quat()


# --------------------------------------------------------------------------- PointCloud2


def pointcloud2_xyz(msg: Any) -> tuple[FloatArray, int]:
    """The x, y, z of a ``sensor_msgs/PointCloud2`` as (n, 3) float64, NaN rows skipped.

    Supports FLOAT32 and FLOAT64 x/y/z fields at any offsets and ``point_step``, rows
    padded to ``row_step``, either byte order (``is_bigendian``). Returns the points and
    how many non-finite rows were skipped. Raises PointCloudLayoutError otherwise.
    """
    fields = {f.name: f for f in msg.fields}
    step, width, height = int(msg.point_step), int(msg.width), int(msg.height)
    frame = getattr(msg.header, "frame_id", "?")
    where = f"PointCloud2 in frame {frame!r}"
    order = ">" if msg.is_bigendian else "<"
    formats, offsets = [], []
    for name in ("x", "y", "z"):
        f = fields.get(name)
        if f is None:
            raise PointCloudLayoutError(
                f"{where} has no field {name!r} (fields: {sorted(fields)}); x, y and z are needed"
            )
        if f.datatype not in (7, 8):
            kind = POINTFIELD_NAMES.get(f.datatype, f"unknown type {f.datatype}")
            raise PointCloudLayoutError(
                f"{where}: field {name!r} is {kind}; only FLOAT32 and FLOAT64 are supported"
            )
        if f.count not in (0, 1):
            raise PointCloudLayoutError(
                f"{where}: field {name!r} has count {f.count}; only scalar fields are supported"
            )
        size = 4 if f.datatype == 7 else 8
        if f.offset < 0 or f.offset + size > step:
            raise PointCloudLayoutError(
                f"{where}: field {name!r} at offset {f.offset} ({size} bytes) does not fit "
                f"point_step {step}"
            )
        formats.append(order + POINTFIELD_TYPES[f.datatype])
        offsets.append(int(f.offset))
    n = width * height
    if n == 0:
        return np.empty((0, 3)), 0
    row = int(msg.row_step)
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if row < width * step or len(data) < row * height:
        raise PointCloudLayoutError(
            f"{where}: {len(data)} data bytes do not hold {height} rows of row_step {row} "
            f"(width {width} x point_step {step})"
        )
    rows = data[: row * height].reshape(height, row)[:, : width * step]
    dtype = np.dtype(
        {"names": ["x", "y", "z"], "formats": formats, "offsets": offsets, "itemsize": step}
    )
    arr = np.frombuffer(np.ascontiguousarray(rows).tobytes(), dtype=dtype)
    xyz = np.column_stack([arr["x"], arr["y"], arr["z"]]).astype(np.float64)
    finite = np.all(np.isfinite(xyz), axis=1)
    dropped = int(n - finite.sum())
    return (xyz[finite] if dropped else xyz), dropped


def pointcloud2_message(
    typestore: Any,
    points: ArrayLike,
    frame_id: str,
    stamp_ns: int,
    dtype: Literal["float64", "float32"] = "float64",
) -> Any:
    """A ``sensor_msgs/PointCloud2`` of (n, 3) points (x, y, z; dense, one row)."""
    t = typestore.types
    p = np.ascontiguousarray(np.asarray(points, dtype=dtype).reshape(-1, 3))
    size, code = (8, 8) if dtype == "float64" else (4, 7)
    fields = [
        t["sensor_msgs/msg/PointField"](name=c, offset=i * size, datatype=code, count=1)
        for i, c in enumerate("xyz")
    ]
    return t[CLOUD_TYPE](
        header=_header(typestore, frame_id, stamp_ns),
        height=1,
        width=len(p),
        fields=fields,
        is_bigendian=False,
        point_step=3 * size,
        row_step=3 * size * len(p),
        data=np.frombuffer(p.astype("<" + dtype[0] + str(size)).tobytes(), dtype=np.uint8),
        is_dense=True,
    )


def _header(typestore: Any, frame_id: str, stamp_ns: int) -> Any:
    t = typestore.types
    stamp = t["builtin_interfaces/msg/Time"](sec=int(stamp_ns // NS), nanosec=int(stamp_ns % NS))
    cls = t["std_msgs/msg/Header"]
    if "seq" in cls.__dataclass_fields__:  # ROS 1
        return cls(seq=0, stamp=stamp, frame_id=frame_id)
    return cls(stamp=stamp, frame_id=frame_id)


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * NS + int(header.stamp.nanosec)


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True, eq=False)
class BagLog:
    """Clouds and odometry read from a bag, each in the bag's own frames.

    cloud_stamps : (K,) int64 ns, sorted; clouds : K arrays (n_k, 3) in their frame
    ``cloud_frames[k]``; cloud_dropped : (K,) non-finite rows skipped.
    odom_stamps : (M,) int64 ns, sorted; odom_positions : (M, 3); odom_quaternions :
    (M, 4) ``(x, y, z, w)``, R_world_body; odom_twists : (M, 3) linear twist as recorded.
    """

    path: Path
    cloud_topic: str
    odom_topic: str
    cloud_stamps: np.ndarray
    clouds: list[FloatArray]
    cloud_frames: list[str]
    cloud_dropped: np.ndarray
    odom_stamps: np.ndarray
    odom_positions: FloatArray
    odom_quaternions: FloatArray
    odom_twists: FloatArray
    world_frame: str
    body_frame: str


def read_bag(path: str | Path, cloud_topic: str, odom_topic: str) -> BagLog:
    """Read the PointCloud2 and Odometry topics of a ROS 1 or ROS 2 bag."""
    highlevel = require("rosbags.highlevel", "ros", "reading ROS bags")
    typesys = require("rosbags.typesys", "ros", "reading ROS bags")
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag file or directory")
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    try:
        with highlevel.AnyReader([path], default_typestore=store) as reader:
            topics = reader.topics
            for topic, want in ((cloud_topic, CLOUD_TYPE), (odom_topic, ODOM_TYPE)):
                if topic not in topics:
                    raise BagError(
                        f"{path}: no topic {topic!r} (topics: {', '.join(sorted(topics))})"
                    )
                if topics[topic].msgtype != want:
                    raise BagError(
                        f"{path}: topic {topic!r} is {topics[topic].msgtype}, expected {want}"
                    )
            clouds, odoms = [], []
            conns = [c for c in reader.connections if c.topic in (cloud_topic, odom_topic)]
            for conn, _, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.topic == cloud_topic:
                    pts, dropped = pointcloud2_xyz(msg)
                    clouds.append((_stamp_ns(msg.header), pts, msg.header.frame_id, dropped))
                else:
                    odoms.append(msg)
    except Evade3dError:
        raise
    except Exception as exc:  # rosbags raises its own reader and serde errors
        raise BagError(f"{path}: cannot read bag: {type(exc).__name__}: {exc}") from exc
    if not clouds:
        raise BagError(f"{path}: topic {cloud_topic!r} has no messages")
    if not odoms:
        raise BagError(f"{path}: topic {odom_topic!r} has no messages")
    clouds.sort(key=lambda c: c[0])
    stamps = np.array([c[0] for c in clouds], dtype=np.int64)
    if np.any(np.diff(stamps) <= 0):
        k = int(np.flatnonzero(np.diff(stamps) <= 0)[0])
        raise BagError(
            f"{path}: clouds on {cloud_topic!r} share the header stamp {stamps[k]} ns; "
            "the controller needs strictly increasing times"
        )
    odoms.sort(key=_odom_stamp)
    pose = [o.pose.pose for o in odoms]
    return BagLog(
        path=path,
        cloud_topic=cloud_topic,
        odom_topic=odom_topic,
        cloud_stamps=stamps,
        clouds=[c[1] for c in clouds],
        cloud_frames=[c[2] for c in clouds],
        cloud_dropped=np.array([c[3] for c in clouds], dtype=np.int64),
        odom_stamps=np.array([_odom_stamp(o) for o in odoms], dtype=np.int64),
        odom_positions=np.array([[p.position.x, p.position.y, p.position.z] for p in pose]),
        odom_quaternions=np.array(
            [[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w] for p in pose]
        ),
        odom_twists=np.array(
            [
                [o.twist.twist.linear.x, o.twist.twist.linear.y, o.twist.twist.linear.z]
                for o in odoms
            ]
        ),
        world_frame=odoms[0].header.frame_id,
        body_frame=odoms[0].child_frame_id,
    )


def _odom_stamp(msg: Any) -> int:
    return _stamp_ns(msg.header)


# --------------------------------------------------------------------------- replay


@dataclass(frozen=True)
class FrameOptions:
    """How bag frames map to the controller's NED frame (see the module docstring)."""

    enu: bool = False  # world frame is ENU (REP 103): convert to NED
    fixed_frame: RigidTransform | None = None  # T_world_cloud for every cloud
    sensor_pose: RigidTransform | None = None  # T_body_sensor, clouds not in the world frame
    twist_frame: Literal["child", "parent"] = "child"
    pose_tolerance: float = 0.05  # s, nearest odometry must be this close to a cloud


@dataclass(frozen=True, eq=False)
class Replay:
    """The controller run over a bag: one row per cloud.

    stamps : (K,) int64 ns; time : (K,) s since the first cloud; positions, velocities :
    (K, 3) NED, the state given to the controller; points : K arrays (n_k, 3) NED;
    commands : (K, 3) m/s; records : K DecisionRecords; pose_offsets : (K,) s between
    each cloud and the odometry used; final_position : (3,) last odometry position.
    """

    log: BagLog
    goal: FloatArray
    dt: float
    stamps: np.ndarray
    time: FloatArray
    positions: FloatArray
    velocities: FloatArray
    points: list[FloatArray]
    commands: FloatArray
    records: list[DecisionRecord]
    pose_offsets: FloatArray
    final_position: FloatArray
    frames: FrameOptions

    @property
    def steps(self) -> int:
        return len(self.stamps)


def cloud_period(stamps: np.ndarray) -> float | None:
    """Median period [s] of the cloud stamps, or None with fewer than two clouds."""
    if len(stamps) < 2:
        return None
    return float(np.median(np.diff(stamps))) / NS


def nearest_odometry(log: BagLog, tolerance: float) -> tuple[np.ndarray, FloatArray]:
    """Index of the odometry message nearest each cloud, and its offset [s]; NoPoseError
    for the first cloud with none within ``tolerance`` seconds."""
    o = log.odom_stamps
    right = np.clip(np.searchsorted(o, log.cloud_stamps), 0, len(o) - 1)
    left = np.clip(right - 1, 0, len(o) - 1)
    use_left = np.abs(log.cloud_stamps - o[left]) <= np.abs(o[right] - log.cloud_stamps)
    idx = np.where(use_left, left, right)
    offset = (o[idx] - log.cloud_stamps) / NS
    bad = np.flatnonzero(np.abs(offset) > tolerance)
    if len(bad):
        k = int(bad[0])
        raise NoPoseError(
            f"{log.path}: cloud {k} (stamp {log.cloud_stamps[k]} ns) has no odometry on "
            f"{log.odom_topic!r} within {tolerance} s (nearest is {abs(offset[k]):.3f} s away)"
        )
    return idx, offset


def replay(
    log: BagLog,
    goal: ArrayLike,
    vehicle: VehicleConfig | None = None,
    controller: ControllerConfig | None = None,
    dt: float | None = None,
    designated_depth: float | None = None,
    frames: FrameOptions | None = None,
    sonar: SonarConfig | None = None,
) -> Replay:
    """Run the controller once per cloud of ``log``.

    goal : (3,) in the controller's NED frame. dt : the controller's sample duration;
    default the median cloud period. The state given to the controller at cloud k is the
    odometry nearest in time: position, and velocity from the twist (see the module
    docstring); points are mapped into the world frame, then to NED when ``frames.enu``.
    sonar : handed to the controller (``Evader.use_sonar``), as the simulator does.
    """
    frames = frames or FrameOptions()
    if dt is None:
        dt = cloud_period(log.cloud_stamps)
        if dt is None:
            raise BagError(f"{log.path}: one cloud only; give the controller's dt")
    idx, offsets = nearest_odometry(log, frames.pose_tolerance)
    to_ned = ENU_TO_NED if frames.enu else np.eye(3)
    evader = Evader(vehicle, controller, dt, designated_depth)
    if sonar is not None:
        evader.use_sonar(sonar)
    g = np.asarray(goal, dtype=float)
    n = log.cloud_stamps.shape[0]
    positions, velocities, commands = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    points, records = [], []
    time = (log.cloud_stamps - log.cloud_stamps[0]) / NS
    for k in range(n):
        j = int(idx[k])
        q = log.odom_positions[j]
        rot = quaternion_matrix(log.odom_quaternions[j])
        v = log.odom_twists[j] if frames.twist_frame == "parent" else rot @ log.odom_twists[j]
        pts = _cloud_in_world(log, k, q, rot, frames)
        if frames.enu:
            q, v, pts = to_ned @ q, to_ned @ v, pts @ to_ned.T
        cmd, rec = evader.step(float(time[k]), q, v, pts, g)
        positions[k], velocities[k], commands[k] = q, v, cmd
        points.append(pts)
        records.append(rec)
    final = log.odom_positions[-1]
    return Replay(
        log=log,
        goal=g,
        dt=float(dt),
        stamps=log.cloud_stamps,
        time=time,
        positions=positions,
        velocities=velocities,
        points=points,
        commands=commands,
        records=records,
        pose_offsets=offsets,
        final_position=to_ned @ final if frames.enu else final.copy(),
        frames=frames,
    )


def _cloud_in_world(
    log: BagLog, k: int, q: FloatArray, rot: FloatArray, frames: FrameOptions
) -> FloatArray:
    pts = log.clouds[k]
    if frames.fixed_frame is not None:
        return frames.fixed_frame.apply(pts)
    if log.cloud_frames[k] == log.world_frame:
        return pts
    if frames.sensor_pose is not None:
        pts = frames.sensor_pose.apply(pts)
    return pts @ rot.T + q


def replay_scenario(rep: Replay, name: str, base: ScenarioConfig | None = None) -> ScenarioConfig:
    """The effective configuration of a replay: ``base``'s vehicle, controller and sonar
    settings (defaults without it), the replay's dt and goal, and no obstacles."""
    base = base or ScenarioConfig(name=name, obstacles=[])
    goal = base.goal.model_copy(update={"position": tuple(float(x) for x in rep.goal)})
    return base.model_copy(
        update={
            "name": name,
            "description": f"replay of {rep.log.path.name} ({rep.log.cloud_topic}, "
            f"{rep.log.odom_topic})",
            "dt": rep.dt,
            "max_time": max(rep.steps, 1) * rep.dt,
            "goal": goal,
            "obstacles": [],
        }
    )


# --------------------------------------------------------------------------- writing


StorageName = Literal["sqlite3", "mcap", "ros1"]


def write_episode_bag(
    ep: Any,
    path: str | Path,
    storage: StorageName = "sqlite3",
    *,
    cloud_topic: str = "/sonar/points",
    odom_topic: str = "/odom",
    cloud_frame: Literal["world", "body"] = "world",
    twist_frame: Literal["child", "parent"] = "child",
    enu: bool = False,
    point_type: Literal["float64", "float32"] = "float64",
    start_ns: int = 1_700_000_000 * NS,
) -> Path:
    """Write a simulated episode as a bag: one PointCloud2 per step (the sensed
    objectPoints) and one Odometry per position (K + 1), stamped ``start_ns + k·dt``.

    storage : ROS 2 ``sqlite3`` or ``mcap`` (a bag directory), or ``ros1`` (a .bag file).
    cloud_frame : ``world`` (frame ``ned``/``enu``, as the odometry) or ``body`` (the
    odometry child frame ``base_link``). twist_frame : ``child`` (the Odometry
    definition, body frame) or ``parent`` (world frame). enu : write REP 103 frames
    (ENU world, FLU body) instead of NED/FRD. The odometry orientation is r(ψ, θ) of the
    velocity heading, as the simulated sonar uses.
    """
    typesys = require("rosbags.typesys", "ros", "writing ROS bags")
    path = Path(path)
    ros1 = storage == "ros1"
    store = typesys.get_typestore(
        typesys.Stores.ROS1_NOETIC if ros1 else typesys.Stores.ROS2_HUMBLE
    )
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    dt_ns = round(ep.scenario.dt * NS)
    world = "enu" if enu else "ned"
    body = "base_link" if enu else "base_link_frd"
    m = ENU_TO_NED if enu else np.eye(3)  # NED <-> ENU, its own inverse
    f = FRD_TO_FLU if enu else np.eye(3)
    velocities = np.vstack(
        [np.asarray(ep.scenario.vehicle.velocity, dtype=float)[None], ep.commands]
    )
    headings = _headings(ep, velocities)
    writer = _open_writer(path, storage)
    with writer:
        kw = {} if ros1 else {"serialization_format": "cdr"}
        c_cloud = writer.add_connection(cloud_topic, CLOUD_TYPE, typestore=store, **kw)
        c_odom = writer.add_connection(odom_topic, ODOM_TYPE, typestore=store, **kw)
        for k in range(len(ep.positions)):
            stamp = start_ns + k * dt_ns
            q, v = ep.positions[k], velocities[k]
            r_ned = rot_yaw_pitch(*headings[k])  # R_ned_frd
            r_world = m @ r_ned @ f  # R_world_body in the written convention
            v_out = m @ v if twist_frame == "parent" else f @ (r_ned.T @ v)
            odom = _odometry(store, world, body, stamp, m @ q, matrix_quaternion(r_world), v_out)
            writer.write(c_odom, stamp, serialize(odom, ODOM_TYPE))
            if k == ep.steps:
                break
            pts = ep.points[ep.points_step == k]
            if cloud_frame == "world":
                out, frame = pts @ m.T, world
            else:
                out, frame = ((pts - q) @ r_ned) @ f.T, body
            cloud = pointcloud2_message(store, out, frame, stamp, point_type)
            writer.write(c_cloud, stamp, serialize(cloud, CLOUD_TYPE))
    return path


def _headings(ep: Any, velocities: FloatArray) -> list[tuple[float, float]]:
    """(ψ, θ) at each position, as the simulator keeps them (last heading at zero speed)."""
    goal = np.asarray(ep.scenario.goal.position, dtype=float)
    out = []
    last = yaw_pitch(goal - ep.positions[0]) if not np.any(velocities[0]) else None
    for v in velocities[: len(ep.positions)]:
        last = yaw_pitch(v) if np.linalg.norm(v) > 0 else last
        out.append(last)
    return out


def _open_writer(path: Path, storage: StorageName) -> Any:
    if storage == "ros1":
        rosbag1 = require("rosbags.rosbag1", "ros", "writing ROS bags")
        return rosbag1.Writer(path)
    rosbag2 = require("rosbags.rosbag2", "ros", "writing ROS bags")
    plugins = {"sqlite3": rosbag2.StoragePlugin.SQLITE3, "mcap": rosbag2.StoragePlugin.MCAP}
    if storage not in plugins:
        raise BagError(f"unknown bag storage {storage!r}; use sqlite3, mcap or ros1")
    return rosbag2.Writer(path, version=9, storage_plugin=plugins[storage])


def _odometry(
    store: Any, world: str, body: str, stamp: int, q: FloatArray, quat: FloatArray, v: FloatArray
) -> Any:
    t = store.types
    vec = t["geometry_msgs/msg/Vector3"]
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(q[0]), y=float(q[1]), z=float(q[2])),
        orientation=t["geometry_msgs/msg/Quaternion"](
            x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3])
        ),
    )
    twist = t["geometry_msgs/msg/Twist"](
        linear=vec(x=float(v[0]), y=float(v[1]), z=float(v[2])), angular=vec(x=0.0, y=0.0, z=0.0)
    )
    return t[ODOM_TYPE](
        header=_header(store, world, stamp),
        child_frame_id=body,
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )
