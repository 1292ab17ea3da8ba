"""``evade3d merge``: one report from sweeps run apart on the same episodes.

A slow method can run on its own (another day, another machine) and still be reported
beside the others: each sweep folder holds its rows (``episodes.csv``) and what it ran
(``sweep.json``). Folders merge when they ran the same classes, episodes, faults, root
seed and encounter parameters, with no method twice; every episode's seed is checked to
agree across them (the same scenarios). The merged rows go through the sweep's own
``write_outputs``: the report of a merge equals that of one sweep of all the methods
but its command line and timing.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from evade3d.errors import InputError
from evade3d.evaluation.encounters import EncounterParams
from evade3d.evaluation.sweep import EPISODE_COLUMNS, SweepResult, SweepSpec

_SHARED = ("classes", "episodes", "root_seed", "faults", "params")  # equal in every folder


def _flag(text: str) -> bool:
    if text not in ("0", "1"):
        raise ValueError(f"not 0 or 1: {text!r}")
    return text == "1"


def _optional(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    return lambda text: None if text == "" else parse(text)


_PARSE: dict[str, Callable[[str], Any]] = {
    **dict.fromkeys(("fault", "method", "class", "outcome"), str),
    **dict.fromkeys(
        "episode seed steps limit_violations avoiding_steps side_flips fallback_steps".split(),
        int,
    ),
    **dict.fromkeys(("reached_goal", "collided", "near_miss"), _flag),
    **dict.fromkeys(("min_clearance", "path_length", "step_p95_ms"), float),
    "time_to_goal": _optional(float),
    "collider_pings": _optional(int),
    "collider_last_seen_s": _optional(float),
}


def _read_json(path: Path) -> dict[str, Any]:
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: not found (a folder written by `evade3d sweep`?)") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not JSON ({exc})") from None
    if not isinstance(record, dict):
        raise InputError(f"{path}: a JSON object expected, found {type(record).__name__}")
    return record


def _spec(record: dict[str, Any], path: Path) -> SweepSpec:
    missing = [k for k in ("methods", *_SHARED) if k not in record]
    if missing:
        raise InputError(f"{path}: missing key(s) {', '.join(missing)}")
    if not isinstance(record["params"], dict):
        raise InputError(f"{path}: params = {record['params']!r}, not an object")
    try:
        params = EncounterParams(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in record["params"].items()}
        )
        return SweepSpec(
            methods=tuple(record["methods"]),
            classes=tuple(record["classes"]),
            episodes=int(record["episodes"]),
            root_seed=int(record["root_seed"]),
            faults=tuple(record["faults"]),
            params=params,
        )
    except (TypeError, ValueError) as exc:  # InputError is a ValueError: named below
        raise InputError(f"{path}: {exc}") from None


def _rows(path: Path) -> list[dict[str, Any]]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = tuple(next(reader, ()))
            if header != EPISODE_COLUMNS:
                raise InputError(
                    f"{path}: columns {', '.join(header) or '(none)'}; "
                    f"expected {', '.join(EPISODE_COLUMNS)}"
                )
            rows = []
            for line, cells in enumerate(reader, start=2):
                if len(cells) != len(header):
                    raise InputError(f"{path}, line {line}: {len(cells)} cells, not {len(header)}")
                row = {}
                for column, text in zip(header, cells, strict=True):
                    try:
                        row[column] = _PARSE[column](text)
                    except ValueError:
                        raise InputError(
                            f"{path}, line {line}, column {column}: bad value {text!r}"
                        ) from None
                rows.append(row)
    except FileNotFoundError:
        raise InputError(f"{path}: not found (a folder written by `evade3d sweep`?)") from None
    return rows


def read_sweep(folder: str | os.PathLike[str]) -> SweepResult:
    """The rows and spec of one sweep's output folder (``episodes.csv``, ``sweep.json``,
    the wall time from ``timing.json``), every episode of its spec exactly once."""
    folder = Path(folder)
    spec = _spec(_read_json(folder / "sweep.json"), folder / "sweep.json")
    timing = _read_json(folder / "timing.json")
    rows = _rows(folder / "episodes.csv")
    asked = {(t.fault, t.method, t.cls, t.episode) for t in spec.tasks()}
    found = [(r["fault"], r["method"], r["class"], r["episode"]) for r in rows]
    if len(set(found)) != len(found) or set(found) != asked:
        extra, missing = sorted(set(found) - asked), sorted(asked - set(found))
        raise InputError(
            f"{folder / 'episodes.csv'}: {len(found)} rows for the {len(asked)} episodes of "
            f"sweep.json (first missing {missing[:1]}, first not asked {extra[:1]}, "
            f"{len(found) - len(set(found))} repeated)"
        )
    wall, workers = timing.get("wall_time_s"), timing.get("workers")
    if not isinstance(wall, int | float) or not math.isfinite(wall):
        raise InputError(f"{folder / 'timing.json'}: wall_time_s = {wall!r}, not a number")
    if not isinstance(workers, int):
        raise InputError(f"{folder / 'timing.json'}: workers = {workers!r}, not an integer")
    return SweepResult(
        spec, sorted(rows, key=spec.order), float(wall), str(timing.get("backend")), workers
    )


def merge(parts: Sequence[SweepResult], names: Sequence[str] | None = None) -> SweepResult:
    """One result of sweeps of other methods on the same episodes (module docstring);
    ``names``: each part's folder, for the errors."""
    if not parts:
        raise InputError("nothing to merge")
    names = list(names or (f"sweep {i + 1}" for i in range(len(parts))))
    first = parts[0].spec
    owner: dict[str, str] = {}
    for part, name in zip(parts, names, strict=True):
        for key in _SHARED:
            if getattr(part.spec, key) != getattr(first, key):
                raise InputError(
                    f"{name}: {key} = {getattr(part.spec, key)!r}, but {names[0]} has "
                    f"{getattr(first, key)!r}: not the same episodes"
                )
        for m in part.spec.methods:
            if m in owner:
                raise InputError(f"method {m!r} in both {owner[m]} and {name}")
            owner[m] = name
    seeds: dict[tuple[str, str, int], tuple[int, str]] = {}
    for part, name in zip(parts, names, strict=True):
        for r in part.rows:
            key = (r["fault"], r["class"], r["episode"])
            seed, where = seeds.setdefault(key, (r["seed"], name))
            if r["seed"] != seed:
                raise InputError(
                    f"{name}: {key[1]} episode {key[2]} ({key[0]}) has seed {r['seed']}, "
                    f"{where} {seed}: not the same scenarios"
                )
    spec = dataclasses.replace(first, methods=tuple(owner))  # the rest is shared
    rows = sorted((r for part in parts for r in part.rows), key=spec.order)
    wall = sum(part.wall_time for part in parts)
    backend = "merged: " + ", ".join(p.backend for p in parts)
    return SweepResult(spec, rows, wall, backend, max(p.workers for p in parts))
