"""Profiles: analytic values, Ruckig as an independent oracle, limits on random inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig, Trajectory

from mecanum.model.profiles import (
    InfeasibleProfileError,
    MotionLimits,
    PiecewiseProfile,
    ProfileError,
    cruise_speed,
    fit_between,
    max_time,
    min_time,
    rest_to_rest,
    t_min,
    time_optimal,
)

PAPER = MotionLimits(a_max=0.5, d_max=0.5, v_max=1.8)


# --- analytic values ----------------------------------------------------------------------------


def test_paper_fig4_example():
    """40 m in 35 s with a = d = 0.5 m/s², v_max = 1.8 m/s (DESIGN.md §3)."""
    assert cruise_speed(40.0, 35.0, PAPER) == pytest.approx(1.2292, abs=5e-5)
    assert t_min(40.0, PAPER) == pytest.approx(25.822, abs=5e-4)
    # t_min written out: D/v + v/(2a) + v/(2d)
    assert t_min(40.0, PAPER) == pytest.approx(40 / 1.8 + 1.8 / (2 * 0.5) + 1.8 / (2 * 0.5), rel=1e-15)


@pytest.mark.parametrize("distance,duration", [(40.0, 35.0), (20.0, 37.0), (40.0, 52.0)])
def test_paper_missions_cruise_speed_is_the_quadratic_root(distance, duration):
    """v solves D = vT − v²/(2a) − v²/(2d): with a = d = 0.5 that is 2v² − Tv + D = 0."""
    roots = np.roots([2.0, -duration, distance])  # independent: numpy's polynomial solver
    v = cruise_speed(distance, duration, PAPER)
    assert v == pytest.approx(float(min(roots.real)), rel=1e-12)
    prof = rest_to_rest(distance, PAPER, duration)
    assert prof.duration == pytest.approx(duration, rel=1e-14)
    assert prof.p_end == pytest.approx(distance, rel=1e-14)
    assert prof.peak_speed == pytest.approx(v, rel=1e-14)


def test_paper_missions_cruise_speeds_to_four_digits():
    assert [round(cruise_speed(d, t, PAPER), 4) for d, t in [(40, 35), (20, 37), (40, 52)]] == [
        1.2292,
        0.5573,
        0.7934,
    ]


def test_triangular_case():
    lim = MotionLimits(a_max=0.4, d_max=1.0, v_max=5.0)
    D = 3.0
    vp = math.sqrt(2 * 0.4 * 1.0 * D / 1.4)
    assert vp < 5.0
    assert t_min(D, lim) == pytest.approx(vp / 0.4 + vp / 1.0, rel=1e-14)
    prof = rest_to_rest(D, lim)
    assert prof.peak_speed == pytest.approx(vp, rel=1e-12)
    assert prof.p_end == pytest.approx(D, rel=1e-12)


def test_duration_below_t_min_is_infeasible_with_a_clear_message():
    with pytest.raises(InfeasibleProfileError, match=r"duration: 20 s is below t_min = 25\.82"):
        cruise_speed(40.0, 20.0, PAPER)
    with pytest.raises(InfeasibleProfileError):
        rest_to_rest(40.0, PAPER, 25.0)


def test_fit_at_exactly_t_min_is_the_time_optimal_profile():
    tm = t_min(40.0, PAPER)
    fit = rest_to_rest(40.0, PAPER, tm)
    opt = rest_to_rest(40.0, PAPER)
    ts = np.linspace(0, tm, 101)
    for a, b in zip(fit.sample(ts), opt.sample(ts)):
        np.testing.assert_allclose(a, b, atol=1e-9)


def test_forward_overshoot_is_infeasible():
    with pytest.raises(InfeasibleProfileError, match="moving forward"):
        time_optimal(0.0, 1.5, 1.0, 0.0, PAPER)  # needs 2.25 m to stop


@pytest.mark.parametrize(
    "call",
    [
        lambda: t_min(-1.0, PAPER),
        lambda: t_min(math.nan, PAPER),
        lambda: cruise_speed(1.0, 0.0, PAPER),
        lambda: cruise_speed(1.0, math.inf, PAPER),
        lambda: time_optimal(0.0, -0.1, 1.0, 0.0, PAPER),
        lambda: time_optimal(0.0, 2.0, 10.0, 0.0, PAPER),
        lambda: MotionLimits(0.0, 1.0, 1.0),
        lambda: MotionLimits(1.0, -1.0, 1.0),
        lambda: MotionLimits(1.0, 1.0, math.nan),
    ],
)
def test_bad_arguments_raise_profile_errors(call):
    with pytest.raises(ProfileError):
        call()


# --- Ruckig as oracle -----------------------------------------------------------------------------


def _ruckig(p0, v0, p1, v1, lim, minimum_duration=None):
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [p0], [v0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [p1], [v1], [0.0]
    inp.max_velocity = [lim.v_max]
    inp.max_acceleration = [lim.a_max]
    inp.min_acceleration = [-lim.d_max]
    inp.max_jerk = [math.inf]
    if minimum_duration is not None:
        inp.minimum_duration = minimum_duration
    traj = Trajectory(1)
    assert Ruckig(1).calculate(inp, traj) == Result.Working
    return traj


def _random_limits(rng):
    return MotionLimits(rng.uniform(0.1, 3.0), rng.uniform(0.1, 3.0), rng.uniform(0.2, 3.0))


def _compare_states(prof, traj, n=15):
    ts = np.linspace(0.0, traj.duration, n)
    p, v, _ = prof.sample(prof.t0 + ts)
    for k, t in enumerate(ts):
        rp, rv, _ = traj.at_time(float(t))
        assert p[k] == pytest.approx(rp[0], abs=1e-8)
        assert v[k] == pytest.approx(rv[0], abs=1e-8)


def _check_limits(prof, lim):
    ts = np.linspace(prof.t0, prof.t_end, 400)
    _, v, a = prof.sample(ts)
    assert np.all(v <= lim.v_max * (1 + 1e-12))
    assert np.all(v >= -1e-12)
    assert np.all(a <= lim.a_max * (1 + 1e-12))
    assert np.all(a >= -lim.d_max * (1 + 1e-12))


def test_rest_to_rest_time_optimal_agrees_with_ruckig():
    rng = np.random.default_rng(20261213)
    for _ in range(1000):
        lim = _random_limits(rng)
        D = float(10 ** rng.uniform(-2, 2))
        prof = rest_to_rest(D, lim)
        traj = _ruckig(0.0, 0.0, D, 0.0, lim)
        assert prof.duration == pytest.approx(traj.duration, abs=1e-9)
        assert t_min(D, lim) == pytest.approx(traj.duration, abs=1e-9)
        _compare_states(prof, traj)
        _check_limits(prof, lim)


def test_fitted_duration_agrees_with_ruckig_minimum_duration():
    rng = np.random.default_rng(7)
    for _ in range(1000):
        lim = _random_limits(rng)
        D = float(10 ** rng.uniform(-2, 2))
        T = t_min(D, lim) * float(rng.uniform(1.0, 3.0))
        prof = rest_to_rest(D, lim, T)
        traj = _ruckig(0.0, 0.0, D, 0.0, lim, minimum_duration=T)
        assert prof.duration == pytest.approx(T, abs=1e-9)
        assert traj.duration == pytest.approx(T, abs=1e-9)
        _compare_states(prof, traj)
        _check_limits(prof, lim)


def test_time_optimal_between_states_agrees_with_ruckig():
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 1000:
        lim = _random_limits(rng)
        v0, v1 = rng.uniform(0, lim.v_max, size=2)
        dp = float(10 ** rng.uniform(-2, 2))
        need = (v0**2 - v1**2) / (2 * lim.d_max) if v0 > v1 else (v1**2 - v0**2) / (2 * lim.a_max)
        p0 = float(rng.uniform(-10, 10))
        if dp < need:
            with pytest.raises(InfeasibleProfileError):
                time_optimal(p0, v0, p0 + dp, v1, lim)
            continue
        prof = time_optimal(p0, v0, p0 + dp, v1, lim, t0=1.5)
        traj = _ruckig(p0, v0, p0 + dp, v1, lim)
        assert prof.duration == pytest.approx(traj.duration, abs=1e-9)
        assert prof.p_end == pytest.approx(p0 + dp, abs=1e-9)
        assert prof.v_end == pytest.approx(v1, abs=1e-9)
        _compare_states(prof, traj)
        _check_limits(prof, lim)
        checked += 1


# --- invariants -------------------------------------------------------------------------------------

lims = st.builds(MotionLimits, st.floats(0.05, 5.0), st.floats(0.05, 5.0), st.floats(0.05, 5.0))


@given(lim=lims, D=st.floats(1e-3, 1e3), stretch=st.floats(1.0, 10.0))
def test_fitted_profile_honours_duration_distance_and_limits(lim, D, stretch):
    T = t_min(D, lim) * stretch
    prof = rest_to_rest(D, lim, T, t0=3.0, p0=-2.0)
    assert prof.t0 == 3.0 and prof.duration == pytest.approx(T, rel=1e-12)
    assert prof.p_end == pytest.approx(D - 2.0, rel=1e-9, abs=1e-9)
    assert prof.v_end == pytest.approx(0.0, abs=1e-9 * max(1.0, lim.v_max))
    _check_limits(prof, lim)
    # Velocity is the derivative of position: the trapezoid rule on a grid holding the phase
    # boundaries integrates the piecewise-linear velocity exactly.
    ts = np.union1d(np.linspace(prof.t0, prof.t_end, 2001), prof.knot_times)
    p, v, _ = prof.sample(ts)
    integral = p[0] + np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(ts))))
    np.testing.assert_allclose(integral, p, atol=1e-9 * max(D, 1.0))


@given(lim=lims, D=st.floats(1e-3, 1e3), stretch=st.floats(1.0, 10.0))
def test_longer_duration_never_raises_cruise_speed(lim, D, stretch):
    T = t_min(D, lim) * stretch
    assert cruise_speed(D, T * 1.1, lim) <= cruise_speed(D, T, lim) * (1 + 1e-12)


@given(lim=lims, D=st.floats(1e-3, 1e3))
def test_outside_the_profile_the_end_points_are_held(lim, D):
    prof = rest_to_rest(D, lim, t0=1.0)
    p, v, a = prof.sample(np.array([-5.0, 0.0, prof.t_end + 1.0, prof.t_end + 100.0]))
    np.testing.assert_allclose(p, [0.0, 0.0, prof.p_end, prof.p_end])
    np.testing.assert_allclose(v, 0.0, atol=1e-9 * max(1.0, lim.v_max))
    np.testing.assert_array_equal(a, 0.0)


# --- fixed-duration profiles between states, inversion, splicing -------------------------------------

states = st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(1e-3, 50.0), st.floats(0.0, 1.0))


@given(lim=lims, st_=states, stretch=st.floats(0.0, 1.0))
def test_fit_between_lasts_the_duration_and_respects_the_limits(lim, st_, stretch):
    f0, f1, dp, u = st_
    v0, v1 = f0 * lim.v_max, f1 * lim.v_max
    try:
        tmin = min_time(0.0, v0, dp, v1, lim)
    except InfeasibleProfileError:
        return
    tmax = max_time(0.0, v0, dp, v1, lim)
    upper = tmax if math.isfinite(tmax) else tmin * 4 + 10.0
    T = tmin + stretch * (upper - tmin)
    prof = fit_between(0.0, v0, dp, v1, T, lim, t0=2.0)
    assert prof.duration == pytest.approx(T, rel=1e-9, abs=1e-9)
    assert prof.p_end == pytest.approx(dp, rel=1e-9, abs=1e-9)
    assert prof.v_end == pytest.approx(v1, rel=1e-9, abs=1e-9)
    _check_limits(prof, lim)


def test_fit_between_durations_outside_the_feasible_range_are_rejected():
    with pytest.raises(InfeasibleProfileError, match="below the minimum"):
        fit_between(0.0, 0.0, 10.0, 0.0, 1.0, PAPER)
    tmax = max_time(0.0, 1.5, 3.0, 1.5, PAPER)  # cannot stop within 3 m and restart to 1.5 m/s
    assert math.isfinite(tmax)
    with pytest.raises(InfeasibleProfileError, match="above the maximum"):
        fit_between(0.0, 1.5, 3.0, 1.5, tmax + 0.1, PAPER)
    assert max_time(0.0, 0.5, 10.0, 0.0, PAPER) == math.inf


def test_fit_between_agrees_with_ruckig_minimum_duration_on_durations():
    rng = np.random.default_rng(5)
    done = 0
    while done < 300:
        lim = _random_limits(rng)
        v0, v1 = rng.uniform(0, lim.v_max, size=2)
        dp = float(10 ** rng.uniform(-1, 2))
        try:
            tmin = min_time(0.0, v0, dp, v1, lim)
        except InfeasibleProfileError:
            continue
        tmax = max_time(0.0, v0, dp, v1, lim)
        if not math.isfinite(tmax):  # Ruckig may then stop and reverse; compare the bounded case too
            tmax = tmin * 3
        T = float(rng.uniform(tmin, tmax))
        prof = fit_between(0.0, v0, dp, v1, T, lim)
        traj = _ruckig(0.0, v0, dp, v1, lim, minimum_duration=T)
        assert traj.duration == pytest.approx(T, abs=1e-9) and prof.duration == pytest.approx(T, abs=1e-9)
        rp, rv, _ = traj.at_time(T)
        assert rp[0] == pytest.approx(prof.p_end, abs=1e-8) and rv[0] == pytest.approx(prof.v_end, abs=1e-8)
        done += 1


@given(lim=lims, D=st.floats(1e-2, 1e3), stretch=st.floats(1.0, 5.0), frac=st.floats(0.0, 1.0))
def test_time_at_inverts_sample(lim, D, stretch, frac):
    prof = rest_to_rest(D, lim, t_min(D, lim) * stretch, t0=4.0)
    t = prof.t0 + frac * prof.duration
    p, _, _ = prof.sample(t)
    first, last = prof.time_at(p)
    assert first <= t + 1e-6 * max(1.0, prof.duration) and (last >= t - 1e-6 * max(1.0, prof.duration))
    np.testing.assert_allclose(prof.sample(first)[0], p, rtol=1e-9, atol=1e-9)


def test_time_at_gives_intervals_where_the_profile_rests():
    prof = PiecewiseProfile(0.0, 0.0, 0.0, (2.0, 3.0, 2.0), (1.0, 0.0, 0.0))  # accelerate, cruise 2 m/s, cruise
    first, last = prof.time_at([2.0, 4.0])
    np.testing.assert_allclose(first, [2.0, 3.0])
    rest = PiecewiseProfile(0.0, 0.0, 1.0, (1.0, 5.0, 1.0), (-1.0, 0.0, 1.0))  # stop at 0.5 m, wait 5 s, go
    first, last = rest.time_at(0.5)
    assert first == pytest.approx(1.0) and last == pytest.approx(6.0)
    first, last = rest.time_at(rest.p_end)
    assert first == pytest.approx(7.0) and last == pytest.approx(7.0)  # moving at the end: no rest interval
    held = rest_to_rest(3.0, PAPER)
    assert held.time_at(3.0)[1] == math.inf


@pytest.mark.parametrize("v0", [0.0, 0.7])
def test_a_profile_without_phases_holds_its_start_in_the_compiled_searches(v0):
    """No phase at all: its knots still have a (zero-length) phase, and the compiled sampling and
    searches give the definition — constant speed v0 (m/s) through the start, before it as after."""
    prof = PiecewiseProfile(3.0, 2.0, v0, (), ())
    assert int(prof.knots.n[0]) == 2 and prof.knots.t[0, 1] == prof.knots.t[0, 0] == 3.0
    p, v, a = prof.sample(np.array([1.0, 3.0, 5.0]))
    np.testing.assert_allclose(p, [2.0 - 2.0 * v0, 2.0, 2.0 + 2.0 * v0], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(v, [v0, v0, v0])
    np.testing.assert_array_equal(a, 0.0)
    first, last = prof.time_at([1.0, 2.0, 9.0])  # before, at and past its (only) position
    np.testing.assert_array_equal(first, 3.0)
    held = math.inf if v0 == 0.0 else 3.0  # at rest it holds its end for ever
    np.testing.assert_array_equal(last, [3.0, held, held])


@given(lim=lims, D=st.floats(1e-2, 1e3), frac=st.floats(0.0, 1.2))
def test_head_tail_and_splice_reassemble_the_profile(lim, D, frac):
    prof = rest_to_rest(D, lim, t0=1.0)
    t = prof.t0 + frac * prof.duration
    joined = prof.head(t).splice(prof.tail(t))
    ts = np.linspace(prof.t0, prof.t_end + 1.0, 301)
    for a, b in zip(joined.sample(ts)[:2], prof.sample(ts)[:2]):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    assert prof.shifted(2.5).sample(t + 2.5)[0] == pytest.approx(prof.sample(t)[0])


def test_splice_rejects_a_discontinuous_profile():
    prof = rest_to_rest(10.0, PAPER)
    with pytest.raises(ProfileError, match="discontinuity"):
        prof.splice(rest_to_rest(5.0, PAPER, t0=3.0, p0=100.0))


def test_fit_between_can_stop_wait_and_go():
    """From 1 m/s with exactly its braking distance to go and time to spare: brake, then wait."""
    prof = fit_between(0.0, 1.0, 1.0, 0.0, 10.0, PAPER)  # v²/(2d) = 1 m
    assert prof.duration == pytest.approx(10.0) and prof.p_end == pytest.approx(1.0) and prof.v_end == pytest.approx(0.0)
    _check_limits(prof, PAPER)


def test_jerk_limited_requests_that_cannot_be_met_raise():
    from mecanum.model.profiles import exact_feasible, plan_between, plan_rest_to_rest, plan_t_min

    smooth = MotionLimits(0.5, 0.5, 1.8, 0.5)
    with pytest.raises(InfeasibleProfileError, match="below t_min"):
        plan_rest_to_rest(40.0, smooth, plan_t_min(40.0, smooth) - 1.0)
    with pytest.raises(InfeasibleProfileError, match="no jerk-limited forward motion"):
        plan_between(0.0, 0.0, 1.5, 0.0, 1.0, 1.5, 0.0, smooth, duration=5.0)  # would have to stop and reverse
    with pytest.raises(InfeasibleProfileError, match="exactly"):  # at rest to rest, far: no 1 s motion
        plan_between(0.0, 0.0, 0.0, 0.0, 30.0, 0.0, 0.0, smooth, duration=1.0)
    assert not exact_feasible(0.0, 1.5, 0.0, 1.0, 1.5, 0.0, 5.0, smooth)
    assert exact_feasible(0.0, 1.5, 0.0, 3.0, 1.5, 0.0, 2.5, PAPER) == (
        min_time(0.0, 1.5, 3.0, 1.5, PAPER) <= 2.5 <= max_time(0.0, 1.5, 3.0, 1.5, PAPER)
    )


# --- feasible up to rounding: the distance left is exactly the speed change's ------------------------
# Regression: paper-random seed 2744 re-planned from (99.998775, 0.035 m/s) to rest at 100 m, where
# p1 − p0 (rounded relative to 100 m) came out 2e-14 m short of v0²/(2d): an absolute slack refused it.

def _ulps(x, k):
    """``x`` moved by ``k`` ulps (towards +inf when k > 0)."""
    for _ in range(abs(k)):
        x = math.nextafter(x, math.inf if k > 0 else -math.inf)
    return x


def _integrated_end(prof):
    """(p, v) at the end, integrating the phases from (p0, v0): the motion itself, not its last knot."""
    p, v = prof.p0, prof.v0
    for d, a in zip(prof.durations, prof.accelerations):
        p, v = p + v * d + 0.5 * a * d * d, v + a * d
    return p, v


def _check_valid(prof, lim, p1, v1, duration=None):
    """Ends exactly at (p1, v1) (and t0 + duration), valid phases, within the limits, and the motion
    itself reaches the end within 1e-9 relative."""
    assert prof.p_end == p1 and prof.v_end == v1
    if duration is not None:
        assert prof.duration == pytest.approx(duration, rel=1e-12, abs=1e-12)
    assert all(d >= 0.0 for d in prof.durations)
    assert np.all(np.diff(prof.knot_times) >= 0.0)
    assert prof.peak_speed <= lim.v_max and min(prof._kv) >= 0.0
    assert all(-lim.d_max <= a <= lim.a_max for a in prof.accelerations)
    # forward only (to rounding: the target may be an ulp behind the start), no knot past the end
    assert np.all(np.diff(prof._kp) >= -1e-12 * max(1.0, abs(p1))) and max(prof._kp[1:]) == p1
    p, v = _integrated_end(prof)
    assert p == pytest.approx(p1, rel=1e-9, abs=1e-9)
    assert v == pytest.approx(v1, rel=1e-9, abs=1e-9 * lim.v_max)


@given(
    lim=lims,
    p0=st.one_of(st.floats(-1e4, 1e4), st.sampled_from([0.0, 40.0, 100.0, 99.99877500000002])),
    f0=st.floats(1e-6, 1.0),
    k=st.integers(-4, 4),
    stretch=st.floats(0.0, 5.0),
)
def test_braking_to_rest_over_exactly_the_stopping_distance_is_feasible(lim, p0, f0, k, stretch):
    """p1 − p0 = v0²/(2d) up to a few ulps of p1: every planner succeeds and ends at rest at p1."""
    from mecanum.model.profiles import plan_between, plan_min_time

    v0 = f0 * lim.v_max
    p1 = _ulps(p0 + v0 * v0 / (2 * lim.d_max), k)
    tmin = min_time(p0, v0, p1, 0.0, lim)
    # braking at once takes v0/d; the few ulps of distance beyond it (k > 0) take at most 2δ/v0 more
    excess = max(p1 - p0 - v0 * v0 / (2 * lim.d_max), 0.0)
    assert v0 / lim.d_max * (1 - 1e-12) <= tmin <= v0 / lim.d_max * (1 + 1e-12) + 2 * excess / v0 + 1e-15
    assert plan_min_time(p0, v0, 0.0, p1, 0.0, 0.0, lim) == tmin
    assert max_time(p0, v0, p1, 0.0, lim) == math.inf  # it can always stop there and wait
    for prof in (time_optimal(p0, v0, p1, 0.0, lim, t0=123.93), plan_between(123.93, p0, v0, -lim.d_max, p1, 0.0, 0.0, lim)):
        _check_valid(prof, lim, p1, 0.0, tmin)
        assert prof.t0 == 123.93
    T = tmin * (1.0 + stretch)
    for prof in (fit_between(p0, v0, p1, 0.0, T, lim, t0=7.0), plan_between(7.0, p0, v0, 0.0, p1, 0.0, 0.0, lim, T)):
        _check_valid(prof, lim, p1, 0.0, T)
        assert prof.t_end == 7.0 + T


@given(lim=lims, p0=st.floats(-1e4, 1e4), f=st.tuples(st.floats(0.0, 1.0), st.floats(1e-6, 1.0)), k=st.integers(-4, 4))
def test_speeding_up_over_exactly_the_distance_of_the_speed_change_is_feasible(lim, p0, f, k):
    """p1 − p0 = (v1² − v0²)/(2a) up to a few ulps: full acceleration all the way, ending at (p1, v1)."""
    v0, v1 = sorted((f[0] * lim.v_max, f[1] * lim.v_max))
    if v1 == v0:
        return
    p1 = _ulps(p0 + (v1 * v1 - v0 * v0) / (2 * lim.a_max), k)
    prof = time_optimal(p0, v0, p1, v1, lim)
    _check_valid(prof, lim, p1, v1, min_time(p0, v0, p1, v1, lim))
    excess = max(p1 - p0 - (v1 * v1 - v0 * v0) / (2 * lim.a_max), 0.0)
    assert (v1 - v0) / lim.a_max * (1 - 1e-9) - 1e-15 <= prof.duration <= (v1 - v0) / lim.a_max * (1 + 1e-9) + 2 * excess / v1 + 1e-15
    prof = fit_between(p0, v0, p1, v1, prof.duration, lim)
    _check_valid(prof, lim, p1, v1)


@given(lim=lims, p0=st.floats(-1e4, 1e4), f0=st.floats(1e-3, 1.0), short=st.floats(1e-9, 1e-3))
def test_stopping_short_by_more_than_rounding_is_still_infeasible(lim, p0, f0, short):
    """Short of the stopping distance by ≥ 1e-9 of the scale (positions, stopping distance): refused."""
    from mecanum.model.profiles import plan_min_time

    v0 = f0 * lim.v_max
    need = v0 * v0 / (2 * lim.d_max)
    p1 = p0 + need - short * max(abs(p0), abs(p0 + need), need)
    with pytest.raises(InfeasibleProfileError, match="moving forward"):
        time_optimal(p0, v0, p1, 0.0, lim)
    with pytest.raises(InfeasibleProfileError):
        fit_between(p0, v0, p1, 0.0, 10.0, lim)
    assert plan_min_time(p0, v0, 0.0, p1, 0.0, 0.0, lim) == math.inf


def test_the_paper_random_seed_2744_request_is_planned():
    s, v = 99.99877500000002, 0.034999999999999254  # the reference state, braking to rest at 100 m
    prof = time_optimal(s, v, 100.0, 0.0, PAPER, t0=123.93)
    _check_valid(prof, PAPER, 100.0, 0.0)
    assert prof.duration == pytest.approx(0.07, abs=1e-12)


@given(lim=lims, D=st.floats(1e-3, 1e3), k=st.integers(-3, 0))
def test_a_duration_a_few_ulps_below_t_min_is_t_min(lim, D, k):
    tm = t_min(D, lim)
    T = _ulps(tm, k)
    assert cruise_speed(D, T, lim) == cruise_speed(D, tm, lim)
    prof = rest_to_rest(D, lim, T, p0=1.0)
    assert prof.p_end == 1.0 + D and prof.duration == pytest.approx(tm, rel=1e-14)
    fit = fit_between(0.0, 0.0, D, 0.0, T, lim, t0=50.0)
    assert fit.t_end == 50.0 + T and fit.p_end == D and all(d >= 0 for d in fit.durations)


# --- the fast public rest-to-rest functions --------------------------------------------------------


@given(lim=lims, D=st.one_of(st.floats(0.0, 1e3), st.just(0.0)), stretch=st.floats(1.0, 10.0))
def test_public_functions_agree_bit_for_bit_with_the_planner(lim, D, stretch):
    from mecanum.model.profiles import TrapezoidPlanner

    planner = TrapezoidPlanner(lim)
    tm, *_ = planner.plan(D)
    assert t_min(D, lim) == tm
    T = tm * stretch if tm > 0 else stretch
    _, vc, t1, tc, t3 = planner.plan(D, T)
    assert cruise_speed(D, T, lim) == vc
    prof = rest_to_rest(D, lim, T, t0=2.0, p0=-3.0)
    if D > 0:
        assert prof.durations == (t1, tc, t3) and prof.peak_speed == vc
    # the closed-form knots are those the validating constructor integrates from the phases
    ref = PiecewiseProfile(2.0, -3.0, 0.0, prof.durations, prof.accelerations)
    np.testing.assert_allclose(prof._kt, ref._kt, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(prof._kp, ref._kp, rtol=1e-12, atol=1e-12 * max(1.0, D))
    np.testing.assert_allclose(prof._kv, ref._kv, rtol=1e-12, atol=1e-12 * lim.v_max)
    assert prof.p_end == -3.0 + D and prof.t_end == 2.0 + T and prof.v_end == 0.0
    assert rest_to_rest(D, lim, t0=2.0).duration == pytest.approx(tm, rel=1e-15, abs=1e-15)


@pytest.mark.parametrize(
    "call,field",
    [
        (lambda: t_min("far", PAPER), "distance"),
        (lambda: t_min(-0.5, PAPER), "distance"),
        (lambda: t_min(math.inf, PAPER), "distance"),
        (lambda: cruise_speed(math.nan, 10.0, PAPER), "distance"),
        (lambda: cruise_speed(1.0, -2.0, PAPER), "duration"),
        (lambda: cruise_speed(1.0, None, PAPER), "duration"),
        (lambda: rest_to_rest(-1.0, PAPER, 10.0), "distance"),
        (lambda: rest_to_rest(1.0, PAPER, math.nan), "duration"),
        (lambda: rest_to_rest(1.0, PAPER, 0.0), "duration"),
        (lambda: rest_to_rest(1.0, PAPER, 10.0, t0=math.inf), "t0"),
        (lambda: rest_to_rest(1.0, PAPER, 10.0, p0="here"), "p0"),
    ],
)
def test_fast_paths_still_validate_and_name_the_field(call, field):
    with pytest.raises(ProfileError, match=rf"^{field}: "):
        call()


def test_fast_paths_accept_ints_and_numpy_floats():
    assert t_min(40, PAPER) == t_min(np.float64(40.0), PAPER) == t_min(40.0, PAPER)
    assert cruise_speed(np.float32(40.0), 35, PAPER) == cruise_speed(40.0, 35.0, PAPER)
    prof = rest_to_rest(np.int64(40), PAPER, np.float64(35.0), t0=1, p0=np.float64(2.0))
    assert prof.p_end == 42.0 and prof.t_end == 36.0 and type(prof.t0) is float
