"""Numerics at the corners of the agreed ranges (issue 11): no overflow, ZeroDivisionError or NaN,
typed errors instead of tracebacks from numpy/ruckig, and a controller that never commands NaN."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracles import command as oracle_command

from mecanum.model.control import ControllerParams, FeedbackLinearizingController
from mecanum.model.estimation import EstimatorError, EstimatorParams, ekf_initial, process_noise
from mecanum.model.kinematics import MecanumGeometry
from mecanum.model.missions import GlobalMission, Mission, MissionError, plan
from mecanum.model.profiles import (
    InfeasibleProfileError,
    MotionLimits,
    ProfileError,
    _rest_to_rest_jerk,
    _ruckig_failure,
    _solve_jerk,
    exact_feasible,
    fit_between,
    plan_between,
    plan_rest_to_rest,
    plan_stop,
    plan_t_min,
    rest_to_rest,
    t_min,
    time_optimal,
)
from mecanum.reconfig.policies import POLICIES, replan, stop


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Log-uniform draws in [lo, hi], the ends themselves drawn often."""
    inner = st.floats(math.log(lo), math.log(hi)).map(lambda x: min(max(math.exp(x), lo), hi))
    return st.one_of(st.sampled_from([lo, hi]), inner, inner)


ACC, SPEED, JERK = log_uniform(1e-4, 1e3), log_uniform(1e-4, 1e3), log_uniform(1e-3, 1e5)
LENGTH, WHEEL_SPEED = log_uniform(1e-3, 100.0), log_uniform(1e-3, 1e5)
DISTANCE, DURATION = log_uniform(1e-6, 1e6), log_uniform(1e-3, 1e7)


def _check_plan(nominal, limits: MotionLimits) -> None:
    prog = nominal.progress
    knots = prog._kt + prog._kp + prog._kv
    assert all(math.isfinite(x) for x in knots)
    assert all(b >= a for a, b in zip(prog._kt, prog._kt[1:]))
    length = nominal.path.length
    assert prog.p_end == pytest.approx(length, rel=1e-9)
    assert abs(prog.v_end) <= 1e-9 * max(prog.peak_speed, 1e-300)
    vmax = max(pm.limits.v_max for pm in nominal.missions)
    assert prog.peak_speed <= vmax * (1 + 1e-9)
    for a in prog.accelerations:
        assert -limits.d_max * (1 + 1e-9) <= a <= limits.a_max * (1 + 1e-9)
    if limits.j_max is not None:
        assert all(abs(j) <= limits.j_max * (1 + 1e-9) for j in prog.jerks)
    for pm in nominal.missions:  # the planned end is the goal, at rest, in the progress itself
        s, v = prog.state(pm.planned_end)
        # a phase shorter than the clock's resolution (1e-16 s at 1e7 s) has no length: the next
        # mission may have started its speed change "at" the same time
        vtol = 1e-9 * prog.peak_speed + 4 * max(limits.a_max, limits.d_max) * math.ulp(pm.planned_end)
        assert s == pytest.approx(pm.s_end, rel=1e-9) and abs(v) <= vtol


def _plan_or_typed_error(missions, limits, geometry):
    try:
        nominal = plan(GlobalMission(tuple(missions)), limits, geometry)
    except (ProfileError, MissionError):
        return None
    _check_plan(nominal, limits)
    return nominal


@st.composite
def robots(draw, jerk: bool):
    limits = MotionLimits(draw(ACC), draw(ACC), draw(SPEED), draw(JERK) if jerk else None)
    geometry = None
    if draw(st.booleans()):
        geometry = MecanumGeometry(draw(LENGTH), draw(LENGTH), draw(LENGTH), draw(WHEEL_SPEED))
    return limits, geometry


@st.composite
def missions(draw):
    direction = draw(st.sampled_from([0.0, math.pi / 4, -2.0]))
    heading = draw(st.one_of(st.none(), st.floats(-1e6, 1e6)))
    return Mission.along((0.0, 0.0), direction, draw(DISTANCE), draw(DURATION), final_heading=heading)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=robots(jerk=False), mission=missions())
def test_trapezoid_plan_over_the_ranges(robot, mission):
    limits, geometry = robot
    assert _plan_or_typed_error([mission], limits, geometry) is not None  # rest-to-rest is always feasible


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=robots(jerk=True), mission=missions())
def test_jerk_limited_plan_over_the_ranges(robot, mission):
    limits, geometry = robot
    assert _plan_or_typed_error([mission], limits, geometry) is not None


@pytest.mark.parametrize("duration", [1e4, 1e5, 1e7])
def test_jerk_limited_profiles_longer_than_ruckigs_range(duration):
    """Ruckig refuses motions longer than ~7.6e3 s (its -101); solved in scaled units they plan."""
    lim = MotionLimits(0.5, 0.5, 1.8, 1.0)
    prof = plan_rest_to_rest(40.0, lim, duration, t0=3.0)
    assert prof.duration == pytest.approx(duration, rel=1e-9)
    assert prof.p_end == 40.0 and prof.v_end == 0.0
    assert plan_t_min(1e6, MotionLimits(1e-4, 1e-4, 1e-4, 1e-3)) > 1e10  # 1e6 m at 1e-4 m/s
    _check_plan(plan(GlobalMission((Mission((0, 0), (40, 0), duration),)), lim), lim)


def test_ruckig_result_codes_become_named_profile_errors():
    err = _ruckig_failure(-101, "from a to b")
    assert type(err) is ProfileError and "-101" in str(err) and "ErrorTrajectoryDuration" in str(err)
    assert isinstance(_ruckig_failure(-110, "x"), InfeasibleProfileError)
    assert "-999" in str(_ruckig_failure(-999, "x"))


@pytest.mark.parametrize("j_max", [1e-300, 1e300])
def test_jerk_far_outside_the_range_plans_or_is_a_typed_error(j_max):
    lim = MotionLimits(0.5, 0.5, 1.8, j_max)
    try:
        nominal = plan(GlobalMission((Mission((0, 0), (40, 0), 35.0),)), lim)
    except ProfileError:
        return
    _check_plan(nominal, lim)


@settings(max_examples=40, deadline=None)
@given(a=ACC, d=ACC, v=SPEED, j=JERK, D=DISTANCE, stretch=log_uniform(1.0, 1e4))
def test_closed_form_jerk_rest_to_rest_agrees_with_ruckig(a, d, v, j, D, stretch):
    """Two implementations: the closed form's minimum time is Ruckig's (where Ruckig computes it);
    fitted to a longer duration it lasts that duration, ends at D at rest, within the limits."""
    lim = MotionLimits(a, d, v, j)
    code, _, _, _, t_ruckig = _solve_jerk(0.0, 0.0, D, 0.0, 0.0, lim)
    t_closed = _rest_to_rest_jerk(D, lim, None)[0]
    if code == 0:
        assert t_closed == pytest.approx(t_ruckig, rel=1e-8)
    T = t_closed * stretch
    T_fit, durations, accels, jerks = _rest_to_rest_jerk(D, lim, T)
    assert T_fit == T and sum(durations) == pytest.approx(T, rel=1e-12)
    prof = PiecewiseProfileFrom(durations, accels, jerks)
    assert prof.p_end == pytest.approx(D, rel=1e-9) and abs(prof.v_end) <= 1e-9 * prof.peak_speed
    assert prof.peak_speed <= v * (1 + 1e-12)
    assert all(-d * (1 + 1e-12) <= x <= a * (1 + 1e-12) for x in accels)
    assert all(abs(x) <= j for x in jerks)


def PiecewiseProfileFrom(durations, accels, jerks):
    from mecanum.model.profiles import PiecewiseProfile

    return PiecewiseProfile(0.0, 0.0, 0.0, durations, accels, jerks)


# --- the library's small and degenerate requests ---------------------------------------------------


@pytest.mark.parametrize("D", [5e-324, 1e-320, 1e-300, 1e-6])
@pytest.mark.parametrize("lim", [MotionLimits(1e3, 1e3, 1e3), MotionLimits(1e-4, 1e-4, 1e-4), MotionLimits(0.5, 0.5, 1.8)])
def test_subnormal_and_tiny_distances(D, lim):
    tm = t_min(D, lim)
    assert math.isfinite(tm) and tm >= 0.0
    for prof in (rest_to_rest(D, lim), rest_to_rest(D, lim, 1.0), time_optimal(0.0, 0.0, D, 0.0, lim), fit_between(0.0, 0.0, D, 0.0, 1.0, lim)):
        assert prof.p_end == D and all(math.isfinite(x) for x in prof._kt + prof._kp + prof._kv)
    jl = MotionLimits(lim.a_max, lim.d_max, lim.v_max, 1.0)
    prof = plan_rest_to_rest(D, jl, 2.0 * plan_t_min(D, jl) + 1e-3)
    assert prof.p_end == D


@pytest.mark.parametrize("jerk", [None, 1.0])
@pytest.mark.parametrize("p", [0.0, 1.0, -1e6, 1e6])
def test_a_wait_at_rest_lasts_its_duration(p, jerk):
    lim = MotionLimits(0.5, 0.5, 1.8, jerk)
    prof = plan_between(7.0, p, 0.0, 0.0, p, 0.0, 0.0, lim, 5.0)
    assert prof.duration == 5.0 and prof.t_end == 12.0 and prof.p_end == p and prof.v_end == 0.0
    assert exact_feasible(p, 0.0, 0.0, p, 0.0, 0.0, 5.0, lim)
    assert fit_between(p, 0.0, p, 0.0, 5.0, MotionLimits(0.5, 0.5, 1.8), t0=7.0).duration == 5.0


def test_a_jerk_limited_stop_from_rest_and_from_full_speed_over_long_times():
    lim = MotionLimits(1e-4, 1e-4, 1e3, 1e-3)
    assert plan_stop(0.0, 5.0, 0.0, 0.0, lim).duration == 0.0
    prof = plan_stop(1e6, 5.0, 1e3, 0.0, lim)  # 1e7 s of braking, beyond Ruckig's own range
    assert prof.duration > 1e7 and abs(prof.v_end) <= 1e-9 * 1e3 and prof.p_end > 5.0


# --- feasibility tolerances at the range ends --------------------------------------------------------

_CORNERS = [
    (1e-6, 1e-3, MotionLimits(1e3, 1e3, 1e3)),
    (1e-6, 1e-3, MotionLimits(1e-4, 1e-4, 1e-4)),
    (1e6, 1e-3, MotionLimits(1e3, 1e3, 1e3)),
    (1e-6, 1e7, MotionLimits(1e3, 1e3, 1e3)),
    (1e6, 1e7, MotionLimits(0.5, 0.5, 1.8)),
    (1e-6, 1e-3, MotionLimits(1e3, 1e3, 1e3, 1e5)),
    (1e6, 1e7, MotionLimits(1e-4, 1e-4, 1e3, 1e-3)),
    (1e6, 1e7, MotionLimits(0.5, 0.5, 1.8, 1.0)),
]


@pytest.mark.parametrize("start_time", [0.0, 1e7])
@pytest.mark.parametrize(("D", "T", "lim"), _CORNERS)
def test_stop_and_replan_at_the_range_ends(D, T, lim, start_time):
    """1e-6 m and 1e6 m missions, 1e-3 s and 1e7 s durations, clocks at 1e7 s: every policy re-plans
    a stop to a continuous reference ending at the path's end (the _FEAS_TOL/_ROUND_TOL checks
    hold), in bounded time (the jerk bisection used to loop at t ~ 1e7 s)."""
    gm = GlobalMission((Mission((0, 0), (D, 0), T), Mission((D, 0), (D, D), T)), start_time=start_time)
    nominal = plan(gm, lim)
    _check_plan(nominal, lim)
    pm = nominal.missions[0]
    for frac in (0.3, 0.999):
        t = pm.planned_start + frac * (pm.planned_end - pm.planned_start)
        stopped = stop(nominal.progress, t, lim)
        for policy in POLICIES:
            new = replan(policy, stopped, t + 0.01 * T, nominal)
            assert new.p_end == pytest.approx(nominal.path.length, rel=1e-9)
            assert all(math.isfinite(x) for x in new._kt + new._kp + new._kv)


# --- through the simulator, at the corners (short runs) -------------------------------------------


@pytest.mark.parametrize(
    ("geometry", "limits", "ts", "distance", "duration"),
    [
        (MecanumGeometry(100.0, 100.0, 100.0, 1e5), MotionLimits(1e3, 1e3, 1e3), 1e-4, 1e-6, 1e-3),
        (MecanumGeometry(1e-3, 1e-3, 1e-3, 1e-3), MotionLimits(1e-4, 1e-4, 1e-4), 1.0, 1e6, 1e7),
        (MecanumGeometry(1e-3, 100.0, 1e-3, None), MotionLimits(1e3, 1e-4, 1e3, 1e5), 0.01, 1.0, 10.0),
        (MecanumGeometry(0.1, 0.25, 0.3, 1e-3), MotionLimits(0.5, 0.5, 1.8, 1e-3), 1.0, 1e6, 1e7),
    ],
)
def test_simulate_at_the_corners(paper, geometry, limits, ts, distance, duration):
    from mecanum.sim.simulate import simulate

    horizon = 200 * ts  # a few hundred samples
    gm = GlobalMission((Mission((0.0, 0.0), (distance, 0.0), duration, final_heading=1.0),))
    sc = paper.with_changes(
        geometry=geometry, limits=limits, controller=ControllerParams((-0.5, -0.5, -0.5), ts),
        global_mission=gm, obstacles=(), horizon=horizon,
    )
    res = simulate(sc)
    assert np.isfinite(res.wheel_speeds).all()
    if geometry.max_wheel_speed is not None:
        assert np.abs(res.wheel_speeds).max() <= geometry.max_wheel_speed * (1 + 1e-9)


# --- the controller: non-finite inputs --------------------------------------------------------------

GEOM = MecanumGeometry(0.1, 0.25, 0.3, 30.0)
PARAMS = ControllerParams((-2.5, -3.0, -20.0), 0.01)
CTRL = FeedbackLinearizingController(GEOM, PARAMS)
coord = st.floats(-1e6, 1e6)
angle = st.floats(-1e3, 1e3)
pose = st.tuples(coord, coord, angle)
bad = st.sampled_from([math.nan, math.inf, -math.inf])


@settings(max_examples=50, deadline=None)
@given(y=pose, r0=pose, r1=pose)
def test_finite_inputs_command_the_oracles_wheel_speeds(y, r0, r1):
    cmd = CTRL.command(np.array(y), np.array(r0), np.array(r1))
    u, v, scale = oracle_command(GEOM, PARAMS.poles, PARAMS.sample_time, "exact", np.array(y), np.array(r0), np.array(r1))
    assert bool(cmd.valid) and cmd.fault == ""
    np.testing.assert_allclose(cmd.wheel_speeds, u, rtol=1e-9, atol=1e-9 * GEOM.max_wheel_speed)
    np.testing.assert_allclose(cmd.velocity, v, rtol=1e-12, atol=1e-9)
    assert np.abs(cmd.wheel_speeds).max() <= GEOM.max_wheel_speed * (1 + 1e-12)


@settings(max_examples=50, deadline=None)
@given(y=pose, r0=pose, r1=pose, which=st.integers(0, 8), value=bad, batch=st.booleans())
def test_a_non_finite_input_gives_a_zero_flagged_command(y, r0, r1, which, value, batch):
    rows = [list(y), list(r0), list(r1)]
    rows[which // 3][which % 3] = value
    arrays = [np.array(r) for r in rows]
    if batch:  # the bad pose among good ones: only it is zeroed
        good = [np.array(y), np.array(r0), np.array(r1)]
        arrays = [np.stack([g, a, g]) for g, a in zip(good, arrays)]
    cmd = CTRL.command(*arrays)
    name = ("measured", "ref_now", "ref_next")[which // 3]
    assert name in cmd.fault
    if batch:
        assert cmd.valid.tolist() == [True, False, True]
        np.testing.assert_array_equal(cmd.wheel_speeds[1], 0.0)
        assert cmd.saturation[1] == 0.0 and np.isfinite(cmd.wheel_speeds).all() and np.isfinite(cmd.velocity).all()
        u, _, _ = oracle_command(GEOM, PARAMS.poles, PARAMS.sample_time, "exact", *(a[0] for a in arrays))
        np.testing.assert_allclose(cmd.wheel_speeds[0], u, rtol=1e-9, atol=1e-9 * GEOM.max_wheel_speed)
    else:
        assert not bool(cmd.valid)
        np.testing.assert_array_equal(cmd.wheel_speeds, np.zeros(4))
        np.testing.assert_array_equal(cmd.velocity, np.zeros(3))
        assert float(cmd.saturation) == 0.0


# --- estimation ------------------------------------------------------------------------------------


def test_process_noise_at_the_range_ends_and_beyond():
    worst = MecanumGeometry(100.0, 1e-3, 1e-3)
    on = EstimatorParams("kalman", wheel_speed_std=1e3, slip_std=1e3, slip_walk=1e3, initial_position_std=1e3, initial_heading_std=1e3)
    q = process_noise(on, worst, 1.0)
    assert all(math.isfinite(x) and x > 0 for x in q)
    _, P = ekf_initial((0.0, 0.0, 0.0), on)
    assert np.isfinite(P).all()
    for kw in ({"wheel_speed_std": 1e300}, {"slip_walk": 1e300}):
        with pytest.raises(EstimatorError, match=next(iter(kw))):
            process_noise(EstimatorParams("kalman", **kw), worst, 1.0)
        q = process_noise(EstimatorParams("none", **kw), worst, 1.0)  # unused without the filter: no error
        assert not all(math.isfinite(x) for x in q)
    with pytest.raises(EstimatorError, match="slip_std"):
        ekf_initial((0.0, 0.0, 0.0), EstimatorParams("kalman", slip_std=1e300))
    # a wheel radius far outside the range no longer overflows the (unused) process noise
    assert process_noise(EstimatorParams(), MecanumGeometry(1e300, 0.25, 0.3), 0.01)[0] == math.inf
