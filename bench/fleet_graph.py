"""Benchmark of the fleet core: conflict zones of 50 robots x 100 segments, and delay propagation.

``python bench/fleet_graph.py [--repeats N]`` prints, as median wall times on this machine:

1. ``conflict_zones`` for 50 robots with 100 segments each (from a home outside, a random walk of
   3 m legs in a 100 m x 100 m bay, and back; footprint 0.45 m, margin 0.1 m);
2. ``build_graph`` on those zones (events, edges) — done once per plan;
3. ``propagate`` (forward + backward pass: release times and slack) on a 1,000-node graph, target
   ≤ 1 ms, against networkx on the same graph: its Bellman–Ford on negated lags from a super source
   (the oracle of tests/test_fleet_graph.py) and the same longest-path recursion written over
   networkx's own graph structure in its topological order;
4. ``release`` (one delay message: its node, the new propagation, the dependents), same graph.

The ~1,000-node graph is a fleet's: the fewest robots with 8 missions each through a 100 m x 100 m
bay that give ≥ 1,000 events, their zones and hand-offs the nominal plans respect (counts printed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import networkx as nx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from floor import median_time  # noqa: E402 - the benchmarks' one timing helper

from mecanum.fleet import (
    DelayMessage,
    GraphError,
    Handoff,
    LinearTiming,
    Route,
    build_graph,
    conflict_zones,
    propagate,
    release,
)


def home(k: int) -> np.ndarray:
    """Robot k's home (m): on a column at x = −100 m, 4 m apart, off the others' paths."""
    return np.array([-100.0, 4.0 * k])


def walk_fleet(n: int, segments: int, size: float, step: float, seed: int) -> list[Route]:
    """n robots: home → a random walk of ``segments − 2`` legs of about ``step`` m in a size x size bay
    → home; robot k leaves at k·300/n s, at 1 m/s; one mission per leg."""
    rng = np.random.default_rng(seed)
    routes = []
    for k in range(n):
        start = rng.uniform(0, size, 2)
        walk = np.clip(start + np.cumsum(rng.normal(0.0, step, (segments - 2, 2)), axis=0), 0, size)
        pts = np.vstack((home(k), start, walk, home(k)))
        pts = pts[np.concatenate(([True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6))]
        length = np.hypot(*np.diff(pts, axis=0).T).sum()
        routes.append(Route(f"R{k}", pts, LinearTiming.at_speed(length, 1.0, start=300.0 * k / n)))
    return routes


def station_fleet(n: int, legs: int, width: float, height: float, seed: int, speed: float = 1.2) -> list[Route]:
    """n robots, each from its home through ``legs − 1`` random stations of a width x height bay
    (x ≥ 0) and back home; one mission per leg; robot k leaves at k·300/n s."""
    rng = np.random.default_rng(seed)
    routes = []
    for k in range(n):
        pts = np.vstack((home(k), rng.uniform((0, 0), (width, height), (legs - 1, 2)), home(k)))
        length = np.hypot(*np.diff(pts, axis=0).T).sum()
        routes.append(Route(f"R{k}", pts, LinearTiming.at_speed(length, speed, start=300.0 * k / n)))
    return routes


def consistent_handoffs(fleet: list[Route]) -> list[Handoff]:
    """For robots 2k, 2k + 1: robot 2k + 1's first mission that nominally starts after robot 2k's
    mission 4 has arrived waits for that arrival (a hand-off the nominal plans respect)."""
    out = []
    for a, b in zip(fleet[0::2], fleet[1::2]):
        arrive = float(a.timing.time_at(a.stops[3])[0])
        s_from = np.concatenate(([0.0], b.stops[:-1]))
        starts = b.timing.time_at(s_from)[1]
        later = np.flatnonzero(starts >= arrive)
        if later.size:
            out.append(Handoff((a.name, 4), (b.name, int(later[0]) + 1)))
    return out


def nx_graph(graph) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(range(graph.size))
    for u, v, w in zip(graph.src.tolist(), graph.dst.tolist(), graph.lag.tolist()):
        if not g.has_edge(u, v) or g[u][v]["lag"] < w:
            g.add_edge(u, v, lag=w)
    return g


def nx_bellman_ford(g: nx.DiGraph, base: np.ndarray) -> np.ndarray:
    h = nx.DiGraph()
    h.add_weighted_edges_from(((u, v, -d["lag"]) for u, v, d in g.edges(data=True)), weight="w")
    h.add_weighted_edges_from((("S", v, -float(b)) for v, b in enumerate(base)), weight="w")
    dist = nx.single_source_bellman_ford_path_length(h, "S", weight="w")
    return np.array([-dist[v] for v in range(base.size)])


def nx_topological(g: nx.DiGraph, base: np.ndarray) -> np.ndarray:
    t = {}
    for v in nx.topological_sort(g):
        t[v] = max([float(base[v])] + [t[u] + d["lag"] for u, d in g.pred[v].items()])
    return np.array([t[v] for v in range(base.size)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    rep = args.repeats

    # 1-2. zones of 50 robots x 100 segments, and their graph
    routes = walk_fleet(50, 100, 100.0, 3.0, seed=1)
    conflict_zones(routes, 0.45, 0.1)  # warm up
    t_zones = median_time(lambda: conflict_zones(routes, 0.45, 0.1), max(rep // 20, 3))
    zones = conflict_zones(routes, 0.45, 0.1)
    visits = sum(len(z.visits) for z in zones)
    t_build = median_time(lambda: build_graph(routes, zones), max(rep // 40, 3))
    big = build_graph(routes, zones)
    built = f"{big.size} events, {big.src.size} edges"
    print(f"conflict_zones, 50 robots x 100 segments: {t_zones * 1e3:8.2f} ms  ({len(zones)} zones, {visits} visits)")
    print(f"build_graph on them:                      {t_build * 1e3:8.2f} ms  ({built})")

    # 3-4. a 1,000-node fleet graph
    for n_robots in range(4, 40):  # the smallest fleet of this kind with ≥ 1,000 events
        fleet = station_fleet(n_robots, 8, 100.0, 100.0, seed=2)
        fz = conflict_zones(fleet, 0.45, 0.1)
        handoffs = consistent_handoffs(fleet)
        while True:  # a hand-off awaited inside a zone another robot needs first is a cycle: drop it
            try:
                graph = build_graph(fleet, fz, handoffs)
                break
            except GraphError:
                handoffs = handoffs[:-1]
        if graph.size >= 1000:
            break
    rng = np.random.default_rng(3)
    delays = np.where(rng.random(graph.size) < 0.1, rng.exponential(5.0, graph.size), 0.0)
    propagate(graph, delays)  # compile / load from the cache
    t_prop = median_time(lambda: propagate(graph, delays), rep)
    g = nx_graph(graph)
    base = graph.nominal + delays
    ours = propagate(graph, delays).times
    assert np.allclose(nx_bellman_ford(g, base), ours, rtol=0, atol=1e-9)
    assert np.allclose(nx_topological(g, base), ours, rtol=0, atol=1e-9)
    t_bf = median_time(lambda: nx_bellman_ford(g, base), max(rep // 20, 3))
    t_topo = median_time(lambda: nx_topological(g, base), max(rep // 20, 3))
    msg = DelayMessage(100.0, fleet[3].name, 12.0)
    release(graph, msg, delays)
    t_rel = median_time(lambda: release(graph, msg, delays), rep)
    r = release(graph, msg, delays)
    print(f"graph: {graph.size} events, {graph.src.size} edges ({n_robots} robots, {len(fz)} zones, "
          f"{len(handoffs)} hand-offs)")
    print(f"propagate (times + slack):                {t_prop * 1e3:8.3f} ms  (target ≤ 1 ms)")
    print(f"  networkx Bellman-Ford, same graph:      {t_bf * 1e3:8.3f} ms  (x{t_bf / t_prop:,.0f})")
    print(f"  networkx topological recursion:         {t_topo * 1e3:8.3f} ms  (x{t_topo / t_prop:,.0f})")
    print(f"release (one message, {r.nodes.size} dependents):    {t_rel * 1e3:8.3f} ms")


if __name__ == "__main__":
    main()
