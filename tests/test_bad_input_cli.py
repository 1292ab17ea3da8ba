"""Every bad scenario input: the CLI exits 2 with one line naming the file, key and value."""

import subprocess
import sys

import pytest

HEAD = 'name = "x"\nmax_time = 60.0\n'
SPHERE = '[[obstacles]]\nshape = "sphere"\ncenter = [0.0, 300.0, 10.0]\nradius = 5.0\n'
OK = HEAD + SPHERE

CASES = {
    # case: (document, substrings the one-line message must hold)
    "toml syntax": (HEAD + "dt = = 1\n" + SPHERE, ["line 3"]),
    "misspelt key": (
        HEAD + "[vehicle]\nmax_sped = 3.0\n" + SPHERE,
        ["vehicle.max_sped", "max_speed"],
    ),
    "unknown section": (HEAD + "[vehicel]\nmax_speed = 3.0\n" + SPHERE, ["vehicel"]),
    "wrong type str": (HEAD + '[sonar]\nrange = "far"\n' + SPHERE, ["sonar.range", "far"]),
    "wrong type float for int": (
        HEAD + "[sonar]\nvertical_rays = 2.5\n" + SPHERE,
        ["sonar.vertical_rays", "2.5"],
    ),
    "bool for float": (
        HEAD + "[vehicle]\nmax_speed = true\n" + SPHERE,
        ["vehicle.max_speed", "True"],
    ),
    "nan": (HEAD + "[goal]\ntolerance = nan\n" + SPHERE, ["goal.tolerance", "nan"]),
    "inf": (HEAD + "[vehicle]\nmax_speed = inf\n" + SPHERE, ["vehicle.max_speed", "inf"]),
    "negative size": (
        HEAD + '[[obstacles]]\nshape = "box"\ncenter = [0.0, 300.0, 10.0]\n'
        "size = [10.0, -1.0, 10.0]\n",
        ["obstacles[0].size", "-1.0"],
    ),
    "negative radius": (
        HEAD + '[[obstacles]]\nshape = "sphere"\ncenter = [0.0, 300.0, 10.0]\nradius = -2.0\n',
        ["obstacles[0].radius", "-2.0"],
    ),
    "dt zero": ('name = "x"\ndt = 0.0\n' + SPHERE, ["dt", "0.0"]),
    "dt negative": ('name = "x"\ndt = -1.0\n' + SPHERE, ["dt", "-1.0"]),
    "min above max speed": (
        HEAD + "[vehicle]\nmin_speed = 20.0\n" + SPHERE,
        ["vehicle", "min_speed", "20.0"],
    ),
    "detection above 1": (
        HEAD + "[sonar]\ndetection_rate = 1.5\n" + SPHERE,
        ["sonar.detection_rate", "1.5"],
    ),
    "detection below 0": (
        HEAD + "[sonar]\ndetection_rate = -0.1\n" + SPHERE,
        ["sonar.detection_rate", "-0.1"],
    ),
    "horizon below 1": (
        HEAD + "[controller]\nhorizon_steps = 0\n" + SPHERE,
        ["controller.horizon_steps", "0"],
    ),
    "zero rays": (HEAD + "[sonar]\nhorizontal_rays = 0\n" + SPHERE, ["sonar.horizontal_rays", "0"]),
    "vector length": (
        HEAD + "[goal]\nposition = [1.0, 2.0]\n" + SPHERE,
        ["goal.position", "[1.0, 2.0]"],
    ),
    "unknown shape": (
        HEAD + '[[obstacles]]\nshape = "cone"\ncenter = [0.0, 300.0, 10.0]\n',
        ["obstacles[0].shape", "cone"],
    ),
    "start inside obstacle": (
        HEAD + '[[obstacles]]\nshape = "sphere"\ncenter = [0.0, 50.0, 10.0]\nradius = 20.0\n',
        ["vehicle.position", "obstacles[0]"],
    ),
    "goal inside obstacle": (
        HEAD + '[[obstacles]]\nshape = "box"\ncenter = [0.0, 500.0, 50.0]'
        "\nsize = [30.0, 30.0, 30.0]\n",
        ["goal.position", "obstacles[0]"],
    ),
    "missing name": (SPHERE, ["name"]),
}


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "evade3d.cli", *args], capture_output=True, timeout=120
    )


def assert_one_line_exit_2(res: subprocess.CompletedProcess, *needles: str) -> str:
    err = res.stderr.decode("utf-8", "replace")
    assert res.returncode == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("command", ["run", "check"])
def test_bad_document(tmp_path, case, command):
    text, needles = CASES[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    res = (
        cli(command, str(path), "--out", str(tmp_path / "o"))
        if command == "run"
        else cli(command, str(path))
    )
    assert_one_line_exit_2(res, str(path), *needles)
    assert not (tmp_path / "o").exists()  # nothing ran


def test_good_document_passes(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(OK)
    assert cli("check", str(path)).returncode == 0


@pytest.mark.parametrize(
    ("case", "needle"),
    [
        ("non-utf8", "UTF-8"),
        ("empty", "empty"),
        ("huge", "large"),
        ("missing", "no such"),
        ("directory", "directory"),
    ],
)
def test_bad_file(tmp_path, case, needle):
    path = tmp_path / "f.toml"
    if case == "non-utf8":
        path.write_bytes(b'name = "caf\xe9"\n')
    elif case == "empty":
        path.write_bytes(b"")
    elif case == "huge":
        path.write_bytes(b"# " + b"x" * (10 * 1024 * 1024) + b"\n")
    elif case == "directory":
        path.mkdir()
    line = assert_one_line_exit_2(cli("check", str(path)), str(path))
    assert needle.lower() in line.lower()


def test_one_bad_file_among_good_ones_runs_nothing(tmp_path):
    good, bad = tmp_path / "good.toml", tmp_path / "bad.toml"
    good.write_text(OK)
    bad.write_text(HEAD + "dt = 0.0\n" + SPHERE)
    res = cli("run", str(good), str(bad), "--out", str(tmp_path / "o"))
    assert_one_line_exit_2(res, str(bad))
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["run"],
        ["frobnicate"],
        ["run", "x.toml", "--seeds", "0"],
        ["run", "x.toml", "--seed", "abc"],
    ],
)
def test_usage_errors_exit_2(args):
    assert_one_line_exit_2(cli(*args))
