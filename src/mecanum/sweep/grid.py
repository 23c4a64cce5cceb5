"""Sweep grids: ``--grid KEY=V1,V2,…`` options read as axes (a document's field path and its values),
and field paths set in a scenario or fleet document (the keys ``mecanum validate`` names)."""

from __future__ import annotations

import json
import re
import tomllib
from dataclasses import dataclass
from typing import Any

from mecanum.scenario.problems import ScenarioError

__all__ = ["GridAxis", "value_label", "split_values", "parse_value", "parse_grid", "set_field"]

#: Other spellings of a key.
_ALIASES = {"estimator.kind": "estimator"}
#: Setting one of these keys removes the other (a scenario gives one or the other).
_EXCLUSIVE = {"rate": "rates", "rates": "rate"}
_KEY = re.compile(r"^[A-Za-z_]\w*(\[\d+\])*(\.[A-Za-z_]\w*(\[\d+\])*)*$")
_BARE = re.compile(r"^[A-Za-z0-9_+\-.]+$")
_PART = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]")


def value_label(value: Any) -> str:
    """A grid value as short text: numbers as Python prints them, strings bare, lists as TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(value_label(v) for v in value) + "]"
    return json.dumps(value, default=str)


@dataclass(frozen=True, slots=True)
class GridAxis:
    """One axis of the grid: a scenario field path and the values it takes (their units are the
    field's own: m/s for ``robot.v_max``, 1/s for ``random_obstacles.rate``, rad/s for poles …)."""

    key: str
    values: tuple[Any, ...]

    @property
    def labels(self) -> tuple[str, ...]:
        """The values as text (see :func:`value_label`)."""
        return tuple(value_label(v) for v in self.values)

    @property
    def numeric(self) -> bool:
        """Whether every value is a number (int or float, not bool)."""
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.values)


def split_values(text: str) -> list[str]:
    """``V1,V2,…`` split at the commas outside brackets and quotes."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote and text[i - 1] != "\\":
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def parse_value(text: str) -> Any:
    """One grid value: a TOML value (``1.5``, ``"x"``, ``[-2, -2, -20]``, ``true``), or a bare word
    (``catch-up``) taken as a string. Raises ``ValueError`` for anything else."""
    s = text.strip()
    if not s:
        raise ValueError("empty value")
    try:
        return tomllib.loads(f"v = {s}")["v"]
    except tomllib.TOMLDecodeError:
        if _BARE.match(s):
            return s
        raise ValueError(f"not a TOML value: {s!r}") from None


def parse_grid(option: str) -> GridAxis:
    """A ``--grid KEY=V1,V2,…`` option as a :class:`GridAxis`; :class:`ScenarioError` naming the key
    (one problem per line) when it cannot be read."""
    key, sep, rest = option.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError([f"--grid {option!r}: expected KEY=V1,V2,... (e.g. robot.v_max=1.2,1.8)"])
    key = _ALIASES.get(key, key)
    if not _KEY.match(key):
        raise ScenarioError([f"{key}: --grid key must be a field path like robot.v_max or missions[1].duration"])
    problems, values = [], []
    for i, part in enumerate(split_values(rest)):
        try:
            values.append(parse_value(part))
        except ValueError as exc:
            problems.append(f"{key}: --grid value {i + 1}: {exc}")
    labels = [value_label(v) for v in values]
    same = [repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else lb  # 1 and 1.0 are one value
            for v, lb in zip(values, labels)]
    for k in sorted({k for k in same if same.count(k) > 1}):
        given = [lb for lb, x in zip(labels, same) if x == k]
        problems.append(f"{key}: --grid value {given[0]} given more than once"
                        + (f" (as {', '.join(given)})" if len(set(given)) > 1 else ""))
    if problems:
        raise ScenarioError(problems)
    return GridAxis(key, tuple(values))



def _parts(key: str) -> list[str | int]:
    return [name if name else int(index) for name, index in _PART.findall(key)]


def set_field(doc: dict[str, Any], key: str, value: Any) -> None:
    """Set the field path ``key`` of ``doc`` to ``value`` (creating missing tables)."""
    parts = _parts(key)
    node: Any = doc
    for depth, part in enumerate(parts[:-1]):
        where = key if depth == 0 else "".join(
            (f"[{p}]" if isinstance(p, int) else ("." if i else "") + p) for i, p in enumerate(parts[: depth + 1])
        )
        nxt = parts[depth + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                size = len(node) if isinstance(node, list) else 0
                raise ScenarioError([f"{key}: there is no item [{part}] ({size} given)"])
            node = node[part]
            continue
        if not isinstance(node, dict):
            raise ScenarioError([f"{key}: {where} is not a table"])
        if part not in node:
            node[part] = [] if isinstance(nxt, int) else {}
        node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ScenarioError([f"{key}: there is no item [{last}]"])
        node[last] = value
        return
    if not isinstance(node, dict):
        raise ScenarioError([f"{key}: the field above it is not a table"])
    node[last] = value
    for mine, other in (("_deg", "_rad"), ("_rad", "_deg")):
        if last.endswith(mine):
            node.pop(last[: -len(mine)] + other, None)
    if last in _EXCLUSIVE:
        node.pop(_EXCLUSIVE[last], None)
