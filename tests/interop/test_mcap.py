"""The MCAP file read back with the mcap reader: channels, schemas, counts, timestamps."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_protobuf")

from mcap.reader import make_reader  # noqa: E402

from evade3d.cli import main  # noqa: E402
from evade3d.interop.mcap_export import TOPICS, write_mcap  # noqa: E402

from .conftest import SHAPES  # noqa: E402

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json"


def _read(path):
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        msgs = {}
        for schema, channel, message in reader.iter_messages():
            msgs.setdefault(channel.topic, []).append((schema, message))
    return summary, msgs


def _decode(schema_name, data):
    import importlib

    short = schema_name.split(".")[1]
    mod = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
    msg = getattr(mod, short)()
    msg.ParseFromString(data)
    return msg


def test_channels_schemas_counts_and_timestamps(tmp_path, shapes_episode):
    ep = shapes_episode
    k = ep.steps
    path = write_mcap(ep, tmp_path / "run.mcap")
    summary, msgs = _read(path)
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(TOPICS)
    for topic, ch in channels.items():
        schema = summary.schemas[ch.schema_id]
        assert (schema.name, schema.encoding, ch.message_encoding) == (
            TOPICS[topic],
            "protobuf",
            "protobuf",
        )
    counts = {
        summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()
    }
    expected = {
        "/tf_static": 1,
        "/sonar/points": k,
        "/command": k,
        "/command/arrow": k,
        "/decision": k,
        "/tf": k + 1,
        "/vehicle/pose": k + 1,
        "/vehicle/path": k + 1,
        "/obstacles": k + 1,
    }
    assert counts == expected
    dt_ns = round(ep.scenario.dt * 1e9)
    for topic, items in msgs.items():
        times = [m.log_time for _, m in items]
        n = len(times)
        assert times == [i * dt_ns for i in range(n)], topic
        assert all(m.publish_time == m.log_time for _, m in items)


def test_payloads(tmp_path, shapes_episode):
    ep = shapes_episode
    _, msgs = _read(write_mcap(ep, tmp_path / "run.mcap"))
    k = int(ep.points_step[len(ep.points_step) // 2])  # a step with points
    schema, m = msgs["/sonar/points"][k]
    cloud = _decode(schema.name, m.data)
    assert cloud.frame_id == "ned" and cloud.point_stride == 24
    pts = np.frombuffer(cloud.data, dtype="<f8").reshape(-1, 3)
    assert np.array_equal(pts, ep.points[ep.points_step == k])
    schema, m = msgs["/obstacles"][k]
    scene = _decode(schema.name, m.data)
    kinds = {e.id: (len(e.cubes), len(e.cylinders), len(e.spheres)) for e in scene.entities}
    assert kinds == {
        "obstacle-0": (1, 0, 0),
        "obstacle-1": (0, 1, 0),
        "obstacle-2": (0, 0, 1),
        "goal": (0, 0, 1),
    }
    moving = next(e for e in scene.entities if e.id == "obstacle-2").spheres[0]
    c = ep.scenario.obstacles[2]
    t = k * ep.scenario.dt
    p = moving.pose.position
    assert np.allclose([p.x, p.y, p.z], np.add(c.center, np.multiply(c.velocity, t)))
    assert moving.size.x == 2 * c.radius
    schema, m = msgs["/command"][k]
    v = _decode(schema.name, m.data)
    assert [v.x, v.y, v.z] == ep.commands[k].tolist()
    schema, m = msgs["/decision"][k]
    log = _decode(schema.name, m.data)
    assert f"branch {ep.branch[k]}," in log.message
    schema, m = msgs["/vehicle/path"][k]
    assert len(_decode(schema.name, m.data).poses) == k + 1
    schema, m = msgs["/tf"][-1]
    tf = _decode(schema.name, m.data)
    assert (tf.parent_frame_id, tf.child_frame_id) == ("ned", "vehicle")
    assert [tf.translation.x, tf.translation.y, tf.translation.z] == ep.positions[-1].tolist()


def test_run_mcap_flag(tmp_path):
    sc = tmp_path / "shapes.toml"
    sc.write_text(SHAPES)
    assert main(["run", str(sc), "--no-figures", "--mcap", "--out", str(tmp_path / "o")]) in (0, 1)
    summary, _ = _read(tmp_path / "o" / "shapes" / "seed-0" / "run.mcap")
    assert {c.topic for c in summary.channels.values()} == set(TOPICS)


def test_layout_names_only_exported_topics():
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    used = set(panels["3D!evade3d"]["topics"])
    used |= {p["value"].split(".")[0] for p in panels["Plot!speed"]["paths"]}
    used.add(panels["RosOut!decisions"]["topicToRender"])
    assert used <= set(TOPICS)
    assert panels["3D!evade3d"]["followTf"] == "enu"


def test_run_mcap_without_mcap_exits_2_naming_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "mcap", None)  # import mcap -> ImportError
    sc = tmp_path / "shapes.toml"
    sc.write_text(SHAPES)
    assert main(["run", str(sc), "--mcap", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'evade3d[foxglove]'" in err
    assert not (tmp_path / "o").exists()  # failed before any run
