"""``evade3d view RUN_DIR [--out FILE]``: write the interactive replay page of a run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_OK, EXIT_BAD_INPUT = 0, 2


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "view",
        help="write an interactive replay page (offline HTML) of a run directory",
        description="Write one self-contained HTML page (plotly.js inline, works offline) "
        "with a time slider over the run's steps: obstacles at that time, the points "
        "sensed, the path so far and the chosen velocity. Open it at a step with "
        "view.html#frame=K. Needs the viz extra: pip install 'evade3d[viz]'.",
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder of evade3d run")
    p.add_argument(
        "--out", type=Path, default=None, help="page to write (default RUN_DIR/view.html)"
    )
    p.set_defaults(func=_view)


def _view(args: argparse.Namespace) -> int:
    try:
        from evade3d.viewer.page import write_view
    except ImportError as exc:
        print(  # noqa: T201 (a command: its output is the point)
            f"evade3d: error: evade3d view needs plotly ({exc.name} is missing): "
            "pip install 'evade3d[viz]'",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    path = write_view(args.run_dir, args.out)
    print(f"wrote {path}")  # noqa: T201
    return EXIT_OK
