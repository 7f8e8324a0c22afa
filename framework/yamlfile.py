"""YAML files with locations: read safely, map every key path to its line, name fields.

What mission and study files share so that an error names the file, the line and the field.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from covplan.errors import MissionError


def parse_assignments(items) -> dict[str, Any]:
    """``KEY=VALUE`` strings (command-line option overrides) as a dict, each value read as a YAML
    scalar (``3`` an int, ``true`` a bool, ``a:b`` a string; empty: ``""``).

    :raises ValueError: naming the item without ``=``.
    """
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"expected KEY=VALUE, got '{item}'")
        key, raw = item.split("=", 1)
        try:
            out[key.strip()] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            out[key.strip()] = raw
    return out


def line_map(text: str) -> dict[tuple, int]:
    """Map every key path of a YAML document to its 1-based line."""
    lines: dict[tuple, int] = {}
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return lines

    def walk(node: yaml.Node, path: tuple) -> None:
        lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                child = path + (key.value,)
                lines[child] = key.start_mark.line + 1
                walk(value, child)
                lines[child] = key.start_mark.line + 1
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                walk(item, path + (i,))

    if root is not None:
        walk(root, ())
    return lines


def field_path(loc: tuple) -> str:
    """A location tuple as a dotted field path: ``('area', 'holes', 2)`` -> ``area.holes[2]``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def clean_loc(loc: tuple) -> tuple:
    """Drop pydantic's union/function tags from an error location."""
    return tuple(p for p in loc if not (isinstance(p, str) and ("[" in p or p.startswith("function-"))))


def read_yaml(path: Path) -> tuple[Any, dict[tuple, int]]:
    """Read a YAML file safely; returns (data, line map). Raises MissionError with the line."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionError(f"cannot read the file: {exc.strerror or exc}", file=path) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        raise MissionError(
            f"not valid YAML: {problem}", file=path, line=mark.line + 1 if mark else None
        ) from None
    return data, line_map(text)


def line_at(lines: dict[tuple, int], loc: tuple) -> int | None:
    """The 1-based line of the longest prefix of ``loc`` in a :func:`line_map`, or None."""
    for n in range(len(loc), -1, -1):
        if loc[:n] in lines:
            return lines[loc[:n]]
    return None


def located_error(exc: ValidationError, lines: dict[tuple, int], path: Path | None,
                  unknown_key_hint: Callable[[tuple], str] = lambda loc: "") -> MissionError:
    """A pydantic error on a YAML document as a :class:`MissionError` at the first problem's
    line and field; ``unknown_key_hint(loc)`` adds to an unknown key's message (a suggestion)."""
    err = exc.errors()[0]
    loc = clean_loc(tuple(err["loc"]))
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        msg = f"unknown key '{loc[-1]}'" + unknown_key_hint(loc)
    elif err["type"] == "missing":
        msg = "this required key is missing"
    more = f" ({len(exc.errors()) - 1} more problem(s) after this one)" if len(exc.errors()) > 1 else ""
    return MissionError(msg + more, file=path, line=line_at(lines, loc), field=field_path(loc) or None)
