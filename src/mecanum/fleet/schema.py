"""Fleet files: the ``[[robots]]`` TOML format — checked, merged into one single-robot document per
robot (checked by :func:`mecanum.scenario.schema.parse_scenario`, pydantic), built into a
:class:`~mecanum.fleet.scenario.FleetScenario` — and back (:func:`dump_fleet`).

The ``[fleet]`` table and its ``[[fleet.zones]]`` are pydantic models built on the single-robot
schema's types (:class:`FleetTableDoc`, :class:`ZoneDoc`), their errors said by the same
:func:`~mecanum.scenario.schema.pydantic_problems`; the rest is the fleet's own: robots' names,
overrides merged table by table, hand-offs resolved, one clock. Every problem is reported in one
round, naming its field (``robots[1].start_time``, ``fleet.zones[0].radius``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError, field_validator, model_validator

from mecanum.fleet import DiscZone, Handoff, PolygonZone, ZoneError
from mecanum.fleet.scenario import (
    GRID_TOL,
    LAG_RANGE,
    LATENCY_RANGE,
    LOSS_RANGE,
    MARGIN_RANGE,
    SEED_RANGE,
    START_TIME_RANGE,
    FleetRobot,
    FleetScenario,
    fleet_policy_problem,
    name_problems,
    robot_horizon,
    robot_policy,
    robot_seed,
)
from mecanum.model.missions import GlobalMission
from mecanum.model.sensors import Blockage
from mecanum.scenario.files import builtin_scenarios, dump_scenario, read_document, toml_table
from mecanum.scenario.problems import RANGES, TEXT_MAX, ScenarioError, check_text, echo
from mecanum.scenario.schema import DEFAULT_SAMPLE_TIME, Point, field_unit, is_fleet_document, parse_scenario
from mecanum.scenario.spec import Scenario

__all__ = ["FleetTableDoc", "ZoneDoc", "FLEET_TOP", "FLEET_TABLE", "ROBOT_KEYS", "ROBOT_TABLES", "ROBOT_SCALARS", "HANDOFF_KEYS",
           "parse_fleet", "load_fleet", "load_any", "builtin_fleets", "dump_fleet", "fleet_field_unit"]

#: Tables a robot may override (merged key by key over the shared one).
ROBOT_TABLES = ("robot", "controller", "noise", "sonar", "kalman", "actuation", "budget")


#: Top-level single-robot keys a robot may override.
ROBOT_SCALARS = ("profile", "estimator", "on_time", "goal_tolerance", "initial_heading_deg", "initial_heading_rad")

from mecanum.scenario.schema import Label, Radius, pydantic_problems, ranged

#: Keys of a ``[[robots]]`` entry.
ROBOT_KEYS = ("name", "start_time", *ROBOT_SCALARS, *ROBOT_TABLES, "missions", "obstacles", "random_obstacles")


#: Top-level keys of a fleet file.
FLEET_TOP = ("name", "description", "seed", "horizon", "fleet", *ROBOT_SCALARS, *ROBOT_TABLES, "robots")


#: Keys of the ``[fleet]`` table.
FLEET_TABLE = ("policy", "margin", "message_latency", "message_loss", "zones")


#: Keys a mission of a fleet file adds to the single-robot ones.
HANDOFF_KEYS = ("after", "after_lag")


#: Single-robot keys that belong elsewhere in a fleet file, with where.
_MOVED = {
    "missions": "missions are per robot: [[robots.missions]]",
    "obstacles": "obstacles are per robot: [[robots.obstacles]]",
    "random_obstacles": "random obstacles are per robot: [robots.random_obstacles]",
    "policy": "the fleet's policy is fleet.policy (none, independent, shared, reorder)",
}


_HEAD = re.compile(r"^([A-Za-z0-9_-]+)(?:\[(\d+)\])?(?:\.([A-Za-z0-9_-]+))?")


def _unknown(path: str, key: object, known: tuple[str, ...]) -> str:
    close = difflib.get_close_matches(str(key), known, n=1, cutoff=0.6) if len(str(key)) <= 60 else []
    hint = f", did you mean '{close[0]}'?" if close else ""
    return f"{path}{'.' if path else ''}{_key(key)}: unknown key{hint}"


def _key(key: object) -> str:
    text = str(key)
    if len(text) > 60:
        text = text[:60] + f"… ({len(str(key))} characters)"
    return text if re.fullmatch(r"[A-Za-z0-9_-]+", text) else f'"{text}"'


def _real(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _place(problem: str, i: int, raw: dict[str, Any], obstacle_index: list[int]) -> tuple[str, bool]:
    """A problem of robot ``i``'s single-robot document in the fleet file's terms: (text, shared),
    ``shared`` when it is about a key of the shared tables (reported once, not per robot)."""
    where = f"robots[{i}]"
    if problem.startswith("(document)"):
        return where + problem[len("(document)"):], False
    m = _HEAD.match(problem)
    if m is None:
        return f"{where}: {problem}", False
    root, index, key = m.group(1), m.group(2), m.group(3)
    if root in ROBOT_TABLES:
        own = root in raw and (key is None or not isinstance(raw[root], dict) or key in raw[root])
        return (f"{where}.{problem}", False) if own else (problem, True)
    if root in ("profile", "estimator", "on_time", "goal_tolerance"):
        return (f"{where}.{problem}", False) if root in raw else (problem, True)
    if root in ("initial_heading_deg", "initial_heading_rad"):
        own = "initial_heading_deg" in raw or "initial_heading_rad" in raw
        return (f"{where}.{problem}", False) if own else (problem, True)
    if root in ("horizon", "seed", "description", "policy"):
        return problem, True
    if root == "obstacles" and index is not None and int(index) < len(obstacle_index):
        problem = f"obstacles[{obstacle_index[int(index)]}]" + problem[m.end(2) + 1:]
    return f"{where}.{problem}", False


def _split_ref(ref: str, names: list[str]) -> tuple[str, str] | None:
    """``"<robot>.<mission>"`` split at the dot after the longest robot name it starts with."""
    best = None
    for n in names:
        if ref.startswith(n + ".") and (best is None or len(n) > len(best)):
            best = n
    return (best, ref[len(best) + 1:]) if best is not None else None


def _mission_names(raw: dict[str, Any]) -> list[str]:
    missions = raw.get("missions")
    if not isinstance(missions, list):
        return []
    out = []
    for k, m in enumerate(missions):
        name = m.get("name") if isinstance(m, dict) else None
        out.append(name if isinstance(name, str) and name else f"Mission {k + 1}")
    return out


def _after(path: str, m: dict[str, Any], p: list[str]) -> list[tuple[str, float]]:
    """The (reference, lag (s)) pairs of a mission's ``after`` and ``after_lag``, checked for shape."""
    raw = m.get("after")
    if raw is None:
        if "after_lag" in m:
            p.append(f"{path}.after_lag: needs after (the mission it lags)")
        return []
    refs = [raw] if isinstance(raw, str) else raw
    if not isinstance(refs, list) or not refs or not all(isinstance(r, str) for r in refs):
        p.append(f"{path}.after: must be a string '<robot>.<mission>' or a non-empty array of them, got {echo(raw)}")
        return []
    if len(refs) > 1000:
        p.append(f"{path}.after: at most 1000 hand-offs per mission, got {len(refs)}")
        return []
    lag_raw = m.get("after_lag", 0.0)
    lags = lag_raw if isinstance(lag_raw, list) else [lag_raw] * len(refs)
    if len(lags) != len(refs):
        p.append(f"{path}.after_lag: needs one lag per hand-off ({len(refs)}) or one number, got {len(lags)}")
        return []
    ok = True
    for j, lag in enumerate(lags):
        if (msg := LAG_RANGE.problem(lag)) is not None:
            p.append(f"{path}.after_lag{f'[{j}]' if isinstance(lag_raw, list) else ''}: {msg}")
            ok = False
    return [(r, float(l)) for r, l in zip(refs, lags)] if ok else []


def _top_level(document: dict[str, Any], p: list[str]) -> tuple[object, object, int, object]:
    """The fleet file's top-level keys: ``(name, description, seed, horizon (s))``; a bad seed is 0."""
    for k in document:
        if k in _MOVED:
            p.append(f"{k}: not in a fleet file: {_MOVED[k]}")
        elif k not in FLEET_TOP:
            p.append(_unknown("", k, FLEET_TOP))
    name = document.get("name", "fleet")
    check_text(p, "name", name, TEXT_MAX["name"])
    description = document.get("description", "")
    check_text(p, "description", description, TEXT_MAX["description"], "\t\n")
    seed = document.get("seed", 0)
    if (msg := SEED_RANGE.problem(seed)) is not None:
        p.append(f"seed: {msg}")
        seed = 0
    return name, description, int(seed), document.get("horizon")


def _vertex_count(value: Any) -> Any:
    """Before validating the points: 3 to 1000 of them (cheap on a huge list)."""
    if isinstance(value, list) and not 3 <= len(value) <= 1000:
        raise ValueError(f"needs 3 to 1000 points [x, y], got {len(value)}")
    return value


class ZoneDoc(BaseModel):
    """A ``[[fleet.zones]]`` entry: a disc (``center`` [x, y], ``radius``, m) or a strictly convex
    polygon (``vertices``, 3 to 1000 points [x, y], m), named."""

    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)

    name: Label
    center: Point | None = None
    radius: Radius | None = None
    vertices: Annotated[list[Point], BeforeValidator(_vertex_count)] | None = None

    @field_validator("name")
    @classmethod
    def _named(cls, name: str) -> str:
        if not name.strip():
            raise ValueError("must not be empty")
        if re.fullmatch(r"zone \d+", name.strip()):
            raise ValueError(f"{name!r} is how the zones found from the paths are named; choose another name")
        return name

    @model_validator(mode="after")
    def _convex(self) -> ZoneDoc:
        if self.vertices is not None:
            try:
                PolygonZone(self.name, tuple((float(x), float(y)) for x, y in self.vertices))
            except ZoneError:
                raise ValueError("vertices: must form a strictly convex polygon (no three points in a line, "
                                 "no crossing edges)") from None
        return self

    @staticmethod
    def shape_problems(raw: object) -> list[str]:
        """What the keys of a zone table lack or mix (a disc or a polygon, not both), as ``key:
        message`` (checked on the keys given, with the values' own problems, in one round)."""
        if not isinstance(raw, dict):
            return []
        disc = "center" in raw or "radius" in raw
        if disc and "vertices" in raw:
            return ["vertices: give center and radius (a disc) or vertices (a convex polygon), not both"]
        if disc:
            return ([] if "center" in raw else ["center: required key is missing (with radius)"]) + (
                [] if "radius" in raw else ["radius: required key is missing (with center)"])
        return [] if "vertices" in raw else ["needs center and radius (a disc) or vertices (a convex polygon)"]

    def zone(self) -> DiscZone | PolygonZone:
        """The zone (m)."""
        if self.vertices is not None:
            return PolygonZone(self.name, tuple((float(x), float(y)) for x, y in self.vertices))
        return DiscZone(self.name, (float(self.center[0]), float(self.center[1])), float(self.radius))  # type: ignore[index, arg-type]


def _fleet_policy(value: Any) -> Any:
    if (problem := fleet_policy_problem(value)) is not None:
        raise ValueError(f"{problem}, got {echo(value)}")
    return value


Margin = ranged(MARGIN_RANGE)
Latency = ranged(LATENCY_RANGE)
Loss = ranged(LOSS_RANGE)


class FleetTableDoc(BaseModel):
    """The ``[fleet]`` table without its zones: the policy, the zone ``margin`` (m), the delay
    messages' ``message_latency`` (s) and ``message_loss`` (probability)."""

    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)

    policy: Annotated[str, BeforeValidator(_fleet_policy)] = "shared"
    margin: Margin = 0.2
    message_latency: Latency = 0.0
    message_loss: Loss = 0.0
    zones: list[Any] = []


#: Known keys per table of a fleet file, for "did you mean" (see :func:`~mecanum.scenario.schema.pydantic_problems`).
_FLEET_KEYS: dict[str, tuple[str, ...]] = {"": FLEET_TOP, "fleet": tuple(FleetTableDoc.model_fields),
                                           "zones": tuple(ZoneDoc.model_fields)}


def _fleet_table(document: dict[str, Any], p: list[str]) -> tuple[str, float, float, float, list[DiscZone | PolygonZone]]:
    """The ``[fleet]`` table: ``(policy, margin (m), message latency (s), message loss, zones)``;
    the defaults where the table is wrong (its problems appended to ``p``), each zone on its own."""
    fl = document.get("fleet", {})
    raw_zones = fl.get("zones", []) if isinstance(fl, dict) else []
    try:
        table = FleetTableDoc.model_validate({**fl, "zones": []} if isinstance(fl, dict) else fl)
    except ValidationError as err:
        p += pydantic_problems(err, ("fleet",), _FLEET_KEYS)
        table = FleetTableDoc()
    if not isinstance(raw_zones, list):
        p.append(f"fleet.zones: must be an array of tables ([[fleet.zones]]), got {echo(raw_zones)}")
        raw_zones = []
    zones: list[DiscZone | PolygonZone] = []
    zone_names: dict[str, int] = {}
    for k, z in enumerate(raw_zones):
        path = f"fleet.zones[{k}]"
        shape = [f"{path}.{s}" if s.split(" ", 1)[0].endswith(":") else f"{path}: {s}" for s in ZoneDoc.shape_problems(z)]
        try:
            doc = ZoneDoc.model_validate(z)
        except ValidationError as err:
            p += pydantic_problems(err, ("fleet", "zones", k), _FLEET_KEYS) + shape
            continue
        if shape:
            p += shape
            continue
        built = doc.zone()
        if built.name in zone_names:
            p.append(f"fleet.zones[{k}].name: {echo(built.name)} is already the name of fleet.zones[{zone_names[built.name]}]")
        else:
            zone_names[built.name] = k
            zones.append(built)
    return table.policy, float(table.margin), float(table.message_latency), float(table.message_loss), zones


def _robot_tables(document: dict[str, Any], p: list[str]) -> tuple[list[dict[str, Any]], list[str], dict[str, int]]:
    """The ``[[robots]]`` tables, each robot's name (``""`` when missing or bad) and the index of
    each good name."""
    raw_robots = document.get("robots")
    if raw_robots is None:
        p.append("robots: required key is missing (one [[robots]] table per robot)")
        raw_robots = []
    elif not isinstance(raw_robots, list) or not all(isinstance(r, dict) for r in raw_robots):
        p.append(f"robots: must be an array of tables ([[robots]]), got {echo(raw_robots)}")
        raw_robots = []
    elif not raw_robots:
        p.append("robots: at least one robot is needed")
    names: list[str] = []
    seen: dict[str, int] = {}
    for i, r in enumerate(raw_robots):
        rn = r.get("name")
        if rn is None:
            p.append(f"robots[{i}].name: required key is missing")
        elif name_problems(p, "robots", i, rn, TEXT_MAX["name"], seen) == "text":
            rn = None  # not a usable name: the robot's document is checked as "robot"
        names.append(rn if isinstance(rn, str) else "")
    return raw_robots, names, seen


def _robot_file_document(i: int, r: dict[str, Any], shared: dict[str, Any], name: str, seed: int, policy: str,
                    horizon: object, p: list[str]) -> tuple[dict[str, Any], list[tuple[str, float, str]], list[int], list[float | None]]:
    """Robot ``i``'s single-robot document: the shared tables with its overrides merged table by
    table, its missions without the hand-off keys, its blockages on its own clock. Returns the
    document, its hand-offs ``(reference, lag (s), path of the mission)``, the file index of each
    obstacle kept and each blockage's start on the fleet's clock (s, None when unchanged)."""
    where = f"robots[{i}]"
    for k in r:
        if k not in ROBOT_KEYS:
            p.append(_unknown(where, k, ROBOT_KEYS) if k not in ("seed", "horizon", "policy", "description")
                     else f"{where}.{k}: a fleet-level key: set it at the top of the file"
                     + (" (policy: fleet.policy)" if k == "policy" else ""))
    doc: dict[str, Any] = dict(shared)
    for t in ROBOT_TABLES:
        if t in r:
            doc[t] = {**doc[t], **r[t]} if isinstance(doc.get(t), dict) and isinstance(r[t], dict) else r[t]
    for sk in ("profile", "estimator", "on_time", "goal_tolerance"):
        if sk in r:
            doc[sk] = r[sk]
    if "initial_heading_deg" in r or "initial_heading_rad" in r:
        doc.pop("initial_heading_deg", None)
        doc.pop("initial_heading_rad", None)
        for hk in ("initial_heading_deg", "initial_heading_rad"):
            if hk in r:
                doc[hk] = r[hk]
    doc["name"] = name if name else "robot"
    doc["seed"] = robot_seed(seed, i)
    doc["policy"] = robot_policy(policy)
    if horizon is not None:
        doc["horizon"] = horizon
    start_time = _start_time(i, r, p)
    # missions: the hand-off keys are the fleet's
    raw_missions = r.get("missions")
    links: list[tuple[str, float, str]] = []
    if isinstance(raw_missions, list):
        clean = []
        for j, m in enumerate(raw_missions):
            if isinstance(m, dict):
                for ref, lag in _after(f"{where}.missions[{j}]", m, p):
                    links.append((ref, lag, f"{where}.missions[{j}]"))
                m = {k: v for k, v in m.items() if k not in HANDOFF_KEYS}
            clean.append(m)
        doc["missions"] = clean
    elif raw_missions is not None:
        doc["missions"] = raw_missions
    # obstacles: blockages only; their times are the fleet's clock (checked against this robot's run)
    raw_obstacles = r.get("obstacles")
    index: list[int] = []
    originals: list[float | None] = []
    if isinstance(raw_obstacles, list):
        kept = []
        for k, o in enumerate(raw_obstacles):
            if isinstance(o, dict) and o.get("kind") == "circle":
                p.append(f"{where}.obstacles[{k}].kind: disc obstacles are not supported in fleets yet; use blockages")
                continue
            if isinstance(o, dict) and _real(o.get("start")) and start_time > 0 and o["start"] >= start_time:
                originals.append(o["start"])
                o = {**o, "start": o["start"] - start_time}
            else:
                originals.append(None)
            kept.append(o)
            index.append(k)
        doc["obstacles"] = kept
    elif raw_obstacles is not None:
        doc["obstacles"] = raw_obstacles
    if "random_obstacles" in r:
        doc["random_obstacles"] = r["random_obstacles"]
    return doc, links, index, originals


def _start_time(i: int, r: dict[str, Any], p: list[str] | None) -> float:
    """Robot ``i``'s ``start_time`` (s, 0 when wrong; its problem appended to ``p`` when given)."""
    start_time = r.get("start_time", 0.0)
    if (msg := START_TIME_RANGE.problem(start_time)) is not None:
        if p is not None:
            p.append(f"robots[{i}].start_time: {msg}")
        return 0.0
    return float(start_time)


def _on_the_fleet_clock(i: int, r: dict[str, Any], sc: Scenario, originals: list[float | None],
                        p: list[str]) -> Scenario:
    """Robot ``i``'s parsed scenario with its blockages back on the fleet's clock and its global
    mission starting at its ``start_time`` (s), which must be a multiple of the sample time."""
    if any(t is not None for t in originals):
        obstacles = tuple(
            dataclasses.replace(o, start=float(t)) if t is not None and isinstance(o, Blockage) else o
            for o, t in zip(sc.obstacles, originals)
        )
        sc = sc.with_changes(obstacles=obstacles)
    start_time = _start_time(i, r, None)
    ts = sc.controller.sample_time
    if start_time:  # 0 for a start_time out of range (its problem is said)
        steps = round(start_time / ts)
        if abs(steps * ts - start_time) > GRID_TOL * max(1.0, start_time):
            p.append(
                f"robots[{i}].start_time: must be a multiple of the sample time {ts:g} s (all robots share "
                f"one clock), got {start_time:g} s"
            )
        else:
            gm = sc.global_mission
            sc = sc.with_changes(global_mission=GlobalMission(gm.missions, gm.initial_heading, start_time))
    return sc


def _one_clock(scenarios: list[Scenario | None], raw_robots: list[dict[str, Any]], p: list[str]) -> None:
    """Every robot's sample time must be the same: the robots that set their own are named."""
    overrides = [isinstance(r.get("controller"), dict) and "sample_time" in r["controller"] for r in raw_robots]
    times = [(i, sc.controller.sample_time) for i, sc in enumerate(scenarios) if sc is not None]
    if len({t for _, t in times}) > 1:
        plain = [t for i, t in times if not overrides[i]]
        ref = plain[0] if plain else times[0][1]
        for i, t in times:
            if t != ref:
                p.append(
                    f"robots[{i}].controller.sample_time: must be the same for all robots (one clock), "
                    f"got {t:g} s, the others {ref:g} s"
                )


#: A mission number in a hand-off reference ``"<robot>.<number>"``: ASCII digits, no sign, no space.
_MISSION_NUMBER = re.compile(r"[0-9]{1,9}")


def _handoffs(pending: list[list[tuple[str, float, str]]], names: list[str], seen: dict[str, int],
              raw_robots: list[dict[str, Any]], p: list[str]) -> list[Handoff]:
    """The hand-offs ``after = "<robot>.<mission>"`` resolved to (robot, mission number) pairs."""
    handoffs: list[Handoff] = []
    known = [n for n in names if n]
    for i, links in enumerate(pending):
        for ref, lag, path in links:
            split = _split_ref(ref, known)
            if split is None:
                p.append(f"{path}.after: {echo(ref)} names no robot (robots: {', '.join(known) or 'none'}); "
                         "write '<robot>.<mission number>' or '<robot>.<mission name>'")
                continue
            other, mission = split
            if other == names[i]:
                p.append(f"{path}.after: {echo(ref)} is a mission of this robot; a hand-off is between two robots")
                continue
            listed = _mission_names(raw_robots[seen[other]])
            if _MISSION_NUMBER.fullmatch(mission):  # the grammar: ASCII digits only ("²", "①" are names)
                number = int(mission)
                if not 1 <= number <= len(listed):
                    p.append(f"{path}.after: {other} has no mission {number} (missions 1 to {len(listed)})")
                    continue
            else:
                hits = [k for k, mn in enumerate(listed) if mn == mission]
                if len(hits) != 1:
                    why = "no mission" if not hits else f"{len(hits)} missions"
                    p.append(f"{path}.after: {other} has {why} named {echo(mission)}; use its number")
                    continue
                number = hits[0] + 1
            mission_index = int(path.rsplit("[", 1)[1].rstrip("]")) + 1
            if any(h.before == (other, number) and h.after == (names[i], mission_index) for h in handoffs):
                p.append(f"{path}.after: {echo(ref)} is listed twice")
                continue
            handoffs.append(Handoff((other, number), (names[i], mission_index), lag))
    return handoffs


def parse_fleet(document: dict[str, Any], source: str = "") -> FleetScenario:
    """Validate a fleet document (the parsed TOML, as a dict) and build the :class:`FleetScenario`.

    Each robot's single-robot document (the shared tables, its overrides merged table by table,
    its missions and obstacles) is checked by :func:`~mecanum.scenario.schema.parse_scenario`; its
    problems read ``robots[i].…`` (or the shared table's path when the key is a shared one).
    Raises :class:`ScenarioError` listing every problem in one round.
    """
    if not isinstance(document, dict):
        raise ScenarioError([f"(document): must be a table, got {echo(document)}"], source)
    p: list[str] = []
    name, description, seed, horizon = _top_level(document, p)
    policy, margin, latency, loss, zones = _fleet_table(document, p)
    raw_robots, names, seen = _robot_tables(document, p)
    shared = {k: v for k, v in document.items() if k in ROBOT_TABLES or k in ROBOT_SCALARS or k == "description"}
    if not isinstance(description, str):
        shared.pop("description", None)
    scenarios: list[Scenario | None] = []
    shared_problems: list[str] = []
    pending: list[list[tuple[str, float, str]]] = []  # per robot: (reference, lag, path of its mission)
    starts = [_start_time(i, r, None) if isinstance(r, dict) else 0.0 for i, r in enumerate(raw_robots)]
    for i, r in enumerate(raw_robots):
        doc, links, index, originals = _robot_file_document(i, r, shared, names[i], seed, policy, horizon, p)
        if horizon is not None and RANGES["horizon"].problem(horizon) is None:  # a bad one is said at the top
            ctl = doc.get("controller")
            ts = ctl.get("sample_time", DEFAULT_SAMPLE_TIME) if isinstance(ctl, dict) else DEFAULT_SAMPLE_TIME
            ts = ts if RANGES["sample_time"].problem(ts) is None else RANGES["horizon"].lo
            doc["horizon"] = robot_horizon(horizon, starts[i], min(starts), ts)  # type: ignore[arg-type]
        pending.append(links)
        try:
            sc: Scenario | None = parse_scenario(doc)
        except ScenarioError as err:
            sc = None
            for prob in err.problems:
                text, is_shared = _place(prob, i, r, index)
                (shared_problems if is_shared else p).append(text)
        scenarios.append(None if sc is None else _on_the_fleet_clock(i, r, sc, originals, p))
    p += list(dict.fromkeys(shared_problems))
    _one_clock(scenarios, raw_robots, p)
    handoffs = _handoffs(pending, names, seen, raw_robots, p)
    if p:
        raise ScenarioError(p, source)
    robots = tuple(FleetRobot(n, sc) for n, sc in zip(names, scenarios) if sc is not None)
    try:
        return FleetScenario(
            name=name,  # type: ignore[arg-type]
            robots=robots,
            handoffs=tuple(handoffs),
            zones=tuple(zones),
            margin=margin,
            policy=policy,  # type: ignore[arg-type]
            message_latency=latency,
            message_loss=loss,
            seed=seed,
            horizon=None if horizon is None else float(horizon),  # type: ignore[arg-type]
            description=description,  # type: ignore[arg-type]
        )
    except ScenarioError as err:  # pragma: no cover - the file checks above cover the object's
        raise ScenarioError(err.problems, source) from None


def load_fleet(source: str | Path) -> FleetScenario:
    """Load a fleet scenario from a TOML file path or a built-in name (see :func:`builtin_fleets`).

    The file rules of :func:`~mecanum.scenario.files.load_scenario` (size, UTF-8, byte order mark,
    regular files). A single-robot file is refused (use :func:`load_any` or :func:`as_fleet`).
    Raises :class:`ScenarioError`.
    """
    document, label = read_document(source, "fleet")
    if not is_fleet_document(document):
        raise ScenarioError(
            ["(document): a single-robot scenario (no [[robots]]): load it with mecanum.scenario.files.load_scenario "
             "(or load_any)"],
            label,
        )
    return parse_fleet(document, label)


def load_any(source: str | Path) -> Scenario | FleetScenario:
    """A :class:`~mecanum.scenario.spec.Scenario` for a single-robot file, a :class:`FleetScenario` for a
    fleet file (``[[robots]]``); a path or any built-in name. Raises :class:`ScenarioError`."""
    document, label = read_document(source, "all")
    if is_fleet_document(document):
        return parse_fleet(document, label)
    return parse_scenario(document, label)


def builtin_fleets() -> dict[str, str]:
    """Built-in fleet scenario names mapped to their descriptions."""
    return builtin_scenarios("fleet")


def _robot_document(sc: Scenario) -> dict[str, Any]:
    """A robot's scenario as the canonical single-robot document (through :func:`dump_scenario`)."""
    gm = sc.global_mission
    if gm.start_time != 0.0:
        sc = sc.with_changes(global_mission=GlobalMission(gm.missions, gm.initial_heading, 0.0))
    return tomllib.loads(dump_scenario(sc))


def fleet_field_unit(path: str) -> str:
    """The unit of a fleet file's numeric field given by its path as ``validate`` names it
    (``fleet.margin`` → "m", ``fleet.message_latency`` → "s", ``robots[2].robot.v_max`` → "m/s",
    ``robots[0].start_time`` → "s", the shared ``robot.v_max`` → "m/s"); "" when it has none or is
    unknown. Read from the ranges the fields are checked against."""
    ranges = {"fleet.margin": MARGIN_RANGE, "fleet.message_latency": LATENCY_RANGE, "fleet.message_loss": LOSS_RANGE}
    if path in ranges:
        return ranges[path].unit
    own = re.fullmatch(r"robots\[\d+\]\.(.+)", path)
    rest = own.group(1) if own else path
    if rest == "start_time":
        return START_TIME_RANGE.unit
    return field_unit(rest)


def dump_fleet(fleet: FleetScenario) -> str:
    """The fleet as a TOML document in canonical form; :func:`parse_fleet` of it gives back an equal
    :class:`FleetScenario` when the robots' seeds and policies are the derived ones (as
    :func:`parse_fleet` sets them).

    Tables and top-level keys that are the same for every robot are written once (shared); the
    others in each robot's own tables. Missions have explicit start and goal, angles are in radians.
    """
    docs = [_robot_document(r.scenario) for r in fleet.robots]
    scalars = ("profile", "estimator", "on_time", "goal_tolerance")
    shared_scalars = {k: docs[0][k] for k in scalars if all(k in d and d[k] == docs[0][k] for d in docs)}
    out = toml_table(
        "",
        {"name": fleet.name, "description": fleet.description, "seed": fleet.seed, "horizon": fleet.horizon,
         **shared_scalars},
    )
    out += toml_table(
        "[fleet]",
        {"policy": fleet.policy, "margin": fleet.margin, "message_latency": fleet.message_latency,
         "message_loss": fleet.message_loss},
    )
    for z in fleet.zones:
        if isinstance(z, DiscZone):
            out += toml_table("[[fleet.zones]]", {"name": z.name, "center": list(z.center), "radius": z.radius})
        else:
            out += toml_table("[[fleet.zones]]", {"name": z.name, "vertices": [list(v) for v in z.vertices]})
    # shared: what every robot has, equal
    shared_tables: dict[str, dict[str, Any]] = {}
    for t in ROBOT_TABLES:
        first = docs[0].get(t, {})
        shared_tables[t] = {k: v for k, v in first.items() if all(t in d and d[t].get(k, _MISSING) == v for d in docs)}
    for t in ROBOT_TABLES:
        if shared_tables[t]:
            out += toml_table(f"[{t}]", shared_tables[t])
    lags: dict[tuple[str, int], list[Handoff]] = {}
    for h in fleet.handoffs:
        lags.setdefault(h.after, []).append(h)
    for r, d in zip(fleet.robots, docs):
        gm = r.scenario.global_mission
        head: dict[str, Any] = {"name": r.name}
        if gm.start_time != 0.0:
            head["start_time"] = gm.start_time
        for k in scalars:
            if k in d and k not in shared_scalars:
                head[k] = d[k]
        head["initial_heading_rad"] = d["initial_heading_rad"]
        out += toml_table("[[robots]]", head)
        for t in ROBOT_TABLES:
            own = {k: v for k, v in d.get(t, {}).items() if k not in shared_tables[t]}
            if own:
                out += toml_table(f"[robots.{t}]", own)
        for j, m in enumerate(d["missions"]):
            items = dict(m)
            hs = lags.get((r.name, j + 1), [])
            if hs:
                items["after"] = [f"{h.before[0]}.{h.before[1]}" for h in hs]
                lag_values = [float(h.lag) for h in hs]
                items["after_lag"] = lag_values[0] if len(set(lag_values)) == 1 else lag_values
            out += toml_table("[[robots.missions]]", items)
        for o in d.get("obstacles", []):
            out += toml_table("[[robots.obstacles]]", o)
        if "random_obstacles" in d:
            out += toml_table("[robots.random_obstacles]", d["random_obstacles"])
    return "\n".join(out)


_MISSING = object()
