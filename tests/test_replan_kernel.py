"""The compiled re-planning (mecanum.kernel.replan) against the reconfiguration block on profile objects.

The compiled flow and the flow on PiecewiseProfile objects (reconfig._replan_flow, which serves
jerk-limited references) are held to each other knot for knot on random stops and re-plans; the
rendezvous search to plain bisection on its definition (tests/oracles.py); a lane decided in one
compiled call to the same lane decided look by look through the supervisor.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import oracles
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum.model.missions import plan
from mecanum.model.profiles import InfeasibleProfileError, MotionLimits, PiecewiseProfile, ProfileError, plan_stop
from mecanum.model.sensors import Blockage
from mecanum.reconfig.policies import POLICIES, _replan_flow, earliest_rendezvous, replan, replan_arrays, stop
from mecanum.scenario.files import load_scenario
from mecanum.sim.lanes import _Lane
from mecanum.sim.simulate import resolve

PAPER = load_scenario("paper")
NOMINAL = plan(PAPER.global_mission, PAPER.limits, PAPER.geometry)
T0, T_END = NOMINAL.progress.t0, NOMINAL.end_time


def _same(a, b) -> None:
    """Two trapezoid profiles equal knot for knot, bit for bit."""
    for x, y in ((a._kt, b._kt), (a._kp, b._kp), (a._kv, b._kv), (a.accelerations, b.accelerations),
                 (a.durations, b.durations)):
        assert list(x) == list(y)
    assert a.jerks == b.jerks


def _stop_on_objects(progress, t, limits):
    """reconfig.stop for a trapezoid on profile objects: the head, then plan_stop."""
    s, v, a = progress.state3(t)
    return progress.splice(plan_stop(t, s, v, a, limits))


limits_st = st.one_of(st.none(), st.builds(MotionLimits, a_max=st.floats(0.2, 2.0), d_max=st.floats(0.2, 2.0),
                                           v_max=st.floats(0.3, 2.0)))


@settings(max_examples=120, deadline=None)
@given(policy=st.sampled_from(POLICIES), events=st.lists(st.tuples(st.floats(0.0, 0.5), st.floats(0.0, 12.0)),
                                                        min_size=1, max_size=4),
       override=limits_st, at_knot=st.booleans())
def test_compiled_stops_and_replans_are_the_flow_on_profiles(policy, events, override, at_knot):
    arrays = replan_arrays(NOMINAL)
    prog = NOMINAL.progress
    t = T0
    for frac, gap in events:
        t = t + frac * (T_END - T0) / 2
        if at_knot:  # a stop exactly at a knot of the reference
            t = min((k for k in prog._kt if k >= t), default=t)
        stopped = stop(prog, t, PAPER.limits)
        _same(stopped, _stop_on_objects(prog, t, PAPER.limits))
        t += gap
        try:
            want = _replan_flow(policy, stopped, t, NOMINAL, override)
        except (ProfileError, RuntimeError) as exc:
            with pytest.raises(type(exc)):
                replan(policy, stopped, t, NOMINAL, override, arrays=arrays)
            return
        got = replan(policy, stopped, t, NOMINAL, override, arrays=arrays)
        _same(got, want)
        np.testing.assert_array_equal(got.rows, np.array(got._knot_rows()))  # its knots as the loop reads them
        assert got.knots.n[0] == got.n_knots
        prog = got


@settings(max_examples=150, deadline=None)
@given(frac=st.floats(0.0, 1.0), behind=st.floats(0.0, 30.0), v0=st.floats(0.0, 1.0), mission=st.integers(0, 2))
def test_the_compiled_rendezvous_is_the_plain_search(frac, behind, v0, mission):
    pm = NOMINAL.missions[mission]
    t0 = pm.planned_start + frac * (pm.planned_end - pm.planned_start)
    s0 = max(NOMINAL.progress.state(t0)[0] - behind, pm.s_end - NOMINAL.missions[mission].mission.distance)
    v = v0 * pm.limits.v_max
    got = earliest_rendezvous(t0, s0, v, NOMINAL.progress, pm.planned_start, pm.planned_end, pm.limits)
    want = oracles.earliest_rendezvous(t0, s0, v, NOMINAL.progress, pm.planned_start, pm.planned_end, pm.limits)
    assert (got is None) == (want is None)
    if got is not None and abs(got - want) > 2e-10:  # the compiled search narrows to 1e-10 s
        # ill-conditioned: where the robot can ride along the nominal, τ − min_time is 0 to
        # rounding over an interval, and either end of it is the earliest rendezvous to rounding
        for t in (got, want):
            assert abs(oracles.rendezvous_gap(t0, s0, v, NOMINAL.progress, t, pm.limits)) <= 1e-9


def test_an_impossible_replan_is_refused_as_on_profiles():
    """Braking too weak to reach the goal, and the nominal out of reach: both flows refuse it alike."""
    weak = MotionLimits(a_max=1.0, d_max=1e-3, v_max=2.0)
    pm = NOMINAL.missions[0]
    t = pm.planned_end - 0.5  # the nominal brakes into its goal
    with pytest.raises(InfeasibleProfileError) as on_objects:
        _replan_flow("catch-up", NOMINAL.progress, t, NOMINAL, weak)
    with pytest.raises(InfeasibleProfileError, match="moving forward") as compiled:
        replan("catch-up", NOMINAL.progress, t, NOMINAL, weak)
    assert str(compiled.value) == str(on_objects.value)
    with pytest.raises(ProfileError, match="before the profile's start"):
        replan("catch-up", NOMINAL.progress, T0 - 1.0, NOMINAL)


blockages_st = st.lists(st.tuples(st.floats(0.0, 130.0), st.floats(0.01, 15.0)), min_size=0, max_size=5)


@settings(max_examples=80, deadline=None)
@given(policy=st.sampled_from(POLICIES), blocks=blockages_st, horizon=st.one_of(st.none(), st.floats(20.0, 150.0)))
def test_a_lane_decided_at_once_is_the_lane_decided_look_by_look(policy, blocks, horizon):
    obstacles = tuple(Blockage(t, d, f"b{i}") for i, (t, d) in enumerate(blocks))
    sc = resolve(load_scenario("paper-clear").with_changes(obstacles=obstacles, horizon=horizon), 0, policy)
    nominal = plan(sc.global_mission, sc.limits, sc.geometry)
    at_once, by_looks = (_Lane(0, obstacles, sc, nominal) for _ in range(2))
    at_once.decide_ahead(nominal, sc)
    by_looks.decide_by_looks(nominal, sc)
    assert at_once.failure == by_looks.failure
    assert (at_once.k, at_once.n_end) == (by_looks.k, by_looks.n_end)
    assert at_once.events == by_looks.events
    _same(at_once.progress, by_looks.progress)
    np.testing.assert_array_equal(at_once.progress.rows, np.array(at_once.progress._knot_rows()))


def test_the_lane_decided_at_once_is_used_and_its_runs_advance_in_one_call(monkeypatch):
    """paper-random's lanes are decided in one compiled call each, then advance together once."""
    import mecanum.kernel.replan as kernel_replan
    import mecanum.sim.lanes as lanes
    from mecanum.sim.simulate import simulate_batch

    calls = {"decide": 0, "advance": 0}
    real_decide, real_advance = kernel_replan.decide_lane, lanes.advance

    def decide(*args):
        calls["decide"] += 1
        return real_decide(*args)

    def advance(*args):
        calls["advance"] += 1
        return real_advance(*args)

    monkeypatch.setattr(kernel_replan, "decide_lane", decide)
    monkeypatch.setattr(lanes, "advance", advance)
    batch = simulate_batch(load_scenario("paper-random"), range(20))
    assert calls == {"decide": 20, "advance": 1}
    assert math.isfinite(float(np.max(batch.lateness)))


def test_the_compiled_code_is_stamped_with_the_sources_it_compiles_from_other_files():
    """numba's cache follows only a function's own file: kernel_replan.SOURCES must change with the
    profiles' closed forms and the kernel's evaluation it compiles, so that its cache does too."""
    import mecanum.kernel.replan as kernel_replan

    assert kernel_replan.SOURCES == kernel_replan.sources_fingerprint(), (
        f"set kernel_replan.SOURCES = {kernel_replan.sources_fingerprint()!r}")


def _weak_first_mission(**limits):
    """paper-clear's plan with its first mission's own limits changed (stops brake at the robot's)."""
    base = load_scenario("paper-clear")
    nominal = plan(base.global_mission, base.limits, base.geometry)
    pm = nominal.missions[0]
    changed = dataclasses.replace(pm, limits=dataclasses.replace(pm.limits, **limits))
    return base, pm, dataclasses.replace(nominal, missions=(changed,) + nominal.missions[1:])


def test_a_lane_that_fails_ahead_fails_as_look_by_look():
    """A re-plan the mission's own limits cannot satisfy (braking 20x weaker than the stop, into its
    goal): the same failure, at the same sample, with the same reference up to it."""
    base, pm, nominal = _weak_first_mission(d_max=PAPER.limits.d_max / 20)
    sc = resolve(base.with_changes(obstacles=(Blockage(pm.planned_end - 4.0, 0.2, "b"),)), 0, "catch-up")
    at_once, by_looks = (_Lane(0, sc.obstacles, sc, nominal) for _ in range(2))
    at_once.decide_ahead(nominal, sc)
    by_looks.decide_by_looks(nominal, sc)
    assert at_once.failure is not None and "moving forward" in at_once.failure
    assert at_once.failure == by_looks.failure
    assert at_once.k == by_looks.k and at_once.events == by_looks.events
    _same(at_once.progress, by_looks.progress)  # the stop, not the nominal


def test_a_discontinuous_reference_is_raised_ahead_as_look_by_look():
    """A mission whose own v_max is below the reference's speed cannot be re-planned continuously: a
    bug-like error, raised by both ways of deciding a lane (not a run's failure)."""
    base, pm, nominal = _weak_first_mission(v_max=0.3)
    sc = resolve(base.with_changes(obstacles=(Blockage(pm.planned_end - 6.0, 0.2, "b"),)), 0, "catch-up")
    for decide in ("decide_ahead", "decide_by_looks"):
        with pytest.raises(RuntimeError, match="discontinuous"):
            getattr(_Lane(0, sc.obstacles, sc, nominal), decide)(nominal, sc)


def test_a_jerk_limited_nominal_is_replanned_with_its_jerks():
    """A trapezoid reference against a jerk-limited plan goes through the flow on profiles (the
    nominal's tail keeps its jerks)."""
    nominal = plan(PAPER.global_mission, dataclasses.replace(PAPER.limits, j_max=2.0), PAPER.geometry)
    trapezoid = stop(NOMINAL.progress, 20.0, PAPER.limits)
    limits = MotionLimits(PAPER.limits.a_max, PAPER.limits.d_max, PAPER.limits.v_max)
    for policy in POLICIES:
        got = replan(policy, trapezoid, 25.0, nominal, limits)
        assert got.jerks is not None
        _same(got, _replan_flow(policy, trapezoid, 25.0, nominal, limits))


def test_a_rendezvous_before_the_nominal_starts_holds_its_start_state():
    """Before its start a profile is at its start position (PiecewiseProfile.state3); the search sees
    the same."""
    nominal = PiecewiseProfile(10.0, 5.0, 0.5, (10.0,), (0.0,))
    limits = MotionLimits(1.0, 1.0, 1.0)
    got = earliest_rendezvous(0.0, 0.0, 0.0, nominal, 0.0, 20.0, limits)
    assert got == pytest.approx(oracles.earliest_rendezvous(0.0, 0.0, 0.0, nominal, 0.0, 20.0, limits), abs=2e-10)
