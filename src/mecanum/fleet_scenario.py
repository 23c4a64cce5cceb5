"""A fleet scenario: many robots, each with its own missions, one global mission (docs/fleet.md).

A fleet file is a single-robot scenario file whose ``[[missions]]`` are replaced by ``[[robots]]``:
each robot has a ``name``, its own ``[[robots.missions]]`` (the single-robot mission keys, plus
``after`` for a hand-off), optional overrides of the shared tables (``[robots.robot]``, …), its own
``[[robots.obstacles]]`` and ``[robots.random_obstacles]``; a ``[fleet]`` table holds the fleet's
policy, the zone margin, the message model and user zones. Each robot becomes a single-robot
:class:`~mecanum.scenario.Scenario` (the shared tables with its overrides), so every robot-level
rule is the single-robot one.

:func:`plan_fleet` derives what the engine and ``mecanum plan`` need: every robot's nominal plan,
its route, the conflict zones and the dependency graph (checked acyclic).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .fleet import DependencyGraph, DiscZone, Handoff, PolygonZone, Route, Zone, build_graph, conflict_zones
from .missions import NominalPlan, plan
from .scenario import SEED_MAX, Scenario

__all__ = [
    "FLEET_POLICIES",
    "FleetPolicy",
    "FleetRobot",
    "FleetScenario",
    "FleetPlan",
    "plan_fleet",
    "robot_seed",
]

#: Fleet policies: ``none`` (no re-planning: wait at dependencies, resume the plan's shape),
#: ``independent`` (each robot catches up its own delay, the paper's strategy per robot),
#: ``shared`` (and delays are told to the others, who re-plan to arrive when released).
FLEET_POLICIES = ("none", "independent", "shared")
FleetPolicy = Literal["none", "independent", "shared"]


def robot_seed(seed: int, index: int) -> int:
    """The seed of robot ``index`` (0-based) in a fleet run of seed ``seed``: the fleet's own seed for
    the first robot (so that a fleet of one is the single-robot run), a SeedSequence draw for the
    others (independent noise streams), in [0, 2**63 − 1]."""
    if index == 0:
        return int(seed)
    word = np.random.SeedSequence([int(seed), int(index)]).generate_state(1, np.uint64)[0]
    return int(word) & SEED_MAX


@dataclass(frozen=True, slots=True)
class FleetRobot:
    """One robot of a fleet.

    Attributes
    ----------
    name : str
        Unique in the fleet; events are labelled ``<name>.mission <i> …``.
    scenario : Scenario
        The robot alone: geometry, limits, controller, noise, its missions (its start pose is the
        first mission's start and the scenario's initial heading), its obstacles. Its ``seed`` and
        ``policy`` are set per run by the engine.
    """

    name: str
    scenario: Scenario


@dataclass(frozen=True, slots=True)
class FleetScenario:
    """Everything a fleet simulation needs, frozen.

    Attributes
    ----------
    name, description : str
    robots : tuple of FleetRobot
        At least one; names unique.
    handoffs : tuple of Handoff
        ``Handoff((A, i), (B, j), lag)``: B's mission j (1-based) starts only once A's mission i has
        arrived, plus ``lag`` (s).
    zones : tuple of DiscZone or PolygonZone
        User zones (tool ports, narrow aisles), exclusive like the zones found from the paths.
    margin : float
        Clearance (m) added to r_a + r_b between two robots' footprints (and to r_i around a user
        zone) when zones are derived; it must cover the tracking errors.
    policy : {"none", "independent", "shared"}
    message_latency : float
        Time (s) from a delay message's sending to its delivery.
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

    @property
    def names(self) -> tuple[str, ...]:
        """The robots' names, in order."""
        return tuple(r.name for r in self.robots)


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


def plan_fleet(fleet: FleetScenario) -> FleetPlan:
    """Plan every robot's missions, derive the conflict zones from the paths and build the graph.

    Raises :class:`~mecanum.fleet.GraphError` (a cycle, naming its events; an unknown hand-off
    robot or mission) or :class:`~mecanum.fleet.ZoneError`.
    """
    nominals = tuple(plan(r.scenario.global_mission, r.scenario.limits, r.scenario.geometry) for r in fleet.robots)
    routes = tuple(Route.from_plan(r.name, nm) for r, nm in zip(fleet.robots, nominals))
    radii = np.array([r.scenario.geometry.footprint_radius for r in fleet.robots], dtype=float)
    zones = conflict_zones(routes, radii, fleet.margin, fleet.zones) if len(routes) > 1 or fleet.zones else ()
    graph = build_graph(routes, zones, fleet.handoffs)
    return FleetPlan(nominals, routes, radii, tuple(zones), graph)
