"""The sweep gives the same files, byte for byte, whatever the workers or the backend."""

import csv
import io

import pytest

from evade3d.cli import main
from evade3d.errors import InputError
from evade3d.evaluation.encounters import EncounterParams
from evade3d.evaluation.sweep import (
    EPISODE_COLUMNS,
    TIMING_COLUMNS,
    Progress,
    SweepSpec,
    Task,
    episode_scenario,
    run_sweep,
    write_outputs,
)

SMALL = EncounterParams(course_length=200.0, max_time=40.0)
SPEC = SweepSpec(
    methods=("none", "paper"),
    classes=("static-field", "crossing-left", "gap"),
    episodes=2,
    root_seed=4,
    params=SMALL,
)
DETERMINISTIC = ("results.csv", "results.md", "failures.txt")


def _without_timing(path):
    rows = list(csv.reader(path.open(encoding="utf-8")))
    keep = [i for i, c in enumerate(rows[0]) if c not in TIMING_COLUMNS]
    return [[r[i] for i in keep] for r in rows]


def _outputs(result, out):
    write_outputs(result, out, command="test", figures=False)
    files = {name: (out / name).read_bytes() for name in DETERMINISTIC}
    files["failures/"] = {p.name: p.read_bytes() for p in sorted((out / "failures").iterdir())}
    return files, _without_timing(out / "episodes.csv")


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return _outputs(run_sweep(SPEC, workers=1), out)


def test_columns_and_canonical_order(serial):
    _, episodes = serial
    assert tuple(episodes[0]) == tuple(c for c in EPISODE_COLUMNS if c not in TIMING_COLUMNS)
    keys = [(r[1], r[2], int(r[3])) for r in episodes[1:]]
    expected = [(m, c, i) for m in SPEC.methods for c in SPEC.classes for i in range(2)]
    assert keys == expected


def test_fallback_steps_count_the_steps_without_an_accepted_command(serial):
    # none has no test of its own, so never a fallback; paper meets the gap's wall
    _, episodes = serial
    head, rows = episodes[0], episodes[1:]
    col = {c: i for i, c in enumerate(head)}
    per = [(r[col["method"]], int(r[col["fallback_steps"]]), int(r[col["steps"]])) for r in rows]
    assert all(k == 0 for m, k, _ in per if m == "none")
    assert all(0 <= k <= n for _, k, n in per)
    assert any(k > 0 for m, k, _ in per if m == "paper"), per


def test_the_report_says_what_the_sonar_saw_of_each_obstacle_hit(serial):
    files, episodes = serial
    head, rows = episodes[0], episodes[1:]
    col = {c: i for i, c in enumerate(head)}
    hits = [r for r in rows if r[col["collided"]] == "1"]
    assert hits, "the small sweep has collisions (method none collides)"
    assert all(r[col["collider_pings"]].isdigit() for r in hits)
    assert all(r[col["collider_pings"]] == "" for r in rows if r[col["collided"]] == "0")
    report = files["results.md"].decode()
    assert "## What the sonar saw of the obstacles hit" in report
    section = report.split("## What the sonar saw of the obstacles hit")[1].split("## ")[0]
    lines = [x for x in section.splitlines() if x.startswith("| nominal |")]
    assert sum(int(x.split("|")[4]) for x in lines) == len(hits)


def test_identical_across_worker_counts(serial, tmp_path):
    assert _outputs(run_sweep(SPEC, workers=2), tmp_path) == serial


def test_identical_on_a_dask_cluster(serial, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        result = run_sweep(SPEC, scheduler=cluster.scheduler_address)
    assert result.backend == "dask"
    assert _outputs(result, tmp_path) == serial


def test_failed_episodes_replay_from_their_files(serial, tmp_path):
    files, episodes = serial
    lines = files["failures.txt"].decode().splitlines()
    failed = [r for r in episodes[1:] if r[5] != "goal"]
    assert len(lines) == len(failed) > 0
    outcome, cmd = lines[0].split(maxsplit=1)
    args = cmd.split()[1:]  # evade3d run FILE --seed S
    assert args[0] == "run"
    assert args[1].startswith("failures/")
    name = args[1].removeprefix("failures/")
    path = tmp_path / name
    path.write_bytes(files["failures/"][name])
    assert (
        main(["run", str(path), "--seed", args[3], "--out", str(tmp_path / "r"), "--no-figures"])
        == 1
    )
    summary = next((tmp_path / "r").rglob("summary.json")).read_text()
    assert f'"outcome": "{outcome}"' in summary


def test_sweep_command_writes_everything(tmp_path):
    code = main(
        [
            "sweep",
            "--methods",
            "none",
            "--classes",
            "head-on",
            "--episodes",
            "2",
            "--workers",
            "1",
            "--out",
            str(tmp_path),
            "--no-progress",
        ]
    )
    assert code == 0
    for name in (
        "episodes.csv",
        "results.csv",
        "results.md",
        "failures.txt",
        "timing.json",
        "rates.png",
        "clearance.png",
    ):
        assert (tmp_path / name).is_file(), name


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--methods", "rrt"], "unknown method 'rrt'"),
        (["--classes", "vortex"], "unknown class 'vortex'"),
        (["--episodes", "0"], "episodes must be >= 1"),
        (["--min-obstacle-extent", "12"], "min_obstacle_extent = 12.0 m"),
        (["--controller", "track_memory_time"], "expected KEY=VALUE, got 'track_memory_time'"),
        (["--controller", "track_memory_tim=15"], "--controller: controller.track_memory_tim"),
        (["--controller", "track_outline=maybe"], "controller.track_outline"),
        (["--controller", "grid=4", "--controller", "grid=5"], "grid given more than once"),
        (["--controller", "method=paper"], "set by the method flown"),
    ],
)
def test_sweep_bad_input_exits_2(argv, message, tmp_path, capsys):
    assert main(["sweep", *argv, "--out", str(tmp_path), "--no-progress"]) == 2
    assert message in capsys.readouterr().err


def test_sweep_command_sets_controller_keys(tmp_path):
    argv = ["sweep", "--methods", "evade3d", "--classes", "gap", "--episodes", "1"]
    keys = ["--controller", "track_memory_time=15", "--controller", "track_registration=surface"]
    out = ["--workers", "1", "--no-figures", "--no-progress", "--out", str(tmp_path)]
    assert main([*argv, *keys, *out]) == 0
    report = (tmp_path / "results.md").read_text()
    assert 'controller = {track_memory_time = 15, track_registration = "surface"}' in report


@pytest.mark.parametrize("fault", ["nominal", "dropout-30"])
def test_controller_keys_reach_the_flown_scenarios(fault):
    params = EncounterParams(controller={"track_memory_time": 15.0})
    flown = episode_scenario(Task(fault, "evade3d", "gap", 0), 0, params)
    assert flown.controller.track_memory_time == 15.0 and flown.controller.method == "evade3d"


def test_spec_rejects_duplicates():
    with pytest.raises(InputError, match="twice"):
        SweepSpec(methods=("paper", "paper"))


def test_progress_bar_lines_when_not_a_terminal():
    buf = io.StringIO()
    bar = Progress(20, stream=buf)
    for _ in range(20):
        bar.update(1)
    bar.close()
    lines = buf.getvalue().splitlines()
    assert 1 <= len(lines) <= 11 and lines[-1].startswith("[" + "#" * 30 + "] 20/20")
