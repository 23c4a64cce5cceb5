"""The fleet dependency graph: propagation against networkx, monotonicity, slack, cycles, messages."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum.fleet import (
    DelayMessage,
    DependencyGraph,
    GraphError,
    Handoff,
    LinearTiming,
    PolygonZone,
    Route,
    build_graph,
    check_acyclic,
    conflict_zones,
    propagate,
    release,
)

SETTINGS = settings(max_examples=40, deadline=None)


@st.composite
def dags(draw, max_nodes: int = 40):
    """A random DAG whose node numbers are not a topological order, with lags, nominal times, delays."""
    n = draw(st.integers(1, max_nodes))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    rank = rng.permutation(n)  # node k sits at position rank[k] of a hidden order
    p = draw(st.floats(0.0, 0.5))
    a, b = np.triu_indices(n, k=1)
    keep = rng.random(a.size) < p
    pos_u, pos_v = a[keep], b[keep]
    inv = np.argsort(rank)
    src, dst = inv[pos_u], inv[pos_v]
    lag = np.where(rng.random(src.size) < 0.3, 0.0, rng.uniform(0.0, 20.0, src.size))
    nominal = rng.uniform(0.0, 100.0, n)
    delays = np.where(rng.random(n) < 0.5, 0.0, rng.exponential(5.0, n))
    return nominal, src, dst, lag, delays


def nx_longest(nominal, src, dst, lag, delays):
    """Release times by networkx: a super source S with an edge to every v of weight nominal + delay;
    longest paths as Bellman–Ford shortest paths on negated weights (an independent algorithm)."""
    g = nx.DiGraph()
    g.add_nodes_from(range(len(nominal)))
    for v, w in enumerate(np.asarray(nominal) + np.asarray(delays)):
        g.add_edge("S", v, w=-float(w))
    for u, v, w in zip(src.tolist(), dst.tolist(), lag.tolist()):
        if g.has_edge(u, v):
            w = max(w, -g[u][v]["w"])
        g.add_edge(u, v, w=-float(w))
    dist = nx.single_source_bellman_ford_path_length(g, "S", weight="w")
    return np.array([-dist[v] for v in range(len(nominal))]), g


@SETTINGS
@given(dags())
def test_release_times_are_networkx_longest_paths(case):
    nominal, src, dst, lag, delays = case
    graph = DependencyGraph.from_edges(nominal, src, dst, lag)
    want, _ = nx_longest(nominal, src, dst, lag, delays)
    got = propagate(graph, delays)
    np.testing.assert_allclose(got.times, want, rtol=0, atol=1e-9)
    assert got.end == pytest.approx(want.max(), abs=1e-9)
    assert np.all(got.slack >= -1e-9)


@SETTINGS
@given(dags())
def test_slack_is_the_backward_longest_path(case):
    nominal, src, dst, lag, delays = case
    graph = DependencyGraph.from_edges(nominal, src, dst, lag)
    got = propagate(graph, delays)
    _, g = nx_longest(nominal, src, dst, lag, delays)
    g.remove_node("S")
    # longest lag-path from v to anywhere (0 at v itself)
    tail = {}
    for v in reversed(list(nx.topological_sort(g))):
        tail[v] = max([0.0] + [-g[v][w]["w"] + tail[w] for w in g.successors(v)])
    want = got.end - np.array([tail[v] for v in range(len(nominal))]) - got.times
    np.testing.assert_allclose(got.slack, want, rtol=0, atol=1e-9)


@SETTINGS
@given(dags())
def test_zero_delay_reproduces_a_consistent_nominal_schedule_exactly(case):
    nominal, src, dst, lag, _ = case
    # make the nominal schedule consistent with the edges: the gated schedule of random times
    fixed = propagate(DependencyGraph.from_edges(nominal, src, dst, lag)).times
    graph = DependencyGraph.from_edges(fixed, src, dst, lag)
    assert graph.violations().size == 0
    np.testing.assert_array_equal(propagate(graph).times, fixed)
    np.testing.assert_array_equal(propagate(graph, np.zeros(graph.size)).times, fixed)


@SETTINGS
@given(dags(), st.integers(0, 2**32 - 1))
def test_more_delay_never_makes_a_time_earlier(case, seed):
    nominal, src, dst, lag, delays = case
    graph = DependencyGraph.from_edges(nominal, src, dst, lag)
    more = delays + np.random.default_rng(seed).exponential(3.0, delays.size) * (np.arange(delays.size) % 2)
    a, b = propagate(graph, delays), propagate(graph, more)
    assert np.all(b.times >= a.times)
    assert b.end >= a.end


@SETTINGS
@given(dags(), st.integers(0, 10**6), st.floats(0.0, 0.999))
def test_a_delay_within_the_slack_leaves_the_end_and_the_others_unchanged(case, pick, frac):
    nominal, src, dst, lag, delays = case
    graph = DependencyGraph.from_edges(nominal, src, dst, lag)
    base = propagate(graph, delays)
    v = pick % graph.size
    x = frac * base.slack[v]
    d = delays.copy()
    # v now happens x later (its own delay ≥ 0: times[v] − nominal[v] may round to −1e-14)
    d[v] = max(base.times[v] + x - nominal[v], 0.0)
    after = propagate(graph, d)
    assert after.times[v] == pytest.approx(base.times[v] + x, abs=1e-9)
    assert after.end == pytest.approx(base.end, abs=1e-9)
    g = nx.DiGraph(list(zip(src.tolist(), dst.tolist())))
    g.add_nodes_from(range(graph.size))
    descendants = nx.descendants(g, v)
    others = np.array([k for k in range(graph.size) if k != v and k not in descendants], dtype=int)
    np.testing.assert_array_equal(after.times[others], base.times[others])
    # and beyond the slack the end moves by exactly the excess
    d[v] = base.times[v] + base.slack[v] + 7.0 - nominal[v]
    assert propagate(graph, d).end == pytest.approx(base.end + 7.0, abs=1e-9)


def _cycle_in_message(message: str) -> list[str]:
    assert message.startswith("cycle: ")
    return message[len("cycle: "):].split(" → ")


@SETTINGS
@given(dags(max_nodes=30), st.integers(0, 10**6))
def test_a_planted_cycle_is_detected_and_named(case, pick):
    nominal, src, dst, lag, _ = case
    if src.size == 0:
        src, dst, lag = np.array([0]), np.array([0]), np.array([0.0])  # a self-loop is a cycle too
        nominal = nominal[:1]
    else:
        g = nx.DiGraph(list(zip(src.tolist(), dst.tolist())))
        u = src[pick % src.size]
        v = sorted(nx.descendants(g, u))[pick % len(nx.descendants(g, u))]
        src, dst, lag = np.append(src, v), np.append(dst, u), np.append(lag, 1.0)  # v → u closes a cycle
    labels = [f"ev{k}" for k in range(nominal.size)]
    with pytest.raises(GraphError) as err:
        DependencyGraph.from_edges(nominal, src, dst, lag, labels)
    names = _cycle_in_message(str(err.value))
    assert names[0] == names[-1]
    edges = set(zip(src.tolist(), dst.tolist()))
    nodes = [labels.index(x) for x in names]
    assert all((a, b) in edges for a, b in zip(nodes[:-1], nodes[1:]))


def test_check_acyclic_gives_a_topological_order():
    src, dst = np.array([2, 2, 0, 3]), np.array([0, 1, 1, 2])
    order = check_acyclic(4, src, dst).tolist()
    assert sorted(order) == [0, 1, 2, 3]
    assert all(order.index(a) < order.index(b) for a, b in zip(src, dst))


# ----------------------------------------------------------------------------------------------
# graphs of fleets


def crossing(start_b: float, speed: float = 1.0):
    """A along x, B along y, crossing at the origin; B leaves at ``start_b`` (s)."""
    a = Route("A", [[-10, 0], [10, 0]], LinearTiming.at_speed(20, speed))
    b = Route("B", [[0, -10], [0, 10]], LinearTiming.at_speed(20, speed, start=start_b))
    return [a, b]



def random_fleet(rng, n: int, gap: float = 0.0, speed=(0.5, 2.0)):
    """n robots from (-30, 4k) to (30, 4k) through 1–3 random points of [-10, 10]²: their starts and
    ends are off the others' paths; robot k leaves at k·gap (+ a random 0–10 s)."""
    routes = []
    for k in range(n):
        mid = rng.uniform(-10, 10, (rng.integers(1, 4), 2))
        pts = np.vstack(([-30.0, 4.0 * k], mid, [30.0, 4.0 * k]))
        length = np.hypot(*np.diff(pts, axis=0).T).sum()
        start = gap * k + rng.uniform(0, 10)
        routes.append(Route(f"R{k}", pts, LinearTiming.at_speed(length, rng.uniform(*speed), start=start)))
    return routes


def test_fleet_graph_nodes_and_edges():
    routes = crossing(30.0)
    zones = conflict_zones(routes, 0.5, 0.2)
    g = build_graph(routes, zones)
    assert set(g.labels) == {
        "A.mission 1 start", "A.mission 1 arrive", "B.mission 1 start", "B.mission 1 arrive",
        "zone 0 enter (A)", "zone 0 exit (A)", "zone 0 enter (B)", "zone 0 exit (B)",
    }
    edges = {(g.labels[u], g.labels[v]) for u, v in zip(g.src, g.dst)}
    assert ("zone 0 exit (A)", "zone 0 enter (B)") in edges
    assert [g.labels[k] for k in g.robot_events(0)] == [
        "A.mission 1 start", "zone 0 enter (A)", "zone 0 exit (A)", "A.mission 1 arrive"]
    assert g.violations().size == 0
    np.testing.assert_array_equal(propagate(g).times, g.nominal)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_zero_delay_reproduces_the_nominal_schedule_of_a_conflict_free_fleet(seed):
    rng = np.random.default_rng(seed)
    routes = random_fleet(rng, 4, gap=200.0)  # each starts after the previous one has finished
    g = build_graph(routes, conflict_zones(routes, 0.4, 0.1))
    assert g.violations().size == 0
    np.testing.assert_array_equal(propagate(g).times, g.nominal)


def test_a_simultaneous_crossing_is_gated_and_the_delay_reaches_the_other_robot():
    routes = crossing(0.0)  # both reach the crossing at the same time: the nominal plan collides
    g = build_graph(routes, conflict_zones(routes, 0.5, 0.2))
    assert g.violations().size == 1
    p = propagate(g)
    a_out, b_in = g.index("zone 0 exit (A)"), g.index("zone 0 enter (B)")
    assert p.times[b_in] == p.times[a_out]  # tie broken by robot order: A first, B waits
    r = release(g, DelayMessage(0.0, "A", 3.0))
    assert r.node == g.index("A.mission 1 start")
    moved = dict(zip(r.nodes.tolist(), (r.times - r.before).tolist()))
    assert moved[b_in] == pytest.approx(3.0)
    assert moved[g.index("B.mission 1 arrive")] == pytest.approx(3.0)
    assert g.index("B.mission 1 start") not in moved


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_release_names_exactly_the_dependents(seed):
    rng = np.random.default_rng(seed)
    routes = random_fleet(rng, 3, gap=5.0, speed=(1.0, 1.0))
    g = build_graph(routes, conflict_zones(routes, 0.3, 0.1))
    delays = np.where(rng.random(g.size) < 0.3, rng.exponential(2.0, g.size), 0.0)
    robot = routes[int(rng.integers(3))].name
    at = float(rng.uniform(0, 120))
    mine = g.robot_events(g.robot_names.index(robot))
    before = propagate(g, delays).times
    if not np.any(before[mine] >= at):
        with pytest.raises(GraphError, match="message.time"):
            release(g, DelayMessage(at, robot, 4.0), delays)
        return
    r = release(g, DelayMessage(at, robot, 4.0), delays)
    assert r.node == mine[before[mine] >= at][0]
    nxg = nx.DiGraph(list(zip(g.src.tolist(), g.dst.tolist())))
    nxg.add_nodes_from(range(g.size))
    assert set(r.nodes.tolist()) == nx.descendants(nxg, r.node) | {r.node}
    np.testing.assert_array_equal(r.times, propagate(g, r.delays).times[r.nodes])
    np.testing.assert_array_equal(r.before, before[r.nodes])
    assert r.delays[r.node] == 4.0


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_gated_zone_visits_never_overlap_under_random_delays(seed):
    rng = np.random.default_rng(seed)
    routes = random_fleet(rng, 5, speed=(1.0, 1.0))
    zones = conflict_zones(routes, 0.3, 0.1)
    g = build_graph(routes, zones)
    t = propagate(g, rng.exponential(3.0, g.size) * (rng.random(g.size) < 0.4)).times
    for z in zones:
        spans = []
        for k in range(len(z.visits)):
            enter = [i for i, e in enumerate(g.events) if e.zone == z.index and e.kind == "enter"][k]
            exits = [i for i, e in enumerate(g.events) if e.zone == z.index and e.kind == "exit"]
            spans.append((t[enter], t[exits[k]] if k < len(exits) else np.inf))
        for (a_in, a_out), (b_in, _) in zip(spans[:-1], spans[1:]):
            assert a_in <= a_out <= b_in


def test_handoff_edges_and_a_handoff_cycle_is_named():
    a = Route("A", [[0, 0], [10, 0], [10, 10]], LinearTiming.at_speed(20, 1.0))
    b = Route("B", [[50, 0], [60, 0], [60, 10]], LinearTiming.at_speed(20, 1.0, start=5.0))
    g = build_graph([a, b], (), [Handoff(("A", 1), ("B", 2))])
    u, v = g.index("A.mission 1 arrive"), g.index("B.mission 2 start")
    assert any(s == u and d == v and k == 1 for s, d, k in zip(g.src, g.dst, g.edge_kind))
    delays = np.zeros(g.size)
    delays[g.index("A.mission 1 arrive")] = 20.0  # A arrives at 30 s instead of 10 s
    p = propagate(g, delays)
    assert p.times[v] == pytest.approx(30.0)
    assert p.times[g.index("B.mission 2 arrive")] == pytest.approx(40.0)
    with pytest.raises(GraphError) as err:
        build_graph([a, b], (), [Handoff(("A", 2), ("B", 2)), Handoff(("B", 2), ("A", 1))])
    names = _cycle_in_message(str(err.value))
    assert names[0] == names[-1]
    assert "A.mission 2 arrive" in names and "B.mission 2 start" in names and "A.mission 1 start" in names


def test_a_handoff_against_the_zone_order_is_a_named_cycle():
    # A crosses first (t = 10 s); B crosses at 40 s; demanding that A's mission start after B has arrived
    routes = crossing(30.0)
    two = [Route("A", routes[0].points, routes[0].timing, None), routes[1]]
    b2 = Route("B", [[0, -10], [0, 10], [5, 10]], LinearTiming.at_speed(25, 1.0, start=30.0))
    with pytest.raises(GraphError, match=r"^cycle: .*zone 0 enter \(B\)"):
        build_graph([two[0], b2], conflict_zones([two[0], b2], 0.5, 0.2), [Handoff(("B", 1), ("A", 1))])


@pytest.mark.parametrize(
    "handoff, field",
    [(Handoff(("C", 1), ("B", 1)), r"handoffs\[0\]\.before: no robot named 'C'"),
     (Handoff(("A", 1), ("B", 3)), r"handoffs\[0\]\.after: B has no mission 3"),
     (Handoff(("A", 1), ("B", 1), lag=-1.0), r"handoffs\[0\]\.lag")],
)
def test_bad_handoffs_are_named(handoff, field):
    with pytest.raises(GraphError, match=field):
        build_graph(crossing(30.0), (), [handoff])


def test_two_robots_starting_in_one_zone_and_a_parked_robot_are_errors():
    # side by side 1 m apart, then apart
    a = Route("A", [[0, 0], [10, 0], [10, -20]], LinearTiming.at_speed(30, 1.0))
    b = Route("B", [[0, 1], [10, 1], [10, 20]], LinearTiming.at_speed(30, 1.0))
    with pytest.raises(GraphError, match="zone 0: B starts inside it, but A visits it first"):
        build_graph([a, b], conflict_zones([a, b], 0.4, 0.5))
    park = Route("P", [[-5, 5], [0, 0.2]], LinearTiming.at_speed(np.hypot(5, 4.8), 1.0))  # parks on A's path
    late = Route("A", [[-10, 0], [10, 0]], LinearTiming.at_speed(20, 1.0, start=50.0))
    with pytest.raises(GraphError, match="P ends its route inside it, before A's visit"):
        build_graph([park, late], conflict_zones([park, late], 0.4, 0.1))
    # parked last is fine: no exit event for it
    early = Route("A", [[-10, 0], [10, 0]], LinearTiming.at_speed(20, 1.0))
    fleet = [Route("P", park.points, LinearTiming.at_speed(park.length, 1.0, start=100.0)), early]
    g = build_graph(fleet, conflict_zones(fleet, 0.4, 0.1))
    assert "zone 0 exit (P)" not in g.labels and "zone 0 enter (P)" in g.labels


def test_messages_and_delays_are_checked():
    g = build_graph(crossing(30.0), ())
    with pytest.raises(GraphError, match="message.delay"):
        DelayMessage(0.0, "A", -1.0)
    with pytest.raises(GraphError, match="message.robot"):
        release(g, DelayMessage(0.0, "Z", 1.0))
    with pytest.raises(GraphError, match="message.node"):
        release(g, DelayMessage(0.0, "A", 1.0, node=g.index("B.mission 1 start")))
    with pytest.raises(GraphError, match=r"delays: shape must be \(4,\)"):
        propagate(g, np.zeros(3))
    with pytest.raises(GraphError, match="delays: must be finite"):
        propagate(g, np.full(4, np.nan))


def test_own_lags_keep_the_nominal_schedule_an_exact_fixed_point():
    # 4.954350870919409 + (50.45419583098643 − 4.954350870919409) rounds above 50.45419583098643
    t0, t1 = 4.954350870919409, 50.45419583098643
    assert t0 + (t1 - t0) > t1
    r = Route("A", [[0, 0], [10, 0]], LinearTiming(np.array([0.0, 0.0, 10.0]), np.array([0.0, t0, t1])))
    g = build_graph([r])
    assert g.nominal.tolist() == [t0, t1]
    np.testing.assert_array_equal(propagate(g).times, g.nominal)


def test_events_at_one_station_are_ordered_reach_before_leave():
    """A zone whose entry is exactly at a station: the robot enters it on reaching the station, so
    the entry comes before the arrival there (and the next start before the exit)."""
    r, m = 0.4, 0.1
    timing = LinearTiming(np.array([0.0, 10.0, 10.0, 20.0]), np.array([0.0, 10.0, 15.0, 25.0]))
    a = Route("A", [[0, 0], [10, 0], [20, 0]], timing)
    port = PolygonZone("port", ((10.5, -1), (12, -1), (12, 1), (10.5, 1)))  # inflated edge at x = 10 exactly
    zones = conflict_zones([a], r, m, [port])
    assert zones[0].visits[0].s_enter == 10.0
    g = build_graph([a], zones)
    assert [g.labels[k] for k in g.robot_events(0)] == [
        "A.mission 1 start", "port enter (A)", "A.mission 1 arrive", "A.mission 2 start", "port exit (A)",
        "A.mission 2 arrive"]
    own = [(g.labels[u], g.labels[v]) for u, v, k in zip(g.src, g.dst, g.edge_kind) if k == 0]
    assert ("port enter (A)", "A.mission 1 arrive") in own


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 8))
def test_zones_ordered_by_entry_time_never_make_a_cycle_without_handoffs(seed, n):
    """Each robot holds at most one zone at a time (zones overlapping on a route are merged) and
    every zone's visits are ordered by (entry time, robot): a cycle would need an entry before itself."""
    routes = random_fleet(np.random.default_rng(seed), n, speed=(0.3, 3.0))
    zones = conflict_zones(routes, 0.5, 0.3)
    g = build_graph(routes, zones)  # raises if there were a cycle
    for r in range(n):
        held = sorted((v.s_enter, v.s_exit) for z in zones for v in z.visits if v.robot == r)
        assert all(b[0] > a[1] for a, b in zip(held[:-1], held[1:]))
    assert g.size == sum(2 * len(z.visits) for z in zones) + 2 * sum(r.stops.size for r in routes)
