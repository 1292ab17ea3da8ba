"""Scenario files: load TOML into validated config, report every failure in one line, dump back.

A scenario is a TOML document whose keys are the fields of
:class:`evade3d.config.ScenarioConfig`. Loading runs four steps, each of which
raises :class:`evade3d.errors.ScenarioError` (a ``ValueError``) naming the file,
the dotted key path (``obstacles[1].radius``) and the offending value:

1. read: the file exists, is a regular file, is at most :data:`MAX_FILE_BYTES`
   (checked before reading) and is UTF-8;
2. parse: TOML syntax (tomllib's line and column are quoted);
3. validate: the pydantic models (unknown keys, types, NaN/inf, ranges, vector
   lengths, obstacle shapes); the first error is reported, with a count of the rest;
4. check geometry: the start and the goal are clear of every obstacle at t = 0
   (:func:`check_scenario_geometry`).

:func:`dump_scenario` writes the full effective configuration, defaults included,
so that ``parse_scenario(dump_scenario(cfg)) == cfg`` exactly.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import reprlib
import stat
import tomllib
import typing
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import tomli_w
from pydantic import BaseModel, ValidationError

from evade3d.config import (
    ControllerConfig,
    ScenarioConfig,
)
from evade3d.errors import ScenarioError
from evade3d.world import ObstacleConfig, obstacle_from_config

__all__ = [
    "MAX_FILE_BYTES",
    "check_scenario_geometry",
    "controller_config",
    "dump_scenario",
    "load_scenario",
    "parse_scenario",
    "scenario_from_dict",
    "write_scenario",
]

MAX_FILE_BYTES = 1 << 20
"""Largest scenario file accepted, in bytes (1 MiB); checked before the file is read."""

_VALUE_CHARS = 60  # a value in a message is its repr cut to about this many characters
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_TOML_POSITION = re.compile(r"\(at line (\d+), column (\d+)\)")
_TABLE_HEADER = re.compile(r"\s*(\[\[?)\s*([^\]#]+?)\s*\]\]?\s*(?:#.*)?$")
_KEY_VALUE = re.compile(r"\s*([A-Za-z0-9_.\-\"' ]+?)\s*=")

Loc = tuple[str | int, ...]


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------


def load_scenario(path: str | os.PathLike[str]) -> ScenarioConfig:
    """Read, parse, validate and geometry-check a TOML scenario file.

    Parameters
    ----------
    path : str or os.PathLike
        The scenario file.

    Returns
    -------
    ScenarioConfig
        The validated configuration, defaults filled in.

    Raises
    ------
    ScenarioError
        On any failure; the message is one line naming the file, the key path and the value.
    """
    name = os.fspath(path)
    text = _read_text(name)
    return parse_scenario(text, name)


def parse_scenario(text: str, path: str = "<string>") -> ScenarioConfig:
    """Parse, validate and geometry-check a scenario given as TOML text.

    ``path`` is only used to name the source in error messages.
    """
    if not isinstance(text, str):
        raise _error(path, "", f"expected TOML text (str), got {_describe_value(text)}")
    text = text.removeprefix("\ufeff")
    if not text.strip():
        raise _error(path, "", "file is empty; the keys 'name' and 'obstacles' are required")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _syntax_error(text, path, exc) from None
    except RecursionError:
        raise _error(path, "", "TOML syntax error: arrays or tables nested too deeply") from None
    return scenario_from_dict(data, path)


def scenario_from_dict(data: Mapping[str, Any], path: str = "<dict>") -> ScenarioConfig:
    """Validate and geometry-check a scenario given as a (TOML-shaped) mapping."""
    if not isinstance(data, Mapping):
        raise _error(path, "", f"expected a table of keys, got {_describe_value(data)}")
    if not data:
        raise _error(path, "", "document has no keys; the keys 'name' and 'obstacles' are required")
    try:
        cfg = ScenarioConfig.model_validate(dict(data))
    except ValidationError as exc:
        raise _validation_error(exc, path) from None
    check_scenario_geometry(cfg, path)
    return cfg


def check_scenario_geometry(cfg: ScenarioConfig, path: str = "<config>") -> None:
    """Check that the start and the goal are clear of every obstacle at t = 0.

    The vehicle start must be at a true distance of at least
    ``vehicle.collision_radius`` from every obstacle surface; the goal position
    must not be inside any obstacle (on the surface is allowed).

    Raises
    ------
    ScenarioError
        Naming ``vehicle.position`` or ``goal.position`` and the first obstacle
        (``obstacles[i]``) that violates the rule, with a count of further violations.
    """
    problems: list[tuple[str, str]] = []
    start = cfg.vehicle.position
    clearance = cfg.vehicle.collision_radius
    for i, obstacle in enumerate(cfg.obstacles):
        d = _signed_distance(obstacle, start)
        if d < clearance:
            where = "inside" if d < 0.0 else "too close to"
            problems.append(
                (
                    "vehicle.position",
                    f"start {_describe_vector(start)} is {where} obstacles[{i}] "
                    f"({obstacle.shape}): distance to its surface {d:.6g} m "
                    f"< vehicle.collision_radius {clearance:.6g} m",
                )
            )
    goal = cfg.goal.position
    for i, obstacle in enumerate(cfg.obstacles):
        d = _signed_distance(obstacle, goal)
        if d < 0.0:
            problems.append(
                (
                    "goal.position",
                    f"goal {_describe_vector(goal)} is inside obstacles[{i}] "
                    f"({obstacle.shape}): {-d:.6g} m below its surface",
                )
            )
    if problems:
        key, message = problems[0]
        raise _error(path, key, message + _more(len(problems) - 1))


def dump_scenario(cfg: ScenarioConfig) -> str:
    """The full effective configuration as TOML: every default written, ``None`` keys omitted.

    Floats are written with ``repr`` so ``parse_scenario(dump_scenario(cfg)) == cfg``
    holds bit for bit.
    """
    text = tomli_w.dumps(_to_toml(cfg.model_dump(mode="python")))
    return _NUMBER_ARRAY.sub(lambda m: "[" + " ".join(m.group(1).split()).rstrip(",") + "]", text)


# tomli_w writes one array item per line; vectors of numbers read better on one line.
_NUMBER_ARRAY = re.compile(r"\[\n((?:[ ]+[-+0-9.eEinfa]+,\n)+)\]")


def write_scenario(cfg: ScenarioConfig, path: str | os.PathLike[str]) -> None:
    """Write :func:`dump_scenario` of ``cfg`` to ``path`` as UTF-8."""
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(dump_scenario(cfg))


# ---------------------------------------------------------------------------
# Step 1: read
# ---------------------------------------------------------------------------


def _read_text(name: str) -> str:
    try:
        info = os.stat(name)
    except FileNotFoundError:
        raise _error(name, "", "no such file") from None
    except OSError as exc:
        raise _error(name, "", f"cannot access file: {_os_reason(exc)}") from None
    if stat.S_ISDIR(info.st_mode):
        raise _error(name, "", "is a directory, not a scenario file")
    if not stat.S_ISREG(info.st_mode):
        raise _error(name, "", "is not a regular file")
    if info.st_size > MAX_FILE_BYTES:
        raise _error(name, "", _too_large(info.st_size))
    try:
        with open(name, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)  # the file may have grown since stat
    except OSError as exc:
        raise _error(name, "", f"cannot read file: {_os_reason(exc)}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise _error(name, "", _too_large(None))
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        bad = raw[exc.start : exc.start + 1]
        raise _error(
            name,
            "",
            f"not valid UTF-8: byte {bad!r} at byte offset {exc.start} (line {line})",
        ) from None


def _too_large(size: int | None) -> str:
    got = f"{size} bytes" if size is not None else "more than that"
    return f"file too large: {got}, the limit is {MAX_FILE_BYTES} bytes"


def _os_reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


# ---------------------------------------------------------------------------
# Step 2: parse
# ---------------------------------------------------------------------------


def _syntax_error(text: str, path: str, exc: tomllib.TOMLDecodeError) -> ScenarioError:
    reason = str(exc)
    match = _TOML_POSITION.search(reason)
    if match is None:
        return _error(path, "", f"TOML syntax error: {reason}")
    lineno = int(match.group(1))
    lines = text.split("\n")  # TOML counts lines by LF only
    source = lines[lineno - 1] if lineno <= len(lines) else ""
    key = _key_near_line(lines, lineno)
    return _error(path, key, f"TOML syntax error: {reason}: {_show(source.strip())}")


def _key_near_line(lines: Sequence[str], lineno: int) -> str:
    """Best-effort key path of line ``lineno`` (1-based), from the table headers above it.

    Only a hint for the message: multi-line strings can fool it.
    """
    table = ""
    counts: dict[str, int] = {}
    for line in lines[: lineno - 1]:
        header = _TABLE_HEADER.match(line)
        if header:
            table = header.group(2)
            if header.group(1) == "[[":
                counts[table] = counts.get(table, -1) + 1
                table = f"{table}[{counts[table]}]"
    if lineno > len(lines):
        return table
    here = lines[lineno - 1]
    header = _TABLE_HEADER.match(here)
    if header:
        return header.group(2)
    assignment = _KEY_VALUE.match(here)
    if assignment is None:
        return table
    key = assignment.group(1).strip()
    return f"{table}.{key}" if table else key


# ---------------------------------------------------------------------------
# Step 3: validate (translate pydantic errors)
# ---------------------------------------------------------------------------


def controller_config(keys: Mapping[str, Any], source: str) -> ControllerConfig:
    """A ``[controller]`` table given as ``keys`` (TOML-shaped values), validated as in a
    scenario file: a bad key or value is a :class:`ScenarioError` naming ``source`` and
    ``controller.KEY``, with the scenario's hints (did you mean, the bound)."""
    try:
        return ControllerConfig.model_validate(dict(keys))
    except ValidationError as exc:
        raise _validation_error(exc, source, ("controller",)) from None


def _validation_error(exc: ValidationError, path: str, within: Loc = ()) -> ScenarioError:
    errors = [{**e, "loc": (*within, *e["loc"])} for e in exc.errors(include_url=False)]
    # A missing key is often the other half of a misspelt one: report the misspelling,
    # which carries the "did you mean" hint. min() keeps the first of equals: pydantic's order.
    first = min(errors, key=lambda e: e["type"] == "missing" and not _is_index(e["loc"]))
    key, message = _translate(first)
    return _error(path, key, message + _more(len(errors) - 1))


_BOUNDS = {
    "greater_than": ("gt", ">"),
    "greater_than_equal": ("ge", ">="),
    "less_than": ("lt", "<"),
    "less_than_equal": ("le", "<="),
}


def _translate(err: Mapping[str, Any]) -> tuple[str, str]:
    """Key path and message for one pydantic error."""
    kind: str = err["type"]
    loc: Loc = tuple(err["loc"])
    inp = err.get("input")
    ctx: Mapping[str, Any] = err.get("ctx") or {}
    walk = _walk_schema(loc)
    key = walk.key
    value = _describe_value(inp)
    shown = _show(inp)

    if kind == "finite_number" or (
        kind in _BOUNDS and isinstance(inp, float) and not math.isfinite(inp)
    ):
        return key, f"must be a finite number, got {shown}"
    if kind in _BOUNDS:
        name, op = _BOUNDS[kind]
        return key, f"must be {op} {ctx.get(name)}, got {shown}"
    if kind == "extra_forbidden":
        message = f"unknown key '{key}'"
        allowed = walk.parent_fields
        leaf = loc[-1]
        if allowed and isinstance(leaf, str):
            close = difflib.get_close_matches(leaf, allowed, n=1)
            if close:
                message += f" (did you mean {close[0]!r}?)"
            else:
                message += f" (allowed keys: {', '.join(allowed)})"
        return key, f"{message}, value {shown}"
    if kind == "missing":
        if _is_index(loc) and isinstance(inp, list | tuple):
            parent = _walk_schema(loc[:-1])
            return parent.key, _wrong_length(parent.vector_length, len(inp), shown)
        return key, f"missing required key '{key}'"
    if kind in ("too_long", "too_short"):
        expected = walk.vector_length or ctx.get("max_length") or ctx.get("min_length")
        actual = ctx.get("actual_length", len(inp) if isinstance(inp, list | tuple) else None)
        return key, _wrong_length(expected, actual, shown)
    if kind == "float_type":
        return key, f"expected a number, got {value}"
    if kind == "int_type":
        return key, f"expected an integer, got {value}"
    if kind == "string_type":
        return key, f"expected a string, got {value}"
    if kind == "string_too_short":
        return key, f"must not be empty, got {shown}"
    if kind == "literal_error":
        return key, f"must be {ctx.get('expected')}, got {shown}"
    if kind == "tuple_type":
        n = walk.vector_length
        what = f"an array of {n} numbers" if n else "an array"
        return key, f"expected {what}, got {value}"
    if kind == "list_type":
        return key, f"expected an array, got {value}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return key, f"expected a table, got {value}"
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        disc = str(ctx.get("discriminator", "shape")).strip("'")
        tags = ", ".join(repr(t) for t in walk.tags)
        key = _join_key((*walk.display, disc))
        if kind == "union_tag_not_found" or not isinstance(inp, Mapping):
            return key, f"missing required key '{key}' (one of {tags}), got {value}"
        return key, f"unknown {disc} {_show(inp.get(disc))} (allowed {disc}s: {tags})"
    if kind == "value_error":
        error = ctx.get("error")
        reason = str(error) if error is not None else str(err.get("msg", ""))
        return key, reason.removeprefix("Value error, ")
    if kind == "invalid_key":
        return key, f"keys must be strings, got {value}"
    return key, f"{err.get('msg', kind)}, got {value}"


def _is_index(loc: Loc) -> bool:
    return bool(loc) and isinstance(loc[-1], int)


def _wrong_length(expected: int | None, actual: int | None, value: str) -> str:
    want = f"{expected} values" if expected else "a different number of values"
    return f"expected {want}, got {actual}: {value}"


class _Walk(typing.NamedTuple):
    display: tuple[str | int, ...]  # loc without the discriminator tags pydantic inserts
    parent_fields: list[str]  # allowed keys of the table holding the last key
    vector_length: int | None  # length of the fixed tuple at loc, if it is one
    tags: list[str]  # discriminator tags allowed at loc, if it is a union

    @property
    def key(self) -> str:
        return _join_key(self.display)


def _walk_schema(loc: Loc) -> _Walk:
    """Follow ``loc`` through the config models, dropping union tags from the key path."""
    candidates: list[type[BaseModel]] = [ScenarioConfig]
    annotation: Any = None
    display: list[str | int] = []
    parent_fields: list[str] = []
    for seg in loc:
        if isinstance(seg, int):
            display.append(seg)
            continue
        if len(candidates) > 1:
            chosen = [c for c in candidates if _tag_of(c) == seg]
            if chosen:  # pydantic's tag segment, not a key of the file
                candidates = chosen
                continue
        display.append(seg)
        model = candidates[0] if len(candidates) == 1 else None
        parent_fields = list(model.model_fields) if model is not None else []
        field = model.model_fields.get(seg) if model is not None else None
        annotation = field.annotation if field is not None else None
        candidates = _models_in(annotation) if annotation is not None else []
    return _Walk(
        display=tuple(display),
        parent_fields=parent_fields,
        vector_length=_tuple_length(annotation),
        tags=[t for t in map(_tag_of, candidates) if t is not None] if len(candidates) > 1 else [],
    )


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """Every config model an annotation can hold (through list, union, Annotated, Optional)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    found: list[type[BaseModel]] = []
    for arg in typing.get_args(annotation):
        for model in _models_in(arg):
            if model not in found:
                found.append(model)
    return found


def _tag_of(model: type[BaseModel]) -> str | None:
    field = model.model_fields.get("shape")
    if field is None:
        return None
    args = typing.get_args(field.annotation)
    return args[0] if len(args) == 1 and isinstance(args[0], str) else None


def _tuple_length(annotation: Any) -> int | None:
    if annotation is None:
        return None
    for candidate in (annotation, *typing.get_args(annotation)):
        if typing.get_origin(candidate) is tuple:
            args = typing.get_args(candidate)
            if args and args[-1] is not Ellipsis:
                return len(args)
    return None


def _signed_distance(obstacle: ObstacleConfig, p: Sequence[float]) -> float:
    """Signed distance from ``p`` to the obstacle surface at t = 0: negative inside, m."""
    shape = obstacle_from_config(obstacle)
    return float(shape.signed_distance(np.array([p], dtype=float), 0.0)[0])


# ---------------------------------------------------------------------------
# Dumping and message helpers
# ---------------------------------------------------------------------------


def _to_toml(value: Any) -> Any:
    """Drop ``None`` entries (TOML has no null) and turn tuples into lists."""
    if isinstance(value, Mapping):
        return {k: _to_toml(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_to_toml(v) for v in value]
    return value


def _error(path: str, key: str, message: str) -> ScenarioError:
    return ScenarioError(_one_line(path), _one_line(key), _one_line(message))


def _more(n: int) -> str:
    return f" (and {n} more)" if n > 0 else ""


def _one_line(text: str) -> str:
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _join_key(loc: Sequence[str | int]) -> str:
    out = ""
    for seg in loc:
        if isinstance(seg, int):
            out += f"[{seg}]"
        else:
            part = seg if _BARE_KEY.fullmatch(seg) else repr(seg)
            out += f".{part}" if out else part
    return out


_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxstring = _VALUE_CHARS
_REPR.maxother = _VALUE_CHARS
_REPR.maxlist = _REPR.maxtuple = 6
_REPR.maxdict = 4

_TOML_TYPES = {bool: "boolean", int: "integer", float: "float", str: "string"}


def _show(value: Any) -> str:
    """``repr`` of a value, cut to about 60 characters."""
    text = _REPR.repr(value)
    return text if len(text) <= _VALUE_CHARS else text[: _VALUE_CHARS - 3] + "..."


def _describe_value(value: Any) -> str:
    """``<toml type> <repr>``, e.g. ``string 'abc'``."""
    text = _show(value)
    if isinstance(value, Mapping):
        kind = "table"
    elif isinstance(value, list | tuple):
        kind = "array"
    else:
        kind = _TOML_TYPES.get(type(value), type(value).__name__)
    return f"{kind} {text}"


def _describe_vector(v: Sequence[float]) -> str:
    return "[" + ", ".join(repr(x) for x in v) + "]"
