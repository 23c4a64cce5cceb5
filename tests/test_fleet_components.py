"""The deciding pass a connected component of the graph at a time (``FleetCoordinator.run``) is the
one pass over all robots in time order (``advance(inf)``), decision for decision: on generated fleets
made of several groups that share no zone and no hand-off (grids of crossing shuttles and lattice
walks side by side, far apart, plus a hand-off inside a group), under every policy, with message
latency and loss, scripted blockages. And ``simulate_fleet`` with the tracking overlapping the
deciding pass (``workers=2``) gives the runs of one thread."""

from __future__ import annotations

import random

import numpy as np
from fleetgen import POLICIES, grid, walk
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mecanum.fleet.coordinator import FleetCoordinator
from mecanum.fleet.schema import parse_fleet
from mecanum.fleet.scenario import checked_plan
from mecanum.fleet.tracking import simulate_fleet


def _shifted(robots: list[dict], dx: float, tag: str) -> list[dict]:
    out = []
    for r in robots:
        r = {**r, "name": f"{tag}{r['name']}", "missions": [dict(m) for m in r["missions"]]}
        for m in r["missions"]:
            for key in ("start", "goal"):
                if key in m:
                    m[key] = [m[key][0] + dx, m[key][1]]
        out.append(r)
    return out


def groups_document(seed: int, groups: int, policy: str, latency: float, loss: float, blockages: int) -> dict:
    """``groups`` fleets (grids and walks by turns) 200 m apart in one document, robots interleaved
    so that a component's robots are not consecutive indices; a hand-off in the first group."""
    rnd = random.Random(seed)
    parts = []
    for g in range(groups):
        make = grid(2, 2, legs=3, spacing=2.5, seed=seed + g, blockages=blockages) if g % 2 == 0 else \
            walk(4, legs=4, size=2, lattice=2.5, seed=seed + g, blockages=blockages)
        parts.append(_shifted(make["robots"], 200.0 * g, f"g{g}"))
    robots = [r for tier in zip(*[p[:4] for p in parts]) for r in tier] + [r for p in parts for r in p[4:]]
    rnd.shuffle(robots)
    doc = grid(1, 1, policy=policy, latency=latency, loss=loss)
    doc["robots"] = robots
    first = parts[0]  # its second robot's mission 2 waits for its first robot's mission 1
    first[1]["missions"][1]["after"] = f"{first[0]['name']}.1"
    return doc


def _decisions(dec) -> tuple:  # type: ignore[no-untyped-def]
    return (dec.happened.tobytes(), dec.waits, dec.messages, dec.swaps, dec.last_sample, dec.deadlock, dec.unfinished,
            tuple(sorted(c) for c in dec.changes), tuple((p._kt, p._kp, p._kv) for p in dec.profiles), dec.events,
            dec.orders, tuple(dec.wait_time.tolist()))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**5), groups=st.integers(2, 4), policy=st.sampled_from(POLICIES),
       latency=st.sampled_from([0.0, 0.5, 2.0]), loss=st.sampled_from([0.0, 0.3]), blockages=st.integers(0, 2))
def test_components_one_at_a_time_decide_as_one_pass(seed, groups, policy, latency, loss, blockages):
    doc = groups_document(seed, groups, policy, latency, loss, blockages)
    fleet = parse_fleet(doc)
    problems, fplan = checked_plan(fleet)
    if problems:
        return
    co = FleetCoordinator(fleet, fleet.seed, fleet.policy, fplan)
    comps = co.components()
    seen: list[list[int]] = []
    by_parts = co.run(seen.append)
    one = FleetCoordinator(fleet, fleet.seed, fleet.policy, fplan)
    one.advance(float("inf"))
    whole = one.decisions()
    assert _decisions(by_parts) == _decisions(whole)
    # every robot once, in groups that never share a graph edge between two robots; at least a group apart
    assert sorted(i for c in seen for i in c) == list(range(len(fleet.robots))) and seen == comps
    assert len(comps) >= groups
    comp_of = {i: c for c, members in enumerate(comps) for i in members}
    g = fplan.graph
    assert all(comp_of[int(g.robot[u])] == comp_of[int(g.robot[v])] for u, v in zip(g.src, g.dst))


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**5), policy=st.sampled_from(POLICIES))
def test_tracking_overlapping_the_deciding_pass_gives_the_runs_of_one_thread(seed, policy):
    fleet = parse_fleet(groups_document(seed, 3, policy, 0.5, 0.2, 1))
    problems, fplan = checked_plan(fleet)
    if problems:
        return
    a = simulate_fleet(fleet, fplan=fplan, workers=1)
    b = simulate_fleet(fleet, fplan=fplan, workers=2)
    for ra, rb in zip(a.runs, b.runs):
        assert np.array_equal(ra.state, rb.state) and ra.outcome == rb.outcome
    assert (a.zones, a.waits, a.messages, a.swaps, a.min_separation, a.reference_clearance) == \
        (b.zones, b.waits, b.messages, b.swaps, b.min_separation, b.reference_clearance)
