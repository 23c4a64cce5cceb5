"""Fleets: many robots, one global mission, exclusive zones and the dependency graph that orders them.

The pure core (docs/fleet.md), exported here: :mod:`~mecanum.fleet.zones` derives the exclusive
zones and their nominal order of visits; :mod:`~mecanum.fleet.graph` builds the dependency graph of
events (own sequence, hand-offs, zone order), checks it acyclic and propagates delays through it.
Above it: :mod:`~mecanum.fleet.scenario` (fleet files and ``plan_fleet``),
:mod:`~mecanum.fleet.coordinator` (the deciding pass), :mod:`~mecanum.fleet.tracking` (the tracking
pass, ``simulate_fleet``) and :mod:`~mecanum.fleet.results`.
"""

from mecanum.fleet.graph import (
    DelayMessage,
    DependencyGraph,
    GraphError,
    Handoff,
    Propagation,
    Release,
    build_graph,
    check_acyclic,
    propagate,
    release,
)
from mecanum.fleet.zones import (
    DiscZone,
    LinearTiming,
    PolygonZone,
    Route,
    Visit,
    Zone,
    ZoneError,
    conflict_zones,
    segment_intervals,
    start_conflicts,
)

__all__ = [
    "DelayMessage",
    "DependencyGraph",
    "DiscZone",
    "GraphError",
    "Handoff",
    "LinearTiming",
    "PolygonZone",
    "Propagation",
    "Release",
    "Route",
    "Visit",
    "Zone",
    "ZoneError",
    "build_graph",
    "check_acyclic",
    "conflict_zones",
    "propagate",
    "release",
    "segment_intervals",
    "start_conflicts",
]
