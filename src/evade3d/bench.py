"""``evade3d bench``: the control step's cost at real sonar density, in one process.

Measures ``Evader.step`` (perception + decision), for every perception (the default
configuration's first; ``--perception`` picks one), at 100, 1,024, 16,384 and 65,536 rays
per ping (10², 32², 128², 256² beams over the paper's 180° × 180° field) for every
checker (the default ``compiled``, ``fast`` and the literal ``reference``; a perception
that models the sonar is told it, as the simulator does; ``--sizes 1000000`` times a
ping that the controller thins to at most 65,536 points first, without the reference),
on pings of the sonar model in a dead-end canyon: a wall ahead, walls either side, the
seafloor below and a sphere moving across (static and moving obstacles). The vehicle
hovers 40 m from the wall at 4 m/s ahead so that every yaw-only command is blocked and
the search runs through Algorithm 2. Also: each paper scenario end to end (no figures)
beside the paper's MATLAB times, the peak memory of one step at the largest size over
the process baseline (tracemalloc) and the cold time of ``import evade3d`` +
``evade3d --version`` (fresh interpreters).

Only the standard library is imported here until the command runs.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

SIZES = (100, 1_024, 16_384, 65_536)
PAPER_MATLAB_S = {"paper-1": 44.0, "paper-2": 55.0, "paper-3": 41.0}
POSITION = (0.0, 10.0, 45.0)  # m, NED: 40 m before the wall, mid-canyon
VELOCITY = (0.0, 4.0, 0.0)  # m/s, heading east (toward the wall)
GOAL = (0.0, 500.0, 50.0)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("bench", help="time the control step at real sonar density")
    p.add_argument("--quick", action="store_true", help="fewer repeats; under a minute")
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write records")
    p.add_argument(
        "--sizes", type=int, nargs="+", default=list(SIZES), help="rays per ping (squares)"
    )
    p.add_argument("--repeats", type=int, default=None, help="timed steps per size")
    p.add_argument(
        "--perception",
        default="all",
        help="perception to run in the step: a name, or all (default: every one, the "
        "default configuration's first)",
    )
    p.set_defaults(func=run)


def canyon_obstacles() -> list:
    from evade3d.config import BoxConfig, SphereConfig

    return [
        BoxConfig(shape="box", center=(0.0, 75.0, 30.0), size=(300.0, 50.0, 60.0)),
        BoxConfig(shape="box", center=(-40.0, 25.0, 30.0), size=(20.0, 100.0, 60.0)),
        BoxConfig(shape="box", center=(40.0, 25.0, 30.0), size=(20.0, 100.0, 60.0)),
        BoxConfig(shape="box", center=(0.0, 50.0, 150.0), size=(400.0, 400.0, 20.0)),
        SphereConfig(
            shape="sphere", center=(12.0, 35.0, 45.0), radius=6.0, velocity=(-1.5, 0.0, 0.5)
        ),
    ]


def sonar_config(rays: int):
    """The bench's sonar: ``rays`` beams (a square) over the paper's field of view."""
    from evade3d.config import SonarConfig

    side = max(1, round(rays**0.5))
    return SonarConfig(horizontal_rays=side, vertical_rays=side)


def told_the_sonar(evader, rays: int):
    """``evader`` told the sonar, as the simulator tells it."""
    evader.use_sonar(sonar_config(rays))
    return evader


def pings(rays: int, count: int, seed: int = 0) -> list:
    """``count`` point clouds, one per second, of a sonar with ``rays`` beams (a square)."""
    import numpy as np

    from evade3d.sonar import Sonar
    from evade3d.world import World

    sonar = Sonar(sonar_config(rays))
    world = World.from_configs(canyon_obstacles())
    rng = np.random.default_rng(seed)
    q = np.array(POSITION)
    return [sonar.ping(world, q, np.pi / 2, 0.0, float(k), rng).points for k in range(count)]


def time_steps(clouds: list, implementation: str, perception: str, warmup: int, rays: int) -> dict:
    """Run one Evader over ``clouds``, warmed up first (``Evader.warm_up``: every kernel
    loaded, as a vehicle's loop does before its first ping); times of the steps after
    ``warmup``."""
    import numpy as np

    from evade3d.config import ControllerConfig, VehicleConfig
    from evade3d.control.controller import Evader

    evader = Evader(
        VehicleConfig(), ControllerConfig(implementation=implementation, perception=perception)
    )
    told_the_sonar(evader, rays)
    evader.warm_up()
    inner = evader.perception.update
    spent: list[float] = []

    def timed_update(*args):
        t0 = time.perf_counter()
        out = inner(*args)
        spent.append(time.perf_counter() - t0)
        return out

    evader.perception.update = timed_update
    q, v, g = np.array(POSITION), np.array(VELOCITY), np.array(GOAL)
    steps, perc, branches = [], [], {}
    for k, cloud in enumerate(clouds):
        t0 = time.perf_counter()
        _, rec = evader.step(float(k), q, v, cloud, g)
        elapsed = time.perf_counter() - t0
        if k >= warmup:
            steps.append(elapsed)
            perc.append(spent[-1])
            branches[rec.branch] = branches.get(rec.branch, 0) + 1
    steps_ms, perc_ms = np.array(steps) * 1e3, np.array(perc) * 1e3
    decision_ms = steps_ms - perc_ms
    return {
        "p50_ms": float(np.percentile(steps_ms, 50)),
        "p95_ms": float(np.percentile(steps_ms, 95)),
        "perception_p50_ms": float(np.percentile(perc_ms, 50)),
        "decision_p50_ms": float(np.percentile(decision_ms, 50)),
        "decision_p95_ms": float(np.percentile(decision_ms, 95)),
        "steps": len(steps),
        "branches": branches,
    }


def peak_memory_mb(clouds: list, perception: str, rays: int) -> float:
    """Peak traced allocation of one default step (after the warm-up ones) over the baseline."""
    import tracemalloc

    import numpy as np

    from evade3d.config import ControllerConfig, VehicleConfig
    from evade3d.control.controller import Evader

    evader = told_the_sonar(Evader(VehicleConfig(), ControllerConfig(perception=perception)), rays)
    q, v, g = np.array(POSITION), np.array(VELOCITY), np.array(GOAL)
    for k, cloud in enumerate(clouds[:-1]):
        evader.step(float(k), q, v, cloud, g)
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    evader.step(float(len(clouds) - 1), q, v, clouds[-1], g)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return (peak - base) / 2**20


def scenario_walls(implementation: str, perception: str) -> list[dict]:
    from evade3d.cli import PAPER_SCENARIOS, bundled_scenario
    from evade3d.scenario import load_scenario
    from evade3d.sim import simulate

    out = []
    for name in PAPER_SCENARIOS:
        sc = load_scenario(bundled_scenario(name))
        sc = sc.model_copy(
            update={
                "controller": sc.controller.model_copy(
                    update={"implementation": implementation, "perception": perception}
                )
            }
        )
        t0 = time.perf_counter()
        ep = simulate(sc, seed=sc.seed)
        wall = time.perf_counter() - t0
        out.append(
            {
                "scenario": name,
                "implementation": implementation,
                "perception": perception,
                "wall_s": wall,
                "steps": ep.steps,
                "outcome": ep.outcome,
                "paper_matlab_s": PAPER_MATLAB_S[name],
            }
        )
    return out


def cold_start_s(runs: int) -> float:
    """Median wall time of a fresh ``import evade3d`` + ``evade3d --version``."""
    code = "import sys, evade3d; from evade3d.cli import main; sys.exit(main(['--version']))"
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]


def machine() -> dict[str, Any]:
    import os

    import numpy as np

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "python": platform.python_version(),
        "numpy": np.__version__,
    }


def _say(*parts: object, err: bool = False) -> None:
    print(*parts, file=sys.stderr if err else sys.stdout)  # noqa: T201 - a command's output


def run(args: argparse.Namespace) -> int:
    from evade3d.config import ControllerConfig
    from evade3d.control.controller import PERCEPTIONS

    default = ControllerConfig().perception
    if args.perception == "all":
        perceptions = [default] + [p for p in PERCEPTIONS if p != default]
    else:
        perceptions = [args.perception]
    if any(p not in PERCEPTIONS for p in perceptions):
        _say(f"evade3d bench: unknown perception {args.perception!r}", err=True)
        return 2
    if min(args.sizes) < 1 or (args.repeats is not None and args.repeats < 1):
        _say("evade3d bench: --sizes and --repeats must be >= 1", err=True)
        return 2
    warmup = 2  # k_d pings before the first ICP estimate
    records: list[dict[str, Any]] = []
    info = machine()
    _say(f"machine: {info['nproc']} x {info['cpu']}, numpy {info['numpy']}")
    head = (
        f"{'rays':>7} {'points':>7} {'perception':<10} {'impl':<10} {'p50_ms':>9} {'p95_ms':>9} "
        f"{'percep_ms':>9} {'decide_ms':>9} {'ratio':>6}  branches"
    )
    _say(head)
    _say("-" * len(head))
    for rays in args.sizes:
        repeats = args.repeats or (3 if args.quick else 15)
        clouds = pings(rays, warmup + repeats)
        mean_points = sum(len(c) for c in clouds) / len(clouds)
        for perception in perceptions:
            _bench_size(records, clouds, rays, mean_points, perception, repeats, warmup, args)
    _say()
    impls = implementations()
    for perception in perceptions[:1] if args.quick else perceptions:
        for impl in impls[:1] if args.quick else impls:
            for row in scenario_walls(impl, perception):
                records.append(row)
                _say(
                    f"{row['scenario']:<8} {perception:<10} {impl:<10} {row['wall_s']:7.3f} s  "
                    f"({row['steps']} steps, {row['outcome']}; "
                    f"paper MATLAB {row['paper_matlab_s']:.0f} s)"
                )
    largest = max(args.sizes)
    for perception in perceptions:
        peak = peak_memory_mb(pings(largest, warmup + 1, seed=1), perception, largest)
        records.append(
            {
                "measure": "peak_memory_mb",
                "points": largest,
                "perception": perception,
                "peak_mb": peak,
            }
        )
        _say(f"peak memory of one step at {largest} rays, {perception}: {peak:.1f} MB over base")
    cold = cold_start_s(1 if args.quick else 5)
    records.append({"measure": "import_version_s", "wall_s": cold})
    _say(f"import evade3d + evade3d --version (fresh interpreter): {cold:.3f} s")
    if args.json is not None:
        doc = {"machine": info, "command": " ".join(sys.argv), "records": records}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
        _say(f"records in {args.json}")
    return 0


def implementations() -> list[str]:
    """Every checker, the default configuration's first and the literal reference last."""
    from evade3d.config import ControllerConfig
    from evade3d.control.controller import CHECKERS

    default = ControllerConfig().implementation
    rest = [i for i in CHECKERS if i not in (default, "reference")]
    return [default, *rest, "reference"]


def _bench_size(records, clouds, rays, mean_points, perception, repeats, warmup, args) -> None:
    """Time one size with one perception, every checker; append records, print rows."""
    from evade3d.control.thinning import MAX_POINTS

    by_impl = {}
    for impl in implementations():
        reps = repeats
        if impl == "reference" and rays > 4096:
            if (args.quick and rays > 16_384) or rays > MAX_POINTS:
                continue  # minutes per step (above MAX_POINTS it checks a thinned cloud)
            reps = min(repeats, 2 if args.quick else 5)
        row = time_steps(clouds[: warmup + reps], impl, perception, warmup, rays)
        row = {
            "points": rays,
            "points_mean": mean_points,
            "implementation": impl,
            "perception": perception,
            **row,
        }
        by_impl[impl] = row
        records.append(row)
    ref = by_impl.get("reference")
    for impl, row in by_impl.items():
        if ref is not None and impl != "reference":  # the speed-up over the literal checker
            row["reference_ratio"] = ref["p50_ms"] / row["p50_ms"]
            row["decision_reference_ratio"] = ref["decision_p50_ms"] / row["decision_p50_ms"]
    for impl, row in by_impl.items():
        r = f"{row['reference_ratio']:6.1f}" if "reference_ratio" in row else " " * 6
        _say(
            f"{rays:>7} {mean_points:>7.0f} {perception:<10} {impl:<10} {row['p50_ms']:>9.2f} "
            f"{row['p95_ms']:>9.2f} {row['perception_p50_ms']:>9.2f} "
            f"{row['decision_p50_ms']:>9.2f} {r}  {row['branches']}"
        )
