"""The ``evade3d`` command: thin commands over the library.

Exit status of ``run``: 0 when every run reached its goal without collision, 1 when
any did not, 2 on bad input or usage (one line on stderr, no traceback). ``demo``
exits 0 once its runs and figures are written, whatever their outcome (the table
shows it).
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from evade3d import __version__
from evade3d.errors import Evade3dError

PAPER_SCENARIOS = ("paper-1", "paper-2", "paper-3")
EXIT_OK, EXIT_FAILED_RUN, EXIT_BAD_INPUT = 0, 1, 2


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        raise UsageError(f"{self.prog}: {message}")


def bundled_scenario(name: str) -> Path:
    """Path of a scenario file shipped with the package (``paper-1`` ...)."""
    path = Path(str(resources.files("evade3d") / "scenarios" / f"{name}.toml"))
    if not path.is_file():
        raise UsageError(f"no bundled scenario named {name!r}")
    return path


def _controller_key(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--controller``: VALUE as a TOML value (``15``, ``false``,
    ``[1.0, 2.0]``), else as a string (``surface``); checked in ``controller_keys``."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return key.strip(), parsed


def add_controller_option(p: argparse.ArgumentParser, of: str) -> None:
    """``--controller KEY=VALUE`` (repeatable): a ``[controller]`` key of ``of``."""
    p.add_argument(
        "--controller",
        type=_controller_key,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"a [controller] key of {of}, as in a scenario file (repeatable; e.g. "
        "track_memory_time=15)",
    )


def controller_keys(pairs: list[tuple[str, Any]], source: str) -> dict[str, Any]:
    """The ``--controller`` keys, each at most once, checked as a ``[controller]`` table."""
    from evade3d.scenario import controller_config

    seen = [key for key, _ in pairs]
    twice = sorted({key for key in seen if seen.count(key) > 1})
    if twice:
        raise UsageError(f"{source}: {', '.join(twice)} given more than once")
    keys = dict(pairs)
    controller_config(keys, source)
    return keys


def _with_controller(sc, keys: dict[str, Any], path: Path):
    """Scenario ``sc`` (from ``path``) with the ``--controller`` keys over its own."""
    if not keys:
        return sc
    from evade3d.scenario import controller_config

    merged = {**sc.controller.model_dump(), **keys}
    return sc.model_copy(update={"controller": controller_config(merged, f"{path}: --controller")})


def _seeds(base: int, count: int) -> list[int]:
    return [base + i for i in range(count)]


def _as_written(sc):
    """The scenario flown with the paper's method and perception (Secs. 4-6 as written)."""
    ctl = sc.controller.model_copy(update={"method": "paper", "perception": "paper"})
    return sc.model_copy(update={"name": f"{sc.name}-as-written", "controller": ctl})


def _run(
    scenarios: list,
    seed: int | None,
    seeds: int,
    out: Path,
    figures: bool,
    mcap: bool = False,
    explain: bool = False,
) -> int:
    from evade3d.results import write_episode
    from evade3d.sim import simulate

    if mcap:
        from evade3d.interop.mcap_export import require_foxglove, write_mcap

        require_foxglove()  # exit 2 naming the extra, before any run
    rows, failed = [], False
    if scenarios:  # numba kernels compiled or loaded now, not in the first run's wall time
        from evade3d.control.controller import Evader

        Evader(controller=scenarios[0].controller).warm_up()
    for sc in scenarios:
        for s in _seeds(sc.seed if seed is None else seed, seeds):
            ep = simulate(sc, seed=s, explain=explain)
            run_dir = out / sc.name / f"seed-{s}"
            write_episode(ep, run_dir)
            if mcap:
                write_mcap(ep, run_dir / "run.mcap")
            if figures:
                from evade3d.plots import save_figures

                save_figures(ep, run_dir)
            if explain:
                from evade3d.plots import save_explained

                save_explained(ep, run_dir)
            sm = ep.summary()
            failed |= not (ep.reached_goal and not ep.collided)
            rows.append(sm)
    _print_table(rows)
    print(f"results in {out}")
    return EXIT_FAILED_RUN if failed else EXIT_OK


def _print_table(rows: list[dict]) -> None:
    head = (
        f"{'scenario':<16} {'seed':>5} {'outcome':<10} {'time_to_goal':>12} "
        f"{'min_clearance':>13} {'violations':>10} {'wall_s':>7}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        ttg = "-" if r["time_to_goal"] is None else f"{r['time_to_goal']:.0f}"
        mc = "-" if r["min_clearance"] is None else f"{r['min_clearance']:.2f}"
        print(
            f"{r['scenario']:<16} {r['seed']:>5} {r['outcome']:<10} {ttg:>12} {mc:>13} "
            f"{r['limit_violations']:>10} {r['wall_time']:>7.3f}"
        )


def _check(paths: list[Path]) -> int:
    from evade3d.scenario import load_scenario

    for p in paths:
        sc = load_scenario(p)
        print(f"ok: {p} ({sc.name}, {len(sc.obstacles)} obstacles)")
    return EXIT_OK


def _defaults() -> int:
    from evade3d.config import ScenarioConfig, SphereConfig
    from evade3d.scenario import dump_scenario

    example = SphereConfig(shape="sphere", center=(0.0, 275.0, 30.0), radius=20.0)
    print("# every key with its default (the paper's values, Sec. 7); one example obstacle")
    print(dump_scenario(ScenarioConfig(name="defaults", obstacles=[example])), end="")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="evade3d", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"evade3d {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def add_run_options(p: argparse.ArgumentParser, default_out: str) -> None:
        p.add_argument(
            "--seed", type=int, default=None, help="first seed (default: the scenario's own seed)"
        )
        p.add_argument("--seeds", type=int, default=1, help="number of seeds (default 1)")
        p.add_argument("--out", type=Path, default=Path(default_out), help="output folder")
        p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
        p.add_argument("--mcap", action="store_true", help="also write run.mcap for Foxglove")
        p.add_argument(
            "--explain",
            action="store_true",
            help="also draw the candidate grid at telling steps (explain-K.png; evade3d method)",
        )

    run = sub.add_parser("run", help="simulate scenario files")
    run.add_argument("scenarios", nargs="+", type=Path, metavar="SCENARIO.toml")
    add_run_options(run, "runs")
    add_controller_option(run, "every scenario")
    demo = sub.add_parser(
        "demo",
        help="run the paper's three scenarios with the default method and as written, with figures",
    )
    add_run_options(demo, "runs/demo")
    check = sub.add_parser("check", help="validate scenario files only")
    check.add_argument("scenarios", nargs="+", type=Path, metavar="SCENARIO.toml")
    sub.add_parser("defaults", help="print a scenario file with every default value")
    for register in _command_modules():
        register(sub)
    return parser


def _command_modules():
    """``register(subparsers)`` of the commands that live in their own modules; each
    sets ``func(args) -> exit status`` on its parser. Imports stay inside ``func``."""
    from evade3d.bench import register as bench
    from evade3d.evaluation.command import register as sweep
    from evade3d.evaluation.command import register_merge as merge
    from evade3d.interop.replay_cli import register as replay
    from evade3d.viewer.command import register as view

    return [sweep, merge, view, replay, bench]


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "seeds", 1) < 1:
            raise UsageError(f"evade3d {args.command}: --seeds must be >= 1, got {args.seeds}")
        if hasattr(args, "func"):
            return args.func(args)
        if args.command == "check":
            return _check(args.scenarios)
        if args.command == "defaults":
            return _defaults()
        from evade3d.scenario import load_scenario

        if args.command == "run":
            keys = controller_keys(args.controller, "--controller")
            scenarios = [  # all valid before any runs
                _with_controller(load_scenario(p), keys, p) for p in args.scenarios
            ]
        else:
            paper = [load_scenario(bundled_scenario(n)) for n in PAPER_SCENARIOS]
            scenarios = [v for sc in paper for v in (sc, _as_written(sc))]
        status = _run(
            scenarios, args.seed, args.seeds, args.out, not args.no_figures, args.mcap, args.explain
        )
        # demo shows the runs, whatever their outcome; run reports pass/fail
        return EXIT_OK if args.command == "demo" else status
    except (UsageError, Evade3dError) as exc:
        print(f"evade3d: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"evade3d: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
