"""A fleet scenario: many robots, each with its own missions, one global mission (docs/fleet.md).

A fleet file is a single-robot scenario file whose ``[[missions]]`` are replaced by ``[[robots]]``:
each robot has a ``name``, its own ``[[robots.missions]]`` (the single-robot mission keys, plus
``after`` for a hand-off), optional overrides of the shared tables (``[robots.robot]``, …), its own
``[[robots.obstacles]]`` and ``[robots.random_obstacles]``; a ``[fleet]`` table holds the fleet's
policy, the zone margin, the message model and user zones. Each robot becomes a single-robot
:class:`~mecanum.scenario.spec.Scenario` (the shared tables with its overrides), so every robot-level
rule is the single-robot one (docs/scenarios.md, "Fleet scenarios").

:func:`plan_fleet` derives what the engine and ``mecanum plan`` need: every robot's nominal plan,
its route, the conflict zones and the dependency graph (checked acyclic). :func:`fleet_problems`
turns what planning refuses into problems, :func:`fleet_warnings` lists what is legal but will
make robots wait.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mecanum.fleet import (
    DependencyGraph,
    DiscZone,
    GraphError,
    Handoff,
    PolygonZone,
    Route,
    Zone,
    ZoneError,
    build_graph,
    conflict_zones,
    propagate,
    start_conflicts,
)
from mecanum.fleet.zones import TOUCH
from mecanum.model.missions import GlobalMission, NominalPlan, plan
from mecanum.model.sensors import Blockage, CircleObstacle
from mecanum.scenario.files import builtin_scenarios, dump_scenario, read_document, toml_table
from mecanum.scenario.problems import RANGES, SEED_MAX, TEXT_MAX, Range, ScenarioError, check_text, echo
from mecanum.scenario.schema import is_fleet_document, parse_scenario
from mecanum.scenario.spec import Scenario

__all__ = [
    "FLEET_POLICIES",
    "FleetPolicy",
    "FleetRobot",
    "FleetScenario",
    "FleetPlan",
    "MAX_MARGIN",
    "MAX_LATENCY",
    "as_fleet",
    "builtin_fleets",
    "dump_fleet",
    "fleet_problems",
    "fleet_warnings",
    "is_fleet_document",
    "load_any",
    "load_fleet",
    "parse_fleet",
    "plan_fleet",
    "checked_plan",
    "robot_seed",
]

#: Fleet policies: ``none`` (no re-planning: wait at dependencies, resume the plan's shape),
#: ``independent`` (each robot catches up its own delay, the paper's strategy per robot),
#: ``shared`` (and delays are told to the others, who re-plan to arrive when released).
FLEET_POLICIES = ("none", "independent", "shared")


def fleet_policy_problem(policy: object) -> str | None:
    """None when ``policy`` is one of :data:`FLEET_POLICIES`, else what it must be (``"must be one
    of none, independent, shared"``), for the caller to name the field and repeat the value: the
    one check of a fleet's policy."""
    return None if isinstance(policy, str) and policy in FLEET_POLICIES else f"must be one of {', '.join(FLEET_POLICIES)}"
FleetPolicy = Literal["none", "independent", "shared"]
#: Largest zone margin (m).
MAX_MARGIN = 10.0
#: Largest message latency (s).
MAX_LATENCY = 1e4

_MARGIN = Range(0.0, MAX_MARGIN, "m")
_LATENCY = Range(0.0, MAX_LATENCY, "s")
_LOSS = Range(0.0, 1.0)
_START_TIME = Range(0.0, 1e7, "s")
_LAG = Range(0.0, 1e7, "s")
_ZONE_RADIUS = RANGES["radius"]
#: Relative tolerance of "start_time is a multiple of the sample time".
_GRID_TOL = 1e-9


#: A zone margin below this (m) gets a warning: it leaves no room for the tracking error.
MARGIN_WARN = 0.1


def robot_seed(seed: int, index: int) -> int:
    """The seed of robot ``index`` (0-based) in a fleet run of seed ``seed``: the fleet's own seed for
    the first robot (so that a fleet of one is the single-robot run), a SeedSequence draw for the
    others (independent noise streams), in [0, 2**63 − 1]."""
    if index == 0:
        return int(seed)
    word = np.random.SeedSequence([int(seed), int(index)]).generate_state(1, np.uint64)[0]
    return int(word) & SEED_MAX


def _robot_policy(policy: str) -> str:
    """A robot's own (single-robot) policy under a fleet policy: no re-planning, or the paper's catch-up."""
    return "none" if policy == "none" else "catch-up"


@dataclass(frozen=True, slots=True)
class FleetRobot:
    """One robot of a fleet.

    Attributes
    ----------
    name : str
        Unique in the fleet; events are labelled ``<name>.mission <i> …``.
    scenario : Scenario
        The robot alone: geometry, limits, controller, noise, its missions (its start pose is the
        first mission's start and the scenario's initial heading; its nominal start time (s) the
        global mission's ``start_time``), its obstacles. Its ``seed`` and ``policy`` are set per run
        by the engine (:func:`parse_fleet` sets ``robot_seed(seed, i)`` and ``catch-up`` or ``none``).
    """

    name: str
    scenario: Scenario


@dataclass(frozen=True, slots=True)
class FleetScenario:
    """Everything a fleet simulation needs, frozen; checked on construction (raises :class:`ScenarioError`).

    Attributes
    ----------
    name, description : str
    robots : tuple of FleetRobot
        At least one; names unique; all with one sample time (s) (one clock).
    handoffs : tuple of Handoff
        ``Handoff((A, i), (B, j), lag)``: B's mission j (1-based) starts only once A's mission i has
        arrived, plus ``lag`` (s). Kept in the order of the missions that wait (robot, mission).
    zones : tuple of DiscZone or PolygonZone
        User zones (tool ports, narrow aisles), exclusive like the zones found from the paths.
    margin : float
        Clearance (m, in [0, 10]) added to r_a + r_b between two robots' footprints (and to r_i
        around a user zone) when zones are derived; it must cover the tracking errors.
    policy : {"none", "independent", "shared"}
    message_latency : float
        Time (s, in [0, 1e4]) from a delay message's sending to its delivery.
    message_loss : float
        Probability in [0, 1] that a message is lost (drawn per message from the run's seed).
    seed : int
        The run's seed; robot i's noise uses :func:`robot_seed`.
    horizon : float or None
        Simulated span (s) per robot; ``None``: until every robot has completed.
    """

    name: str
    robots: tuple[FleetRobot, ...]
    handoffs: tuple[Handoff, ...] = ()
    zones: tuple[DiscZone | PolygonZone, ...] = ()
    margin: float = 0.2
    policy: FleetPolicy = "shared"
    message_latency: float = 0.0
    message_loss: float = 0.0
    seed: int = 0
    horizon: float | None = None
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "robots", tuple(self.robots))
        object.__setattr__(self, "zones", tuple(self.zones))
        handoffs = tuple(self.handoffs)
        names = [r.name for r in self.robots if isinstance(r, FleetRobot)]
        if all(isinstance(h, Handoff) for h in handoffs):  # canonical order: by the mission that waits
            rank = {n: i for i, n in enumerate(names)}
            handoffs = tuple(sorted(handoffs, key=lambda h: (rank.get(h.after[0], len(rank)), _int_or(h.after[1]))))
        object.__setattr__(self, "handoffs", handoffs)
        problems = _fleet_object_problems(self)
        if problems:
            raise ScenarioError(problems)

    @property
    def names(self) -> tuple[str, ...]:
        """The robots' names, in order."""
        return tuple(r.name for r in self.robots)

    @property
    def sample_time(self) -> float:
        """The fleet's one sample time (s)."""
        return self.robots[0].scenario.controller.sample_time

    def robot(self, name: str) -> FleetRobot:
        """The robot of that name (KeyError when none)."""
        for r in self.robots:
            if r.name == name:
                return r
        raise KeyError(name)

    def with_changes(self, **changes: object) -> FleetScenario:
        """A copy with some fields replaced, checked again (raises :class:`ScenarioError`).

        Changing ``seed``, ``policy`` or ``horizon`` also sets every robot's scenario accordingly
        (seed :func:`robot_seed`, policy ``none`` or ``catch-up``, the horizon (s)).
        """
        unknown = [k for k in changes if k not in FleetScenario.__dataclass_fields__]
        if unknown:
            raise TypeError(f"with_changes: unknown field(s) {', '.join(unknown)}")
        new = {k: changes.get(k, getattr(self, k)) for k in FleetScenario.__dataclass_fields__}
        per_robot: dict[str, object] = {}
        if "seed" in changes and _RANGE_SEED.problem(changes["seed"]) is None:
            per_robot["seed"] = True
        if "policy" in changes and fleet_policy_problem(changes["policy"]) is None:
            per_robot["policy"] = _robot_policy(str(changes["policy"]))
        if "horizon" in changes and (changes["horizon"] is None or RANGES["horizon"].problem(changes["horizon"]) is None):
            per_robot["horizon"] = changes["horizon"]
        if per_robot and "robots" not in changes:
            robots = []
            for i, r in enumerate(self.robots):
                kw: dict[str, Any] = {}
                if "seed" in per_robot:
                    kw["seed"] = robot_seed(int(changes["seed"]), i)  # type: ignore[call-overload]
                if "policy" in per_robot:
                    kw["policy"] = per_robot["policy"]
                if "horizon" in per_robot:
                    kw["horizon"] = per_robot["horizon"]
                try:
                    robots.append(FleetRobot(r.name, r.scenario.with_changes(**kw)))
                except ScenarioError as err:
                    raise ScenarioError([f"robots[{i}].{p}" for p in err.problems]) from None
            new["robots"] = tuple(robots)
        return FleetScenario(**new)  # type: ignore[arg-type]


_RANGE_SEED = RANGES["seed"]


def _int_or(value: object) -> int:
    return int(value) if isinstance(value, numbers.Integral) and not isinstance(value, bool) else 0


def _fleet_object_problems(fleet: FleetScenario) -> list[str]:
    """Every problem of a built :class:`FleetScenario`, named by the file's fields."""
    p: list[str] = []
    check_text(p, "name", fleet.name, TEXT_MAX["name"])
    check_text(p, "description", fleet.description, TEXT_MAX["description"], "\t\n")
    msg = _RANGE_SEED.problem(fleet.seed)
    if msg is not None:
        p.append(f"seed: {msg}")
    if fleet.horizon is not None and (msg := RANGES["horizon"].problem(fleet.horizon)) is not None:
        p.append(f"horizon: {msg}")
    if (problem := fleet_policy_problem(fleet.policy)) is not None:
        p.append(f"fleet.policy: {problem}, got {echo(fleet.policy)}")
    for key, rng in (("margin", _MARGIN), ("message_latency", _LATENCY), ("message_loss", _LOSS)):
        if (msg := rng.problem(getattr(fleet, key))) is not None:
            p.append(f"fleet.{key}: {msg}")
    if not fleet.robots:
        p.append("robots: at least one robot is needed")
    seen: dict[str, int] = {}
    missions: dict[str, int] = {}
    sample_times: list[tuple[int, float]] = []
    for i, r in enumerate(fleet.robots):
        if not isinstance(r, FleetRobot) or not isinstance(r.scenario, Scenario):
            p.append(f"robots[{i}]: must be a FleetRobot holding a Scenario, got {echo(r)}")
            continue
        before = len(p)
        check_text(p, f"robots[{i}].name", r.name, TEXT_MAX["name"])
        if len(p) == before:
            if not r.name.strip():
                p.append(f"robots[{i}].name: must not be empty")
            elif r.name in seen:
                p.append(f"robots[{i}].name: {echo(r.name)} is already the name of robots[{seen[r.name]}]")
            else:
                seen[r.name] = i
                missions[r.name] = len(r.scenario.global_mission.missions)
        for k, o in enumerate(r.scenario.obstacles):
            if isinstance(o, CircleObstacle):
                p.append(f"robots[{i}].obstacles[{k}].kind: disc obstacles are not supported in fleets yet; use blockages")
        sample_times.append((i, r.scenario.controller.sample_time))
    if sample_times:
        i0, ts0 = sample_times[0]
        for i, ts in sample_times[1:]:
            if ts != ts0:
                p.append(
                    f"robots[{i}].controller.sample_time: must be the same for all robots (one clock): "
                    f"robots[{i0}] has {ts0:g} s, got {ts:g} s"
                )
    for k, h in enumerate(fleet.handoffs):
        if not isinstance(h, Handoff):
            p.append(f"handoffs[{k}]: must be a Handoff, got {echo(h)}")
            continue
        for part in ("before", "after"):
            ref = getattr(h, part)
            if not (isinstance(ref, tuple) and len(ref) == 2):
                p.append(f"handoffs[{k}].{part}: must be (robot name, mission number), got {echo(ref)}")
                continue
            name, number = ref
            if name not in missions:
                p.append(f"handoffs[{k}].{part}: no robot named {echo(name)}")
            elif isinstance(number, bool) or not isinstance(number, numbers.Integral) or not 1 <= number <= missions[name]:
                p.append(f"handoffs[{k}].{part}: {name} has no mission {echo(number)} (missions 1 to {missions[name]})")
        if isinstance(h.before, tuple) and isinstance(h.after, tuple) and h.before[:1] == h.after[:1]:
            p.append(f"handoffs[{k}]: a hand-off is between two robots, got {echo(h.before[0])} twice")
        if (msg := _LAG.problem(h.lag)) is not None:
            p.append(f"handoffs[{k}].lag: {msg}")
    zone_names: dict[str, int] = {}
    for k, z in enumerate(fleet.zones):
        if not isinstance(z, (DiscZone, PolygonZone)):
            p.append(f"fleet.zones[{k}]: must be a DiscZone or a PolygonZone, got {echo(z)}")
            continue
        before = len(p)
        check_text(p, f"fleet.zones[{k}].name", z.name, TEXT_MAX["label"])
        if len(p) == before:
            if not z.name.strip():
                p.append(f"fleet.zones[{k}].name: must not be empty")
            elif z.name in zone_names:
                p.append(f"fleet.zones[{k}].name: {echo(z.name)} is already the name of fleet.zones[{zone_names[z.name]}]")
            else:
                zone_names[z.name] = k
    return p


@dataclass(frozen=True, slots=True)
class FleetPlan:
    """The nominal fleet: per robot its plan and route; the zones and the dependency graph.

    Attributes
    ----------
    nominals : tuple of NominalPlan
        One per robot (its missions planned with its own limits).
    routes : tuple of Route
    radii : ndarray
        Footprint radius of each robot (m).
    zones : tuple of Zone
        Exclusive zones, visits in nominal order.
    graph : DependencyGraph
        Own sequences, hand-offs and zone order; acyclic.
    """

    nominals: tuple[NominalPlan, ...]
    routes: tuple[Route, ...]
    radii: np.ndarray
    zones: tuple[Zone, ...]
    graph: DependencyGraph = field(repr=False)


def _routes(fleet: FleetScenario) -> tuple[tuple[NominalPlan, ...], tuple[Route, ...], np.ndarray]:
    nominals = tuple(plan(r.scenario.global_mission, r.scenario.limits, r.scenario.geometry) for r in fleet.robots)
    routes = tuple(Route.from_plan(r.name, nm) for r, nm in zip(fleet.robots, nominals))
    radii = np.array([r.scenario.geometry.footprint_radius for r in fleet.robots], dtype=float)
    return nominals, routes, radii


def hold_distance(nominal: NominalPlan, sample_time: float) -> float:
    """How far short of a zone's entry (m) a robot held at it may stop.

    The engine decides a gate at the last sample from which braking still ends before it
    (docs/fleet.md), so a robot held there stops at most the distance its stopping point
    s + v²/(2 d_max) moves in one sample before the gate: at most Ts · v_max (1 + a_max / d_max)
    with trapezoids; doubled here for jerk-limited braking and rounding. Pieces of its route closer
    than this are one visit (:func:`~mecanum.fleet.conflict_zones`' ``join``): a robot held at a
    zone's entry has always left the zone before it.
    """
    lims = [nominal.limits, *(m.limits for m in nominal.missions)]
    v = max(lim.v_max for lim in lims)
    a = max(lim.a_max for lim in lims)
    d = min(lim.d_max for lim in lims)
    return 2.0 * sample_time * v * (1.0 + a / d)


def _zones_and_graph(
    fleet: FleetScenario, routes: tuple[Route, ...], radii: np.ndarray, nominals: tuple[NominalPlan, ...]
) -> tuple[tuple[Zone, ...], DependencyGraph]:
    join = [hold_distance(nm, r.scenario.controller.sample_time) for nm, r in zip(nominals, fleet.robots)]
    zones = conflict_zones(routes, radii, fleet.margin, fleet.zones, join) if len(routes) > 1 or fleet.zones else ()
    zones = _gated_order(routes, tuple(zones), fleet.handoffs)
    return tuple(zones), build_graph(routes, zones, fleet.handoffs)


def _gated_order(routes: tuple[Route, ...], zones: tuple[Zone, ...], handoffs: tuple[Handoff, ...]) -> tuple[Zone, ...]:
    """The zones with their visits ordered by the *gated* nominal schedule: a robot whose mission
    waits for a hand-off does its later visits that much later (the release times of its mission
    starts in the graph of own sequences and hand-offs), so a zone is not promised to it before it
    can get there — which would make a cycle of the graph out of a mere wait (docs/fleet.md)."""
    if not handoffs or not zones:
        return zones
    g0 = build_graph(routes, (), handoffs)  # a cycle of hand-offs alone is reported here
    late = propagate(g0).times - g0.nominal
    starts: dict[int, list[tuple[float, float]]] = {}
    for v, ev in enumerate(g0.events):
        if ev.kind == "start":
            starts.setdefault(ev.robot, []).append((ev.s, float(late[v])))
    if not any(d > 0 for pts in starts.values() for _, d in pts):
        return zones

    def shift(robot: int, s: float) -> float:  # the release delay of the last mission it started by s
        return max((d for s0, d in starts.get(robot, []) if s0 <= s + TOUCH), default=0.0)

    out = []
    for z in zones:
        visits = sorted(z.visits, key=lambda v: (-np.inf if v.s_enter <= TOUCH else v.nominal_enter + shift(v.robot, v.s_enter),
                                                 v.robot, v.s_enter))
        out.append(Zone(z.index, z.name, tuple(visits), z.sources))
    return tuple(out)


def plan_fleet(fleet: FleetScenario) -> FleetPlan:
    """Plan every robot's missions, derive the conflict zones from the paths and build the graph.

    Raises :class:`~mecanum.fleet.GraphError` (a cycle, naming its events; an unknown hand-off
    robot or mission) or :class:`~mecanum.fleet.ZoneError`.
    """
    nominals, routes, radii = _routes(fleet)
    zones, graph = _zones_and_graph(fleet, routes, radii, nominals)
    return FleetPlan(nominals, routes, radii, zones, graph)


def fleet_problems(fleet: FleetScenario) -> list[str]:
    """The problems only planning finds, one line each: start poses closer than r_a + r_b + margin
    (m), a cycle of the dependency graph (naming its events), zones that cannot be ordered.

    Empty when :func:`plan_fleet` succeeds and every start is apart.
    """
    return checked_plan(fleet)[0]


def checked_plan(fleet: FleetScenario) -> tuple[list[str], FleetPlan | None]:
    """:func:`fleet_problems` and, when there are none, the :func:`plan_fleet` found on the way
    (planning once)."""
    out: list[str] = []
    nominals, routes, radii = _routes(fleet)
    rad = {r.name: float(x) for r, x in zip(routes, radii)}
    start = {r.name: r.points[0] for r in routes}
    for a, b in start_conflicts(routes, radii, fleet.margin):
        gap = float(np.hypot(*(start[a] - start[b])))
        need = rad[a] + rad[b] + fleet.margin
        out.append(
            f"robots: {a} and {b} start {gap:.3g} m apart, closer than r_{a} + r_{b} + margin = {need:.3g} m"
        )
    found: FleetPlan | None = None
    try:
        zones, graph = _zones_and_graph(fleet, routes, radii, nominals)
        found = FleetPlan(nominals, routes, radii, zones, graph)
    except GraphError as exc:
        text = str(exc)
        if text.startswith("cycle:"):
            out.append(
                f"dependencies: the hand-offs and the zones' nominal orders wait for each other, {text} "
                "(change a hand-off or a start time)"
            )
        else:
            out.append(f"dependencies: {text}")
    except ZoneError as exc:
        out.append(f"fleet.zones: {exc}")
    return out, (found if not out else None)


def fleet_warnings(fleet: FleetScenario, fleet_plan: FleetPlan | None = None) -> list[str]:
    """Legal but costly settings, one line each: missions shorter than their t_min (planned late,
    s), and dependencies the nominal schedules break (two robots nominally in one zone at once, a
    mission nominally starting before its hand-off arrives): the gated schedule makes some wait.

    ``fleet_plan``: the fleet's plan when already made; empty when planning fails (see
    :func:`fleet_problems`).
    """
    out: list[str] = []
    if fleet_plan is None:
        try:
            fleet_plan = plan_fleet(fleet)
        except (GraphError, ZoneError):
            return out
    for i, nm in enumerate(fleet_plan.nominals):
        for j, pm in enumerate(nm.missions):
            if pm.mission.duration < pm.t_min:
                out.append(
                    f"robots[{i}].missions[{j}].duration: {pm.mission.duration:g} s is below its t_min "
                    f"{pm.t_min:.3f} s: {fleet.robots[i].name} will be {pm.t_min - pm.mission.duration:.3f} s late"
                )
    if len(fleet.robots) > 1 and fleet.margin < MARGIN_WARN:
        out.append(
            f"fleet.margin: {fleet.margin:g} m leaves the robots' tracking error no room (robots are gated on "
            f"their references): footprints may touch; {MARGIN_WARN:g} m or more is advised"
        )
    for i, r in enumerate(fleet.robots):
        if r.scenario.actuation.slip > 0 and len(fleet.robots) > 1:
            out.append(
                f"robots[{i}].actuation.slip: {r.scenario.actuation.slip:g}: {r.name} lags its reference; gating is "
                f"on references, so [fleet] margin ({fleet.margin:g} m) must cover that lag"
            )
    g = fleet_plan.graph
    names = g.robot_names
    for e in g.violations().tolist():
        u, v = int(g.src[e]), int(g.dst[e])
        kind = int(g.edge_kind[e])
        if kind == 2:
            ev = g.events[v]
            zone = fleet_plan.zones[ev.zone]
            out.append(
                f"{zone.name}: the nominal schedules put {names[g.events[u].robot]} and {names[ev.robot]} in it at once "
                f"({g.labels[u]} at {g.nominal[u]:.3f} s, {g.labels[v]} at {g.nominal[v]:.3f} s): "
                f"the gated schedule will make {names[ev.robot]} wait"
            )
        elif kind == 1:
            out.append(
                f"robots[{g.events[v].robot}].missions[{g.events[v].mission - 1}].after: {g.labels[v]} nominally at "
                f"{g.nominal[v]:.3f} s, before {g.labels[u]} ({g.nominal[u]:.3f} s) + lag {g.lag[e]:g} s: "
                f"{names[g.events[v].robot]} will wait"
            )
        else:  # pragma: no cover - own lags are rounded so that the nominal schedule keeps them
            out.append(f"dependencies: {g.labels[u]} → {g.labels[v]} broken by the nominal schedule")
    return out


# --- the file format ----------------------------------------------------------------------------

#: Tables a robot may override (merged key by key over the shared one).
ROBOT_TABLES = ("robot", "controller", "noise", "sonar", "kalman", "actuation", "budget")
#: Top-level single-robot keys a robot may override.
ROBOT_SCALARS = ("profile", "estimator", "on_time", "goal_tolerance", "initial_heading_deg", "initial_heading_rad")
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
    "policy": "the fleet's policy is fleet.policy (none, independent, shared)",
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


def _zone(path: str, z: object, p: list[str]) -> DiscZone | PolygonZone | None:
    if not isinstance(z, dict):
        p.append(f"{path}: must be a table, got {echo(z)}")
        return None
    before = len(p)
    for k in z:
        if k not in ("name", "center", "radius", "vertices"):
            p.append(_unknown(path, k, ("name", "center", "radius", "vertices")))
    name = z.get("name")
    if name is None:
        p.append(f"{path}.name: required key is missing")
    else:
        check_text(p, f"{path}.name", name, TEXT_MAX["label"])
        if isinstance(name, str) and not name.strip():
            p.append(f"{path}.name: must not be empty")
        elif isinstance(name, str) and re.fullmatch(r"zone \d+", name.strip()):
            p.append(f"{path}.name: {name!r} is how the zones found from the paths are named; choose another name")

    def point(where: str, value: object) -> tuple[float, float] | None:
        if not (isinstance(value, list) and len(value) == 2):
            p.append(f"{where}: needs 2 values (x, y), got {echo(value)}")
            return None
        ok = True
        for j, v in enumerate(value):
            if (msg := RANGES["coordinate"].problem(v)) is not None:
                p.append(f"{where}[{j}]: {msg}")
                ok = False
        return (float(value[0]), float(value[1])) if ok else None

    disc = "center" in z or "radius" in z
    if disc and "vertices" in z:
        p.append(f"{path}.vertices: give center and radius (a disc) or vertices (a convex polygon), not both")
        return None
    if disc:
        center = point(f"{path}.center", z["center"]) if "center" in z else None
        if "center" not in z:
            p.append(f"{path}.center: required key is missing (with radius)")
        radius = z.get("radius")
        if radius is None:
            p.append(f"{path}.radius: required key is missing (with center)")
        elif (msg := _ZONE_RADIUS.problem(radius)) is not None:
            p.append(f"{path}.radius: {msg}")
        if len(p) > before or center is None:
            return None
        return DiscZone(str(name), center, float(radius))  # type: ignore[arg-type]
    if "vertices" not in z:
        p.append(f"{path}: needs center and radius (a disc) or vertices (a convex polygon)")
        return None
    raw_v = z["vertices"]
    if not isinstance(raw_v, list) or not 3 <= len(raw_v) <= 1000:
        p.append(f"{path}.vertices: needs 3 to 1000 points [x, y], got {echo(raw_v)}")
        return None
    pts = [point(f"{path}.vertices[{j}]", v) for j, v in enumerate(raw_v)]
    if len(p) > before or any(q is None for q in pts):
        return None
    try:
        return PolygonZone(str(name), tuple(pts))  # type: ignore[arg-type]
    except ZoneError:
        p.append(f"{path}.vertices: must form a strictly convex polygon (no three points in a line, no crossing edges)")
        return None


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
        if (msg := _LAG.problem(lag)) is not None:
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
    if (msg := _RANGE_SEED.problem(seed)) is not None:
        p.append(f"seed: {msg}")
        seed = 0
    return name, description, int(seed), document.get("horizon")


def _fleet_table(document: dict[str, Any], p: list[str]) -> tuple[str, float, float, float, list[DiscZone | PolygonZone]]:
    """The ``[fleet]`` table: ``(policy, margin (m), message latency (s), message loss, zones)``;
    the default where a value is wrong."""
    fl = document.get("fleet", {})
    policy, margin, latency, loss = "shared", 0.2, 0.0, 0.0
    zones: list[DiscZone | PolygonZone] = []
    if not isinstance(fl, dict):
        p.append(f"fleet: must be a table, got {echo(fl)}")
        fl = {}
    for k in fl:
        if k not in FLEET_TABLE:
            p.append(_unknown("fleet", k, FLEET_TABLE))
    if "policy" in fl:
        if (problem := fleet_policy_problem(fl["policy"])) is None:
            policy = fl["policy"]
        else:
            p.append(f"fleet.policy: {problem}, got {echo(fl['policy'])}")
    for key, rng, default in (("margin", _MARGIN, 0.2), ("message_latency", _LATENCY, 0.0), ("message_loss", _LOSS, 0.0)):
        value = fl.get(key, default)
        if (msg := rng.problem(value)) is not None:
            p.append(f"fleet.{key}: {msg}")
            value = default
        if key == "margin":
            margin = float(value)
        elif key == "message_latency":
            latency = float(value)
        else:
            loss = float(value)
    raw_zones = fl.get("zones", [])
    if not isinstance(raw_zones, list):
        p.append(f"fleet.zones: must be an array of tables ([[fleet.zones]]), got {echo(raw_zones)}")
        raw_zones = []
    zone_names: dict[str, int] = {}
    for k, z in enumerate(raw_zones):
        built = _zone(f"fleet.zones[{k}]", z, p)
        if built is not None:
            if built.name in zone_names:
                p.append(f"fleet.zones[{k}].name: {echo(built.name)} is already the name of fleet.zones[{zone_names[built.name]}]")
            else:
                zone_names[built.name] = k
                zones.append(built)
    return policy, margin, latency, loss, zones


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
        before = len(p)
        if rn is not None:
            check_text(p, f"robots[{i}].name", rn, TEXT_MAX["name"])
        if rn is None:
            p.append(f"robots[{i}].name: required key is missing")
        elif len(p) > before:
            rn = None
        elif isinstance(rn, str) and not rn.strip():
            p.append(f"robots[{i}].name: must not be empty")
        elif isinstance(rn, str) and rn in seen:
            p.append(f"robots[{i}].name: {echo(rn)} is already the name of robots[{seen[rn]}]")
        elif isinstance(rn, str):
            seen[rn] = i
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
    doc["policy"] = _robot_policy(policy)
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
    if (msg := _START_TIME.problem(start_time)) is not None:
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
        if abs(steps * ts - start_time) > _GRID_TOL * max(1.0, start_time):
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
            if mission.isdigit():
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
    for i, r in enumerate(raw_robots):
        doc, links, index, originals = _robot_file_document(i, r, shared, names[i], seed, policy, horizon, p)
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


def as_fleet(scenario: Scenario, name: str = "robot") -> FleetScenario:
    """A single-robot scenario as a fleet of one robot ``name``: its scenario unchanged (seed,
    policy: ``none`` stays none, the others become ``independent``), its horizon (s) and seed."""
    return FleetScenario(
        name=scenario.name,
        robots=(FleetRobot(name, scenario),),
        policy="none" if scenario.policy == "none" else "independent",
        seed=scenario.seed,
        horizon=scenario.horizon,
        description=scenario.description,
    )


def _robot_document(sc: Scenario) -> dict[str, Any]:
    """A robot's scenario as the canonical single-robot document (through :func:`dump_scenario`)."""
    gm = sc.global_mission
    if gm.start_time != 0.0:
        sc = sc.with_changes(global_mission=GlobalMission(gm.missions, gm.initial_heading, 0.0))
    return tomllib.loads(dump_scenario(sc))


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
