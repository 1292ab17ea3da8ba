"""``evade3d sweep``: methods × encounter classes × seeds, in parallel; see ``sweep.py``.
``evade3d merge``: one report from sweeps of other methods on the same episodes; see
``merge.py``.

Exit status 0 once the sweep ran (or the merge read its folders) and the files are
written (failed episodes are results, not errors), 2 on bad input.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def _names(text: str) -> tuple[str, ...]:
    return tuple(n.strip() for n in text.split(",") if n.strip())


def _command_line() -> str:
    """This process's command line, for the report (empty when there is none)."""
    return "evade3d " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv else ""


def register(subparsers) -> None:
    from evade3d.cli import add_controller_option

    p = subparsers.add_parser(
        "sweep",
        help="evaluate decision methods on randomized encounters",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--methods", type=_names, default=None, help="comma list (default: all)")
    p.add_argument("--classes", type=_names, default=None, help="comma list (default: all)")
    p.add_argument("--episodes", type=int, default=20, help="episodes per class (default 20)")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler address")
    p.add_argument("--stress", action="store_true", help="also run every sensor fault")
    p.add_argument(
        "--sonar",
        default="paper",
        help="sonar preset: paper (10 x 10 beams, 180 deg) or dense (128 x 128, 50 deg)",
    )
    p.add_argument(
        "--min-obstacle-extent",
        type=float,
        default=0.0,
        metavar="M",
        help="tell the controller no obstacle is smaller than M m: clusters of random "
        "returns too small to be one are dropped as noise (default 0: none dropped)",
    )
    add_controller_option(p, "every episode")
    p.add_argument("--out", type=Path, default=Path("runs/sweep"), help="output folder")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from evade3d.cli import controller_keys
    from evade3d.control.controller import METHODS
    from evade3d.evaluation.encounters import CLASSES, EncounterParams
    from evade3d.evaluation.sweep import (
        STRESS_FAULTS,
        Progress,
        SweepSpec,
        run_sweep,
        write_outputs,
    )

    spec = SweepSpec(
        params=EncounterParams(
            sonar=args.sonar,
            min_obstacle_extent=args.min_obstacle_extent,
            controller=controller_keys(args.controller, "--controller"),
        ),
        methods=args.methods or tuple(METHODS),
        classes=args.classes or CLASSES,
        episodes=args.episodes,
        root_seed=args.seed,
        faults=("nominal", *STRESS_FAULTS) if args.stress else ("nominal",),
    )
    total = len(spec.tasks())
    result = run_sweep(
        spec,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=Progress(total, enabled=not args.no_progress),
    )
    command = _command_line()
    files = write_outputs(result, args.out, command=command, figures=not args.no_figures)
    failed = sum(1 for r in result.rows if r["collided"] or not r["reached_goal"])
    sys.stdout.write(
        f"{total} episodes in {result.wall_time:.1f} s ({result.episodes_per_second:.2f}/s, "
        f"{result.backend}, {result.workers} workers); {failed} failed\n"
        f"results in {files['markdown']}\n"
    )
    return 0


def register_merge(subparsers) -> None:
    p = subparsers.add_parser(
        "merge",
        help="one sweep report from sweep folders of other methods on the same episodes",
        description="one sweep report from the folders of sweeps of other methods on the same "
        "episodes (the same classes, episodes, faults, root seed and encounter parameters)",
    )
    p.add_argument("sweeps", nargs="+", type=Path, metavar="SWEEP_DIR", help="sweep folders")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=merge_main)


def merge_main(args: argparse.Namespace) -> int:
    from evade3d.evaluation.merge import merge, read_sweep
    from evade3d.evaluation.sweep import write_outputs

    parts = [read_sweep(folder) for folder in args.sweeps]  # every folder valid first
    result = merge(parts, [str(folder) for folder in args.sweeps])
    command = _command_line()
    files = write_outputs(result, args.out, command=command, figures=not args.no_figures)
    sys.stdout.write(
        f"{len(result.rows)} episodes of {', '.join(result.spec.methods)} from "
        f"{len(parts)} sweeps\nresults in {files['markdown']}\n"
    )
    return 0
