"""Scenario files: the issue's format loads as written; every bad input is one clear line."""

from __future__ import annotations

import math
import os
import struct
import tomllib
from collections.abc import Callable
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evade3d import scenario
from evade3d.config import (
    BoxConfig,
    ControllerConfig,
    CylinderConfig,
    GoalConfig,
    ScenarioConfig,
    SonarConfig,
    SphereConfig,
    VehicleConfig,
)
from evade3d.errors import ScenarioError
from evade3d.scenario import (
    MAX_FILE_BYTES,
    check_scenario_geometry,
    dump_scenario,
    load_scenario,
    parse_scenario,
    scenario_from_dict,
    write_scenario,
)

PAPER_2 = """\
name = "paper-2"
description = "Kim 2022, Sec. 7.2: the cylinder moves at (-3, -3, 0) m/s"
dt = 1.0                      # s
max_time = 300.0              # s
seed = 0

[vehicle]
position = [0.0, 50.0, 10.0]  # m, NED: x north, y east, z down
velocity = [0.0, 6.3, 0.0]    # m/s
min_speed = 1.2               # m/s
max_speed = 12.75             # m/s
max_accel = 2.0               # m/s^2 (speed rate)
max_turn_rate = 1.2           # rad/s
safety_radius = 10.0          # r, m
collision_radius = 5.0        # r_c, m
process_noise = 1.0           # n_p, m

[goal]
position = [0.0, 500.0, 50.0] # m
tolerance = 10.0              # m
# designated_depth = 50.0     # m, optional

[sonar]
range = 120.0                 # m
horizontal_fov_deg = 180.0
vertical_fov_deg = 180.0
horizontal_rays = 10
vertical_rays = 10
noise_std = 0.05              # m
detection_rate = 0.95

[controller]
horizon_steps = 80            # k_p
grid = 10                     # N
max_collision_count = 100     # maxColNum
icp_min_points = 10           # Th_ICP
icp_lag_steps = 2             # k_d
max_obstacle_speed = 6.0      # m/s

[[obstacles]]
shape = "cylinder"            # vertical axis
center = [0.0, 200.0, 50.0]   # m, middle of the axis
radius = 20.0
height = 100.0
velocity = [-3.0, -3.0, 0.0]  # m/s, optional (default static)

[[obstacles]]
shape = "box"                 # axis-aligned
center = [-112.5, 370.0, 50.0]
size = [175.0, 100.0, 100.0]  # extents along x, y, z

[[obstacles]]
shape = "sphere"
center = [0.0, 300.0, 80.0]
radius = 15.0
"""

MINIMAL = 'name = "minimal"\nobstacles = []\n'


def write(tmp_path: Path, text: str | bytes, name: str = "scenario.toml") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def load_error(path: str | os.PathLike[str]) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    return info.value


def check_error(err: ScenarioError, path: Path | str, key: str, *fragments: str) -> str:
    """The error is a ValueError, one line, and names the file, the key path and the value."""
    text = str(err)
    assert isinstance(err, ValueError)
    assert "\n" not in text and len(text.splitlines()) == 1, text
    assert str(path) in text, text
    assert err.path == str(path)
    assert err.key == key, text
    if key:
        assert key in text, text
    for fragment in fragments:
        assert fragment in text, text
    return text


def bad_file(tmp_path: Path, text: str, key: str, *fragments: str) -> str:
    path = write(tmp_path, text)
    return check_error(load_error(path), path, key, *fragments)


def with_table(table: str, line: str) -> str:
    """MINIMAL plus one key in one table (top level when ``table`` is empty)."""
    if table:
        return f"{MINIMAL}[{table}]\n{line}\n"
    return f"{line}\n{MINIMAL}"


def obstacle(lines: str, extra: str = "") -> str:
    return f'name = "o"\n{extra}[[obstacles]]\n{lines}\n'


# ---------------------------------------------------------------------------
# The format, defaults
# ---------------------------------------------------------------------------


def test_paper_2_document_loads_as_written(tmp_path: Path) -> None:
    cfg = load_scenario(write(tmp_path, PAPER_2))
    assert cfg.name == "paper-2"
    assert cfg.description.startswith("Kim 2022, Sec. 7.2")
    assert (cfg.dt, cfg.max_time, cfg.seed) == (1.0, 300.0, 0)
    assert cfg.vehicle.position == (0.0, 50.0, 10.0)
    assert cfg.vehicle.velocity == (0.0, 6.3, 0.0)
    assert (cfg.vehicle.min_speed, cfg.vehicle.max_speed) == (1.2, 12.75)
    assert (cfg.vehicle.safety_radius, cfg.vehicle.collision_radius) == (10.0, 5.0)
    assert cfg.goal.position == (0.0, 500.0, 50.0)
    assert cfg.goal.designated_depth is None  # commented out
    assert cfg.sonar.detection_rate == 0.95
    assert cfg.sonar.horizontal_fov == pytest.approx(math.pi)
    assert cfg.controller.horizon_steps == 80
    # keys the document leaves out get their defaults
    assert cfg.controller.icp_max_iterations == 30
    assert cfg.controller.icp_tolerance == 1e-4
    assert cfg.controller.method == "evade3d"

    cylinder, box, sphere = cfg.obstacles
    assert isinstance(cylinder, CylinderConfig)
    assert (cylinder.center, cylinder.radius, cylinder.height) == ((0.0, 200.0, 50.0), 20.0, 100.0)
    assert cylinder.velocity == (-3.0, -3.0, 0.0)
    assert isinstance(box, BoxConfig)
    assert box.size == (175.0, 100.0, 100.0)
    assert box.velocity == (0.0, 0.0, 0.0)  # static by default
    assert isinstance(sphere, SphereConfig)
    assert (sphere.center, sphere.radius, sphere.velocity) == ((0.0, 300.0, 80.0), 15.0, (0, 0, 0))


def test_minimal_file_gets_all_paper_defaults(tmp_path: Path) -> None:
    cfg = load_scenario(write(tmp_path, MINIMAL))
    assert cfg.obstacles == []
    assert cfg.vehicle == VehicleConfig()
    assert cfg.goal == GoalConfig()
    assert cfg.sonar == SonarConfig()
    assert cfg.controller == ControllerConfig()
    assert (cfg.description, cfg.dt, cfg.max_time, cfg.seed) == ("", 1.0, 300.0, 0)
    # Kim 2022, Section 7, spelled out so that a changed default fails here
    assert cfg.vehicle.position == (0.0, 50.0, 10.0)
    assert (cfg.vehicle.min_speed, cfg.vehicle.max_speed, cfg.vehicle.max_accel) == (
        1.2,
        12.75,
        2.0,
    )
    assert cfg.sonar.range == 120.0
    assert (cfg.sonar.horizontal_rays, cfg.sonar.vertical_rays) == (10, 10)
    assert (cfg.controller.horizon_steps, cfg.controller.grid) == (80, 10)
    assert cfg.controller.max_collision_count == 100
    # the paper document only restates defaults, apart from its name and obstacles
    paper = parse_scenario(PAPER_2)
    assert paper.model_copy(update={"name": "minimal", "description": "", "obstacles": []}) == cfg


def test_integer_literal_is_accepted_for_a_float_key() -> None:
    cfg = parse_scenario(MINIMAL + "[vehicle]\nmax_speed = 12\n")
    assert cfg.vehicle.max_speed == 12.0
    assert type(cfg.vehicle.max_speed) is float


def test_parse_and_dict_entry_points_agree_with_load(tmp_path: Path) -> None:
    from_file = load_scenario(write(tmp_path, PAPER_2))
    assert parse_scenario(PAPER_2) == from_file
    assert scenario_from_dict(tomllib.loads(PAPER_2)) == from_file
    assert load_scenario(str(tmp_path / "scenario.toml")) == from_file


def test_utf8_bom_is_accepted(tmp_path: Path) -> None:
    assert load_scenario(write(tmp_path, b"\xef\xbb\xbf" + MINIMAL.encode())).name == "minimal"


# ---------------------------------------------------------------------------
# Reading the file
# ---------------------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    check_error(load_error(path), path, "", "no such file")


def test_directory(tmp_path: Path) -> None:
    check_error(load_error(tmp_path), tmp_path, "", "is a directory")


def test_not_a_regular_file() -> None:
    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null")
    check_error(load_error("/dev/null"), "/dev/null", "", "not a regular file")


def test_unreadable_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = write(tmp_path, MINIMAL)

    def denied(*args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Permission denied")

    # chmod 000 does not stop root (the CI user here), so fail the open itself
    monkeypatch.setattr(scenario, "open", denied, raising=False)
    check_error(load_error(path), path, "", "cannot read file", "Permission denied")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root reads anything")
def test_unreadable_file_by_permissions(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL)
    path.chmod(0)
    check_error(load_error(path), path, "", "Permission denied")


def test_too_large_file_is_refused_before_reading(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "huge.toml"
    with open(path, "wb") as f:
        f.truncate(10_000_000)  # sparse: 10 MB on paper, instant to make

    def must_not_open(*args: object, **kwargs: object) -> None:
        raise AssertionError("the file was opened although its size is over the limit")

    monkeypatch.setattr(scenario, "open", must_not_open, raising=False)
    check_error(load_error(path), path, "", "too large", "10000000 bytes", str(MAX_FILE_BYTES))


def test_file_at_the_limit_is_read(tmp_path: Path) -> None:
    text = MINIMAL + "#" * (MAX_FILE_BYTES - len(MINIMAL) - 1) + "\n"
    assert len(text.encode()) == MAX_FILE_BYTES
    assert load_scenario(write(tmp_path, text)).name == "minimal"
    err = load_error(write(tmp_path, text + "\n"))
    assert "too large" in str(err)


def test_non_utf8_bytes_name_the_offset(tmp_path: Path) -> None:
    raw = b'name = "caf\xe9"\nobstacles = []\n'  # latin-1, not UTF-8
    path = write(tmp_path, raw)
    check_error(load_error(path), path, "", "not valid UTF-8", "byte offset 11", "\\xe9", "line 1")


@pytest.mark.parametrize("text", ["", "   \n\n", "\ufeff"])
def test_empty_file(tmp_path: Path, text: str) -> None:
    bad_file(tmp_path, text, "", "empty", "'name'", "'obstacles'")


def test_comments_only_file(tmp_path: Path) -> None:
    bad_file(tmp_path, "# a scenario\n# to be written\n", "", "no keys", "'name'", "'obstacles'")


def test_missing_required_key(tmp_path: Path) -> None:
    bad_file(tmp_path, 'name = "x"\n', "obstacles", "missing required key 'obstacles'")


# ---------------------------------------------------------------------------
# TOML syntax
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "key", "line", "source"),
    [
        (MINIMAL + "dt = 1.0.0\n", "dt", 3, "'dt = 1.0.0'"),
        (MINIMAL + "[vehicle]\nmax_speed = \n", "vehicle.max_speed", 4, "'max_speed ='"),
        (PAPER_2.replace("radius = 15.0", "radius = 15.0 m"), "obstacles[2].radius", 55, "15.0 m"),
        (MINIMAL + "[sonar\nrange = 1.0\n", "", 3, "'[sonar'"),
    ],
)
def test_toml_syntax_error(tmp_path: Path, text: str, key: str, line: int, source: str) -> None:
    bad_file(tmp_path, text, key, "TOML syntax error", f"at line {line}, column", source)


def test_duplicate_key_is_a_syntax_error(tmp_path: Path) -> None:
    bad_file(tmp_path, MINIMAL + 'name = "again"\n', "name", "TOML syntax error", "overwrite")


def test_deep_nesting_is_reported_not_crashed(tmp_path: Path) -> None:
    bad_file(tmp_path, MINIMAL + "x = " + "[" * 50_000, "", "nested too deeply")


# ---------------------------------------------------------------------------
# Unknown keys
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "key", "hint"),
    [
        (
            MINIMAL + "[vehicle]\nmax_sped = 12.0\n",
            "vehicle.max_sped",
            "(did you mean 'max_speed'?)",
        ),
        (MINIMAL + "[vehical]\nmax_speed = 12.0\n", "vehical", "(did you mean 'vehicle'?)"),
        (with_table("", "max_tme = 12.0"), "max_tme", "(did you mean 'max_time'?)"),
        (MINIMAL + "[sonar]\ndetection_rat = 12.0\n", "sonar.detection_rat", "'detection_rate'"),
        (
            obstacle('shape = "sphere"\ncenter = [0.0, 0.0, 0.0]\nradus = 12.0'),
            "obstacles[0].radus",
            "(did you mean 'radius'?)",
        ),
        (
            obstacle(
                'shape = "box"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 1.0, 1.0]\nsise = 12.0'
            ),
            "obstacles[0].sise",
            "(did you mean 'size'?)",
        ),
    ],
)
def test_unknown_key_suggests_close_match(tmp_path: Path, text: str, key: str, hint: str) -> None:
    bad_file(tmp_path, text, key, f"unknown key '{key}'", hint, "12.0")


def test_unknown_key_without_close_match_lists_allowed_keys(tmp_path: Path) -> None:
    text = bad_file(tmp_path, MINIMAL + "[goal]\nwibble = 3\n", "goal.wibble", "value 3")
    assert "did you mean" not in text
    assert "allowed keys: position, tolerance, designated_depth" in text


def test_unknown_key_with_newline_stays_one_line(tmp_path: Path) -> None:
    text = bad_file(tmp_path, MINIMAL + '[vehicle]\n"max\\nspeed" = 3\n', "vehicle.'max\\nspeed'")
    assert "unknown key" in text


def test_obstacle_key_of_another_shape_is_unknown(tmp_path: Path) -> None:
    text = obstacle('shape = "sphere"\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nheight = 2.0')
    bad_file(tmp_path, text, "obstacles[0].height", "unknown key", "value 2.0")


# ---------------------------------------------------------------------------
# Wrong types, non-finite numbers, out-of-range values
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("table", "line", "key", "value"),
    [
        ("", 'dt = "1.0"', "dt", "string '1.0'"),
        ("vehicle", 'max_speed = "fast"', "vehicle.max_speed", "string 'fast'"),
        ("vehicle", "max_speed = true", "vehicle.max_speed", "boolean True"),
        ("", "seed = 1.0", "seed", "float 1.0"),
        ("sonar", "horizontal_rays = 10.0", "sonar.horizontal_rays", "float 10.0"),
        ("controller", "grid = false", "controller.grid", "boolean False"),
        ("", "description = 3", "description", "integer 3"),
        ("vehicle", "position = 3.0", "vehicle.position", "float 3.0"),
        ("vehicle", 'position = [0.0, "x", 1.0]', "vehicle.position[1]", "string 'x'"),
        ("goal", "designated_depth = [1.0]", "goal.designated_depth", "array [1.0]"),
        ("", "vehicle = 3", "vehicle", "integer 3"),
        ("", 'controller = "paper"', "controller", "string 'paper'"),
    ],
)
def test_wrong_type(tmp_path: Path, table: str, line: str, key: str, value: str) -> None:
    bad_file(tmp_path, with_table(table, line), key, "expected", value)


def test_obstacles_must_be_an_array_of_tables(tmp_path: Path) -> None:
    bad_file(tmp_path, 'name = "x"\nobstacles = 3\n', "obstacles", "expected an array", "3")
    bad_file(tmp_path, 'name = "x"\nobstacles = [1]\n', "obstacles[0]", "expected a table", "1")


@pytest.mark.parametrize("literal", ["nan", "+nan", "-nan", "inf", "+inf", "-inf"])
@pytest.mark.parametrize(
    ("table", "name"),
    [
        ("", "dt"),
        ("vehicle", "max_speed"),
        ("goal", "designated_depth"),
        ("sonar", "horizontal_fov_deg"),  # a bounded key without allow_inf_nan in config.py
        ("controller", "icp_tolerance"),
    ],
)
def test_non_finite_number(tmp_path: Path, table: str, name: str, literal: str) -> None:
    key = f"{table}.{name}" if table else name
    shown = repr(float(literal))
    bad_file(tmp_path, with_table(table, f"{name} = {literal}"), key, "finite", f"got {shown}")


def test_non_finite_vector_component(tmp_path: Path) -> None:
    line = "velocity = [0.0, inf, 0.0]"
    bad_file(tmp_path, with_table("vehicle", line), "vehicle.velocity[1]", "finite", "inf")


@pytest.mark.parametrize(
    ("text", "key", "rule", "value"),
    [
        (with_table("", "dt = 0.0"), "dt", "must be > 0.0", "0.0"),
        (with_table("", "dt = -0.5"), "dt", "must be > 0.0", "-0.5"),
        (with_table("", "max_time = -1.0"), "max_time", "must be > 0.0", "-1.0"),
        (with_table("", "seed = -1"), "seed", "must be >= 0", "-1"),
        ('name = ""\nobstacles = []\n', "name", "must not be empty", "''"),
        (with_table("sonar", "detection_rate = 1.5"), "sonar.detection_rate", "<= 1.0", "1.5"),
        (with_table("sonar", "detection_rate = -0.1"), "sonar.detection_rate", ">= 0.0", "-0.1"),
        (with_table("sonar", "horizontal_rays = 0"), "sonar.horizontal_rays", ">= 1", "0"),
        (with_table("sonar", "vertical_rays = -3"), "sonar.vertical_rays", ">= 1", "-3"),
        (
            with_table("sonar", "horizontal_fov_deg = 400.0"),
            "sonar.horizontal_fov_deg",
            "<= 360",
            "400.0",
        ),
        (with_table("sonar", "noise_std = -0.05"), "sonar.noise_std", ">= 0.0", "-0.05"),
        (with_table("controller", "horizon_steps = 0"), "controller.horizon_steps", ">= 1", "0"),
        (with_table("controller", "icp_min_points = 2"), "controller.icp_min_points", ">= 3", "2"),
        (with_table("controller", 'method = "rrt"'), "controller.method", "'paper'", "'rrt'"),
        (with_table("vehicle", "max_accel = 0.0"), "vehicle.max_accel", "> 0.0", "0.0"),
        (
            obstacle('shape = "sphere"\ncenter = [0.0, 0.0, 0.0]\nradius = -15.0'),
            "obstacles[0].radius",
            "> 0.0",
            "-15.0",
        ),
        (
            obstacle('shape = "cylinder"\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nheight = 0.0'),
            "obstacles[0].height",
            "> 0.0",
            "0.0",
        ),
        (
            obstacle('shape = "box"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, -2.5, 1.0]'),
            "obstacles[0].size[1]",
            "> 0.0",
            "-2.5",
        ),
    ],
)
def test_out_of_range(tmp_path: Path, text: str, key: str, rule: str, value: str) -> None:
    bad_file(tmp_path, text, key, rule, f"got {value}")


def test_min_speed_above_max_speed(tmp_path: Path) -> None:
    text = MINIMAL + "[vehicle]\nmin_speed = 13.0\nmax_speed = 12.75\n"
    bad_file(tmp_path, text, "vehicle", "min_speed = 13.0", "max_speed = 12.75")


def test_collision_radius_above_safety_radius(tmp_path: Path) -> None:
    text = MINIMAL + "[vehicle]\ncollision_radius = 11.0\n"
    bad_file(tmp_path, text, "vehicle", "collision_radius = 11.0", "safety_radius = 10.0")


@pytest.mark.parametrize(
    ("table", "line", "key", "fragment"),
    [
        ("vehicle", "position = [0.0, 50.0]", "vehicle.position", "expected 3 values, got 2"),
        ("vehicle", "velocity = [1.0, 2.0, 3.0, 4.0]", "vehicle.velocity", "got 4"),
        ("goal", "position = []", "goal.position", "expected 3 values, got 0"),
    ],
)
def test_vector_of_wrong_length(
    tmp_path: Path, table: str, line: str, key: str, fragment: str
) -> None:
    value = line.split(" = ")[1]
    bad_file(tmp_path, with_table(table, line), key, fragment, value)


def test_obstacle_vector_of_wrong_length(tmp_path: Path) -> None:
    text = obstacle('shape = "box"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 2.0]')
    bad_file(tmp_path, text, "obstacles[0].size", "expected 3 values, got 2", "[1.0, 2.0]")


def test_unknown_obstacle_shape(tmp_path: Path) -> None:
    text = obstacle('shape = "cone"\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0')
    bad_file(
        tmp_path,
        text,
        "obstacles[0].shape",
        "unknown shape 'cone'",
        "'box', 'cylinder', 'sphere'",
    )


def test_obstacle_without_shape(tmp_path: Path) -> None:
    text = obstacle("center = [0.0, 0.0, 0.0]\nradius = 1.0")
    bad_file(tmp_path, text, "obstacles[0].shape", "missing", "'box', 'cylinder', 'sphere'")


def test_second_obstacle_is_named_by_index(tmp_path: Path) -> None:
    text = PAPER_2.replace("radius = 15.0", "radius = -15.0")
    bad_file(tmp_path, text, "obstacles[2].radius", "> 0.0", "-15.0")


def test_misspelt_required_key_reports_the_misspelling_not_the_missing_key(
    tmp_path: Path,
) -> None:
    bad_file(tmp_path, 'nme = "x"\nobstacles = []\n', "nme", "did you mean 'name'?", "(and 1 more)")


def test_several_errors_report_the_first_and_count_the_rest(tmp_path: Path) -> None:
    text = MINIMAL + "dt = -1.0\nmax_time = -2.0\n[sonar]\nrange = -3.0\n"
    path = write(tmp_path, text)
    message = check_error(load_error(path), path, "dt", "got -1.0", "(and 2 more)")
    assert str(load_error(path)) == message  # deterministic


def test_long_value_is_truncated(tmp_path: Path) -> None:
    text = with_table("", f'seed = "{"x" * 5000}"')
    message = bad_file(tmp_path, text, "seed", "expected an integer", "xxxxxx", "...")
    assert len(message) < len(str(tmp_path)) + 200


# ---------------------------------------------------------------------------
# Geometry at t = 0
# ---------------------------------------------------------------------------

SPHERE = 'shape = "sphere"\ncenter = [{c}]\nradius = 10.0'
CYLINDER = 'shape = "cylinder"\ncenter = [{c}]\nradius = 10.0\nheight = 20.0'
BOX = 'shape = "box"\ncenter = [{c}]\nsize = [20.0, 20.0, 20.0]'
START = "0.0, 50.0, 10.0"  # the default vehicle.position
GOAL = "0.0, 500.0, 50.0"  # the default goal.position
FAR = "900.0, 900.0, 900.0"


def _obstacles(*blocks: str) -> str:
    return 'name = "g"\n' + "".join(f"[[obstacles]]\n{b}\n" for b in blocks)


@pytest.mark.parametrize("shape", [SPHERE, CYLINDER, BOX])
def test_start_inside_obstacle(tmp_path: Path, shape: str) -> None:
    text = _obstacles(shape.format(c=FAR), shape.format(c=FAR), shape.format(c=START))
    bad_file(tmp_path, text, "vehicle.position", "inside obstacles[2]", "[0.0, 50.0, 10.0]")


@pytest.mark.parametrize("shape", [SPHERE, CYLINDER, BOX])
def test_goal_inside_obstacle(tmp_path: Path, shape: str) -> None:
    text = _obstacles(shape.format(c=FAR), shape.format(c=GOAL))
    bad_file(tmp_path, text, "goal.position", "inside obstacles[1]", "[0.0, 500.0, 50.0]")


@pytest.mark.parametrize(
    ("shape", "center"),
    [
        (SPHERE, "0.0, 50.0, 24.9"),  # 14.9 m from the centre: 4.9 m from the surface
        (CYLINDER, "0.0, 64.9, 10.0"),  # beside the wall
        (CYLINDER, "0.0, 50.0, 24.9"),  # above its top cap (the cylinder is deeper, z down)
        (BOX, "-14.9, 50.0, 10.0"),  # in front of a face
    ],
)
def test_start_closer_than_collision_radius(tmp_path: Path, shape: str, center: str) -> None:
    text = _obstacles(shape.format(c=center))
    bad_file(tmp_path, text, "vehicle.position", "too close to obstacles[0]", "collision_radius")


@pytest.mark.parametrize(
    ("shape", "center"),
    [
        (SPHERE, "0.0, 50.0, 25.0"),  # exactly collision_radius from the surface
        (CYLINDER, "0.0, 65.0, 10.0"),
        (CYLINDER, "0.0, 50.0, 25.0"),
        (BOX, "-15.0, 50.0, 10.0"),
        # off a box edge: per-axis gaps 3 and 4 m, true distance 5 m
        (BOX, "-13.0, 64.0, 10.0"),
        # off the cylinder's rim: radial gap 3 m, axial gap 4 m, true distance 5 m
        (CYLINDER, "0.0, 63.0, 24.0"),
    ],
)
def test_start_at_collision_radius_is_allowed(shape: str, center: str) -> None:
    cfg = parse_scenario(_obstacles(shape.format(c=center)))
    assert len(cfg.obstacles) == 1


@pytest.mark.parametrize(
    ("shape", "center"),
    [
        (BOX, "-13.0, 63.5, 10.0"),  # edge: per-axis gaps 3 and 3.5, true distance 4.6 m
        (CYLINDER, "0.0, 63.0, 23.5"),  # rim: radial 3, axial 3.5, true distance 4.6 m
    ],
)
def test_start_near_an_edge_uses_true_distance(tmp_path: Path, shape: str, center: str) -> None:
    text = _obstacles(shape.format(c=center))
    bad_file(tmp_path, text, "vehicle.position", "too close to obstacles[0]", "4.60977")


@pytest.mark.parametrize("shape", [SPHERE, CYLINDER, BOX])
def test_goal_on_the_surface_is_allowed(shape: str) -> None:
    on_surface = "0.0, 510.0, 50.0"  # 10 m from the goal along y: on every shape's surface
    cfg = parse_scenario(_obstacles(shape.format(c=on_surface)))
    assert cfg.goal.position == (0.0, 500.0, 50.0)


def test_obstacles_are_checked_at_their_initial_position(tmp_path: Path) -> None:
    # moving, but at t = 0 it is where it is
    block = SPHERE.format(c=START) + "\nvelocity = [100.0, 0.0, 0.0]"
    bad_file(tmp_path, _obstacles(block), "vehicle.position", "inside obstacles[0]")


def test_geometry_reports_every_violation_count(tmp_path: Path) -> None:
    text = _obstacles(SPHERE.format(c=START), SPHERE.format(c=GOAL), SPHERE.format(c=START))
    bad_file(tmp_path, text, "vehicle.position", "obstacles[0]", "(and 2 more)")


def test_check_scenario_geometry_on_a_built_config() -> None:
    cfg = ScenarioConfig(
        name="built", obstacles=[SphereConfig(shape="sphere", center=(0.0, 50.0, 10.0), radius=1.0)]
    )
    with pytest.raises(ScenarioError, match=r"^cfg\.toml: vehicle\.position: .*obstacles\[0\]"):
        check_scenario_geometry(cfg, "cfg.toml")
    check_scenario_geometry(parse_scenario(PAPER_2), "paper.toml")  # no error


# ---------------------------------------------------------------------------
# Other entry points
# ---------------------------------------------------------------------------


def test_scenario_from_dict_errors_name_the_source() -> None:
    with pytest.raises(ScenarioError, match=r"^<dict>: dt: must be > 0\.0, got -1\.0$"):
        scenario_from_dict({"name": "x", "obstacles": [], "dt": -1.0})
    with pytest.raises(ScenarioError, match=r"^src: expected a table of keys, got array"):
        scenario_from_dict([1, 2], "src")  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match=r"no keys"):
        scenario_from_dict({})


def test_integer_too_large_for_a_float_is_reported() -> None:
    with pytest.raises(ScenarioError, match=r"^<dict>: dt: .*integer 1000") as info:
        scenario_from_dict({"name": "x", "obstacles": [], "dt": 10**400})
    assert "\n" not in str(info.value) and len(str(info.value)) < 120


def test_parse_scenario_default_path() -> None:
    with pytest.raises(ScenarioError, match=r"^<string>: TOML syntax error"):
        parse_scenario("= 1")


# ---------------------------------------------------------------------------
# Dumping
# ---------------------------------------------------------------------------

EVERYTHING_CHANGED = {
    "name": "changed",
    "description": 'quotes " and \\ and\nnewlines, ünïcode',
    "dt": 0.1,
    "max_time": 123.456,
    "seed": 2**40 + 7,
    "vehicle": {
        "position": [1.5, -2.25, 3.0e-3],
        "velocity": [0.1, 0.2, 0.3],
        "min_speed": 0.5,
        "max_speed": 3.333333333333333,
        "max_accel": 0.7,
        "max_turn_rate": 0.4,
        "safety_radius": 8.0,
        "collision_radius": 2.5,
        "process_noise": 0.0,
    },
    "goal": {"position": [100.0, 200.0, 30.0], "tolerance": 1.1, "designated_depth": -0.0},
    "sonar": {
        "range": 80.0,
        "horizontal_fov_deg": 360.0,
        "vertical_fov_deg": 1e-9,
        "horizontal_rays": 33,
        "vertical_rays": 1,
        "noise_std": 0.0,
        "detection_rate": 1.0,
    },
    "controller": {
        "horizon_steps": 7,
        "grid": 3,
        "max_collision_count": 0,
        "icp_min_points": 3,
        "icp_lag_steps": 5,
        "icp_max_iterations": 99,
        "icp_tolerance": 5e-324,
        "max_obstacle_speed": 1e300,
    },
    "obstacles": [
        {"shape": "sphere", "center": [-50.0, 0.0, 0.0], "radius": 1.0, "velocity": [1.0, 0, 0]},
        {"shape": "box", "center": [-9.0, 9.0, 9.0], "size": [0.1, 0.2, 0.3]},
        {"shape": "cylinder", "center": [50.0, 1.0, 2.0], "radius": 3.0, "height": 4.0},
    ],
}


def test_round_trip_of_the_paper_document() -> None:
    cfg = parse_scenario(PAPER_2)
    text = dump_scenario(cfg)
    assert parse_scenario(text) == cfg
    assert "designated_depth" not in text  # None is omitted
    assert "icp_max_iterations = 30" in text  # defaults are written out
    assert text.count("[[obstacles]]") == 3


def test_round_trip_with_every_section_changed() -> None:
    cfg = scenario_from_dict(EVERYTHING_CHANGED)
    assert cfg.goal.designated_depth == 0.0 and math.copysign(1.0, cfg.goal.designated_depth) < 0
    back = parse_scenario(dump_scenario(cfg))
    assert back == cfg
    assert back.model_dump() == scenario_from_dict(EVERYTHING_CHANGED).model_dump()
    assert back.goal.designated_depth is not None
    assert math.copysign(1.0, back.goal.designated_depth) < 0  # -0.0 survives
    assert back.controller.icp_tolerance == 5e-324
    assert dump_scenario(back) == dump_scenario(cfg)


def test_round_trip_of_minimal_config_writes_every_default() -> None:
    cfg = parse_scenario(MINIMAL)
    text = dump_scenario(cfg)
    assert parse_scenario(text) == cfg
    data = tomllib.loads(text)
    assert set(data) == set(ScenarioConfig.model_fields)
    assert set(data["vehicle"]) == set(VehicleConfig.model_fields)
    assert set(data["goal"]) == set(GoalConfig.model_fields) - {"designated_depth"}
    assert data["obstacles"] == []


def test_write_scenario_then_load(tmp_path: Path) -> None:
    cfg = scenario_from_dict(EVERYTHING_CHANGED)
    path = tmp_path / "out" / "used.toml"
    path.parent.mkdir()
    write_scenario(cfg, path)
    assert load_scenario(path) == cfg


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


@settings(max_examples=200, derandomize=True, deadline=None)
@given(
    dt=st.floats(min_value=5e-324, allow_infinity=False),
    depth=st.floats(allow_nan=False, allow_infinity=False),
    x=st.floats(min_value=-1e6, max_value=1e6),
)
def test_round_trip_floats_bit_for_bit(dt: float, depth: float, x: float) -> None:
    cfg = scenario_from_dict(
        {
            "name": "f",
            "dt": dt,
            "goal": {"designated_depth": depth},
            "obstacles": [{"shape": "sphere", "center": [x, -1e7, x], "radius": 1.0}],
        }
    )
    back = parse_scenario(dump_scenario(cfg))
    assert back == cfg
    assert _bits(back.dt) == _bits(dt)
    assert _bits(back.goal.designated_depth) == _bits(depth)  # type: ignore[arg-type]
    assert _bits(back.obstacles[0].center[0]) == _bits(x)


# ---------------------------------------------------------------------------
# Fuzz: only ScenarioError may escape
# ---------------------------------------------------------------------------

FUZZ = settings(
    max_examples=200,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _only_scenario_errors(call: Callable[..., ScenarioConfig], *args: object) -> None:
    try:
        cfg = call(*args)
    except ScenarioError as err:
        text = str(err)
        assert "\n" not in text and len(text.splitlines()) == 1, text
        return
    assert isinstance(cfg, ScenarioConfig)
    assert parse_scenario(dump_scenario(cfg)) == cfg


@FUZZ
@given(raw=st.binary(max_size=400))
def test_fuzz_random_bytes(tmp_path: Path, raw: bytes) -> None:
    path = write(tmp_path, raw, "fuzz.toml")
    _only_scenario_errors(load_scenario, path)


@FUZZ
@given(text=st.text(max_size=300))
def test_fuzz_random_text(text: str) -> None:
    _only_scenario_errors(parse_scenario, text)


_SECTIONS = {
    "vehicle": VehicleConfig,
    "goal": GoalConfig,
    "sonar": SonarConfig,
    "controller": ControllerConfig,
}
_SHAPES = {"box": BoxConfig, "cylinder": CylinderConfig, "sphere": SphereConfig}


def _keys(fields: list[str]) -> st.SearchStrategy[str]:
    """Mostly allowed keys, sometimes misspelt ones, sometimes anything."""
    misspelt = [f[:-1] for f in fields] + [f.upper() for f in fields]
    return st.one_of(
        st.sampled_from(fields),
        st.sampled_from(fields),
        st.sampled_from(misspelt),
        st.text(max_size=6),
    )


_SCALARS = st.one_of(
    st.floats(),  # nan and inf included
    st.floats(min_value=-200.0, max_value=200.0),
    st.floats(min_value=0.0, max_value=1.0),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.integers(min_value=-2, max_value=100),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["paper", "box", "cylinder", "sphere", "cone", ""]),
)
_VALUES = st.one_of(
    _SCALARS,
    st.lists(st.floats(min_value=-600.0, max_value=600.0), min_size=2, max_size=4),
    st.recursive(
        _SCALARS,
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner),
        max_leaves=6,
    ),
)


def _table(fields: list[str]) -> st.SearchStrategy[dict[str, object]]:
    return st.dictionaries(_keys(fields), _VALUES, max_size=6)


@st.composite
def _documents(draw: st.DrawFn) -> dict[str, object]:
    top = [f for f in ScenarioConfig.model_fields if f not in _SECTIONS and f != "obstacles"]
    doc = draw(_table(top))
    for section in draw(st.lists(st.sampled_from(sorted(_SECTIONS)), unique=True)):
        doc[section] = draw(_table(list(_SECTIONS[section].model_fields)))
    if draw(st.booleans()):
        obstacles = []
        for _ in range(draw(st.integers(0, 3))):
            shape = draw(st.sampled_from([*_SHAPES, "cone"]))
            fields = list(_SHAPES.get(shape, SphereConfig).model_fields)
            block = draw(_table(fields))
            if draw(st.integers(0, 4)):
                block["shape"] = shape
            obstacles.append(block)
        doc["obstacles"] = obstacles
    return doc


@FUZZ
@given(doc=_documents())
def test_fuzz_toml_documents_from_allowed_keys(tmp_path: Path, doc: dict[str, object]) -> None:
    text = tomli_w.dumps(doc)
    _only_scenario_errors(parse_scenario, text)
    _only_scenario_errors(load_scenario, write(tmp_path, text, "doc.toml"))
    _only_scenario_errors(scenario_from_dict, doc)


@FUZZ
@given(
    start=st.integers(0, len(PAPER_2)),
    length=st.integers(0, 40),
    insert=st.text(alphabet='[]{}=".,#\n -+0123456789abcdefinx_', max_size=12),
)
def test_fuzz_mutated_paper_document(start: int, length: int, insert: str) -> None:
    text = PAPER_2[:start] + insert + PAPER_2[start + length :]
    _only_scenario_errors(parse_scenario, text)
