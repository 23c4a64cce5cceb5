"""Fleets: conflict zones from the robots' paths and the dependency graph that orders them.

The pure core the fleet engine stands on (docs/fleet.md): :mod:`~mecanum.fleet.zones` derives the
exclusive zones and their nominal order of visits; :mod:`~mecanum.fleet.graph` builds the
dependency graph of events (own sequence, hand-offs, zone order), checks it acyclic and propagates
delays through it (release times as longest paths, slack).
"""

from .graph import (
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
from .zones import (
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
