"""``evade3d merge``: sweeps of other methods on the same episodes give one sweep's report."""

import dataclasses
import json

import pytest

from evade3d.cli import main
from evade3d.errors import InputError
from evade3d.evaluation.encounters import EncounterParams
from evade3d.evaluation.merge import merge, read_sweep
from evade3d.evaluation.sweep import TIMING_COLUMNS, SweepSpec, run_sweep, write_outputs
from tests.evaluation.test_sweep import _without_timing

SMALL = EncounterParams(course_length=200.0, max_time=40.0)
BOTH = SweepSpec(
    methods=("none", "paper"),
    classes=("static-field", "crossing-left"),
    episodes=2,
    root_seed=4,
    params=SMALL,
)


def _written(spec, out):
    write_outputs(run_sweep(spec, workers=1), out, command="test", figures=False)
    return out


def _report(path):
    return [
        line for line in path.read_text(encoding="utf-8").splitlines() if "Command:" not in line
    ]


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("merge")
    one = {m: dataclasses.replace(BOTH, methods=(m,)) for m in BOTH.methods}
    return {
        "both": _written(BOTH, root / "both"),
        **{m: _written(spec, root / m) for m, spec in one.items()},
        "seed 5": _written(dataclasses.replace(one["paper"], root_seed=5), root / "seed5"),
        "root": root,
    }


def test_a_merge_reports_what_one_sweep_of_both_methods_reports(folders):
    out = folders["root"] / "merged"
    status = main(["merge", str(folders["none"]), str(folders["paper"]), "--out", str(out)])
    assert status == 0
    both = folders["both"]
    for name in ("results.csv", "failures.txt"):
        assert (out / name).read_bytes() == (both / name).read_bytes(), name
    assert _report(out / "results.md") == _report(both / "results.md")
    assert _without_timing(out / "episodes.csv") == _without_timing(both / "episodes.csv")
    failures = {p.name: p.read_bytes() for p in (both / "failures").iterdir()}
    assert failures and {p.name: p.read_bytes() for p in (out / "failures").iterdir()} == failures
    assert json.loads((out / "sweep.json").read_text()) == json.loads(
        (both / "sweep.json").read_text()
    )


def test_read_sweep_types_each_column_as_the_sweep_made_it(folders):
    rows = read_sweep(folders["both"]).rows
    fresh = run_sweep(BOTH, workers=1).rows
    for read, made in zip(rows, fresh, strict=True):
        for column, value in made.items():
            if column not in TIMING_COLUMNS:
                assert read[column] == value and type(read[column]) is type(value), column


def test_folders_of_other_episodes_do_not_merge(folders):
    with pytest.raises(InputError, match="root_seed = 5.*not the same episodes"):
        merge([read_sweep(folders["none"]), read_sweep(folders["seed 5"])], ["a", "b"])
    with pytest.raises(InputError, match="method 'paper' in both a and b"):
        merge([read_sweep(folders["paper"]), read_sweep(folders["both"])], ["a", "b"])


def test_a_changed_seed_is_caught_as_other_scenarios(folders, tmp_path):
    copy = tmp_path / "paper"
    copy.mkdir()
    for name in ("sweep.json", "timing.json"):
        (copy / name).write_bytes((folders["paper"] / name).read_bytes())
    text = (folders["paper"] / "episodes.csv").read_text().splitlines()
    cells = text[1].split(",")
    cells[4] = str(int(cells[4]) + 1)
    (copy / "episodes.csv").write_text("\n".join([text[0], ",".join(cells), *text[2:]]) + "\n")
    with pytest.raises(InputError, match="seed .* not the same scenarios"):
        merge([read_sweep(folders["none"]), read_sweep(copy)], ["a", "b"])


@pytest.mark.parametrize(
    "damage, message",
    [
        ("no sweep.json", r"sweep\.json: not found"),
        ("bad flag", r"episodes\.csv, line 2, column collided: bad value '2'"),
        ("a row missing", r"episodes\.csv: 3 rows for the 4 episodes"),
        ("a column missing", r"episodes\.csv: columns .*; expected"),
        ("no root seed", r"sweep\.json: missing key\(s\) root_seed"),
        ("params a number", r"sweep\.json: params = 5, not an object"),
        ("an unknown param", r"sweep\.json: .*unexpected keyword argument 'speed'"),
    ],
)
def test_a_damaged_folder_is_named_with_what_is_wrong(folders, tmp_path, damage, message, capsys):
    for name in ("sweep.json", "timing.json", "episodes.csv"):
        (tmp_path / name).write_bytes((folders["paper"] / name).read_bytes())
    lines = (tmp_path / "episodes.csv").read_text().splitlines()
    spec = json.loads((tmp_path / "sweep.json").read_text())
    if damage == "bad flag":
        cells = lines[1].split(",")
        cells[7] = "2"
        lines[1] = ",".join(cells)
    elif damage == "a row missing":
        del lines[2]
    elif damage == "a column missing":
        lines = [",".join(line.split(",")[:-1]) for line in lines]
    elif damage == "no root seed":
        del spec["root_seed"]
    elif damage == "params a number":
        spec["params"] = 5
    elif damage == "an unknown param":
        spec["params"]["speed"] = 1.0
    (tmp_path / "episodes.csv").write_text("\n".join(lines) + "\n")
    (tmp_path / "sweep.json").write_text(json.dumps(spec))
    if damage == "no sweep.json":
        (tmp_path / "sweep.json").unlink()
    with pytest.raises(InputError, match=message):
        read_sweep(tmp_path)
    status = main(["merge", str(folders["none"]), str(tmp_path), "--out", str(tmp_path / "m")])
    assert status == 2 and "evade3d: error:" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()  # nothing written from a bad folder
