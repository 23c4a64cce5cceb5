"""Run-time re-ordering of zone visits (issue 23, the ``reorder`` policy).

- :class:`~mecanum.fleet.reorder.ZoneOrders` against networkx: a swap is made exactly when the
  swapped graph (built independently from the new order) is acyclic, its order stays a topological
  order, and a refused swap changes nothing;
- the crossing of the issue: the robot due first is blocked, the other is on time; ``reorder``
  lets the punctual one through first, costs the late one nothing, records the swap;
- with no swap, ``reorder`` is ``shared`` sample for sample (its reports change no decision);
- the guarantees on generated fleets are tests/test_fleet_safety.py's, under every policy.
"""

from __future__ import annotations

import json
import math
import random

import networkx as nx
import numpy as np
import pytest
from fleetgen import fleet_document, grid, walk
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_fleet_engine import _random_fleet, _robot
from test_fleet_safety import _check_run
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.fleet.reorder import ZoneOrders
from mecanum.fleet.scenario import FleetScenario, checked_plan
from mecanum.fleet.schema import dump_fleet, parse_fleet
from mecanum.fleet.tracking import simulate_fleet
from mecanum.model.sensors import Blockage


def _edges_of(orders: ZoneOrders, seqs: dict[int, list[tuple[int, int | None]]]) -> set[tuple[int, int]]:
    """The graph of an order, built from scratch: the own and hand-off edges, and per zone exit → next entry."""
    g = orders.graph
    edges = {(int(u), int(v)) for u, v, k in zip(g.src, g.dst, g.edge_kind) if k != 2}
    for seq in seqs.values():
        edges |= {(a[1], b[0]) for a, b in zip(seq[:-1], seq[1:]) if a[1] is not None}
    return edges


def _is_topological(pos: list[int], edges: set[tuple[int, int]]) -> bool:
    return all(pos[u] < pos[v] for u, v in edges)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), kind=st.sampled_from(["grid", "walk"]), tries=st.integers(1, 60))
def test_zone_orders_swap_exactly_when_the_swapped_graph_is_acyclic(seed, kind, tries):
    doc = grid(3, 3, legs=3, spacing=2.5, seed=seed) if kind == "grid" else walk(5, legs=6, size=2, lattice=2.5, seed=seed)
    problems, fplan = checked_plan(parse_fleet(doc))
    if problems:
        return
    orders = ZoneOrders(fplan.graph)
    enters = [e for seq in orders.seq.values() for e, _ in seq]
    rnd = random.Random(seed)
    made = 0
    for _ in range(tries):
        if not enters:
            break
        e = rnd.choice(enters)
        z, j = orders.where[e]
        before = {k: list(v) for k, v in orders.seq.items()}
        pos_before = list(orders.pos)
        # the oracle: the new order by hand, its graph from scratch, networkx's verdict
        trial = {k: list(v) for k, v in before.items()}
        legal = j > 0 and trial[z][j - 1][1] is not None and trial[z][j][1] is not None and \
            fplan.graph.robot[trial[z][j - 1][0]] != fplan.graph.robot[e]
        if legal:
            trial[z][j - 1], trial[z][j] = trial[z][j], trial[z][j - 1]
        acyclic = legal and nx.is_directed_acyclic_graph(nx.DiGraph(list(_edges_of(orders, trial))))
        changed = orders.swap(e)
        assert (changed is not None) == acyclic
        if changed is None:
            assert orders.seq == before and orders.pos == pos_before  # a refused swap changes nothing
        else:
            made += 1
            assert orders.seq == trial
            assert orders.where[e] == (z, j - 1)
        now = _edges_of(orders, orders.seq)
        assert set(orders.edges()) == now  # the adjacency is the order's graph
        assert _is_topological(orders.pos, now)  # and pos a topological order of it
        assert sorted(orders.pos) == list(range(len(orders.pos)))
    assert orders.swaps == made


def test_a_swap_that_would_close_a_cycle_is_refused_naming_nothing_changed():
    # A visits zone X then zone Y; B visits Y then X: with A first at X and B first at Y, moving B
    # ahead of A at X as well as A ahead of B at Y would make each wait for the other's exit
    a = _robot("A", [((0.0, 0.0), 0.0, 30.0, 30.0)])
    b = _robot("B", [((25.0, -5.0), math.pi / 2, 10.0, 12.0), ((25.0, 5.0), math.pi, 20.0, 20.0),
                     ((5.0, 5.0), -math.pi / 2, 10.0, 12.0)])
    fplan = checked_plan(FleetScenario("loop", (a, b)))[1]
    orders = ZoneOrders(fplan.graph)
    pairs = [seq for seq in orders.seq.values() if len(seq) == 2]
    assert len(pairs) == 2
    first = orders.swap(pairs[0][1][0])  # one swap alone is fine
    assert first is not None
    second = pairs[1]
    snapshot = ({k: list(v) for k, v in orders.seq.items()}, list(orders.pos))
    assert orders.swap(second[1][0]) is None  # both swapped: each visit waits for the other robot's later one
    assert ({k: list(v) for k, v in orders.seq.items()}, list(orders.pos)) == snapshot


def _crossing(block: float):
    a = _robot("A", [((0.0, 0.0), 0.0, 40.0, 35.0)], [Blockage(5.0, block, "A stop")])
    b = _robot("B", [((20.0, -20.0), math.pi / 2, 40.0, 36.0)])
    return FleetScenario("crossing", (a, b))


def test_the_punctual_robot_goes_first_when_the_one_due_first_is_blocked():
    fleet = _crossing(12.0)
    shared = simulate_fleet(fleet, policy="shared")
    reorder = simulate_fleet(fleet, policy="reorder")
    (z_shared,), (z_reorder,) = shared.zones, reorder.zones
    assert [v.robot for v in z_shared.visits] == ["A", "B"]  # the nominal order: B waits for A
    assert shared.waits and shared.waits[0].robot == "B"
    (sw,) = reorder.swaps
    assert (sw.zone, sw.first, sw.then) == (z_reorder.name, "B", "A")
    assert [v.robot for v in z_reorder.visits] == ["B", "A"]  # granted in the new order
    b_visit, a_visit = z_reorder.visits
    assert b_visit.exit <= a_visit.enter  # one at a time
    assert not reorder.waits
    late = {p: [r.outcome.lateness for r in res.runs] for p, res in (("shared", shared), ("reorder", reorder))}
    assert late["reorder"][0] == pytest.approx(late["shared"][0], abs=1e-9)  # A loses nothing
    assert late["reorder"][1] < late["shared"][1] - 5.0  # B is spared its wait
    assert reorder.runs[1].outcome.lateness <= 1e-6
    # the predicted gain is B's wait under shared, to the braking and restart it saves
    (w,) = shared.waits
    assert sw.predicted_gain == pytest.approx(w.until - w.since, abs=1.0)
    assert reorder.lateness <= shared.lateness + 1e-9  # never at the cost of the global mission
    assert reorder.min_clearance >= 0.0 and reorder.reference_clearance >= -1e-6


def test_a_short_blockage_makes_no_swap():
    # blocked so briefly that B could not pass and leave before A's decision point: no swap, no loss
    fleet = _crossing(1.0)
    reorder, shared = simulate_fleet(fleet, policy="reorder"), simulate_fleet(fleet, policy="shared")
    assert reorder.swaps == ()
    for x, y in zip(reorder.runs, shared.runs):
        assert np.array_equal(x.state, y.state)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), n=st.integers(2, 5))
def test_reorder_without_a_swap_is_shared_sample_for_sample(data, n):
    fleet = _random_fleet(data, n)
    if fleet is None:
        return
    reorder = simulate_fleet(fleet, policy="reorder")
    if reorder.swaps:  # swapped: the run is checked by the safety tests, and here for order
        for z in reorder.zones:
            done = [v for v in z.visits if math.isfinite(v.enter)]
            for p, q in zip(done[:-1], done[1:]):
                if p.robot != q.robot:
                    assert q.enter >= p.exit - 1e-9
        return
    shared = simulate_fleet(fleet, policy="shared")
    assert reorder.waits == shared.waits
    for x, y in zip(reorder.runs, shared.runs):
        assert np.array_equal(x.state, y.state)


def test_reorder_through_the_cli_lists_its_swaps(tmp_path):
    fleet = _crossing(12.0)
    path = tmp_path / "crossing.toml"
    path.write_text(dump_fleet(fleet), encoding="utf-8")
    out = CliRunner().invoke(app, ["simulate", str(path), "--policy", "reorder", "--out", str(tmp_path / "o")])
    assert out.exit_code == 0, out.output
    assert "swap" in out.output
    summary = json.loads((tmp_path / "o" / "fleet_summary.json").read_text(encoding="utf-8"))
    assert summary["policy"] == "reorder"
    (sw,) = summary["swaps"]
    assert (sw["first"], sw["then"]) == ("B", "A") and sw["predicted_gain"] > 5.0
    assert [v["robot"] for v in summary["zones"][0]["visits"]] == ["B", "A"]
    report = (tmp_path / "o" / "fleet_report.md").read_text(encoding="utf-8")
    assert "## Re-ordered visits" in report and "B before A" in report
    assert (tmp_path / "o" / "fleet_gantt.png").stat().st_size > 0
    # the same file under shared: no swaps, an empty list
    out = CliRunner().invoke(app, ["simulate", str(path), "--policy", "shared", "--no-plots", "--out", str(tmp_path / "s")])
    assert out.exit_code == 0, out.output
    assert json.loads((tmp_path / "s" / "fleet_summary.json").read_text(encoding="utf-8"))["swaps"] == []


def test_reorder_as_the_fleet_files_policy(tmp_path):
    doc = fleet_document([{"name": "A", "missions": [{"start": [0.0, 0.0], "goal": [10.0, 0.0], "duration": 12.0}]}],
                         policy="reorder")
    assert parse_fleet(doc).policy == "reorder"


def test_a_swap_behind_an_exit_nobody_waited_for_yet_still_opens_the_gate():
    # fab-fleet-delays, seed 162 (found by its 1,000-run study): T1 went ahead of M2 at zone 8 and was
    # then to wait for M2's previous visit's exit — one M2 had already done, but no gate had waited on
    # it, so the pass had not recorded it: T1 was held for ever. An exit that becomes a dependency by a
    # swap is taken as happened when its robot's reference has done it.
    from mecanum.fleet.schema import load_fleet

    res = simulate_fleet(load_fleet("fab-fleet-delays"), seed=162, policy="reorder")
    assert res.swaps
    assert not res.unfinished and not res.failures and res.completed
    assert all(math.isfinite(w.until) for w in res.waits)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), robots=st.integers(3, 8), blockages=st.integers(1, 3),
       loss=st.sampled_from([0.0, 0.0, 0.3, 1.0]), latency=st.sampled_from([0.0, 0.5, 3.0]))
def test_reorder_on_revisited_zones_with_blockages_keeps_every_guarantee(seed, robots, blockages, loss, latency):
    # lattice walks (zones passed several times, in any order) blocked at random: where swaps happen
    # and interact with later visits of the same zones
    doc = walk(robots, legs=6, size=2, lattice=2.5, seed=seed, start_spread=10.0, blockages=blockages,
               policy="reorder", loss=loss, latency=latency)
    problems, fplan = checked_plan(parse_fleet(doc))
    if problems:
        return
    _check_run(parse_fleet(doc), fplan, "reorder")


def test_reorder_through_compare_montecarlo_and_animate(tmp_path):
    path = tmp_path / "crossing.toml"
    path.write_text(dump_fleet(_crossing(12.0)), encoding="utf-8")
    runner = CliRunner()
    out = runner.invoke(app, ["compare", str(path), "--no-plots", "--out", str(tmp_path / "c")])
    assert out.exit_code == 0, out.output
    assert "reorder" in out.output
    out = runner.invoke(app, ["montecarlo", str(path), "--runs", "3", "--policy", "reorder", "--no-plots",
                              "--out", str(tmp_path / "m")])
    assert out.exit_code == 0, out.output
    doc = json.loads((tmp_path / "m" / "montecarlo.json").read_text(encoding="utf-8"))
    assert [p["policy"] for p in doc["policies"]] == ["reorder"]
    out = runner.invoke(app, ["animate", str(path), "--policy", "reorder", "--speed", "20", "--out", str(tmp_path / "a.gif")])
    assert out.exit_code == 0, out.output


def test_fab_fleet_delays_is_consistent_at_the_decision_points_and_reorder_pays_there():
    from mecanum.fleet.scenario import effective_slack, fleet_warnings, plan_fleet
    from mecanum.fleet.schema import load_fleet
    from mecanum.fleet.tracking import simulate_fleet_batch

    fleet = load_fleet("fab-fleet-delays")
    assert fleet.policy == "reorder"
    fp = plan_fleet(fleet)
    assert fleet_warnings(fleet, fp) == []
    effective, _ = effective_slack(fleet, fp)
    assert np.nanmin(effective) >= -1e-9  # packed, but every dependency holds where it is decided
    quiet = simulate_fleet(fleet.with_changes(robots=tuple(
        type(r)(r.name, r.scenario.with_changes(random_obstacles=None)) for r in fleet.robots)), policy="reorder", fplan=fp)
    assert not quiet.waits and not quiet.swaps and quiet.lateness <= 1e-9  # no delay: no robot waits
    seeds = list(range(24))
    summed = {}
    for p in ("independent", "shared", "reorder"):
        b = simulate_fleet_batch(fleet, seeds, policy=p)
        assert not b.collision.any() and b.completed.all()
        summed[p] = float(np.maximum(b.robot_lateness, 0.0).sum(axis=1).mean())
    assert summed["reorder"] < 0.9 * min(summed["shared"], summed["independent"])  # 1,000 runs: -33 %


@pytest.mark.parametrize("policy", ["independent", "shared", "reorder"])
def test_the_coordinator_fed_online_decides_what_the_offline_pass_does(policy):
    # the crossing's blockage, scripted (offline) or reported as it begins and ends (online, the
    # coordinator advanced in steps as a live loop would): the same references, waits and swaps
    from mecanum.fleet.coordinator import FleetCoordinator

    offline = FleetCoordinator(_crossing(12.0), 0, policy).run()
    quiet = FleetScenario("crossing", tuple(type(r)(r.name, r.scenario.with_changes(obstacles=()))
                                            for r in _crossing(12.0).robots))
    co = FleetCoordinator(quiet, 0, policy)
    t = 0.0
    for when, what in ((5.0, "blocked"), (17.0, "cleared")):
        while t + 0.5 < when:
            t += 0.5
            co.advance(t)
        getattr(co, what)("A", when, "sonar")
    co.advance(30.0)
    with pytest.raises(ValueError, match="time order"):
        co.blocked("A", 29.0)
    with pytest.raises(ValueError, match="no robot named"):
        co.blocked("C", 40.0)
    online = co.run()
    assert [sorted(c) for c in online.changes] == [sorted(c) for c in offline.changes]
    grid = np.arange(0.0, 60.0, 0.01)
    for a, b in zip(online.profiles, offline.profiles):  # the same references, sample for sample
        assert [a.state3(t) for t in grid] == [b.state3(t) for t in grid]
    assert online.waits == offline.waits and online.swaps == offline.swaps
    assert np.array_equal(online.happened, offline.happened, equal_nan=True)
    assert co.reference("B") is online.profiles[1]
