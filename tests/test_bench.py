"""``evade3d bench``: its quick path runs and writes records of the documented shape."""

import json

from evade3d.cli import main


def test_bench_quick_writes_records(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--sizes", "16", "100", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert {"nproc", "cpu", "numpy"} <= set(doc["machine"])
    records = doc["records"]
    steps = [r for r in records if "implementation" in r and "points" in r]
    assert {(r["points"], r["implementation"], r["perception"]) for r in steps} == {
        (n, impl, perc)
        for n in (16, 100)
        for impl in ("compiled", "fast", "reference")
        for perc in ("paper", "tracked")  # the default configuration's is measured too
    }
    for r in steps:
        assert r["p50_ms"] > 0 and r["p95_ms"] >= r["p50_ms"]
        assert r["decision_p50_ms"] >= 0 and r["steps"] >= 1
    for r in steps:  # every checker's speed-up over the literal one, in the same process
        if r["points"] == 100 and r["implementation"] != "reference":
            assert r["reference_ratio"] > 0 and r["decision_reference_ratio"] > 0
    scenarios = {r["scenario"]: r for r in records if "scenario" in r}
    assert set(scenarios) == {"paper-1", "paper-2", "paper-3"}
    assert all(r["wall_s"] > 0 and r["paper_matlab_s"] > 0 for r in scenarios.values())
    measures = {r["measure"]: r for r in records if "measure" in r}
    assert measures["peak_memory_mb"]["points"] == 100
    assert measures["import_version_s"]["wall_s"] > 0
    assert "p50_ms" in capsys.readouterr().out


def test_bench_rejects_unknown_perception(capsys):
    assert main(["bench", "--quick", "--sizes", "16", "--perception", "nope"]) == 2
    assert "unknown perception" in capsys.readouterr().err
