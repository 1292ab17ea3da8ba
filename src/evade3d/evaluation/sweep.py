"""The sweep: every (fault, method, class, episode) simulated, in parallel, reproducibly.

An episode is fully determined by (root seed, class, episode index, fault, method,
encounter params): :func:`episode_scenario` rebuilds its scenario anywhere, so workers
receive small task tuples and return one row each; the rows are sorted into the
canonical order (fault, method, class, episode) whatever finished first. Hence the
deterministic outputs (``episodes.csv`` without its timing column, ``results.csv``,
``results.md``, ``failures.txt`` and the failure scenario files) are identical byte
for byte whatever the number of workers or the backend. Timing goes apart: the
``step_p95_ms`` column of ``episodes.csv`` (last column, the only one that varies
between runs) and ``timing.json``.

Backends: in-process (``workers=1``), local processes (``concurrent.futures``,
default: all cores) or a Dask distributed cluster (``scheduler="tcp://host:8786"``).
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from evade3d.config import ScenarioConfig
from evade3d.errors import InputError
from evade3d.evaluation import stats
from evade3d.evaluation.encounters import CLASSES, EncounterParams, episode_seeds, generate

EPISODE_COLUMNS = (
    "fault",
    "method",
    "class",
    "episode",
    "seed",
    "outcome",
    "reached_goal",
    "collided",
    "near_miss",
    "min_clearance",
    "time_to_goal",
    "path_length",
    "steps",
    "limit_violations",
    "avoiding_steps",
    "side_flips",
    "fallback_steps",
    "collider_pings",
    "collider_last_seen_s",
    "step_p95_ms",
)
TIMING_COLUMNS = ("step_p95_ms",)  # vary between runs; excluded from determinism checks


# ---------------------------------------------------------------------------
# Faults (the --stress option)
# ---------------------------------------------------------------------------


def _sonar(**changes: Callable[[Any], Any]) -> Callable[[ScenarioConfig], ScenarioConfig]:
    def apply(sc: ScenarioConfig) -> ScenarioConfig:
        son = sc.sonar
        new = son.model_copy(update={k: f(getattr(son, k)) for k, f in changes.items()})
        return sc.model_copy(update={"sonar": new})

    return apply


def _dropout(fraction: float, burst: float = 0.0) -> Callable[[ScenarioConfig], ScenarioConfig]:
    """``fraction`` of the pings missing, in dropouts of ``burst`` s (B = ⌈burst/dt⌉ pings):
    a dropout starts at a received ping with probability r = f / (B − f·(B − 1)), so that
    the long-run missing fraction r·B / (1 + r·(B − 1)) is f whatever the burst."""

    def apply(sc: ScenarioConfig) -> ScenarioConfig:
        b = max(1, math.ceil(burst / sc.dt - 1e-9))
        rate = fraction / (b - fraction * (b - 1))
        return _sonar(ping_dropout_rate=lambda _: rate, ping_dropout_burst=lambda _: burst)(sc)

    return apply


FAULTS: dict[str, Callable[[ScenarioConfig], ScenarioConfig]] = {
    "nominal": lambda sc: sc,
    "noise-3x": _sonar(noise_std=lambda x: 3.0 * x),
    "detection-0.7": _sonar(detection_rate=lambda x: 0.7),
    "dropout-10": _dropout(0.10),
    "dropout-30": _dropout(0.30),
    "burst-3s": _dropout(0.10, burst=3.0),  # 10 % of the pings, in dropouts of 3 s
    "outliers-1": _sonar(outlier_rate=lambda _: 0.01),
}
"""Sensor faults as scenario transforms, so a faulty episode is still a scenario file
that ``evade3d run`` replays (the sonar keys ``ping_dropout_rate``, ``ping_dropout_burst``
and ``outlier_rate`` carry the dropout and outlier faults)."""
STRESS_FAULTS = tuple(f for f in FAULTS if f != "nominal")


# ---------------------------------------------------------------------------
# One episode
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    fault: str
    method: str
    cls: str
    episode: int


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs: methods × classes × episodes (× faults), from one root seed."""

    methods: tuple[str, ...]
    classes: tuple[str, ...] = CLASSES
    episodes: int = 10
    root_seed: int = 0
    faults: tuple[str, ...] = ("nominal",)
    params: EncounterParams = field(default_factory=EncounterParams)

    def __post_init__(self) -> None:
        from evade3d.control.controller import METHODS

        for kind, names, known in (
            ("method", self.methods, tuple(METHODS)),
            ("class", self.classes, CLASSES),
            ("fault", self.faults, tuple(FAULTS)),
        ):
            if not names:
                raise InputError(f"no {kind} selected")
            for n in names:
                if n not in known:
                    raise InputError(f"unknown {kind} {n!r}; known: {', '.join(known)}")
            if len(set(names)) != len(names):
                raise InputError(f"{kind} listed twice: {', '.join(names)}")
        if self.episodes < 1:
            raise InputError(f"episodes must be >= 1, got {self.episodes}")
        if self.root_seed < 0:
            raise InputError(f"seed must be >= 0, got {self.root_seed}")

    def tasks(self) -> list[Task]:
        """Every episode, ordered episode-major so partial progress covers every group."""
        return [
            Task(f, m, c, i)
            for i in range(self.episodes)
            for c in self.classes
            for f in self.faults
            for m in self.methods
        ]

    def order(self, row: dict[str, Any]) -> tuple[int, int, int, int]:
        return (
            self.faults.index(row["fault"]),
            self.methods.index(row["method"]),
            self.classes.index(row["class"]),
            row["episode"],
        )


def episode_scenario(
    task: Task, root_seed: int, params: EncounterParams | None = None
) -> ScenarioConfig:
    """The scenario of one episode (its ``seed`` is the simulation seed)."""
    seq = episode_seeds(root_seed, task.cls, task.episode + 1)[task.episode]
    name = f"{task.cls}-{task.episode}-{task.method}"
    if task.fault != "nominal":
        name += f"-{task.fault}"
    sc = generate(task.cls, seq, params, method=task.method, name=name)
    return FAULTS[task.fault](sc)


def run_task(task: Task, root_seed: int, params: EncounterParams | None = None) -> dict:
    """Simulate one episode; its row of ``episodes.csv``."""
    from evade3d.sim import simulate

    sc = episode_scenario(task, root_seed, params)
    ep = simulate(sc, seed=sc.seed)
    r = sc.vehicle.safety_radius
    flips = ep.side_flips()
    return {
        "fault": task.fault,
        "method": task.method,
        "class": task.cls,
        "episode": task.episode,
        "seed": sc.seed,
        "outcome": ep.outcome,
        "reached_goal": ep.reached_goal,
        "collided": ep.collided,
        "near_miss": (not ep.collided) and ep.min_clearance < r,
        "min_clearance": ep.min_clearance,
        "time_to_goal": ep.time_to_goal,
        "path_length": ep.path_length,
        "steps": ep.steps,
        "limit_violations": int(ep.limit_violation_count.sum()),
        "avoiding_steps": flips["avoiding_steps"],
        "side_flips": flips["side_flips"],
        "fallback_steps": ep.fallback_steps(),
        **ep.collider_sightings(),  # what the sonar saw of the obstacle hit
        "step_p95_ms": float(np.percentile(ep.step_ms, 95)) if len(ep.step_ms) else math.nan,
    }


def run_chunk(tasks: Sequence[Task], root_seed: int, params: EncounterParams) -> list[dict]:
    return [run_task(t, root_seed, params) for t in tasks]


# ---------------------------------------------------------------------------
# Backends
# ---------------------------------------------------------------------------


@dataclass
class SweepResult:
    spec: SweepSpec
    rows: list[dict]  # canonical order
    wall_time: float  # s
    backend: str
    workers: int

    @property
    def episodes_per_second(self) -> float:
        return len(self.rows) / self.wall_time if self.wall_time > 0 else math.inf


def _chunks(tasks: list[Task], workers: int) -> list[list[Task]]:
    size = max(1, min(16, len(tasks) // (8 * max(1, workers))))
    return [tasks[i : i + size] for i in range(0, len(tasks), size)]


def run_sweep(
    spec: SweepSpec,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
) -> SweepResult:
    """Run every episode of ``spec``: local processes, or Dask at ``scheduler``."""
    tasks = spec.tasks()
    prog = progress or Progress(len(tasks), enabled=False)
    start = time.perf_counter()
    rows: list[dict] = []
    if scheduler is not None:
        backend, n_workers = "dask", 0
        client = _dask_client(scheduler)
        try:
            from dask.distributed import as_completed

            n_workers = len(client.scheduler_info().get("workers", {}))
            futures = client.map(
                run_chunk,
                _chunks(tasks, max(1, n_workers)),
                root_seed=spec.root_seed,
                params=spec.params,
                pure=False,
            )
            for fut in as_completed(futures):
                got = fut.result()
                rows.extend(got)
                prog.update(len(got))
        finally:
            client.close()
    else:
        n_workers = workers or os.cpu_count() or 1
        if n_workers < 1:
            raise InputError(f"workers must be >= 1, got {workers}")
        if n_workers == 1:
            backend = "serial"
            for chunk in _chunks(tasks, 1):
                got = run_chunk(chunk, spec.root_seed, spec.params)
                rows.extend(got)
                prog.update(len(got))
        else:
            backend = "processes"
            with cf.ProcessPoolExecutor(max_workers=n_workers) as pool:
                futures = [
                    pool.submit(run_chunk, c, spec.root_seed, spec.params)
                    for c in _chunks(tasks, n_workers)
                ]
                for fut in cf.as_completed(futures):
                    got = fut.result()
                    rows.extend(got)
                    prog.update(len(got))
    prog.close()
    rows.sort(key=spec.order)
    return SweepResult(spec, rows, time.perf_counter() - start, backend, n_workers)


def _dask_client(address: str):
    try:
        from dask.distributed import Client
    except ImportError:  # pragma: no cover - depends on the install
        raise InputError(
            "--scheduler needs dask.distributed: pip install 'evade3d[dask]'"
        ) from None
    try:
        return Client(address, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None


class Progress:
    """A progress bar on stderr: redrawn in place on a terminal, a line per 10 % otherwise."""

    def __init__(self, total: int, stream: TextIO | None = None, enabled: bool = True) -> None:
        self.total, self.done = total, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.perf_counter()
        self._last_decile = -1

    def update(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        frac = self.done / self.total
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        bar = "#" * int(30 * frac)
        text = (
            f"[{bar:<30}] {self.done}/{self.total} episodes, {rate:.1f}/s, eta {eta:.0f} s"
            if math.isfinite(eta)
            else f"[{bar:<30}] {self.done}/{self.total}"
        )
        if self.tty:
            self.stream.write("\r" + text)
        elif int(10 * frac) > self._last_decile:
            self._last_decile = int(10 * frac)
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


# ---------------------------------------------------------------------------
# Outputs
# ---------------------------------------------------------------------------


def _cell(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, bool | np.bool_):
        return "1" if x else "0"
    if isinstance(x, float | np.floating):
        return "nan" if math.isnan(x) else format(float(x), ".17g")
    return str(x)


def write_csv(path: Path, columns: Sequence[str], rows: Iterable[dict]) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(columns)
        for r in rows:
            w.writerow([_cell(r[c]) for c in columns])


def spec_record(spec: SweepSpec) -> dict[str, Any]:
    """``sweep.json``: what the sweep ran, enough to rebuild its ``SweepSpec``
    (``merge.read_sweep``)."""
    return {
        "methods": list(spec.methods),
        "classes": list(spec.classes),
        "episodes": spec.episodes,
        "root_seed": spec.root_seed,
        "faults": list(spec.faults),
        "params": asdict(spec.params),
    }


def failed(row: dict) -> bool:
    return bool(row["collided"] or not row["reached_goal"])


def write_outputs(
    result: SweepResult, out: str | os.PathLike[str], command: str = "", figures: bool = True
) -> dict[str, Path]:
    """Write every output of the sweep into ``out`` (created); return the files by name."""
    from evade3d.evaluation.report import results_markdown
    from evade3d.scenario import write_scenario

    out_dir = Path(out)
    fail_dir = out_dir / "failures"
    fail_dir.mkdir(parents=True, exist_ok=True)
    spec = result.spec
    files = {
        "episodes": out_dir / "episodes.csv",
        "results": out_dir / "results.csv",
        "markdown": out_dir / "results.md",
        "failures": out_dir / "failures.txt",
        "timing": out_dir / "timing.json",
        "spec": out_dir / "sweep.json",
    }
    write_csv(files["episodes"], EPISODE_COLUMNS, result.rows)
    table = stats.summarize(result.rows, spec.methods, spec.classes, spec.faults)
    write_csv(files["results"], stats.RESULT_COLUMNS, table)

    replays = []
    for row in filter(failed, result.rows):
        task = Task(row["fault"], row["method"], row["class"], row["episode"])
        sc = episode_scenario(task, spec.root_seed, spec.params)
        path = fail_dir / f"{sc.name}.toml"
        write_scenario(sc, path)
        # relative to the sweep's folder, so the files do not depend on where it was written
        replays.append((row, f"evade3d run failures/{path.name} --seed {row['seed']}"))
    files["failures"].write_text(
        "".join(f"{r['outcome']:<9} {cmd}\n" for r, cmd in replays), encoding="utf-8"
    )
    files["markdown"].write_text(results_markdown(spec, table, replays, command), encoding="utf-8")
    timing = {
        "episodes": len(result.rows),
        "wall_time_s": result.wall_time,
        "episodes_per_second": result.episodes_per_second,
        "backend": result.backend,
        "workers": result.workers,
        "step_p95_ms_median": {
            m: float(np.nanmedian([r["step_p95_ms"] for r in result.rows if r["method"] == m]))
            for m in spec.methods
        },
        "params": asdict(spec.params),
    }
    files["timing"].write_text(json.dumps(timing, indent=2) + "\n", encoding="utf-8")
    files["spec"].write_text(json.dumps(spec_record(spec), indent=2) + "\n", encoding="utf-8")
    if figures:
        from evade3d.evaluation.plots import save_sweep_figures

        files.update(save_sweep_figures(table, result.rows, spec, out_dir))
    return files
