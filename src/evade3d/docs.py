"""Reference pages generated from the code: ``docs/scenario-reference.md`` from the config
models (``config.py``) and ``docs/cli.md`` from the command's argparse parser.

    python -m evade3d.docs            # rewrite both pages in docs/
    python -m evade3d.docs --check    # exit 1 if either page is out of date

Keys, types, defaults and ranges come from the models (their JSON schema and field
defaults); units and one-line meanings from ``FIELD_DOCS`` below, which must name every
key (``undocumented_keys()`` lists those it misses; a test keeps it empty).
"""

from __future__ import annotations

import argparse
import functools
import sys
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from evade3d.config import ObstacleConfig, ScenarioConfig

DOCS_DIR = Path("docs")
HELP_WIDTH = 88

# "section.key" -> (unit, meaning). Sections as in the file: "" (top level), "vehicle",
# "goal", "sonar", "controller", "obstacles.box", "obstacles.cylinder", "obstacles.sphere".
FIELD_DOCS: dict[str, tuple[str, str]] = {
    ".name": ("", "scenario name; runs are written under OUT/NAME/seed-S/"),
    ".description": ("", "free text"),
    ".dt": ("s", "sample time: one sonar ping and one command per step"),
    ".max_time": ("s", "the run stops (timeout) after ceil(max_time / dt) steps"),
    ".seed": ("", "root seed of the sonar and process noise (`--seed` overrides it)"),
    "vehicle.position": ("m", "start position q_0, NED (x north, y east, z down)"),
    "vehicle.velocity": ("m/s", "start velocity v_0; the sonar points along it"),
    "vehicle.min_speed": ("m/s", "s_min, lowest commanded speed (Eq. 17)"),
    "vehicle.max_speed": ("m/s", "s_max, highest commanded speed (Eq. 17)"),
    "vehicle.max_accel": ("m/s²", "a_max, largest speed change per second (Eq. 5)"),
    "vehicle.max_turn_rate": ("rad/s", "α, largest combined yaw and pitch rate (Eq. 6)"),
    "vehicle.safety_radius": ("m", "r, the clearance Lemma 1 keeps from every point"),
    "vehicle.collision_radius": ("m", "r_c: a true clearance below it is a collision"),
    "vehicle.process_noise": ("m", "n_p, side of the uniform position noise cube (Eq. 28)"),
    "goal.position": ("m", "goal g, NED"),
    "goal.tolerance": ("m", "the goal is reached when a step's segment passes this close"),
    "goal.designated_depth": ("m", "preferred depth z for vertical escapes (Sec. 5.3)"),
    "sonar.range": ("m", "maximum range of a beam"),
    "sonar.horizontal_fov_deg": ("deg", "horizontal field of view"),
    "sonar.vertical_fov_deg": ("deg", "vertical field of view"),
    "sonar.horizontal_rays": ("", "beams across the horizontal field of view"),
    "sonar.vertical_rays": ("", "beams across the vertical field of view"),
    "sonar.noise_std": ("m", "standard deviation of the point noise per axis (Eq. 29)"),
    "sonar.detection_rate": ("", "probability that a beam returns its hit"),
    "sonar.ping_dropout_rate": (
        "",
        "fault: probability that a ping is missing (starts a dropout); the controller "
        "gets points=None",
    ),
    "sonar.ping_dropout_burst": ("s", "fault: a dropout lasts this long; 0 = single pings"),
    "sonar.outlier_rate": (
        "",
        "fault: fraction of beams that return a uniformly random range in (0, range]",
    ),
    "controller.method": ("", "decision rule: the paper's (Secs. 5-6), this project's, a baseline"),
    "controller.perception": (
        "",
        "obstacle motion estimate: the paper's whole-cloud ICP or tracks",
    ),
    "controller.implementation": (
        "",
        "Lemma 1 checker: the literal reference, the numpy octree (fast) or its compiled twin",
    ),
    "controller.horizon_steps": ("steps", "k_p, the prediction horizon of Lemma 1"),
    "controller.grid": ("", "N, candidate speeds and angles per search (Alg. 1-2)"),
    "controller.max_collision_count": ("", "maxColNum, the cap on col() (Alg. 4)"),
    "controller.icp_min_points": ("points", "Th_ICP, fewest points for a motion estimate"),
    "controller.icp_lag_steps": ("steps", "k_d, lag between the two registered pings"),
    "controller.icp_max_iterations": ("", "ICP iterations at most"),
    "controller.icp_tolerance": ("m", "ICP stops when the transform changes less"),
    "controller.max_obstacle_speed": ("m/s", "faster estimates are rejected (Eq. 10)"),
    "controller.min_depth": (
        "m",
        "the sea surface (z of the shallowest allowed position); the evade3d method never "
        "chooses a command that ends the step above it (the paper's method has no surface); "
        "omit for no floor",
    ),
    "controller.scan_unseen": (
        "",
        "evade3d method, nothing seen: the goal command is turned, to either side in turn, "
        "so that a beam looks along a blind sonar axis and a narrow view sees the edge of "
        "the cone of collision courses; false flies straight at the goal",
    ),
    "controller.track_registration": ("", "perception = tracked: how a track is registered"),
    "controller.track_memory_time": ("s", "T: points out of view are kept, unseen tracks live"),
    "controller.track_static_memory_time": (
        "s",
        "T of a track whose velocity is known (to 10 % of the prior), static or moving, "
        "while it stays so",
    ),
    "controller.track_accel_std": ("m/s²", "process noise of the constant-velocity filter"),
    "controller.track_widen_time": ("s", "each point's radius grows by min(2σ_v·this, r)"),
    "controller.track_outline": (
        "",
        "on a track's outline σ_v is also taken along the outline's outward direction "
        "(motion along a face, which its fits cannot observe)",
    ),
    "controller.track_outline_motion": (
        "",
        "with track_outline: a track's velocity along the directions its fits cannot "
        "observe is also measured by the motion of its outline's two edges there, where "
        "they agree and the motion is significant",
    ),
    "controller.track_merge_velocity": (
        "",
        "a track dropped as the duplicate of another (one cluster sees both again: two "
        "faces of one box) leaves its velocity estimate to the survivor, fused along the "
        "directions it observed where consistent; false: dropped with it",
    ),
    "controller.min_obstacle_extent": (
        "m",
        "the smallest extent of any obstacle (a stated assumption; 0: none): where such an "
        "obstacle shows a 2 × 2 block of beams (range × beam spacing ≤ extent / (2√2)), a "
        "cluster with no return that has two of its cluster around it is dropped as noise "
        "(tracked perception)",
    ),
}
for _shape in ("box", "cylinder", "sphere"):
    FIELD_DOCS[f"obstacles.{_shape}.shape"] = ("", "the shape")
    FIELD_DOCS[f"obstacles.{_shape}.center"] = ("m", "centre at t = 0, NED")
    FIELD_DOCS[f"obstacles.{_shape}.velocity"] = ("m/s", "constant velocity")
FIELD_DOCS["obstacles.box.size"] = ("m", "edge lengths along x, y, z")
FIELD_DOCS["obstacles.cylinder.radius"] = ("m", "radius of the vertical cylinder")
FIELD_DOCS["obstacles.cylinder.height"] = ("m", "height; `center` is the middle of the axis")
FIELD_DOCS["obstacles.sphere.radius"] = ("m", "radius")

CROSS_KEY_RULES = (
    "`vehicle.min_speed` <= `vehicle.max_speed`",
    "`vehicle.collision_radius` <= `vehicle.safety_radius`",
    "the start `vehicle.position` is at least `vehicle.collision_radius` from every "
    "obstacle's surface at t = 0, and `goal.position` is inside none",
)


# -- the scenario reference ---------------------------------------------------------


def _sections() -> list[tuple[str, str, type[BaseModel]]]:
    """(section key, heading, model) in file order."""
    out: list[tuple[str, str, type[BaseModel]]] = [("", "Top level", ScenarioConfig)]
    for name, field in ScenarioConfig.model_fields.items():
        if isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel):
            out.append((name, f"[{name}]", field.annotation))
    union = typing.get_args(ObstacleConfig)[0]
    for model in typing.get_args(union):
        shape = typing.get_args(model.model_fields["shape"].annotation)[0]
        out.append((f"obstacles.{shape}", f'[[obstacles]] shape = "{shape}"', model))
    return out


def _keys(model: type[BaseModel]) -> list[str]:
    return [
        name
        for name, field in model.model_fields.items()
        if not (isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel))
        and name != "obstacles"
    ]


def undocumented_keys() -> list[str]:
    """Keys of the config models that ``FIELD_DOCS`` does not describe."""
    return [
        f"{section}.{key}"
        for section, _, model in _sections()
        for key in _keys(model)
        if f"{section}.{key}" not in FIELD_DOCS
    ]


def _markdown(doc: str) -> str:
    """A docstring as one Markdown paragraph (reST ``code`` -> `code`)."""
    return " ".join(doc.split()).replace("``", "`")


def _num(x: float) -> str:
    return repr(x) if isinstance(x, float) else str(x)


def _bounds(prop: dict[str, Any]) -> list[str]:
    out = []
    for key, sign in (
        ("exclusiveMinimum", ">"),
        ("minimum", ">="),
        ("exclusiveMaximum", "<"),
        ("maximum", "<="),
    ):
        if key in prop:
            out.append(f"{sign} {_num(prop[key])}")
    return out


def _type_and_range(prop: dict[str, Any]) -> tuple[str, str]:
    if "anyOf" in prop:
        kinds = [p for p in prop["anyOf"] if p.get("type") != "null"]
        kind, rng = _type_and_range(kinds[0])
        return f"{kind} or unset", rng
    if "const" in prop:
        return "string", f'`"{prop["const"]}"`'
    if "enum" in prop:
        return "string", "one of " + ", ".join(f'`"{v}"`' for v in prop["enum"])
    kind = prop.get("type")
    if kind == "array" and "prefixItems" in prop:
        items = prop["prefixItems"]
        item_kind = {"number": "float", "integer": "integer"}[items[0]["type"]]
        bounds = {tuple(_bounds(i)) for i in items}
        rng = "finite" if item_kind == "float" else ""
        if bounds != {()}:
            rng = "each " + ", ".join(next(iter(bounds)))
        return f"[{', '.join([item_kind] * len(items))}]", rng
    if kind == "number":
        return "float", ", ".join(_bounds(prop)) or "finite"
    if kind == "integer":
        return "integer", ", ".join(_bounds(prop))
    if kind == "string":
        return "string", "non-empty" if prop.get("minLength") else ""
    return str(kind), ""


def _default(model: type[BaseModel], key: str) -> str:
    field = model.model_fields[key]
    if field.is_required():
        return "**required**"
    value = field.get_default(call_default_factory=True)
    if value is None:
        return "unset"
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, tuple | list):
        return "`[" + ", ".join(_num(v) for v in value) + "]`"
    return f"`{_num(value)}`"


def scenario_reference() -> str:
    """The text of docs/scenario-reference.md."""
    schema = ScenarioConfig.model_json_schema()
    defs = schema.get("$defs", {})
    lines = [
        "# Scenario file reference",
        "",
        "<!-- generated by `python -m evade3d.docs` from src/evade3d/config.py; do not edit -->",
        "",
        "A scenario is a TOML file; every section but `name` and `[[obstacles]]` is optional",
        "and defaults to the paper's values (Kim 2022, Section 7). Frame: NED (x north, y",
        "east, z down), SI units and radians, except keys ending in `_deg`. Numbers must be",
        "finite; a float key does not take an integer (`1.0`, not `1`), nor the reverse.",
        "Unknown keys, wrong types and values out of range are errors that name the file,",
        "the key and the value (`evade3d check FILE`). `evade3d defaults` prints every key",
        "with its default. Each run writes the effective configuration to `scenario.toml`.",
        "",
    ]
    for section, heading, model in _sections():
        props = (schema if model is ScenarioConfig else defs[model.__name__])["properties"]
        lines += [f"## {heading}", ""]
        if model.__doc__ and model is not ScenarioConfig:
            lines += [_markdown(model.__doc__), ""]
        lines += ["| key | type | unit | default | range | meaning |", "|---|---|---|---|---|---|"]
        for key in _keys(model):
            kind, rng = _type_and_range(props[key])
            unit, meaning = FIELD_DOCS.get(f"{section}.{key}", ("?", "(undocumented)"))
            lines.append(
                f"| `{key}` | {kind} | {unit} | {_default(model, key)} | {rng} | {meaning} |"
            )
        lines.append("")
    lines += ["## Rules across keys", ""]
    lines += [f"- {rule}" for rule in CROSS_KEY_RULES]
    return "\n".join(lines) + "\n"


# -- the CLI reference --------------------------------------------------------------


def _fixed_width(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = functools.partial(argparse.HelpFormatter, width=HELP_WIDTH)


def cli_reference() -> str:
    """The text of docs/cli.md: ``evade3d --help`` and each command's ``--help``."""
    from evade3d import cli

    parser = cli.build_parser()
    _fixed_width(parser)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    lines = [
        "# Command-line reference",
        "",
        "<!-- generated by `python -m evade3d.docs` from src/evade3d/cli.py; do not edit -->",
        "",
        _markdown(cli.__doc__ or ""),
        "",
        "```text",
        parser.format_help().rstrip(),
        "```",
        "",
    ]
    for name, p in sub.choices.items():
        _fixed_width(p)
        lines += [f"## evade3d {name}", "", "```text", p.format_help().rstrip(), "```", ""]
    return "\n".join(lines)


PAGES = {"scenario-reference.md": scenario_reference, "cli.md": cli_reference}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m evade3d.docs", description=__doc__)
    ap.add_argument("--check", action="store_true", help="only report stale pages (exit 1)")
    ap.add_argument("--dir", type=Path, default=DOCS_DIR, help="docs folder (default docs/)")
    args = ap.parse_args(argv)
    missing = undocumented_keys()
    if missing:
        sys.stderr.write(f"evade3d.docs: add to FIELD_DOCS: {', '.join(missing)}\n")
        return 1
    stale = []
    for name, make in PAGES.items():
        path = args.dir / name
        text = make()
        if args.check:
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                stale.append(str(path))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
    if stale:
        sys.stderr.write(f"out of date: {', '.join(stale)} (run python -m evade3d.docs)\n")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
