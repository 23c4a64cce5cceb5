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

import bisect
import math
import numbers
import unicodedata
from dataclasses import dataclass, field
from collections.abc import Callable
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
from mecanum.fleet.graph import EDGE_KINDS
from mecanum.fleet.passes import no_collection
from mecanum.fleet.zones import TOUCH
from mecanum.model.missions import NominalPlan, plan
from mecanum.model.profiles import MotionLimits, PiecewiseProfile, plan_stop
from mecanum.model.sensors import CircleObstacle
from mecanum.scenario.problems import RANGES, SEED_MAX, TEXT_MAX, Range, ScenarioError, check_text, echo
from mecanum.scenario.spec import Scenario, estimate_run, infeasible_lines, unit_warnings
from mecanum.sim.lanes import sample_index

__all__ = [
    "FLEET_POLICIES",
    "FleetPolicy",
    "FleetRobot",
    "FleetScenario",
    "FleetPlan",
    "MAX_MARGIN",
    "MAX_LATENCY",
    "as_fleet",
    "fleet_problems",
    "fleet_warnings",
    "plan_fleet",
    "checked_plan",
    "robot_seed",
    "AT_GATE",
    "reached",
    "stop_point",
    "decision_sample",
    "decision_times",
    "effective_slack",
    "name_problems",
    "MARGIN_RANGE",
    "LATENCY_RANGE",
    "LOSS_RANGE",
    "START_TIME_RANGE",
    "LAG_RANGE",
    "ZONE_RADIUS_RANGE",
    "SEED_RANGE",
    "GRID_TOL",
    "robot_policy",
    "fleet_policy_problem",
]

#: Fleet policies: ``none`` (no re-planning: wait at dependencies, resume the plan's shape),
#: ``independent`` (each robot catches up its own delay, the paper's strategy per robot),
#: ``shared`` (and delays are told to the others, who re-plan to arrive when released),
#: ``reorder`` (shared, and two robots' visits of a zone swap at run time when the one due first
#: is predicted too late to make the other wait).
FLEET_POLICIES = ("none", "independent", "shared", "reorder")


def fleet_policy_problem(policy: object) -> str | None:
    """None when ``policy`` is one of :data:`FLEET_POLICIES`, else what it must be (``"must be one
    of none, independent, shared"``), for the caller to name the field and repeat the value: the
    one check of a fleet's policy."""
    return None if isinstance(policy, str) and policy in FLEET_POLICIES else f"must be one of {', '.join(FLEET_POLICIES)}"
FleetPolicy = Literal["none", "independent", "shared", "reorder"]
#: Largest zone margin (m).
MAX_MARGIN = 10.0
#: Largest message latency (s).
MAX_LATENCY = 1e4

#: The ranges of the fleet's own fields: zone margin (m), message latency (s) and loss, a robot's
#: start time (s), a hand-off's lag (s), a user zone's radius (m); the seed's is the scenario's.
MARGIN_RANGE = Range(0.0, MAX_MARGIN, "m")
LATENCY_RANGE = Range(0.0, MAX_LATENCY, "s")
LOSS_RANGE = Range(0.0, 1.0)
START_TIME_RANGE = Range(0.0, 1e7, "s")
LAG_RANGE = Range(0.0, 1e7, "s")
ZONE_RADIUS_RANGE = RANGES["radius"]
#: Relative tolerance of "start_time is a multiple of the sample time".
GRID_TOL = 1e-9


#: A zone margin below this (m) gets a warning: it leaves no room for the tracking error.
MARGIN_WARN = 0.1


def name_problems(p: list[str], table: str, i: int, name: object, limit: int, seen: dict[str, int]) -> str | None:
    """Check the name of entry ``i`` of ``table`` (``robots``, ``fleet.zones``): a text of at most
    ``limit`` characters without control characters, not empty, not the name of an earlier entry
    (``seen``: name → index, updated with a good name; nor one that differs from an earlier name only
    in case or Unicode normalisation, :func:`name_key`). Appends the problem to ``p`` and returns its
    kind — ``"text"`` (not such a text), ``"empty"``, ``"taken"`` — or None for a good name."""
    path, before = f"{table}[{i}].name", len(p)
    check_text(p, path, name, limit)
    if len(p) > before:
        return "text"
    if not name.strip():  # type: ignore[union-attr]
        p.append(f"{path}: must not be empty")
        return "empty"
    if name in seen:
        p.append(f"{path}: {echo(name)} is already the name of {table}[{seen[name]}]")  # type: ignore[index]
        return "taken"
    folded = _FOLDED + name_key(name)  # type: ignore[arg-type]
    if folded in seen:  # the same name to a reader: differs only in case or Unicode normalisation
        p.append(f"{path}: {echo(name)} differs from the name of {table}[{seen[folded]}] only in case or Unicode "
                 "form; names must differ to a reader")
        return "taken"
    seen[name] = i  # type: ignore[index]
    seen[folded] = i
    return None


#: The prefix of the folded names :func:`name_problems` keeps in ``seen`` beside the names as
#: written (a control character: never part of a name, which refuses them).
_FOLDED = "\x00"


def name_key(name: str) -> str:
    """A name as a reader tells names apart: NFC-normalised and case-folded."""
    return unicodedata.normalize("NFC", name).casefold()


def robot_seed(seed: int, index: int) -> int:
    """The seed of robot ``index`` (0-based) in a fleet run of seed ``seed``: the fleet's own seed for
    the first robot (so that a fleet of one is the single-robot run), a SeedSequence draw for the
    others (independent noise streams), in [0, 2**63 − 1]."""
    if index == 0:
        return int(seed)
    word = np.random.SeedSequence([int(seed), int(index)]).generate_state(1, np.uint64)[0]
    return int(word) & SEED_MAX


def robot_horizon(horizon: float | None, start: float, first: float, sample_time: float) -> float | None:
    """A robot's own horizon (s, from its start) under the fleet's ``horizon`` (s, on the fleet's
    clock from the first robot's start ``first``): what is left of it at the robot's ``start`` (s),
    at least one sample (``sample_time``, s: a robot starting after the fleet's horizon runs one
    sample); None with no horizon."""
    if horizon is None:
        return None
    return max(float(horizon) - (float(start) - float(first)), float(sample_time))


def robot_policy(policy: str) -> str:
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
    policy : {"none", "independent", "shared", "reorder"}
    message_latency : float
        Time (s, in [0, 1e4]) from a delay message's sending to its delivery.
    message_loss : float
        Probability in [0, 1] that a message is lost (drawn per message from the run's seed).
    seed : int
        The run's seed; robot i's noise uses :func:`robot_seed`.
    horizon : float or None
        Simulated span (s) of the fleet, on its clock from the first robot's start (each robot's
        own horizon is what is left of it at its start, :func:`robot_horizon`); ``None``: until every
        robot has completed.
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
        (seed :func:`robot_seed`, policy ``none`` or ``catch-up``, the horizon (s):
        :func:`robot_horizon`).
        """
        unknown = [k for k in changes if k not in FleetScenario.__dataclass_fields__]
        if unknown:
            raise TypeError(f"with_changes: unknown field(s) {', '.join(unknown)}")
        new = {k: changes.get(k, getattr(self, k)) for k in FleetScenario.__dataclass_fields__}
        per_robot: dict[str, object] = {}
        if "seed" in changes and SEED_RANGE.problem(changes["seed"]) is None:
            per_robot["seed"] = True
        if "policy" in changes and fleet_policy_problem(changes["policy"]) is None:
            per_robot["policy"] = robot_policy(str(changes["policy"]))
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
                    first = min(x.scenario.global_mission.start_time for x in self.robots)
                    kw["horizon"] = robot_horizon(per_robot["horizon"], r.scenario.global_mission.start_time,  # type: ignore[arg-type]
                                                  first, r.scenario.controller.sample_time)
                try:
                    robots.append(FleetRobot(r.name, r.scenario.with_changes(**kw)))
                except ScenarioError as err:
                    raise ScenarioError([f"robots[{i}].{p}" for p in err.problems]) from None
            new["robots"] = tuple(robots)
        return FleetScenario(**new)  # type: ignore[arg-type]


SEED_RANGE = RANGES["seed"]


def _int_or(value: object) -> int:
    return int(value) if isinstance(value, numbers.Integral) and not isinstance(value, bool) else 0


def _fleet_budget_problems(fleet: FleetScenario) -> list[str]:
    """The fleet-wide budget: the samples of every robot's run together (each robot's own span from
    its start, :func:`~mecanum.scenario.spec.estimate_run`; waits at gates come on top) against
    ``[budget] max_fleet_samples`` (the smallest the robots have)."""
    est = [estimate_run(r.scenario).samples for r in fleet.robots]
    budget = min(r.scenario.budget.max_fleet_samples for r in fleet.robots)
    total = float(sum(est))
    if total <= budget:
        return []
    worst = int(np.argmax(est))
    need = math.ceil(total)
    fix = (f"to allow it: [budget] max_fleet_samples = {need}" if need <= RANGES["max_fleet_samples"].hi
           else "more than [budget] max_fleet_samples can allow: shorten the runs or split the fleet")
    return [f"budget.max_fleet_samples: the robots' runs need {total:,.0f} samples together (the most "
            f"robots[{worst}] {fleet.robots[worst].name}: {est[worst]:,.0f}), over the budget of {budget:,} samples of a "
            f"fleet run (≈ 100 bytes each); {fix}"]


def _fleet_object_problems(fleet: FleetScenario) -> list[str]:
    """Every problem of a built :class:`FleetScenario`, named by the file's fields."""
    p: list[str] = []
    check_text(p, "name", fleet.name, TEXT_MAX["name"])
    check_text(p, "description", fleet.description, TEXT_MAX["description"], "\t\n")
    msg = SEED_RANGE.problem(fleet.seed)
    if msg is not None:
        p.append(f"seed: {msg}")
    if fleet.horizon is not None and (msg := RANGES["horizon"].problem(fleet.horizon)) is not None:
        p.append(f"horizon: {msg}")
    elif fleet.horizon is not None and fleet.robots and all(isinstance(r, FleetRobot) for r in fleet.robots):
        ts = max(r.scenario.controller.sample_time for r in fleet.robots)
        if fleet.horizon < ts:
            p.append(f"horizon: must be at least the sample time ({ts:g} s), got {echo(fleet.horizon)}")
    if (problem := fleet_policy_problem(fleet.policy)) is not None:
        p.append(f"fleet.policy: {problem}, got {echo(fleet.policy)}")
    for key, rng in (("margin", MARGIN_RANGE), ("message_latency", LATENCY_RANGE), ("message_loss", LOSS_RANGE)):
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
        if name_problems(p, "robots", i, r.name, TEXT_MAX["name"], seen) is None:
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
    if fleet.robots and len(sample_times) == len(fleet.robots):
        p += _fleet_budget_problems(fleet)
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
        if (msg := LAG_RANGE.problem(h.lag)) is not None:
            p.append(f"handoffs[{k}].lag: {msg}")
    zone_names: dict[str, int] = {}
    for k, z in enumerate(fleet.zones):
        if not isinstance(z, (DiscZone, PolygonZone)):
            p.append(f"fleet.zones[{k}]: must be a DiscZone or a PolygonZone, got {echo(z)}")
            continue
        name_problems(p, "fleet.zones", k, z.name, TEXT_MAX["label"], zone_names)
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
    with no_collection():
        nominals, routes, radii = _routes(fleet)
        zones, graph = _zones_and_graph(fleet, routes, radii, nominals)
        return FleetPlan(nominals, routes, radii, zones, graph)


def fleet_problems(fleet: FleetScenario) -> list[str]:
    """The problems only planning finds, one line each: start poses closer than r_a + r_b + margin
    (m), a cycle of the dependency graph (naming its events), zones that cannot be ordered.

    Empty when :func:`plan_fleet` succeeds and every start is apart.
    """
    return checked_plan(fleet)[0]


# --- gates: where a robot must decide, braking with its own limits ----------------------------------

#: Position tolerance (m, relative to max(1, |s|)) of "the reference is at the gate".
AT_GATE = 1e-9


def reached(p: PiecewiseProfile, s: float) -> bool:
    """Whether progress profile ``p`` gets to ``s`` (m, to :data:`AT_GATE`)."""
    return p.p_end >= s - AT_GATE * max(1.0, abs(s))


def stop_point(p: PiecewiseProfile, limits: MotionLimits, t: float) -> float:
    """Where (m) the reference ``p`` comes to rest if it brakes with ``limits`` from time ``t`` (s)."""
    s, v, a = p.state3(t)
    if not limits.jerk_limited:
        v = max(v, 0.0)
        return s + v * v / (2.0 * limits.d_max)
    return plan_stop(t, s, v, a, limits).p_end


def decision_sample(p: PiecewiseProfile, limits: MotionLimits, t0: float, ts: float, s_g: float, lo: int,
                    budget: int) -> int | None:
    """The robot's decision point for a gate at progress ``s_g`` (m): the last of its samples
    (t0 + k ts, s) from ``lo`` on from which braking with ``limits`` still stops before the gate
    (``lo`` itself when that is already past); None when its reference does not get there, or
    comes to rest there and stays, or rests there for more than ``budget`` samples. The one rule of
    where a gate is decided: the coordinator gates there, ``plan`` measures slack there."""
    tol = AT_GATE * max(1.0, abs(s_g))
    if not reached(p, s_g) or (p.rests_at_end and p.p_end <= s_g + tol):
        return None  # it does not get there, or it comes to rest there and stays: nothing to decide

    def stop_end(k: int) -> float:
        return stop_point(p, limits, t0 + ts * k)

    if stop_end(lo) > s_g + tol:
        return lo
    if not limits.jerk_limited:
        guess = _crossing(p, s_g, limits.d_max, t0 + ts * lo)
        if guess is not None:  # the crossing of s + v²/(2 d) = s_g in closed form: check ±1 sample
            k = max(int(math.floor((guess - t0) / ts)), lo)
            if k > lo and stop_end(k) > s_g + tol:  # rounding put the crossing a sample late
                if k - 1 == lo or stop_end(k - 1) <= s_g + tol:
                    return k - 1
                # more than one: the closed form passed a stop at the gate to rounding — searched below
            elif stop_end(k + 1) <= s_g + tol:  # at rest at the gate until it leaves: when (within budget)?
                return _last_before(stop_end, s_g + tol, k + 1, k + budget + 1)
            else:
                return k
    first, last = p.time_at(s_g)
    t_hi = float(last) if math.isfinite(float(last)) else float(first)
    hi = max(sample_index(t_hi, t0, ts) + 1, lo + 1)
    while stop_end(hi) <= s_g + tol:  # rests exactly at the gate on a sample: look further
        if hi - lo > budget:
            return None
        hi = lo + 2 * (hi - lo)
    while hi - lo > 1:  # stop_end is non-decreasing in time: the last sample that still stops in time
        mid = (lo + hi) // 2
        if stop_end(mid) <= s_g + tol:
            lo = mid
        else:
            hi = mid
    return lo


def _last_before(stop_end: Callable[[int], float], limit: float, lo: int, top: int) -> int | None:
    """The sample before the first one in (``lo``, ``top``] whose stop point (m, non-decreasing in
    the sample) passes ``limit`` (m), given ``stop_end(lo) <= limit``; None when none does. Searched
    by doubling steps, then halving: a robot at rest at a gate for a long while costs a few dozen
    evaluations, not one per sample."""
    step = 1
    while True:
        hi = min(lo + step, top)
        if stop_end(hi) > limit:
            break
        if hi == top:
            return None
        lo, step = hi, 2 * step
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if stop_end(mid) <= limit:
            lo = mid
        else:
            hi = mid
    return lo


def _crossing(p: PiecewiseProfile, s_g: float, d: float, t_from: float) -> float | None:
    """First time ≥ ``t_from`` (s) at which a trapezoid profile's stopping point s + v²/(2 d) (m)
    reaches ``s_g`` (m), solved per phase (a quadratic in the time into the phase); None if never
    within the profile (it then holds its end)."""
    kt, kp, kv, acc = p._kt, p._kp, p._kv, p.accelerations
    for i in range(max(bisect.bisect_right(kt, t_from) - 1, 0), len(acc)):
        t1 = kt[i + 1]
        if t1 < t_from:
            continue
        v1 = max(kv[i + 1], 0.0)
        if kp[i + 1] + v1 * v1 / (2.0 * d) < s_g:
            continue
        t0, v0, a = kt[i], kv[i], acc[i]
        # f(τ) = p0 + v0 τ + a τ²/2 + (v0 + a τ)²/(2 d) − s_g = A τ² + B τ + C
        A = 0.5 * a + a * a / (2.0 * d)
        B = v0 + a * v0 / d
        C = kp[i] + v0 * v0 / (2.0 * d) - s_g
        if C >= 0.0:
            return max(t0, t_from)
        if abs(A) < 1e-300:  # braking at d exactly: the stop point is constant to rounding, B ≈ 0
            tau = min(-C / B, t1 - t0) if B > 0 else 0.0
        else:
            disc = max(B * B - 4.0 * A * C, 0.0)
            roots = [(-B + sgn * math.sqrt(disc)) / (2.0 * A) for sgn in (1.0, -1.0)]
            good = [r for r in roots if 0.0 <= r <= (t1 - t0) * (1 + 1e-12) + 1e-12]
            tau = min(good) if good else (t1 - t0)
        return max(t0 + tau, t_from)
    return None


def decision_times(fleet: FleetScenario, fplan: FleetPlan | None = None) -> np.ndarray:
    """Per graph event, when its robot on its nominal reference reaches the decision point of the
    event as a gate (s, :func:`decision_sample`): the time by which every other robot's event the
    gate waits on (+ lag) must have happened for the robot to go on without braking. NaN for an
    event no other robot's event gates. The effective slack of a dependency u → v is
    ``decision_times[v] − (nominal[u] + lag)``: with no delay a robot waits exactly where one is negative."""
    fp = plan_fleet(fleet) if fplan is None else fplan
    g = fp.graph
    out = np.full(g.size, math.nan)
    cross = (g.edge_kind != EDGE_KINDS.index("own")) & (g.robot[g.src] != g.robot[g.dst])
    for v in sorted(set(g.dst[cross].tolist())):
        i = int(g.robot[v])
        sc, nominal = fleet.robots[i].scenario, fp.nominals[i]
        t0, ts = sc.global_mission.start_time, sc.controller.sample_time
        k = decision_sample(nominal.progress, sc.limits, t0, ts, g.events[v].s, 0, sc.budget.max_samples - 1)
        if k is not None:
            out[v] = t0 + ts * k
    return out


def effective_slack(fleet: FleetScenario, fplan: FleetPlan | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per edge of the fleet's graph: its effective slack (s) — the dependent robot's decision time
    (:func:`decision_times`; the event's nominal time where it is no gate) minus when the event it
    waits for nominally happens, plus lag — and the least start-time delay (s, a multiple of the
    dependent robot's sample time) that makes a negative one 0. NaN and 0 for a robot's own edges.
    The one rule behind ``plan``'s effective slack and ``validate``'s braking warnings."""
    fp = plan_fleet(fleet) if fplan is None else fplan
    g = fp.graph
    decide = decision_times(fleet, fp)
    effective = np.full(g.src.size, math.nan)
    shift = np.zeros(g.src.size)
    for e in range(g.src.size):
        u, v = int(g.src[e]), int(g.dst[e])
        if g.robot[u] == g.robot[v]:
            continue
        at = decide[v] if math.isfinite(decide[v]) else g.nominal[v]
        effective[e] = float(at - (g.nominal[u] + g.lag[e]))
        if effective[e] < -1e-9:
            ts = fleet.robots[int(g.robot[v])].scenario.controller.sample_time
            shift[e] = math.ceil(-effective[e] / ts - 1e-9) * ts
    return effective, shift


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
        out += [f"robots[{i}].{line}" for line in infeasible_lines(nm, fleet.robots[i].name)]
    for i, r in enumerate(fleet.robots):
        out += [f"robots[{i}].{line}" for line in unit_warnings(r.scenario)]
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
    out += _braking_warnings(fleet, fleet_plan, set(g.violations().tolist()))
    return out


def _braking_warnings(fleet: FleetScenario, fleet_plan: FleetPlan, broken: set[int]) -> list[str]:
    """The dependencies the nominal schedules keep, but not at the dependent robot's decision point
    (:func:`effective_slack`): it must start braking for the gate before the event it waits for has
    happened, so it stops and waits though the order holds at the gate itself."""
    g = fleet_plan.graph
    effective, shift = effective_slack(fleet, fleet_plan)
    out = []
    for e in np.flatnonzero(shift > 0).tolist():
        if e in broken:
            continue
        u, v = int(g.src[e]), int(g.dst[e])
        ready = float(g.nominal[u] + g.lag[e])
        out.append(
            f"{g.labels[v]}: {fleet.robots[int(g.robot[v])].name} reaches its decision point for it at "
            f"{ready + effective[e]:.3f} s, {-effective[e]:.3f} s before {g.labels[u]} ({g.nominal[u]:.3f} s"
            f"{f' + lag {g.lag[e]:g} s' if g.lag[e] else ''}): braking with its own limits it will stop and wait; "
            f"start it {shift[e]:.2f} s later to keep the schedule"
        )
    return out


# --- the file format ----------------------------------------------------------------------------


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


