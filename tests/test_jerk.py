"""Jerk-limited profiles (Ruckig): limits, durations, re-planning, the paper's run on time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum.model.missions import plan
from mecanum.model.profiles import (
    InfeasibleProfileError,
    MotionLimits,
    exact_feasible,
    plan_between,
    plan_min_time,
    plan_rest_to_rest,
    plan_t_min,
)
from mecanum.model.sensors import PoseSensor
from mecanum.reconfig.policies import POLICIES, earliest_rendezvous, replan, stop
from mecanum.scenario.files import load_scenario
from mecanum.scenario.problems import ScenarioError
from mecanum.scenario.schema import parse_scenario
from mecanum.sim.simulate import simulate

jlims = st.builds(
    MotionLimits, st.floats(0.1, 3.0), st.floats(0.1, 3.0), st.floats(0.2, 3.0), st.floats(0.1, 5.0)
)


def _check(prof, lim, tol=1e-6):
    """Velocity, acceleration and jerk within the limits, sampled finely."""
    t = np.linspace(prof.t0, prof.t_end, 20001)
    _, v, a = prof.sample(t)
    assert np.all(v >= -tol) and np.all(v <= lim.v_max * (1 + 1e-9) + tol)
    assert np.all(a <= lim.a_max * (1 + 1e-9) + tol) and np.all(a >= -lim.d_max * (1 + 1e-9) - tol)
    jerk = np.diff(a) / np.diff(t)
    assert np.all(np.abs(jerk) <= lim.j_max * (1 + 1e-6) + tol)
    assert all(abs(j) <= lim.j_max * (1 + 1e-9) for j in prof.jerks)


@settings(max_examples=150, deadline=None)
@given(lim=jlims, D=st.floats(0.05, 200.0), stretch=st.floats(1.0, 3.0))
def test_rest_to_rest_jerk_limited_fits_the_duration_within_the_limits(lim, D, stretch):
    tm = plan_t_min(D, lim)
    prof = plan_rest_to_rest(D, lim, tm * stretch, t0=2.0)
    assert prof.duration == pytest.approx(tm * stretch, rel=1e-9, abs=1e-9)
    p, v, a = prof.sample(prof.t_end)
    assert p == pytest.approx(D, rel=1e-9, abs=1e-9) and v == pytest.approx(0, abs=1e-9) and a == pytest.approx(0, abs=1e-9)
    _check(prof, lim)
    assert tm >= plan_t_min(D, MotionLimits(lim.a_max, lim.d_max, lim.v_max)) - 1e-9  # jerk costs time


@settings(max_examples=150, deadline=None)
@given(lim=jlims, f=st.tuples(st.floats(0, 1), st.floats(-1, 1), st.floats(0, 1), st.floats(-1, 1)), dp=st.floats(0.1, 100))
def test_between_states_jerk_limited(lim, f, dp):
    v0, a0 = f[0] * lim.v_max, f[1] * (lim.a_max if f[1] > 0 else lim.d_max)
    v1, a1 = f[2] * lim.v_max, 0.0
    if v0 + a0 * abs(a0) / (2 * lim.j_max) > lim.v_max or v0 + a0 * abs(a0) / (2 * lim.j_max) < 0:
        return  # the state itself will leave [0, v_max] whatever the jerk: not one a plan produces
    try:
        prof = plan_between(1.0, 0.0, v0, a0, dp, v1, a1, lim)
    except InfeasibleProfileError:
        return
    p, v, a = prof.sample(prof.t_end)
    assert p == pytest.approx(dp, abs=1e-8) and v == pytest.approx(v1, abs=1e-8) and a == pytest.approx(a1, abs=1e-8)
    assert prof.duration == pytest.approx(plan_min_time(0.0, v0, a0, dp, v1, a1, lim), rel=1e-12)
    _check(prof, lim)


def test_paper_obstacle_run_with_jerk_limits_ends_on_time():
    sc = load_scenario("paper")
    lim = MotionLimits(0.5, 0.5, 1.8, 0.5)
    for noisy in (False, True):
        run = sc.with_changes(limits=lim) if noisy else sc.with_changes(limits=lim, sensor=PoseSensor(np.zeros((3, 3))))
        res = simulate(run)
        assert res.arrival_times()[0] > 36.0 and abs(res.lateness) < 0.1
        t = np.linspace(0, res.time[-1], 200001)
        _, v, a = res.reference.progress.sample(t)
        assert np.max(np.abs(np.diff(a))) <= 0.5 * (t[1] - t[0]) * (1 + 1e-6) + 1e-9  # no acceleration jumps
        assert np.all(v <= 1.8 + 1e-9) and np.all(a <= 0.5 + 1e-9) and np.all(a >= -0.5 - 1e-9)
        if not noisy:
            assert np.max(np.abs(res.errors())) < 1e-6
    nominal = plan(sc.global_mission, lim)
    for pm in nominal.missions:  # fitted to the mission durations
        assert pm.planned_end - pm.planned_start == pytest.approx(pm.mission.duration, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    policy=st.sampled_from(POLICIES),
    blockages=st.lists(st.tuples(st.floats(0.0, 120.0), st.floats(0.05, 15.0)), min_size=1, max_size=3),
)
def test_jerk_limited_re_planning_stays_within_the_limits(policy, blockages):
    sc = load_scenario("paper")
    lim = MotionLimits(0.5, 0.5, 1.8, 0.4)
    nominal = plan(sc.global_mission, lim)
    progress = nominal.progress
    for start, duration in sorted(blockages):
        start = round(start, 2)
        progress = stop(progress, start, lim)
        progress = replan(policy, progress, round(max(start + duration, start + 0.01), 2), nominal)
    _check(progress, lim)
    assert progress.p_end == pytest.approx(nominal.path.length, abs=1e-6)


def test_jerk_limited_rendezvous_is_the_first_root_of_the_minimum_time():
    """For a robot no faster than the nominal, the earliest rendezvous is where t − t0 first reaches
    Ruckig's minimum time to the nominal state: a scan finds the same time."""
    rng = np.random.default_rng(9)
    compared = 0
    for _ in range(40):
        lim = MotionLimits(*rng.uniform(0.3, 1.5, size=2), rng.uniform(0.8, 2.5), rng.uniform(0.2, 2.0))
        D = float(rng.uniform(10.0, 60.0))
        nominal = plan_rest_to_rest(D, lim, plan_t_min(D, lim) * float(rng.uniform(1.3, 2.5)))
        t0 = float(rng.uniform(0.2, 0.5) * nominal.duration)
        s_nom, w0, _ = nominal.state3(t0)
        s0, v0 = s_nom - float(rng.uniform(0.5, 0.3 * D)), float(rng.uniform(0.0, w0))
        ours = earliest_rendezvous(t0, s0, v0, nominal, nominal.t0, nominal.t_end, lim, a0=0.0)
        grid = np.linspace(t0, nominal.t_end, 4001)

        def gap(t):
            p, w, acc = nominal.state3(t)
            return (t - t0) - plan_min_time(s0, v0, 0.0, p, max(w, 0.0), acc, lim)

        vals = np.array([gap(t) for t in grid])
        hit = np.nonzero(vals >= 0)[0]
        if ours is None:
            assert hit.size == 0
            continue
        assert hit.size and grid[hit[0] - 1] - 1e-6 <= ours <= grid[hit[0]] + 1e-6
        p, w, acc = nominal.state3(ours)
        assert exact_feasible(s0, v0, 0.0, p, w, acc, ours - t0, lim)
        compared += 1
    assert compared >= 20


def test_scenario_profile_key():
    import tomllib
    from importlib import resources

    doc = tomllib.loads(resources.files("mecanum").joinpath("scenarios").joinpath("paper.toml").read_text("utf-8"))
    doc["profile"] = "jerk-limited"
    with pytest.raises(ScenarioError, match=r"robot\.j_max: required"):
        parse_scenario(doc)
    doc["robot"]["j_max"] = 0.5
    sc = parse_scenario(doc)
    assert sc.limits.j_max == 0.5
    doc["profile"] = "trapezoid"
    assert parse_scenario(doc).limits.j_max is None
    doc["profile"] = "smooth"
    with pytest.raises(ScenarioError, match="profile: must be one of"):
        parse_scenario(doc)


def test_circle_obstacle_with_jerk_limits_keeps_the_safety_distance():
    from mecanum.model.sensors import CircleObstacle, Sonar

    sc = load_scenario("paper")
    lim = MotionLimits(0.5, 0.5, 1.8, 0.3)
    sonar = Sonar(range=10.0, field_of_view=math.radians(60), safety_distance=1.0)
    box = CircleObstacle((20.0, 0.0), 0.5, 0.0, 40.0, "box")
    res = simulate(sc.with_changes(limits=lim, sonar=sonar, obstacles=(box,)))
    assert [e.kind for e in res.events] == ["blocked", "clear"]
    assert np.min(res.clearance) >= sonar.safety_distance
    assert abs(res.lateness) < 0.1


def test_sonar_range_check_counts_the_jerk_ramp():
    import tomllib
    from importlib import resources

    doc = tomllib.loads(resources.files("mecanum").joinpath("scenarios").joinpath("paper.toml").read_text("utf-8"))
    doc["obstacles"] = [{"kind": "circle", "center": [20.0, 0.0], "radius": 0.5, "appear": 0.0, "disappear": 40.0}]
    doc["sonar"]["range"] = 4.5  # enough with trapezoids (3.24 + 0.5 + 0.018 m)
    parse_scenario(doc)
    doc["profile"], doc["robot"]["j_max"] = "jerk-limited", 0.3  # +3 m of braking ramp
    with pytest.raises(ScenarioError, match=r"sonar\.range: must be at least .* \+ v_max d_max / j_max"):
        parse_scenario(doc)
