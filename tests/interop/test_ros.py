"""Bags written with rosbags from a simulated run, replayed: the controller sees the same
inputs and so gives the same commands."""

import csv
import json
import sys
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("rosbags")

from evade3d.cli import main  # noqa: E402
from evade3d.interop import ros  # noqa: E402
from evade3d.interop._deps import MissingExtraError, require  # noqa: E402
from evade3d.scenario import write_scenario  # noqa: E402

TOPICS = ["--cloud-topic", "/sonar/points", "--odom-topic", "/odom"]


def _read_commands(out):
    with (out / "commands.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    cmd = np.array([[float(r[f"cmd_{c}"]) for c in "xyz"] for r in rows])
    with (out / "decisions.csv").open() as fh:
        branches = [r["branch"] for r in csv.DictReader(fh)]
    return cmd, branches


def _bag(tmp_path, ep, storage, **kw):
    path = tmp_path / ("run.bag" if storage == "ros1" else f"run-{storage}")
    return ros.write_episode_bag(ep, path, storage, **kw)


@pytest.mark.parametrize(("storage", "enu"), [("sqlite3", False), ("mcap", False), ("ros1", True)])
def test_replay_gives_the_simulated_commands_bit_for_bit(tmp_path, field_episode, storage, enu):
    ep = field_episode
    bag = _bag(tmp_path, ep, storage, twist_frame="parent", enu=enu)
    config = tmp_path / "scenario.toml"
    write_scenario(ep.scenario, config)
    out = tmp_path / "out"
    args = [
        "replay",
        str(bag),
        *TOPICS,
        "--config",
        str(config),
        "--twist-frame",
        "parent",
        "--out",
        str(out),
        "--no-figures",
    ]
    assert main(args + (["--enu"] if enu else [])) == 0
    cmd, branches = _read_commands(out)
    assert cmd.shape == ep.commands.shape
    assert np.array_equal(cmd, ep.commands)  # the CSV holds 17 significant digits
    assert branches == list(ep.branch)
    info = json.loads((out / "replay.json").read_text())
    assert info["clouds"] == ep.steps and info["odometry_messages"] == ep.steps + 1
    assert info["dt"] == ep.scenario.dt and info["max_pose_offset"] == 0.0


def test_replay_of_body_frame_clouds_and_child_twist(tmp_path, field_episode):
    """REP 103 frames (ENU world, FLU body), clouds in the body frame and the twist in the
    child frame, as nav_msgs/Odometry defines it: equal up to the rounding of the rotations."""
    ep = field_episode
    bag = _bag(tmp_path, ep, "sqlite3", cloud_frame="body", enu=True)
    sc = ep.scenario
    log = ros.read_bag(bag, "/sonar/points", "/odom")
    assert log.world_frame == "enu" and set(log.cloud_frames) == {"base_link"}
    rep = ros.replay(
        log,
        sc.goal.position,
        sc.vehicle,
        sc.controller,
        designated_depth=sc.goal.designated_depth,
        sonar=sc.sonar,  # as the simulator tells it
        frames=ros.FrameOptions(enu=True),
    )
    np.testing.assert_allclose(rep.commands, ep.commands, rtol=0, atol=1e-9)
    assert [r.branch for r in rep.records] == list(ep.branch)
    np.testing.assert_allclose(rep.positions, ep.positions[:-1], rtol=0, atol=1e-12)


def test_replay_writes_figures_and_mcap(tmp_path, field_episode):
    ep = field_episode
    bag = _bag(tmp_path, ep, "mcap")
    out = tmp_path / "out"
    goal = ",".join(str(g) for g in ep.scenario.goal.position)
    assert main(["replay", str(bag), *TOPICS, "--goal", goal, "--out", str(out), "--mcap"]) == 0
    for f in (
        "commands.csv",
        "decisions.csv",
        "replay.json",
        "scenario.toml",
        "top_view.png",
        "view_3d.png",
        "state.png",
        "run.mcap",
    ):
        assert (out / f).is_file(), f


def _cloud(fields, data, width, point_step, big=False, height=1, row_step=None):
    return SimpleNamespace(
        header=SimpleNamespace(frame_id="sonar"),
        fields=[SimpleNamespace(name=n, offset=o, datatype=t, count=1) for n, o, t in fields],
        data=np.frombuffer(data, dtype=np.uint8),
        width=width,
        height=height,
        point_step=point_step,
        row_step=row_step if row_step is not None else width * point_step,
        is_bigendian=big,
    )


@pytest.mark.parametrize("big", [False, True])
def test_pointcloud2_float32_with_padding_offsets_and_nans(big):
    pts = np.array([[1.5, -2.0, 3.25], [np.nan, 0.0, 1.0], [4.0, 5.0, -6.5]])
    order = ">" if big else "<"
    # point_step 20: intensity first, z before y, 4 bytes of padding; rows padded too
    dt = np.dtype(
        {
            "names": ["i", "x", "z", "y"],
            "formats": [order + "f4"] * 4,
            "offsets": [0, 4, 8, 12],
            "itemsize": 20,
        }
    )
    rec = np.zeros(3, dtype=dt)
    rec["x"], rec["y"], rec["z"], rec["i"] = pts[:, 0], pts[:, 1], pts[:, 2], 7.0
    rows = rec.tobytes()
    row_step = 3 * 20 + 8
    data = rows + b"\0" * 8 + rows + b"\0" * 8  # two rows
    msg = _cloud(
        [("intensity", 0, 7), ("x", 4, 7), ("z", 8, 7), ("y", 12, 7)],
        data,
        width=3,
        point_step=20,
        big=big,
        height=2,
        row_step=row_step,
    )
    xyz, dropped = ros.pointcloud2_xyz(msg)
    assert dropped == 2 and xyz.dtype == np.float64
    expected = pts[[0, 2]]
    assert np.array_equal(xyz, np.vstack([expected, expected]))


def test_pointcloud2_float64_is_exact():
    pts = np.random.default_rng(0).normal(size=(5, 3)) * 100
    msg = _cloud(
        [("x", 0, 8), ("y", 8, 8), ("z", 16, 8)],
        pts.astype("<f8").tobytes(),
        width=5,
        point_step=24,
    )
    xyz, dropped = ros.pointcloud2_xyz(msg)
    assert dropped == 0 and np.array_equal(xyz, pts)


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ([("x", 0, 8), ("y", 8, 8)], "no field 'z'"),
        ([("x", 0, 3), ("y", 2, 3), ("z", 4, 3)], "field 'x' is INT16; only FLOAT32 and FLOAT64"),
        ([("x", 0, 8), ("y", 8, 8), ("z", 20, 8)], "does not fit point_step 24"),
    ],
)
def test_pointcloud2_unsupported_layouts(fields, match):
    with pytest.raises(ros.PointCloudLayoutError, match=match):
        ros.pointcloud2_xyz(_cloud(fields, bytes(48), width=2, point_step=24))


def test_pointcloud2_short_data():
    msg = _cloud([("x", 0, 8), ("y", 8, 8), ("z", 16, 8)], bytes(30), width=2, point_step=24)
    with pytest.raises(ros.PointCloudLayoutError, match="30 data bytes"):
        ros.pointcloud2_xyz(msg)


def _log(cloud_stamps, odom_stamps, cloud_frame="ned"):
    n, m = len(cloud_stamps), len(odom_stamps)
    return ros.BagLog(
        path=ros.Path("x"),
        cloud_topic="/c",
        odom_topic="/o",
        cloud_stamps=np.array(cloud_stamps, dtype=np.int64),
        clouds=[np.array([[1.0, 0.0, 0.0]])] * n,
        cloud_frames=[cloud_frame] * n,
        cloud_dropped=np.zeros(n, dtype=np.int64),
        odom_stamps=np.array(odom_stamps, dtype=np.int64),
        odom_positions=np.arange(3 * m, dtype=float).reshape(m, 3),
        odom_quaternions=np.tile([0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)], (m, 1)),  # yaw 90°
        odom_twists=np.tile([1.0, 0.0, 0.0], (m, 1)),
        world_frame="ned",
        body_frame="base",
    )


def test_nearest_odometry_and_tolerance():
    ms = 1_000_000
    log = _log([0, 100 * ms, 260 * ms], [0, 90 * ms, 140 * ms, 240 * ms])
    idx, off = ros.nearest_odometry(log, tolerance=0.05)
    assert idx.tolist() == [0, 1, 3] and np.allclose(off, [0.0, -0.01, -0.02])
    with pytest.raises(ros.NoPoseError, match=r"cloud 2 .* within 0.01 s \(nearest is 0.020 s"):
        ros.nearest_odometry(log, tolerance=0.01)


def test_frames_body_sensor_fixed_and_child_twist():
    log = _log([0, ros.NS], [0, ros.NS], cloud_frame="sonar")
    rep = ros.replay(log, [100.0, 0.0, 0.0], dt=1.0)
    # body x (1, 0, 0) under a 90° yaw is world y (+ the position (0, 1, 2)); the child
    # twist turns the same way
    assert np.allclose(rep.points[0], [[0.0, 2.0, 2.0]])
    assert np.allclose(rep.velocities[0], [0.0, 1.0, 0.0])
    mount = ros.RigidTransform.from_xyz_rpy([0.5, 0.0, 0.0, 0.0, 0.0, np.pi / 2])
    rep = ros.replay(
        log,
        [100.0, 0.0, 0.0],
        dt=1.0,
        frames=ros.FrameOptions(sensor_pose=mount, twist_frame="parent"),
    )
    # sensor x -> body y, + 0.5 forward: (0.5, 1, 0) in the body -> (-1, 0.5, 0) + (0, 1, 2)
    assert np.allclose(rep.points[0], [[-1.0, 1.5, 2.0]])
    assert np.allclose(rep.velocities[0], [1.0, 0.0, 0.0])
    fixed = ros.RigidTransform.from_xyz_rpy([10.0, 20.0, 30.0, 0.0, 0.0, 0.0])
    rep = ros.replay(log, [100.0, 0.0, 0.0], dt=1.0, frames=ros.FrameOptions(fixed_frame=fixed))
    assert np.allclose(rep.points[1], [[11.0, 20.0, 30.0]])


# ---------------------------------------------------------------- CLI errors: exit 2, one line


def _one_line_error(capsys, args, match):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("evade3d: error: "), err
    assert match in err, err


def test_missing_topic(tmp_path, field_episode, capsys):
    bag = _bag(tmp_path, field_episode, "sqlite3")
    _one_line_error(
        capsys,
        [
            "replay",
            str(bag),
            "--cloud-topic",
            "/points",
            "--odom-topic",
            "/odom",
            "--goal",
            "0,0,0",
            "--out",
            str(tmp_path / "o"),
        ],
        "no topic '/points' (topics: /odom, /sonar/points)",
    )


def test_topic_of_wrong_type(tmp_path, field_episode, capsys):
    bag = _bag(tmp_path, field_episode, "sqlite3")
    _one_line_error(
        capsys,
        [
            "replay",
            str(bag),
            "--cloud-topic",
            "/odom",
            "--odom-topic",
            "/odom",
            "--goal",
            "0,0,0",
            "--out",
            str(tmp_path / "o"),
        ],
        "topic '/odom' is nav_msgs/msg/Odometry, expected sensor_msgs/msg/PointCloud2",
    )


def _hand_bag(path, cloud_fields, odom_offset_ns):
    """A ROS 2 bag with one cloud at t0 of the given fields and odometry at t0 + offset."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    t0 = 5 * ros.NS
    cloud = t[ros.CLOUD_TYPE](
        header=ros._header(store, "ned", t0),
        height=1,
        width=1,
        fields=[
            t["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=1)
            for n, o, d in cloud_fields
        ],
        is_bigendian=False,
        point_step=24,
        row_step=24,
        data=np.zeros(24, dtype=np.uint8),
        is_dense=True,
    )
    odom = ros._odometry(
        store,
        "ned",
        "base",
        t0 + odom_offset_ns,
        np.zeros(3),
        np.array([0.0, 0.0, 0.0, 1.0]),
        np.ones(3),
    )
    with Writer(path, version=9) as w:
        c = w.add_connection("/cloud", ros.CLOUD_TYPE, typestore=store)
        o = w.add_connection("/odom", ros.ODOM_TYPE, typestore=store)
        w.write(c, t0, store.serialize_cdr(cloud, ros.CLOUD_TYPE))
        w.write(o, t0, store.serialize_cdr(odom, ros.ODOM_TYPE))
    return path


def test_unsupported_layout_exits_2(tmp_path, capsys):
    bag = _hand_bag(tmp_path / "b", [("x", 0, 5), ("y", 4, 5), ("z", 8, 5)], 0)
    _one_line_error(
        capsys,
        [
            "replay",
            str(bag),
            "--cloud-topic",
            "/cloud",
            "--odom-topic",
            "/odom",
            "--goal",
            "0,0,0",
            "--dt",
            "1",
            "--out",
            str(tmp_path / "o"),
        ],
        "field 'x' is INT32; only FLOAT32 and FLOAT64 are supported",
    )


def test_no_pose_near_a_cloud_exits_2(tmp_path, capsys):
    bag = _hand_bag(tmp_path / "b", [("x", 0, 8), ("y", 8, 8), ("z", 16, 8)], ros.NS // 2)
    _one_line_error(
        capsys,
        [
            "replay",
            str(bag),
            "--cloud-topic",
            "/cloud",
            "--odom-topic",
            "/odom",
            "--goal",
            "0,0,0",
            "--dt",
            "1",
            "--out",
            str(tmp_path / "o"),
        ],
        "has no odometry on '/odom' within 0.05 s (nearest is 0.500 s away)",
    )


def test_other_bad_input_exits_2(tmp_path, capsys):
    _one_line_error(
        capsys,
        [
            "replay",
            str(tmp_path / "nope"),
            *TOPICS,
            "--goal",
            "0,0,0",
            "--out",
            str(tmp_path / "o"),
        ],
        "no such bag file or directory",
    )
    _one_line_error(
        capsys,
        ["replay", str(tmp_path), *TOPICS, "--out", str(tmp_path / "o")],
        "replay needs a goal",
    )
    _one_line_error(
        capsys,
        ["replay", str(tmp_path), *TOPICS, "--goal", "1,2", "--out", str(tmp_path / "o")],
        "--goal must be 3 finite numbers",
    )


def test_missing_extra_names_it():
    with pytest.raises(MissingExtraError, match=r"pip install 'evade3d\[ros\]'"):
        require("evade3d_no_such_module", "ros", "reading ROS bags")


def test_replay_without_rosbags_exits_2_naming_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags -> ImportError
    _one_line_error(
        capsys,
        ["replay", str(tmp_path), *TOPICS, "--goal", "0,0,0", "--out", str(tmp_path / "o")],
        "pip install 'evade3d[ros]'",
    )
