"""The fleet engine (issue 12): safety, order, liveness under random delays; a fleet of one is the
single-robot run bit for bit; zero delay keeps the nominal schedule; the policies' lateness order."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mecanum.fleet import GraphError, start_conflicts
from mecanum.fleet.coordinator import decide_fleet
from mecanum.fleet.scenario import FleetRobot, FleetScenario, plan_fleet, robot_seed
from mecanum.fleet.tracking import separation, simulate_fleet
from mecanum.model.missions import GlobalMission, Mission
from mecanum.model.profiles import t_min
from mecanum.model.sensors import Blockage
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate

PAPER = load_scenario("paper")


def _robot(name: str, legs: list[tuple[tuple[float, float], float, float, float]], obstacles=()) -> FleetRobot:
    """A robot of the paper's kind on straight legs: (start, direction rad, distance m, duration s)."""
    missions = []
    start = legs[0][0]
    for i, (_, direction, dist, dur) in enumerate(legs):
        m = Mission.along(start, direction, dist, dur, name=f"M{i + 1}")
        missions.append(m)
        start = m.goal
    gm = GlobalMission(tuple(missions), legs[0][1])
    return FleetRobot(name, PAPER.with_changes(global_mission=gm, obstacles=tuple(obstacles), name=name))


def _random_fleet(data, n: int) -> FleetScenario | None:
    """Robots crossing a 30 m square on one to two legs each, with random blockages."""
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1), label="fleet seed"))
    robots = []
    for i in range(n):
        legs = []
        start = (float(rng.uniform(0, 30)), float(rng.uniform(0, 30)))
        for _ in range(int(rng.integers(1, 3))):
            direction = float(rng.uniform(-math.pi, math.pi))
            dist = float(rng.uniform(8, 25))
            dur = t_min(dist, PAPER.limits) * float(rng.uniform(1.1, 2.0))
            legs.append((start, direction, dist, dur))
            start = (start[0] + dist * math.cos(direction), start[1] + dist * math.sin(direction))
        total = sum(leg[3] for leg in legs)
        blocks = [Blockage(float(rng.uniform(0, total)), float(rng.uniform(0.5, 8.0)), f"B{i}.{k}")
                  for k in range(int(rng.integers(0, 3)))]
        robots.append(_robot(f"R{i}", legs, blocks))
    fleet = FleetScenario(
        "random", tuple(robots), margin=0.3,
        policy=data.draw(st.sampled_from(["none", "independent", "shared"]), label="policy"),
        message_latency=data.draw(st.sampled_from([0.0, 0.05, 1.0, 5.0]), label="latency"),
        message_loss=data.draw(st.sampled_from([0.0, 0.3, 1.0]), label="loss"),
        seed=data.draw(st.integers(0, 1000), label="seed"),
    )
    try:
        fp = plan_fleet(fleet)
    except GraphError:  # e.g. a robot parks on another's path before it passes: refused at load
        return None
    if start_conflicts(fp.routes, fp.radii, fleet.margin):
        return None
    return fleet


def _clock(runs):
    ts = runs[0].scenario.controller.sample_time
    T0 = min(float(r.time[0]) for r in runs)
    return ts, T0


def _held(run, s_enter: float, s_exit: float, ts: float, T0: float) -> set[int]:
    """Common-clock samples at which the robot's reference holds [s_enter, s_exit]."""
    off = int(round((float(run.time[0]) - T0) / ts))
    inside = (run.progress >= s_enter) & (run.progress <= s_exit)
    return {int(k) + off for k in np.flatnonzero(inside)}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(data=st.data(), n=st.integers(2, 5))
def test_random_delays_keep_zones_exclusive_apart_ordered_and_live(data, n):
    fleet = _random_fleet(data, n)
    assume(fleet is not None)
    fp = plan_fleet(fleet)
    res = simulate_fleet(fleet, fplan=fp)
    ts, T0 = _clock(res.runs)
    # no deadlock: every robot finishes
    assert res.completed, [r.outcome.lateness for r in res.runs]
    for z, zr in zip(fp.zones, res.zones):
        held = [_held(res.runs[v.robot], v.s_enter, v.s_exit, ts, T0) for v in z.visits]
        for a in range(len(held)):
            for b in range(a + 1, len(held)):
                if z.visits[a].robot != z.visits[b].robot:
                    assert not (held[a] & held[b]), f"{z.name}: visits {a} and {b} at once"
        # visits in the graph's order, one after the other
        for prev, nxt in zip(zr.visits[:-1], zr.visits[1:]):
            assert nxt.enter >= prev.exit - 1e-9, (z.name, prev, nxt)
    # the footprints stay apart: centre distance ≥ 2 × footprint radius at every sample
    r = max(res.footprint_radius)
    assert res.min_separation >= 2 * r, (res.min_separation, res.min_separation_at)
    # the graph stays acyclic (it is checked on build) and every event happened, in its order
    dec = decide_fleet(fleet, fleet.seed, fleet.policy, fp)
    assert not dec.deadlock
    happened = dec.happened
    assert np.all(np.isfinite(happened))
    g = fp.graph
    cross = g.edge_kind != 0  # zone order and hand-offs with their lags; a robot's own events in order
    assert np.all(happened[g.dst[cross]] >= happened[g.src[cross]] + g.lag[cross] - 1e-9)
    assert np.all(happened[g.dst[~cross]] >= happened[g.src[~cross]] - 1e-9)


@pytest.mark.parametrize("policy, robot_policy", [("independent", "catch-up"), ("shared", "catch-up"), ("none", "none")])
@pytest.mark.parametrize("name, seed", [("paper", 0), ("paper-random", 7), ("paper-random", 2744)])
def test_a_fleet_of_one_is_the_single_robot_run_bit_for_bit(name, seed, policy, robot_policy):
    sc = load_scenario(name)
    fleet = FleetScenario("one", (FleetRobot("A", sc.with_changes(name="A")),), policy=policy)
    res = simulate_fleet(fleet, seed=seed, record="all")
    single = simulate(sc.with_changes(name="A"), seed=seed, policy=robot_policy)
    run = res.runs[0]
    for field in ("time", "state", "measurement", "progress", "delay", "robot_delay", "wheel_speeds", "saturation",
                  "reference_pose", "nominal_pose"):
        assert np.array_equal(getattr(run, field), getattr(single, field)), field
    assert run.events == single.events
    assert run.outcome == single.outcome
    assert res.lateness == single.lateness
    assert robot_seed(seed, 0) == seed


@pytest.mark.parametrize("basis", ["reference", "robot"])
@pytest.mark.parametrize("goal_tolerance, tolerance", [(0.05, 0.1), (0.05, 0.0), (2.0, 0.0), (1e-4, 0.1)])
def test_a_fleet_of_one_is_on_time_as_its_robot_on_the_robots_own_basis(basis, goal_tolerance, tolerance):
    """FleetResult.on_time judges each robot on its scenario's on_time_basis, as SimulationResult.on_time."""
    sc = load_scenario("paper").with_changes(name="A", on_time_basis=basis, goal_tolerance=goal_tolerance)
    res = simulate_fleet(FleetScenario("one", (FleetRobot("A", sc),), policy="independent"), seed=3)
    single = simulate(sc, seed=3)
    assert res.on_time(tolerance) == single.on_time(tolerance)
    for other in ("reference", "robot"):
        assert res.on_time(tolerance, basis=other) == single.on_time(tolerance, basis=other)


def test_zero_delay_keeps_the_nominal_schedule():
    # three robots whose nominal plans cross at different times: nothing waits, nobody re-plans
    a = _robot("A", [((0.0, 0.0), 0.0, 30.0, 40.0)])
    b = _robot("B", [((4.0, -10.0), math.pi / 2, 20.0, 30.0)])
    c = _robot("C", [((27.0, 12.0), -math.pi / 2, 20.0, 25.0)])
    for policy in ("none", "independent", "shared"):
        fleet = FleetScenario("cross", (a, b, c), policy=policy)
        fp = plan_fleet(fleet)
        assert len(fp.zones) >= 2 and fp.graph.violations().size == 0
        dec = decide_fleet(fleet, 0, policy, fp)
        assert not dec.waits and not dec.messages and all(not ch for ch in dec.changes)
        assert np.array_equal(dec.happened, fp.graph.nominal)  # every event at its nominal time, exactly
        for p, nm in zip(dec.profiles, fp.nominals):
            assert p is nm.progress


def test_a_robot_waits_at_a_closed_zone_and_goes_when_it_opens():
    # A is held 8 s by a blockage before the crossing; B, nominally after A, must wait for A's exit
    a = _robot("A", [((0.0, 0.0), 0.0, 40.0, 35.0)], [Blockage(5.0, 8.0, "A stop")])
    b = _robot("B", [((20.0, -20.0), math.pi / 2, 40.0, 36.0)])
    fleet = FleetScenario("wait", (a, b), policy="independent")
    res = simulate_fleet(fleet)
    (zone,) = res.zones
    first, second = zone.visits
    assert (first.robot, second.robot) == ("A", "B")
    (w,) = res.waits
    assert w.robot == "B" and w.waits_for == ("A",)
    assert w.until == pytest.approx(first.exit, abs=PAPER.controller.sample_time + 1e-9)  # released at A's exit
    assert second.enter > first.exit
    # B braked with its own limits and stopped before the zone: its reference stayed out while waiting
    run = res.robot("B")
    waiting = (run.time >= w.since) & (run.time < w.until)
    assert np.all(run.progress[waiting] <= second.s_enter + 1e-9)


def test_the_shared_policy_lets_the_dependent_pass_without_stopping():
    a = _robot("A", [((0.0, 0.0), 0.0, 40.0, 35.0)], [Blockage(5.0, 6.0, "A stop")])
    b = _robot("B", [((20.0, -20.0), math.pi / 2, 40.0, 36.0)])
    late = {}
    for policy in ("none", "independent", "shared"):
        res = simulate_fleet(FleetScenario("wait", (a, b), policy=policy))
        late[policy] = [r.outcome.lateness for r in res.runs]
        if policy == "shared":
            assert res.messages and res.messages[0].robot == "A"
            assert not res.waits  # B slowed down early instead of stopping at the zone
        else:
            assert not res.messages
    assert late["shared"][1] <= late["independent"][1] <= late["none"][1]
    assert late["shared"][1] < late["independent"][1]


def test_a_lost_message_changes_nothing_but_the_prediction():
    a = _robot("A", [((0.0, 0.0), 0.0, 40.0, 35.0)], [Blockage(5.0, 6.0, "A stop")])
    b = _robot("B", [((20.0, -20.0), math.pi / 2, 40.0, 36.0)])
    lost = simulate_fleet(FleetScenario("w", (a, b), policy="shared", message_loss=1.0))
    indep = simulate_fleet(FleetScenario("w", (a, b), policy="independent"))
    assert lost.messages and all(math.isnan(m.delivered) for m in lost.messages)
    for x, y in zip(lost.runs, indep.runs):
        assert np.array_equal(x.state, y.state)


def test_separation_oracle():
    # an independent computation: every pair of samples on the common clock, the shorter run held at its end
    a = _robot("A", [((0.0, 0.0), 0.0, 40.0, 35.0)])
    b = _robot("B", [((20.0, -20.0), math.pi / 2, 40.0, 36.0)])
    res = simulate_fleet(FleetScenario("s", (a, b)))
    ra, rb = res.runs
    n = max(len(ra.time), len(rb.time))
    pa = np.array([ra.state[min(k, len(ra.time) - 1), :2] for k in range(n)])
    pb = np.array([rb.state[min(k, len(rb.time) - 1), :2] for k in range(n)])
    d = [math.dist(p, q) for p, q in zip(pa, pb)]
    best, (t, x, y) = separation(res.runs)
    assert best == pytest.approx(min(d), abs=1e-12)
    assert {x, y} == {"A", "B"} and t == pytest.approx(float(np.argmin(d)) * PAPER.controller.sample_time)
    r = PAPER.geometry.footprint_radius
    assert separation(res.runs, [r, 2 * r])[0] == pytest.approx(min(d) - 3 * r, abs=1e-12)
    assert res.min_clearance == pytest.approx(min(d) - 2 * r, abs=1e-12)


def test_separation_search_equals_all_pairs_on_many_robots():
    rng = np.random.default_rng(5)
    runs = []
    for i in range(7):
        p0 = rng.uniform(0, 20, 2)
        sc = _robot(f"R{i}", [((float(p0[0]), float(p0[1])), float(rng.uniform(-3, 3)), 15.0, 20.0)]).scenario
        runs.append(simulate(sc))
    radii = rng.uniform(0.2, 0.6, 7)
    n = max(len(r.time) for r in runs)
    pos = np.array([[r.state[min(k, len(r.time) - 1), :2] for k in range(n)] for r in runs])
    brute = min(float(np.min(np.hypot(*(pos[a] - pos[b]).T)) - radii[a] - radii[b])
                for a in range(7) for b in range(a + 1, 7))
    assert separation(runs, radii)[0] == pytest.approx(brute, abs=1e-12)


@pytest.mark.parametrize("name", ["fleet-handoff", "fab-fleet"])
def test_sharing_delays_never_makes_the_builtin_fleets_later(name):
    from mecanum.fleet.schema import load_fleet

    fleet = load_fleet(name)
    fp = plan_fleet(fleet)
    for seed in range(4):
        late = {p: simulate_fleet(fleet, seed=seed, policy=p, fplan=fp) for p in ("none", "independent", "shared")}
        g = {p: r.lateness for p, r in late.items()}
        assert g["shared"] <= g["independent"] + 1e-9 <= g["none"] + 2e-9, (seed, g)
        held = {p: sum(w.until - w.since for w in r.waits) for p, r in late.items()}
        assert held["shared"] <= held["independent"] + 1e-9, (seed, held)
        for r in late.values():
            assert r.completed and r.min_separation >= 2 * max(r.footprint_radius)


def test_the_threads_that_track_the_robots_change_nothing():
    from mecanum.fleet.schema import load_fleet
    from mecanum.fleet.tracking import simulate_fleet_batch

    fleet = load_fleet("fab-fleet")
    one = simulate_fleet(fleet, seed=3, workers=1)
    two = simulate_fleet(fleet, seed=3, workers=2)
    for a, b in zip(one.runs, two.runs):
        assert np.array_equal(a.state, b.state) and a.outcome == b.outcome
    b1 = simulate_fleet_batch(fleet, [1, 2], policy="shared", workers=1)
    b2 = simulate_fleet_batch(fleet, [1, 2], policy="shared", workers=2)
    assert np.array_equal(b1.robot_lateness, b2.robot_lateness) and np.array_equal(b1.zone_wait, b2.zone_wait)


def test_recording_only_the_pose_keeps_every_figure_and_the_pose_bit_for_bit():
    from mecanum.fleet.schema import load_fleet

    fleet = load_fleet("fleet-handoff")
    lean = simulate_fleet(fleet, record="pose")
    full = simulate_fleet(fleet, record="all")
    for a, b in zip(lean.runs, full.runs):
        # the nominal pose and the robot's δ are computed from the kept pose when read
        for field in ("time", "state", "progress", "reference_pose", "delay", "clearance", "nominal_pose", "robot_delay"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
        assert a.outcome == b.outcome and a.events == b.events
        for field in ("measurement", "wheel_speeds", "saturation", "reference_velocity"):
            kept = getattr(b, field)
            assert getattr(a, field).shape == kept.shape and np.all(np.isnan(getattr(a, field))), field
            assert np.all(np.isfinite(kept)), field
    assert lean.min_separation == full.min_separation and lean.zones == full.zones
    with pytest.raises(ValueError, match="record"):
        simulate_fleet(fleet, record="some")


# --- gates that cost only what they must: the effective slack (issue 23) --------------------------


def _crossing_pair(start_b: float) -> FleetScenario:
    """A crosses B's path first; B starts ``start_b`` s late (s)."""
    a = _robot("A", [((0.0, 0.0), 0.0, 40.0, 35.0)])
    b = _robot("B", [((20.0, -20.0), math.pi / 2, 40.0, 36.0)])
    gm = b.scenario.global_mission
    b = FleetRobot("B", b.scenario.with_changes(global_mission=GlobalMission(gm.missions, gm.initial_heading, start_b)))
    return FleetScenario("pair", (a, b), policy="independent")


def _effective(fleet: FleetScenario, fp) -> np.ndarray:
    from mecanum.fleet.scenario import decision_times

    g = fp.graph
    cross = np.flatnonzero((g.edge_kind != 0) & (g.robot[g.src] != g.robot[g.dst]))
    return decision_times(fleet, fp)[g.dst[cross]] - (g.nominal[g.src[cross]] + g.lag[cross])


@pytest.mark.parametrize("start_b", [0.0, 0.8, 1.25, 1.75, 2.2, 2.5, 3.0, 6.0])
def test_with_no_delay_a_robot_waits_exactly_its_negative_effective_slack(start_b):
    """The nominal order can hold at the zone (B enters after A has left) and B still wait: it must
    start braking before A has left. The effective slack (at B's decision point) says how long."""
    fleet = _crossing_pair(start_b)
    fp = plan_fleet(fleet)
    (eff,) = _effective(fleet, fp)
    for policy in ("none", "independent", "shared"):
        dec = decide_fleet(fleet, 0, policy, fp)
        waited = sum(w.until - w.since for w in dec.waits)
        ts = PAPER.controller.sample_time
        assert waited == pytest.approx(max(-eff, 0.0), abs=ts + 1e-9), (policy, eff, dec.waits)
        if eff >= 0:  # consistent at the decision point: nothing moves off its nominal schedule
            assert not dec.waits and not dec.messages and all(not ch for ch in dec.changes)
            assert np.array_equal(dec.happened, fp.graph.nominal)


def test_the_start_shift_plan_proposes_repairs_the_dependency():
    from mecanum.cli.fleet import dependency_rows

    fleet = _crossing_pair(1.75)  # the schedule holds at the zone by 0.63 s, not at B's decision point
    fp = plan_fleet(fleet)
    (row,) = dependency_rows(fleet, fp)
    assert row["after_nominal"] - row["before_nominal"] > 0 > row["effective_slack"] and row["broken"]
    shifted = _crossing_pair(1.75 + row["shift"])
    fp2 = plan_fleet(shifted)
    short = _crossing_pair(1.75 + row["shift"] - 0.01)  # a sample less: still broken (the least shift)
    assert _effective(shifted, fp2)[0] >= 0 > _effective(short, plan_fleet(short))[0]
    assert not decide_fleet(shifted, 0, "independent", fp2).waits


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), rows=st.integers(1, 3), cols=st.integers(1, 3),
       spread=st.sampled_from([6.0, 60.0, 200.0]))
def test_generated_fleets_with_no_delay_wait_only_where_the_effective_slack_is_negative(seed, rows, cols, spread):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from fleetgen import grid

    from mecanum.fleet.schema import parse_fleet
    from mecanum.scenario.problems import ScenarioError

    try:
        fleet = parse_fleet(grid(rows, cols, legs=2, seed=seed, start_spread=spread, policy="independent"))
        fp = plan_fleet(fleet)
    except (ScenarioError, GraphError):
        assume(False)
    dec = decide_fleet(fleet, 0, "independent", fp)
    if np.all(_effective(fleet, fp) >= -1e-9):
        assert not dec.waits and np.array_equal(dec.happened, fp.graph.nominal)
    else:
        assert dec.waits  # the first robot whose decision point comes too early brakes


@pytest.mark.parametrize("start_b", [17.0, 18.0, 20.0])
def test_a_delay_message_delivered_before_a_robot_starts_shapes_its_first_plan(start_b):
    """A is held 12 s early on and tells its delay at t = 16 s; B, dispatched on a timetable after
    that, must cross behind it. Under shared it leaves already planned to pass the zone when A has
    left — no wait, less late than under independent (which stops it at the zone)."""
    a = _robot("A", [((0.0, 0.0), 0.0, 40.0, 35.0)], [Blockage(2.0, 14.0, "A stop")])
    b = _robot("B", [((20.0, -6.0), math.pi / 2, 26.0, 22.0)])
    gm = b.scenario.global_mission
    b = FleetRobot("B", b.scenario.with_changes(global_mission=GlobalMission(gm.missions, gm.initial_heading, start_b)))
    fleet = FleetScenario("dispatched", (a, b))
    shared, independent = simulate_fleet(fleet, policy="shared"), simulate_fleet(fleet, policy="independent")
    (message,) = shared.messages
    assert message.robot == "A" and message.delivered < start_b  # told before B left
    assert independent.waits and not shared.waits
    (zone,) = shared.zones
    first, second = zone.visits
    assert (first.robot, second.robot) == ("A", "B") and second.enter > first.exit
    assert not shared.failures and shared.min_clearance > 0  # footprints apart at every sample
    assert shared.robot("B").lateness < independent.robot("B").lateness


@pytest.mark.parametrize("start_b", [1.0, 1.75, 2.2])
def test_a_follower_whose_gate_opens_while_it_brakes_resumes_without_stopping(start_b):
    """B brakes for the zone at its decision point; A leaves before B has come to rest, and B is
    re-planned from where its braking left it: its reference never stops (no restart from rest)."""
    fleet = _crossing_pair(start_b)
    res = simulate_fleet(fleet, policy="independent", record="all")
    (w,) = res.waits
    b = res.robot("B")
    cruise = b.plan.missions[0].cruise_speed
    assert 0 < w.until - w.since < cruise / b.scenario.limits.d_max  # opened before a full stop
    moving = (b.time > b.time[0] + 2.0) & (b.time < b.outcome.arrival_times[0] - 2.0)
    speed = np.gradient(b.progress, b.time)
    assert speed[moving].min() > 0.1 * cruise


def test_separation_with_late_starts_and_gaps_equals_the_dense_clock():
    # robots starting late, one after the others have ended: the positions are kept only where a
    # robot moves (a gap where all are parked is one sample) — the answer is the dense clock's
    from mecanum.fleet.tracking import _clock

    rng = np.random.default_rng(11)
    runs = []
    for i, start in enumerate((0.0, 7.0, 90.0, 90.0, 400.0)):
        p0 = rng.uniform(0, 12, 2)
        m = Mission.along((float(p0[0]), float(p0[1])), float(rng.uniform(-3, 3)), 10.0, 15.0, name="M1")
        sc = PAPER.with_changes(global_mission=GlobalMission((m,), 0.0, start), obstacles=(), name=f"R{i}")
        runs.append(simulate(sc))
    ts = PAPER.controller.sample_time
    T0 = min(r.time[0] for r in runs)
    n = int(round((max(r.time[-1] for r in runs) - T0) / ts)) + 1
    dense = np.empty((len(runs), n, 2))
    for i, r in enumerate(runs):  # the oracle: every sample of the clock, parked before and after
        off = int(round((r.time[0] - T0) / ts))
        idx = np.clip(np.arange(n) - off, 0, len(r.time) - 1)
        dense[i] = r.state[idx, :2]
    radii = rng.uniform(0.2, 0.6, len(runs))
    pairs = [(a, b) for a in range(len(runs)) for b in range(a + 1, len(runs))]
    d = {(a, b): np.hypot(*(dense[a] - dense[b]).T) - radii[a] - radii[b] for a, b in pairs}
    brute = min(float(v.min()) for v in d.values())
    best, (t, x, y) = separation(runs, radii)
    assert best == pytest.approx(brute, abs=1e-12)
    a, b = sorted(int(name[1:]) for name in (x, y))
    assert float(d[(a, b)][int(round((t - T0) / ts))]) == pytest.approx(brute, abs=1e-12)  # where it says
    ks = _clock(runs)[0]
    assert ks.size < n and ks.size <= sum(len(r.time) for r in runs) + len(runs)  # no gap stored


def test_a_robot_starting_at_a_late_time_costs_its_own_samples_only():
    # issue 26: a robot with start_time 3e6 s asked for (2, 3e8, 2) floats (9.6 GB) on the fleet clock
    from mecanum.fleet.tracking import _clock

    a = _robot("A", [((0.0, 0.0), 0.0, 4.0, 8.0)])
    m = Mission.along((0.0, 5.0), 0.0, 4.0, 8.0, name="M1")
    b = FleetRobot("B", PAPER.with_changes(global_mission=GlobalMission((m,), 0.0, 3e6), obstacles=(), name="B"))
    res = simulate_fleet(FleetScenario("late", (a, b)))
    ra, rb = res.runs
    oracle = min(float(np.min(np.hypot(*(ra.state[:, :2] - rb.state[0, :2]).T))),  # A moves, B parked at its start
                 float(np.min(np.hypot(*(rb.state[:, :2] - ra.state[-1, :2]).T))))  # B moves, A parked at its end
    assert res.completed and res.min_separation == pytest.approx(oracle, abs=1e-12)
    assert _clock(res.runs)[0].size <= len(ra.time) + len(rb.time) + 1


def test_the_separation_search_in_chunks_is_the_search_at_once(monkeypatch):
    # memory bounded by the chunk, the answer (distance, time, pair) the same as in one piece
    import mecanum.fleet.tracking as tracking

    rng = np.random.default_rng(2)
    runs = []
    for i, start in enumerate((0.0, 3.0, 3.0, 11.0)):
        p0 = rng.uniform(0, 8, 2)
        m = Mission.along((float(p0[0]), float(p0[1])), float(rng.uniform(-3, 3)), 10.0, 15.0, name="M1")
        runs.append(simulate(PAPER.with_changes(global_mission=GlobalMission((m,), 0.0, start), obstacles=(), name=f"R{i}")))
    radii = rng.uniform(0.2, 0.6, len(runs))
    whole = separation(runs, radii)
    monkeypatch.setattr(tracking, "_CHUNK_FLOATS", 2 * len(runs) * 64)  # 64 samples a chunk
    assert separation(runs, radii) == whole
