"""``results.md``: the sweep's tables in Markdown (deterministic: no timing in it)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

from evade3d.evaluation.stats import ALL_CLASSES, GLIMPSE_PINGS, collisions_by_sighting


def _inline_table(pairs: Sequence[tuple[str, Any]]) -> str:
    """``{a = 1, b = "x"}``: the sweep's ``[controller]`` keys as they would be written."""

    def toml(v: Any) -> str:
        return json.dumps(v) if isinstance(v, bool | str) else repr(v)

    return "{" + ", ".join(f"{k} = {toml(v)}" for k, v in pairs) + "}"


def _pct(x: float) -> str:
    return "–" if math.isnan(x) else f"{100.0 * x:.1f}"


def _num(x: float, digits: int = 1) -> str:
    return "–" if x is None or math.isnan(x) else f"{x:.{digits}f}"


def _ratio(x: float | None) -> str:
    if x is None or math.isnan(x):
        return "–"
    return "∞" if math.isinf(x) else f"{x:.2f}"


def _rate_ci(k: int, n: int, lo: float, hi: float) -> str:
    return f"{k}/{n} ({_pct(k / n) if n else '–'} %, {_pct(lo)}–{_pct(hi)})"


def results_markdown(
    spec: Any,
    table: Sequence[dict],
    replays: Sequence[tuple[dict, str]],
    command: str = "",
) -> str:
    lines: list[str] = []
    add = lines.append
    add("# Sweep results")
    add("")
    if command:
        add(f"Command: `{command}`")
        add("")
    add(
        f"{spec.episodes} episodes per class and method, root seed {spec.root_seed}; "
        f"methods {', '.join(spec.methods)}; classes {', '.join(spec.classes)}; "
        f"faults {', '.join(spec.faults)}. Every method flies the same scenarios with the "
        "same simulation seeds (paired episodes)."
    )
    add("")
    fields = {**asdict(spec.params), "controller": _inline_table(spec.params.controller)}
    params = ", ".join(f"{k} = {v}" for k, v in fields.items())
    add(f"Encounter parameters: {params}.")
    add("")
    add(
        "Rates in %, with the 95 % Clopper–Pearson interval. Success: goal reached without "
        "collision. Collision: true clearance below r_c. Near miss: no collision but "
        "clearance below r. Timeout: neither within max_time. Medians over successful "
        "episodes. Side flips: sign changes of the yaw offset on consecutive avoiding steps, "
        "per avoiding step. Risk ratio: collision rate / that of `none` on the same seeds."
    )
    for fault in spec.faults:
        rows = [r for r in table if r["fault"] == fault]
        cols = (*spec.classes, ALL_CLASSES)
        for title, key in (("Success", "success"), ("Collision", "collision")):
            add("")
            add(f"## {title} rate, {fault}")
            add("")
            add("| method | " + " | ".join(cols) + " |")
            add("|---|" + "---:|" * len(cols))
            for m in spec.methods:
                cells = []
                for c in cols:
                    r = next(x for x in rows if x["method"] == m and x["class"] == c)
                    cells.append(
                        f"{_pct(r[key + '_rate'])} ({_pct(r[key + '_lo'])}–{_pct(r[key + '_hi'])})"
                    )
                add(f"| {m} | " + " | ".join(cells) + " |")
        add("")
        add(f"## All statistics, {fault}")
        add("")
        add(
            "| method | class | episodes | success | collision | near miss % | timeout % "
            "| median time to goal (s) | median path (m) | limit violations | side flips % "
            "| fallback steps % | risk ratio |"
        )
        add("|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for r in rows:
            n = r["episodes"]
            succ = _rate_ci(r["successes"], n, r["success_lo"], r["success_hi"])
            coll = _rate_ci(r["collisions"], n, r["collision_lo"], r["collision_hi"])
            add(
                f"| {r['method']} | {r['class']} | {n} | {succ} | {coll} "
                f"| {_pct(r['near_miss_rate'])} | {_pct(r['timeout_rate'])} "
                f"| {_num(r['median_time_to_goal'])} | {_num(r['median_path_length'])} "
                f"| {r['limit_violations']} | {_pct(r['side_flip_rate'])} "
                f"| {_pct(r['fallback_share'])} | {_ratio(r['risk_ratio'])} |"
            )
    sightings = collisions_by_sighting(row for row, _ in replays)
    if sightings:
        add("")
        add("## What the sonar saw of the obstacles hit")
        add("")
        add(
            "Per collision, the pings that returned a point of the obstacle hit: none, "
            f"at most {GLIMPSE_PINGS} (fewer than a track's first velocity needs) or more; "
            "and the median time from its last return to the colliding step."
        )
        add("")
        add(
            "| fault | method | class | collisions | never seen | glimpsed | seen | last seen (s) |"
        )
        add("|---|---|---|---:|---:|---:|---:|---:|")
        for g in sightings:
            add(
                f"| {g['fault']} | {g['method']} | {g['class']} | {g['collisions']} "
                f"| {g['never_seen']} | {g['glimpsed']} | {g['seen']} "
                f"| {_num(g['median_last_seen_s'])} |"
            )
    add("")
    add("## Failed episodes")
    add("")
    add(
        f"{len(replays)} episodes failed (collision or timeout). Each one's scenario file is "
        "in `failures/`; `failures.txt` lists the replay command of every one, to run in the "
        "sweep's output folder. The first of each method and class:"
    )
    add("")
    seen: dict[tuple[str, str, str], list] = {}
    for row, cmd in replays:
        seen.setdefault((row["fault"], row["method"], row["class"]), []).append((row, cmd))
    if seen:
        add("| fault | method | class | failed | first replay |")
        add("|---|---|---|---:|---|")
        for (fault, m, c), items in seen.items():
            row, cmd = items[0]
            add(f"| {fault} | {m} | {c} | {len(items)} | `{cmd}` ({row['outcome']}) |")
    add("")
    return "\n".join(lines)
