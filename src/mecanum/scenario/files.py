"""Scenario files: read (built-in names or TOML paths, bounded in size and nesting), load and dump.

:func:`load_scenario` reads a built-in (``mecanum/scenarios/*.toml``) or a file and parses it with
:func:`mecanum.scenario.schema.parse_scenario`; :func:`dump_scenario` writes a scenario back as TOML
that loads to the same scenario.
"""

from __future__ import annotations

import json
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from mecanum.model.kinematics import PLANNING_HEADROOM
from mecanum.model.missions import GOAL_TOLERANCE
from mecanum.model.sensors import Blockage
from mecanum.scenario.problems import ScenarioError
from mecanum.scenario.schema import MAX_DEPTH, is_fleet_document, parse_scenario
from mecanum.scenario.spec import Budget, Scenario

__all__ = [
    "MAX_FILE_BYTES",
    "builtin_scenarios",
    "read_document",
    "load_scenario",
    "dump_scenario",
    "toml_table",
]


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def toml_table(header: str, items: dict[str, object]) -> list[str]:
    lines = [header] if header else []
    lines += [f"{k} = {_toml_value(v)}" for k, v in items.items() if v is not None]
    return lines + [""]


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as a TOML document in canonical form (explicit start and goal for every mission,
    angles in radians); :func:`parse_scenario` of it gives back an equal :class:`Scenario`."""
    sc = scenario
    gm = sc.global_mission
    if gm.start_time != 0.0:
        raise ValueError("start_time: scenario files start at t = 0")
    out = toml_table(
        "",
        {
            "name": sc.name,
            "description": sc.description,
            "seed": sc.seed,
            "horizon": sc.horizon,
            "policy": sc.policy,
            "on_time": None if sc.on_time_basis == "reference" else sc.on_time_basis,
            "goal_tolerance": None if sc.goal_tolerance == GOAL_TOLERANCE else sc.goal_tolerance,
            "profile": "jerk-limited" if sc.limits.jerk_limited else "trapezoid",
            "estimator": sc.estimator.kind,
            "initial_heading_rad": gm.initial_heading,
        },
    )
    out += toml_table(
        "[robot]",
        {
            "wheel_radius": sc.geometry.wheel_radius,
            "lx": sc.geometry.lx,
            "ly": sc.geometry.ly,
            "max_wheel_speed": sc.geometry.max_wheel_speed,
            "planning_headroom": None if sc.geometry.planning_headroom == PLANNING_HEADROOM else sc.geometry.planning_headroom,
            "a_max": sc.limits.a_max,
            "d_max": sc.limits.d_max,
            "v_max": sc.limits.v_max,
            "j_max": sc.limits.j_max,
        },
    )
    out += toml_table(
        "[controller]",
        {
            "sample_time": sc.controller.sample_time,
            "poles": list(sc.controller.poles),
            "discretization": sc.controller.discretization,
        },
    )
    out += toml_table("[noise]", {"covariance": [list(r) for r in sc.sensor.covariance]})
    est = sc.estimator
    out += toml_table(
        "[kalman]",
        {
            "wheel_speed_std": est.wheel_speed_std,
            "slip_std": est.slip_std,
            "slip_walk": est.slip_walk,
            "initial_position_std": est.initial_position_std,
            "initial_heading_std": est.initial_heading_std,
        },
    )
    out += toml_table(
        "[actuation]", {"wheel_speed_noise": sc.actuation.wheel_speed_noise, "slip": sc.actuation.slip}
    )
    out += toml_table(
        "[sonar]",
        {
            "range": sc.sonar.range,
            "field_of_view_rad": sc.sonar.field_of_view,
            "safety_distance": sc.sonar.safety_distance,
        },
    )
    for m in gm.missions:
        out += toml_table(
            "[[missions]]",
            {
                "name": m.name,
                "start": list(m.start),
                "goal": list(m.goal),
                "duration": m.duration,
                "final_heading_rad": m.final_heading,
            },
        )
    for o in sc.obstacles:
        if isinstance(o, Blockage):
            items: dict[str, object] = {"kind": "blockage", "name": o.name, "start": o.start, "duration": o.duration}
        else:
            items = {
                "kind": "circle",
                "name": o.name,
                "center": list(o.center),
                "radius": o.radius,
                "appear": o.appear,
                "disappear": o.disappear,
            }
        out += toml_table("[[obstacles]]", items)
    ro = sc.random_obstacles
    if ro is not None:
        out += toml_table(
            "[random_obstacles]",
            {
                "rates": list(ro.rates),
                "distribution": ro.distribution,
                "mean": ro.mean,
                "low": ro.low,
                "high": ro.high,
                "sigma": ro.sigma,
            },
        )
    if sc.budget != Budget():
        b = sc.budget
        out += toml_table(
            "[budget]", {"max_samples": b.max_samples, "max_obstacles": b.max_obstacles, "max_frames": b.max_frames,
                         "max_fleet_samples": b.max_fleet_samples}
        )
    return "\n".join(out)


#: A bare dotted key (or table header) of more than MAX_DEPTH parts at the start of a line.
_DOTTED = re.compile(r"^[ \t]*\[*[ \t]*(?:[A-Za-z0-9_-]+[ \t]*\.[ \t]*){%d,}" % MAX_DEPTH, re.MULTILINE)


def builtin_scenarios(kind: Literal["single", "fleet", "all"] = "single") -> dict[str, str]:
    """Built-in scenario names mapped to their descriptions: the single-robot ones (default), the
    fleet ones (``kind="fleet"``, files with ``[[robots]]``) or both (``kind="all"``)."""
    out = {}
    for entry in sorted(resources.files("mecanum").joinpath("scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            doc = tomllib.loads(entry.read_text(encoding="utf-8"))
            fleet = is_fleet_document(doc)
            if kind == "all" or (kind == "fleet") == fleet:
                out[entry.name[: -len(".toml")]] = str(doc.get("description", ""))
    return out


def load_scenario(source: str | Path = "paper") -> Scenario:
    """Load a scenario from a TOML file path or a built-in name (see :func:`builtin_scenarios`).

    Raises :class:`ScenarioError` on a missing file, a file over :data:`MAX_FILE_BYTES`, unreadable or
    malformed TOML, or invalid content. A UTF-8 byte order mark at the start is ignored. A fleet
    file (``[[robots]]``) is refused: load it with :func:`mecanum.fleet.schema.load_fleet`.
    """
    document, label = read_document(source)
    return parse_scenario(document, label)


def is_fleet_source(source: str | Path) -> bool:
    """Whether ``source`` (a path or a built-in name) is a fleet scenario (``[[robots]]`` or
    ``[fleet]``); False when it cannot be read (the single-robot loader then says why)."""
    try:
        document, _ = read_document(source, "all")
    except ScenarioError:
        return False
    return is_fleet_document(document)


def not_found(source: str, kind: Literal["single", "fleet", "all"] = "single") -> str:
    """The message for a name that is neither a file nor a built-in: the closest built-in names
    (did you mean …?), then every built-in, fleets marked (``kind``: kept for callers; a name of the
    other kind is still worth naming)."""
    import difflib

    every = builtin_scenarios("all")
    fleets = set(builtin_scenarios("fleet"))
    close = difflib.get_close_matches(Path(source).stem, list(every), n=3, cutoff=0.6)
    guess = f"; did you mean {' or '.join(repr(c) + (' (a fleet)' if c in fleets else '') for c in close)}?" if close else ""
    names = ", ".join(n + (" (fleet)" if n in fleets else "") for n in every)
    return f"no such file, and not a built-in scenario{guess} (built-ins: {names})"


def read_document(source: str | Path, kind: Literal["single", "fleet", "all"] = "single") -> tuple[dict[str, Any], str]:
    """The parsed TOML document of a file path or a built-in name, and its label for messages.

    The file rules of :func:`load_scenario` (size, UTF-8, byte order mark, regular files, nesting);
    ``kind`` selects the built-ins a "no such file" message lists. Raises :class:`ScenarioError`.
    """
    path = Path(source)
    label = str(source)
    if path.is_file():
        try:
            size = path.stat().st_size
            if size > MAX_FILE_BYTES:
                raise ScenarioError(
                    [f"(file): {size / 2**20:.1f} MiB, larger than a scenario file may be ({MAX_FILE_BYTES // 2**20} MiB)"],
                    label,
                )
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ScenarioError([f"not UTF-8 text ({exc.reason} at byte {exc.start})"], label) from None
        except OSError as exc:
            raise ScenarioError([f"cannot read the file: {exc.strerror}"], label) from None
    else:
        resource = resources.files("mecanum").joinpath("scenarios").joinpath(f"{source}.toml")
        if isinstance(source, str) and "/" not in source and resource.is_file():
            text = resource.read_text(encoding="utf-8")
        elif path.exists():  # a folder, a device, a pipe
            raise ScenarioError(["not a regular file (a scenario is a TOML file or a built-in name)"], label)
        else:
            raise ScenarioError([not_found(str(source), kind)], label)
    if text.startswith("\ufeff"):  # a UTF-8 byte order mark, as some editors write
        text = text[1:]
    deep = _DOTTED.search(text)
    if deep is not None:  # tomllib takes time quadratic in the parts of a dotted key
        line = text.count("\n", 0, deep.start()) + 1
        raise ScenarioError(
            [f"(document): a dotted key at line {line} has more than {MAX_DEPTH} parts; a scenario needs at most 4"],
            label,
        )
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"malformed TOML: {exc}"], label) from None
    except RecursionError:
        raise ScenarioError(
            ["(document): nested too deeply (arrays or inline tables); a scenario needs at most 4 levels"], label
        ) from None
    return document, label


#: Largest scenario file (bytes) :func:`load_scenario` reads (10,000 obstacles take about 1.5 MB).
MAX_FILE_BYTES = 4 * 2**20
