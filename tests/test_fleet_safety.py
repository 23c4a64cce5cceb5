"""Fleet safety on generated fleets (tests/fleetgen.py): every fleet ``validate`` accepts runs with
no deadlock and no collision, every robot arrives, the zones stay exclusive and their visits keep the
graph's order — or ``validate`` refuses it with a named reason. Checked under every policy, with
scripted blockages, message latency and loss, late start times, horizons."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from fleetgen import POLICIES, fleet_document, grid, walk
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.fleet.coordinator import decide_fleet
from mecanum.fleet.results import COORDINATION_TOL
from mecanum.fleet.scenario import FLEET_POLICIES, checked_plan, hold_distance
from mecanum.fleet.schema import dump_fleet, parse_fleet
from mecanum.fleet.tracking import simulate_fleet
from mecanum.scenario.problems import ScenarioError

#: Fleets per property test (bounded for CI; MECANUM_FLEET_EXAMPLES=2000 for a long hunt).
SETTINGS = settings(max_examples=int(os.environ.get("MECANUM_FLEET_EXAMPLES", "30")), deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
#: How many fleets the property tests ran (reported by the last test of the module).
RAN = {"accepted": 0, "refused": 0, "runs": 0}


def _check_run(fleet, fplan, policy: str) -> None:
    """One run of an accepted fleet: the safety and liveness claims of docs/fleet.md."""
    res = simulate_fleet(fleet, policy=policy, fplan=fplan)
    RAN["runs"] += 1
    assert not res.deadlock, res.unfinished
    assert not res.failures, res.failures
    if fleet.horizon is None:
        assert res.completed, res.unfinished  # every robot arrives
        assert not res.unfinished
    else:  # a horizon may cut runs: each robot that did not finish says why, and none is a deadlock
        assert {n for n, _ in res.unfinished} == {n for n, r in zip(res.names, res.runs) if not r.completed}
        assert all("deadlock" not in why for _, why in res.unfinished)
    # footprints apart at every sample: centre distance ≥ r_a + r_b (the margin covers the tracking)
    assert res.min_clearance >= 0.0, (res.min_clearance, res.min_separation_at)
    # no two references in one zone: the references' centres at least r_a + r_b + margin apart
    assert res.reference_clearance >= -COORDINATION_TOL, res.reference_clearance
    # each zone's visits in the graph's order, each after the previous visitor (another robot) left
    for z in res.zones:
        done = [v for v in z.visits if math.isfinite(v.enter)]
        assert [v for v in z.visits[:len(done)]] == done, z.name  # visits happen in order
        for prev, nxt in zip(done[:-1], done[1:]):
            if prev.robot != nxt.robot:
                assert nxt.enter >= prev.exit - 1e-9, (z.name, prev, nxt)


def _run_document(doc: dict, policies=POLICIES) -> None:
    try:
        fleet = parse_fleet(doc)
    except ScenarioError as exc:  # refused at the file boundary, each problem naming its field
        assert all(":" in p for p in exc.problems)
        RAN["refused"] += 1
        return
    problems, fplan = checked_plan(fleet)
    if problems:  # refused by validate, each problem named
        assert all(p.split(":")[0] for p in problems)
        RAN["refused"] += 1
        return
    RAN["accepted"] += 1
    for policy in policies:
        _check_run(fleet, fplan, policy)


fleet_settings = st.fixed_dictionaries({
    "policy": st.sampled_from(POLICIES),
    "latency": st.sampled_from([0.0, 0.5, 3.0]),
    "loss": st.sampled_from([0.0, 0.3, 1.0]),
    "jerk": st.sampled_from([None, None, None, 2.0]),  # jerk-limited references now and then
})


@SETTINGS
@given(
    shape=st.sampled_from([(1, 1), (2, 3), (4, 4), (8, 8), (10, 10), (20, 10), (3, 12)]),
    legs=st.integers(1, 4),
    # spacing: zones merged into one (< 2 R), a hair apart (within one sample's braking), close, apart
    spacing=st.sampled_from([1.5, 1.97, 2.0, 2.03, 2.1, 2.5, 3.0, 4.0]),
    seed=st.integers(0, 10**6),
    start_base=st.sampled_from([0.0, 0.0, 3333.33, 10013.37]),
    start_spread=st.sampled_from([0.0, 7.0, 60.0]),
    blockages=st.integers(0, 2),
    horizon=st.sampled_from([None, None, None, 90.0]),
    fs=fleet_settings,
)
def test_generated_grids_of_crossing_shuttles_are_safe(shape, legs, spacing, seed, start_base, start_spread, blockages,
                                                        horizon, fs):
    rows, cols = shape
    doc = grid(rows, cols, legs=legs, spacing=spacing, seed=seed, start_base=start_base, start_spread=start_spread,
               blockages=blockages, horizon=horizon, **fs)
    _run_document(doc, policies=(fs["policy"],))


@SETTINGS
@given(
    robots=st.integers(2, 10),
    legs=st.integers(2, 9),
    size=st.integers(1, 4),
    lattice=st.sampled_from([2.0, 2.5, 3.0, 4.0]),
    seed=st.integers(0, 10**6),
    start_base=st.sampled_from([0.0, 10013.37]),
    start_spread=st.sampled_from([0.0, 30.0, 100.0]),
    blockages=st.integers(0, 2),
    fs=fleet_settings,
)
def test_generated_lattice_walks_that_revisit_zones_are_safe(robots, legs, size, lattice, seed, start_base, start_spread,
                                                            blockages, fs):
    doc = walk(robots, legs=legs, size=size, lattice=lattice, seed=seed, start_base=start_base,
               start_spread=start_spread, blockages=blockages, **fs)
    _run_document(doc, policies=(fs["policy"],))


@pytest.fixture(scope="module", autouse=True)
def _say_how_many_fleets_ran():
    # not a test: how many fleets the generators gave, run and refused (shown with pytest -s)
    yield
    print(f"\ngenerated fleets: {RAN['accepted']} accepted ({RAN['runs']} runs), {RAN['refused']} refused")


# --- the fleets that broke the old code, through the command line, each policy ------------------

#: An 8-robot lattice walk whose shared-policy slow-downs outran the tracking pass's cap: robot w0's
#: run ended while its body was parked in zone 0, and w3 drove into it (exit 0).
PARKED = dict(robots=8, legs=8, size=3, lattice=3.0, seed=8, start_spread=60.0)
#: Late start times (1e4 s): a decided event past the tracked run (IndexError in the run's result).
LATE = dict(robots=7, legs=7, size=5, lattice=4.0, seed=22, start_spread=100.0, start_base=10000.0)
#: A 10 × 10 grid with blockages: a blockage's end rounded below its sample, the robot stayed stopped,
#: everyone behind it waited until the sample budget (deadlock-like, exit 0).
ROUNDED = dict(rows=10, cols=10, legs=2, spacing=3.0, blockages=2)
#: The smallest fleet the generators found that broke the old engine: two crossing robots, one with a
#: blockage whose end rounded below its sample (it never re-planned; the other waited for ever).
SMALLEST = dict(rows=1, cols=1, legs=1, spacing=3.0, seed=39262, start_spread=0.0, blockages=1)


@pytest.mark.parametrize("make, kw", [(walk, PARKED), (walk, LATE), (grid, ROUNDED), (grid, SMALLEST)],
                         ids=["parked", "late", "rounded", "smallest"])
@pytest.mark.parametrize("policy", POLICIES)
def test_fleets_that_broke_run_through_the_cli(tmp_path, make, kw, policy):
    doc = make(**kw, policy=policy)
    path = tmp_path / "fleet.toml"
    path.write_text(dump_fleet(parse_fleet(doc)), encoding="utf-8")
    runner = CliRunner()
    assert runner.invoke(app, ["validate", str(path)]).exit_code == 0
    out = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    assert out.exit_code == 0, out.output
    summary = json.loads((tmp_path / "o" / "fleet_summary.json").read_text(encoding="utf-8"))
    assert summary["failures"] == [] and summary["unfinished"] == []
    assert all(r["arrival_time"] is not None for r in summary["robots"])  # every robot arrives
    radii = max(r["footprint_radius"] for r in summary["robots"])
    assert summary["min_separation"] >= 2 * radii  # no collision


# --- gates and the braking horizon ---------------------------------------------------------------


def _two(gap: float, b_start: float = 0.0) -> dict:
    """A runs east along y = 0 past two crossings (x = 0 and x = 2R + gap): B runs north at x = 0,
    C at the other; all three cross at the same time (B and C first)."""
    import random

    from fleetgen import _robot

    rnd = random.Random(0)
    probe = parse_fleet(fleet_document([_robot("A", [(0.0, 0.0), (1.0, 0.0)], 1.2, 0.0, rnd, 0)]))
    r_ab = 2 * probe.robots[0].scenario.geometry.footprint_radius + probe.margin
    x2 = 2 * r_ab + gap
    robots = [
        _robot("A", [(-12.0, 0.0), (12.0, 0.0)], 1.2, 4.0, rnd, 0),
        _robot("B", [(0.0, -8.0), (0.0, 8.0)], 1.2, b_start, rnd, 0),
        _robot("C", [(x2, -8.0), (x2, 8.0)], 1.2, b_start, rnd, 0),
    ]
    return fleet_document(robots, policy="independent")


@pytest.mark.parametrize("gap", [0.001, 0.02, 0.05, 0.2])
def test_zones_closer_than_a_held_robots_stop_are_one_visit(gap):
    fleet = parse_fleet(_two(gap))
    fplan = checked_plan(fleet)[1]
    a = fleet.names.index("A")
    join = hold_distance(fplan.nominals[a], fleet.sample_time)
    visits = [v for z in fplan.zones for v in z.visits if v.robot == a]
    if gap < join:  # a robot held at the second crossing would still hold the first: one visit
        assert len(visits) == 1
    else:
        assert len(visits) == 2 and visits[1].s_enter - visits[0].s_exit >= join
    for policy in POLICIES:
        _check_run(fleet, fplan, policy)


def test_a_robot_held_at_a_gate_stops_within_the_hold_distance_of_it():
    # every wait of generated fleets: the stopped reference rests within hold_distance before the gate
    for doc in (grid(6, 6, legs=3, spacing=2.2, seed=3), walk(8, legs=8, size=3, seed=5, start_spread=10.0)):
        fleet = parse_fleet(doc)
        fplan = checked_plan(fleet)[1]
        for policy in POLICIES:
            dec = decide_fleet(fleet, 0, policy, fplan)
            g = fplan.graph
            for w in dec.waits:
                r = fleet.names.index(w.robot)
                s_gate = g.events[g.index(w.gate)].s
                # where the brake for the gate ends: the stopping point s + v²/(2 d_max) when it began
                s, v = (float(x) for x in dec.profiles[r].state(w.since)[:2])
                p = s + v * v / (2.0 * fleet.robots[r].scenario.limits.d_max)
                assert s_gate - hold_distance(fplan.nominals[r], fleet.sample_time) <= p <= s_gate + 1e-9, (w, p, s_gate)


def test_a_robots_own_consecutive_visits_of_a_zone_never_make_it_wait_for_itself():
    # A goes east through B's crossing and comes straight back through it (an out-and-back leg that
    # turns 1 m past the crossing): its two visits are consecutive in the zone's order
    import random

    from fleetgen import _robot

    rnd = random.Random(0)
    robots = [_robot("A", [(-12.0, 0.0), (2.2, 0.0), (-12.0, 0.0)], 1.2, 0.0, rnd, 0),
              _robot("B", [(0.0, -9.0), (0.0, 9.0)], 1.3, 60.0, rnd, 0)]
    fleet = parse_fleet(fleet_document(robots))
    fplan = checked_plan(fleet)[1]
    (z,) = fplan.zones
    assert [fleet.names[v.robot] for v in z.visits] == ["A", "A", "B"]  # A's two visits in a row
    assert z.visits[1].s_enter - z.visits[0].s_exit < 0.5 * 1.8**2 / 0.5  # within a braking distance
    for policy in POLICIES:
        dec = decide_fleet(fleet, 0, policy, fplan)
        assert not [w for w in dec.waits if w.robot == "A"]  # never held by its own visit
        _check_run(fleet, fplan, policy)


def test_a_late_start_time_does_not_leave_a_blockage_in_force_past_its_end():
    # a robot starting late (a fleet of one is the single-robot run) whose blockage ends on a
    # sample that t0 + k Ts rounds below: it is clear there, re-plans and arrives
    for start in (10015.16, 10013.37, 3333.33, 12345.67):
        robot = {"name": "A", "start_time": start,
                 "missions": [{"start": [0.0, 0.0], "goal": [20.0, 0.0], "duration": 25.0}],
                 "obstacles": [{"kind": "blockage", "start": round(start + 5.13, 2), "duration": 2.44}]}
        res = simulate_fleet(parse_fleet(fleet_document([robot])))
        run = res.runs[0]
        assert res.completed and [e.kind for e in run.events] == ["blocked", "clear"], (start, run.events)
        assert np.isfinite(run.outcome.arrival_times[-1])


def test_a_deadlock_fails_simulate_compare_and_montecarlo_naming_it(tmp_path, monkeypatch):
    # no fleet validate accepts deadlocks any more, so one is planted in the engine's result: the
    # commands still write their outputs, say who is held where since when, count it, and exit 1
    import dataclasses

    import mecanum.fleet.tracking as FE

    real = FE.simulate_fleet

    def stuck(fleet, **kw):
        res = real(fleet, **kw)
        why = "deadlock: held at zone 0 enter (c0) from t = 12.00 s for r0, who are held in turn"
        return dataclasses.replace(res, deadlock=("c0",), unfinished=(("c0", why),))

    monkeypatch.setattr(FE, "simulate_fleet", stuck)
    path = tmp_path / "g.toml"
    path.write_text(dump_fleet(parse_fleet(grid(1, 1, legs=1))), encoding="utf-8")
    runner = CliRunner()
    out = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "s")])
    assert out.exit_code == 1 and "c0: deadlock: held at zone 0 enter (c0) from t = 12.00 s" in out.output
    summary = json.loads((tmp_path / "s" / "fleet_summary.json").read_text(encoding="utf-8"))
    assert summary["failures"] == ["c0: deadlock: held at zone 0 enter (c0) from t = 12.00 s for r0, who are held in turn"]
    out = runner.invoke(app, ["compare", str(path), "--no-plots", "--out", str(tmp_path / "c")])
    assert out.exit_code == 1 and "none: c0: deadlock" in out.output
    out = runner.invoke(app, ["montecarlo", str(path), "--runs", "2", "--no-plots", "--out", str(tmp_path / "m")])
    assert out.exit_code == 1 and "seed 0: deadlock" in out.output
    doc = json.loads((tmp_path / "m" / "montecarlo.json").read_text(encoding="utf-8"))
    assert [p["deadlocks"] for p in doc["policies"]] == [2] * len(FLEET_POLICIES)
