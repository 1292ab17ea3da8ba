import json
import subprocess
import sys

import pytest

from evade3d import __version__
from evade3d.cli import main

from .conftest import SCENARIO_DIR

MINIMAL = 'name = "tiny"\nmax_time = 60.0\nobstacles = []\n'


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "evade3d.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_version():
    res = run_cli("--version")
    assert res.returncode == 0 and __version__ in res.stdout


def test_run_writes_outputs_and_table(tmp_path, capsys):
    sc = tmp_path / "tiny.toml"
    sc.write_text(MINIMAL)
    code = main(["run", str(sc), "--seed", "3", "--seeds", "2", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert code == 0
    for s in (3, 4):
        d = tmp_path / "o" / "tiny" / f"seed-{s}"
        for f in (
            "summary.json",
            "trajectory.csv",
            "points.csv",
            "scenario.toml",
            "top_view.png",
            "view_3d.png",
            "state.png",
        ):
            assert (d / f).is_file(), f
        assert json.loads((d / "summary.json").read_text())["seed"] == s
    assert "tiny" in out and "goal" in out and "min_clearance" in out


def test_effective_config_replays_the_same_run(tmp_path):
    sc = SCENARIO_DIR / "paper-2.toml"
    assert main(["run", str(sc), "--no-figures", "--out", str(tmp_path / "a")]) == 0
    eff = tmp_path / "a" / "paper-2" / "seed-0" / "scenario.toml"
    assert main(["run", str(eff), "--no-figures", "--out", str(tmp_path / "b")]) == 0
    a = (tmp_path / "a" / "paper-2" / "seed-0" / "trajectory.csv").read_bytes()
    b = (tmp_path / "b" / "paper-2" / "seed-0" / "trajectory.csv").read_bytes()
    assert a == b


def test_run_controller_keys_override_the_file_and_are_recorded(tmp_path):
    sc = SCENARIO_DIR / "paper-2.toml"
    keys = ["--controller", "method=paper", "--controller", "perception=paper"]
    assert main(["run", str(sc), *keys, "--no-figures", "--out", str(tmp_path / "a")]) == 0
    eff = tmp_path / "a" / "paper-2" / "seed-0" / "scenario.toml"
    assert 'method = "paper"' in eff.read_text() and 'perception = "paper"' in eff.read_text()
    # the same run as the file with those keys written in it (the demo's "as written")
    assert main(["run", str(eff), "--no-figures", "--out", str(tmp_path / "b")]) == 0
    a = (tmp_path / "a" / "paper-2" / "seed-0" / "trajectory.csv").read_bytes()
    b = (tmp_path / "b" / "paper-2" / "seed-0" / "trajectory.csv").read_bytes()
    plain = tmp_path / "c"
    assert main(["run", str(sc), "--no-figures", "--out", str(plain)]) == 0
    assert a == b != (plain / "paper-2" / "seed-0" / "trajectory.csv").read_bytes()


@pytest.mark.parametrize(
    "key, needle",
    [
        (
            "methd=paper",
            "controller.methd: unknown key 'controller.methd' (did you mean 'method'?)",
        ),
        ("grid=0", "controller.grid: must be >= 1, got 0"),
        ("grid", "expected KEY=VALUE, got 'grid'"),
    ],
)
def test_run_bad_controller_keys_exit_2_with_one_line(tmp_path, key, needle):
    res = run_cli(
        "run", str(SCENARIO_DIR / "paper-2.toml"), "--controller", key, "--out", str(tmp_path)
    )
    assert res.returncode == 2 and needle in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_exit_1_when_a_run_fails(tmp_path):
    sc = tmp_path / "crash.toml"
    sc.write_text(
        'name = "crash"\nmax_time = 60.0\n[vehicle]\nvelocity = [0.0, 12.0, 0.0]\n'
        "process_noise = 0.0\n[sonar]\ndetection_rate = 0.0\n"
        '[[obstacles]]\nshape = "sphere"\ncenter = [0.0, 85.0, 10.0]\nradius = 20.0\n'
    )
    assert main(["run", str(sc), "--no-figures", "--out", str(tmp_path)]) == 1


def test_check_validates_only(tmp_path, capsys):
    assert main(["check", *map(str, sorted(SCENARIO_DIR.glob("*.toml")))]) == 0
    assert "ok:" in capsys.readouterr().out
    assert not (tmp_path / "runs").exists()


BAD = {
    "syntax": ("name = \n", "line"),
    "unknown key": (MINIMAL + "[vehicle]\nmax_sped = 3.0\n", "max_sped"),
    "wrong type": (MINIMAL + '[sonar]\nrange = "far"\n', "sonar.range"),
    "negative radius": (
        'name = "x"\n[[obstacles]]\nshape = "sphere"\ncenter = [0.0, 300.0, 10.0]\nradius = -1.0\n',
        "radius",
    ),
    "dt": (MINIMAL + "dt = 0.0\n", "dt"),
    "speeds": (MINIMAL + "[vehicle]\nmin_speed = 20.0\n", "min_speed"),
    "detection": (MINIMAL + "[sonar]\ndetection_rate = 1.5\n", "detection_rate"),
    "nan": (MINIMAL + "[goal]\ntolerance = nan\n", "goal.tolerance"),
    "vector length": (MINIMAL + "[goal]\nposition = [1.0, 2.0]\n", "goal.position"),
    "unknown shape": (
        'name = "x"\n[[obstacles]]\nshape = "cone"\ncenter = [0.0, 300.0, 10.0]\n',
        "cone",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_exit_2_with_one_line(tmp_path, case):
    text, needle = BAD[case]
    sc = tmp_path / "bad.toml"
    sc.write_text(text)
    res = run_cli("run", str(sc), "--out", str(tmp_path / "o"))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert str(sc) in lines[0] and needle in lines[0]
    assert "Traceback" not in res.stderr


def test_missing_file_and_usage_errors_exit_2(tmp_path):
    res = run_cli("run", str(tmp_path / "nope.toml"))
    assert res.returncode == 2 and "nope.toml" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = run_cli("run")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    res = run_cli("frobnicate")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


def test_demo_runs_the_three_paper_scenarios_with_figures(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for n in (1, 2, 3):
        for name in (f"paper-{n}", f"paper-{n}-as-written"):
            d = tmp_path / name / "seed-0"
            assert all(
                (d / f).stat().st_size > 10_000
                for f in ("top_view.png", "view_3d.png", "state.png")
            )
            assert name in out
        written = (tmp_path / f"paper-{n}-as-written" / "seed-0" / "scenario.toml").read_text()
        assert 'method = "paper"' in written and 'perception = "paper"' in written


def test_explain_draws_the_candidate_grid_of_telling_steps(tmp_path):
    sc = SCENARIO_DIR / "crossing-sphere.toml"
    main(["run", str(sc), "--no-figures", "--explain", "--out", str(tmp_path)])
    pngs = sorted((tmp_path / "crossing-sphere" / "seed-0").glob("explain-*.png"))
    assert 1 <= len(pngs) <= 4
    assert all(p.stat().st_size > 10_000 for p in pngs)


def test_defaults_prints_a_valid_scenario_with_paper_values(tmp_path, capsys):
    assert main(["defaults"]) == 0
    text = capsys.readouterr().out
    assert "max_speed = 12.75" in text and "horizon_steps = 80" in text
    path = tmp_path / "d.toml"
    path.write_text(text)
    assert main(["check", str(path)]) == 0
