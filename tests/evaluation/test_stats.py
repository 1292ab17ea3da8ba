import math

import pytest

from evade3d.evaluation.stats import clopper_pearson, collisions_by_sighting, summarize


def test_clopper_pearson_known_values():
    lo, hi = clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10))
    lo, hi = clopper_pearson(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 10))
    lo, hi = clopper_pearson(5, 10)  # a textbook value
    assert lo == pytest.approx(0.18709, abs=1e-5) and hi == pytest.approx(0.81291, abs=1e-5)
    assert clopper_pearson(0, 0) == (0.0, 1.0)
    # rule of three: 0 of 1000 bounds the rate near 3/n (one-sided 97.5 % here)
    assert clopper_pearson(0, 1000)[1] == pytest.approx(0.00368, abs=1e-5)
    with pytest.raises(ValueError):
        clopper_pearson(3, 2)


def _row(method, cls, i, goal, coll, clear=20.0, avoiding=10, flips=0, steps=40, fallback=0):
    return {
        "fault": "nominal",
        "method": method,
        "class": cls,
        "episode": i,
        "reached_goal": goal,
        "collided": coll,
        "near_miss": (not coll) and clear < 10.0,
        "time_to_goal": 40.0 + i if goal else None,
        "path_length": 450.0 + i,
        "limit_violations": 0,
        "avoiding_steps": avoiding,
        "side_flips": flips,
        "steps": steps,
        "fallback_steps": fallback,
    }


def test_summary_rates_medians_and_risk_ratio():
    rows = [_row("none", "a", i, i < 1, i >= 1) for i in range(4)]  # 3/4 collide
    rows += [_row("paper", "a", i, i < 3, i == 3, clear=8.0) for i in range(4)]  # 1/4
    rows += [_row("none", "b", i, True, False) for i in range(2)]
    rows += [_row("paper", "b", i, i == 0, False) for i in range(2)]  # one timeout
    table = summarize(rows, ["none", "paper"], ["a", "b"])
    get = {(r["method"], r["class"]): r for r in table}
    pa = get["paper", "a"]
    assert pa["collision_rate"] == 0.25 and pa["success_rate"] == 0.75
    assert pa["near_miss_rate"] == 0.75  # clearance 8 < r in the three without collision
    assert pa["median_time_to_goal"] == 41.0  # over the successes 40, 41, 42
    assert pa["risk_ratio"] == pytest.approx(0.25 / 0.75)
    assert get["paper", "b"]["timeout_rate"] == 0.5
    assert math.isnan(get["paper", "b"]["risk_ratio"])  # 0 / 0
    assert get["paper", "all"]["episodes"] == 6 and get["paper", "all"]["collisions"] == 1
    assert get["none", "all"]["risk_ratio"] == 1.0


def test_side_flip_rate_is_flips_over_the_groups_avoiding_steps():
    rows = [_row("evade3d", "a", 0, True, False, avoiding=30, flips=3)]
    rows += [_row("evade3d", "a", 1, True, False, avoiding=10, flips=1)]
    rows += [_row("evade3d", "b", 0, True, False, avoiding=0, flips=0)]
    get = {r["class"]: r for r in summarize(rows, ["evade3d"], ["a", "b"])}
    assert get["a"]["side_flip_rate"] == pytest.approx(4 / 40)  # pooled, not a mean of rates
    assert math.isnan(get["b"]["side_flip_rate"])  # no avoiding step: undefined
    assert get["all"]["side_flip_rate"] == pytest.approx(4 / 40)


def test_fallback_share_is_fallback_steps_over_the_groups_steps():
    rows = [_row("paper", "a", 0, True, False, steps=30, fallback=3)]
    rows += [_row("paper", "a", 1, True, False, steps=10, fallback=7)]
    rows += [_row("paper", "b", 0, True, False, steps=40, fallback=0)]
    get = {r["class"]: r for r in summarize(rows, ["paper"], ["a", "b"])}
    assert get["a"]["fallback_share"] == pytest.approx(10 / 40)  # pooled over steps
    assert get["b"]["fallback_share"] == 0.0
    assert get["all"]["fallback_share"] == pytest.approx(10 / 80)


def test_collisions_are_split_by_what_the_sonar_saw_of_the_obstacle_hit():
    def hit(method, cls, pings, last):
        return {**_row(method, cls, 0, False, True), "collider_pings": pings,
                "collider_last_seen_s": last}  # fmt: skip

    rows = [hit("none", "a", 0, None), hit("none", "a", 2, 4.0), hit("none", "a", 7, 0.0)]
    rows += [hit("none", "a", 1, 10.0), _row("none", "a", 1, True, False)]
    rows += [hit("evade3d", "b", 3, 12.0)]
    rows += [{**_row("evade3d", "a", 0, True, False), "collider_pings": None}]
    got = collisions_by_sighting(rows)
    assert [(g["method"], g["class"]) for g in got] == [("none", "a"), ("evade3d", "b")]
    a, b = got
    assert (a["collisions"], a["never_seen"], a["glimpsed"], a["seen"]) == (4, 1, 2, 1)
    assert a["median_last_seen_s"] == 4.0  # over the three seen: 4, 0, 10
    assert (b["collisions"], b["glimpsed"], b["seen"], b["median_last_seen_s"]) == (1, 0, 1, 12.0)
    assert collisions_by_sighting([_row("none", "a", 0, True, False)]) == []
