"""Profiles: analytic values, Ruckig as an independent oracle, limits on random inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig, Trajectory

from mecanum.profiles import (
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
    from mecanum.profiles import exact_feasible, plan_between, plan_rest_to_rest, plan_t_min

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
