"""Delay management: the paper's obstacle run, time-optimal catch-up, limits of re-planned references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from mecanum.model.missions import plan
from mecanum.model.profiles import InfeasibleProfileError, MotionLimits, PiecewiseProfile, min_time, rest_to_rest
from mecanum.model.sensors import Blockage, CircleObstacle, PoseSensor, Sonar
from mecanum.reconfig.policies import POLICIES, delay, earliest_rendezvous, replan, stop
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate


@pytest.fixture(scope="module")
def paper_obstacles():
    return load_scenario("paper")


@pytest.fixture(scope="module")
def runs(paper_obstacles):
    noiseless = paper_obstacles.with_changes(sensor=PoseSensor(np.zeros((3, 3))))
    out = {("catch-up", "noisy"): simulate(paper_obstacles)}
    for policy in POLICIES:
        out[(policy, "noiseless")] = simulate(noiseless, policy=policy)
    return out


@pytest.mark.parametrize("noise", ["noiseless", "noisy"])
def test_paper_obstacle_run_with_catch_up(runs, noise):
    res = runs[("catch-up", noise)]
    m1, m2, m3 = res.plan.missions
    arrival = res.arrival_times()
    assert arrival[0] > m1.nominal_end + 1.0  # mission 1 cannot absorb obstacle 1
    before = (res.time > 50.0) & (res.time < 66.0)
    assert np.all(res.delay[before] < 0.05)  # compensated in mission 2 before obstacle 2
    assert arrival[1] > m2.nominal_end + 1.0  # obstacle 2 spills into mission 3
    assert abs(arrival[2] - m3.nominal_end) < 0.1  # the global mission ends on time
    assert abs(res.lateness) < 0.1
    obs = {o.name: o for o in res.obstacle_delays()}
    assert obs["Obstacle 1"].met_at == pytest.approx(28.0) and obs["Obstacle 2"].met_at == pytest.approx(66.0)
    assert obs["Obstacle 1"].compensated_at < 66.0 and obs["Obstacle 2"].compensated_at < m3.nominal_end
    assert res.peak_speed == pytest.approx(res.scenario.limits.v_max)


def test_noise_does_not_change_the_reference(runs):
    np.testing.assert_array_equal(runs[("catch-up", "noisy")].progress, runs[("catch-up", "noiseless")].progress)
    assert np.max(np.abs(runs[("catch-up", "noiseless")].errors())) < 1e-6


def test_policy_none_is_late_by_about_the_blocked_time(runs, paper_obstacles):
    blocked = sum(o.duration for o in paper_obstacles.obstacles)
    res = runs[("none", "noiseless")]
    assert res.lateness == pytest.approx(blocked, abs=1.0)
    assert res.peak_speed <= max(pm.cruise_speed for pm in res.plan.missions) + 1e-9


def test_policy_deadline_is_on_time_with_a_lower_peak_speed(runs):
    dl, cu = runs[("deadline", "noiseless")], runs[("catch-up", "noiseless")]
    assert abs(dl.lateness) < 0.1
    assert dl.peak_speed < cu.peak_speed


def test_delay_of_a_shifted_nominal_is_the_shift():
    lim = MotionLimits(0.5, 0.5, 1.8)
    nominal = rest_to_rest(40.0, lim, 35.0)
    t = np.linspace(3.0, 35.0, 200)
    late = nominal.shifted(1.7)
    np.testing.assert_allclose(delay(nominal, t, late.sample(t)[0]), 1.7, atol=1e-9)
    np.testing.assert_allclose(delay(nominal, t, nominal.sample(t)[0]), 0.0, atol=1e-9)


def test_delay_matches_a_brute_force_inverse(runs):
    res = runs[("catch-up", "noiseless")]
    dense = np.linspace(0.0, 124.0, 1_240_001)
    s_dense = res.plan.progress.sample(dense)[0]
    idx = np.minimum(np.searchsorted(s_dense, res.progress, side="left"), dense.size - 1)
    brute = res.time - np.minimum(dense[idx], res.time)
    np.testing.assert_allclose(res.delay, brute, atol=2e-4)


# --- time-optimality of the rendezvous against Ruckig ----------------------------------------------


def _ruckig_min_time(s0, v0, p, w, lim):
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [s0], [v0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [p], [w], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.min_acceleration = [lim.v_max], [lim.a_max], [-lim.d_max]
    inp.min_velocity = [0.0]
    inp.max_jerk = [math.inf]
    traj = Trajectory(1)
    try:
        assert Ruckig(1).calculate(inp, traj) == Result.Working
    except RuckigError:  # no forward-only motion reaches that state
        return math.inf
    return traj.duration


def _reachable(v0, w, tau, lim):
    """[shortest, longest] distance (m) a forward motion can cover in exactly tau (s) from speed v0 to w.

    Computed independently of mecanum.model.profiles: the longest accelerates then brakes (with a cruise at
    v_max if needed), the shortest brakes then accelerates (resting at 0 if there is time to spare).
    """
    a, d, vm = lim.a_max, lim.d_max, lim.v_max
    need = (w - v0) / a if w >= v0 else (v0 - w) / d
    if tau < need - 1e-12:
        return None
    vp = (tau + v0 / a + w / d) / (1 / a + 1 / d)
    if vp <= vm:
        longest = (vp**2 - v0**2) / (2 * a) + (vp**2 - w**2) / (2 * d)
    else:
        t1, t3 = (vm - v0) / a, (vm - w) / d
        longest = (vm**2 - v0**2) / (2 * a) + (vm**2 - w**2) / (2 * d) + vm * (tau - t1 - t3)
    vl = (v0 / d + w / a - tau) / (1 / d + 1 / a)
    vl = max(vl, 0.0)
    shortest = (v0**2 - vl**2) / (2 * d) + (w**2 - vl**2) / (2 * a)
    return shortest, longest


def _oracle(t0, s0, v0, nominal, lim, step=0.01):
    """Earliest t at which the robot can be exactly in the nominal state: a scan, then bisection."""

    def ok(t):
        p, w = nominal.state(t)
        span = _reachable(v0, max(w, 0.0), t - t0, lim)
        return span is not None and span[0] - 1e-9 <= p - s0 <= span[1] + 1e-9

    grid = np.append(np.arange(t0, nominal.t_end, step), nominal.t_end)
    first = next((float(t) for t in grid if ok(float(t))), None)
    if first is None:
        return None
    lo, hi = max(first - step, t0), first
    if ok(lo):
        return lo
    while hi - lo > 1e-11:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def _ruckig_scan(t0, s0, v0, nominal, lim, step=0.01):
    """First t at which Ruckig's minimum time to the nominal state fits in t − t0 (scan, bisection)."""

    def ok(t):
        p, w = nominal.state(t)
        return _ruckig_min_time(s0, v0, p, max(w, 0.0), lim) <= t - t0

    grid = np.append(np.arange(t0, nominal.t_end, step), nominal.t_end)
    first = next((float(t) for t in grid if ok(float(t))), None)
    if first is None:
        return None
    lo, hi = max(first - step, t0), first
    while hi - lo > 1e-11:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def test_catch_up_rendezvous_is_the_earliest_possible():
    """The planned rendezvous is the earliest time at which the robot, moving forward within the
    limits, can be exactly in the nominal state (position and speed). Two independent checks: a scan
    over candidate times of the distances reachable in exactly that time, and — when the robot is not
    faster than the nominal — a scan with Ruckig's minimum-time solution to each candidate state."""
    rng = np.random.default_rng(42)
    compared = faster = with_ruckig = 0
    for _ in range(150):
        lim = MotionLimits(*rng.uniform(0.2, 2.0, size=2), rng.uniform(0.5, 3.0))
        D = float(rng.uniform(5.0, 60.0))
        nominal = rest_to_rest(D, lim, min_time(0.0, 0.0, D, 0.0, lim) * float(rng.uniform(1.2, 3.0)))
        t0 = float(rng.uniform(0.0, 0.7 * nominal.duration))
        s_nom, w0 = nominal.state(t0)
        s0 = float(s_nom - rng.uniform(0.0, 0.4) * D)
        if s0 < 0:
            continue
        v0 = float(rng.uniform(0.0, lim.v_max))
        try:
            min_time(s0, v0, D, 0.0, lim)
        except InfeasibleProfileError:
            continue  # would overshoot the mission's goal
        ours = earliest_rendezvous(t0, s0, v0, nominal, nominal.t0, nominal.t_end, lim)
        oracle = _oracle(t0, s0, v0, nominal, lim)
        if ours is None or oracle is None:
            assert ours is None and oracle is None, (ours, oracle)
            continue
        assert ours == pytest.approx(oracle, abs=1e-6), (t0, s0, v0, lim, nominal)
        compared += 1
        if v0 > w0:
            faster += 1
        else:
            assert ours == pytest.approx(_ruckig_scan(t0, s0, v0, nominal, lim), abs=1e-6)
            with_ruckig += 1
    assert compared >= 60 and faster >= 10 and with_ruckig >= 30


# --- limits of every re-planned reference (reference level, exhaustive in time) ------------------


def _check_reference(progress, nominal, lim, t_end):
    t = np.linspace(nominal.progress.t0, t_end, 40001)
    s, v, a = progress.sample(t)
    assert np.all(v >= -1e-9) and np.all(v <= lim.v_max * (1 + 1e-9))
    assert np.all(a >= -lim.d_max * (1 + 1e-9)) and np.all(a <= lim.a_max * (1 + 1e-9))
    assert np.all(np.diff(s) >= -1e-9)  # never backwards
    for k in progress.knot_times:  # continuity of s and ṡ at every junction
        before, after = progress.sample(np.array([k - 1e-9, k + 1e-9]))[:2]
        assert abs(before[1] - before[0]) < 1e-6 and abs(after[1] - after[0]) < 1e-6
    knots = progress.knot_times
    ks, kv, _ = progress.sample(knots)
    for pm in nominal.missions:  # every mission reached ends at rest at its goal
        if progress.p_end >= pm.s_end - 1e-6:
            at_goal = np.abs(ks - pm.s_end) < 1e-6
            assert np.any(at_goal & (np.abs(kv) < 1e-9)), pm.mission.name


@settings(max_examples=150, deadline=None)
@given(
    policy=st.sampled_from(POLICIES),
    blockages=st.lists(
        st.tuples(st.floats(0.0, 120.0), st.floats(0.05, 20.0)), min_size=1, max_size=3
    ),
)
def test_re_planned_references_stay_within_the_limits(paper_obstacles, policy, blockages):
    nominal = plan(paper_obstacles.global_mission, paper_obstacles.limits)
    lim = nominal.limits
    progress = nominal.progress
    ts = 0.01
    for start, duration in sorted(blockages):
        start = round(start / ts) * ts
        end = round((start + duration) / ts) * ts
        progress = stop(progress, start, lim)
        progress = replan(policy, progress, max(end, start + ts), nominal)
    _check_reference(progress, nominal, lim, progress.t_end + 1.0)
    assert progress.p_end == pytest.approx(nominal.path.length, abs=1e-6)


def test_replan_while_still_decelerating_and_interrupting_a_catch_up(paper_obstacles):
    nominal = plan(paper_obstacles.global_mission, paper_obstacles.limits)
    lim = nominal.limits
    progress = stop(nominal.progress, 20.0, lim)
    _, v = progress.state(21.0)
    assert v > 0.5  # still braking from the cruise speed
    progress = replan("catch-up", progress, 21.0, nominal)
    _, v_catch = progress.state(24.0)
    assert v_catch > nominal.missions[0].cruise_speed  # catching up above the nominal speed
    progress = stop(progress, 24.0, lim)
    progress = replan("catch-up", progress, 26.0, nominal)
    _check_reference(progress, nominal, lim, 130.0)
    assert abs(delay(nominal.progress, 40.0, progress.state(40.0)[0])) < 1e-6  # caught up in mission 1


# --- geometric obstacles -------------------------------------------------------------------------


@pytest.mark.parametrize("noisy", [False, True])
def test_circle_obstacle_on_the_path_keeps_the_safety_distance(paper_obstacles, noisy):
    box = CircleObstacle((20.0, 0.0), 0.5, 0.0, 40.0, "box")
    beside = CircleObstacle((10.0, 2.5), 0.5, 0.0, 124.0, "beside")  # near, but off the path
    behind = CircleObstacle((60.0, -2.0), 0.5, 0.0, 124.0, "behind")  # never ahead within range
    sonar = Sonar(range=6.0, field_of_view=math.radians(60), safety_distance=1.0)
    sc = paper_obstacles.with_changes(obstacles=(box, beside, behind), sonar=sonar)
    if not noisy:
        sc = sc.with_changes(sensor=PoseSensor(np.zeros((3, 3))))
    res = simulate(sc)
    kinds = [(e.kind, e.obstacles) for e in res.events]
    assert kinds == [("blocked", ("box",)), ("clear", ())]
    assert res.events[1].time == pytest.approx(40.0)  # resumes when the obstacle is gone
    near = np.hypot(res.state[:, 0] - 20.0, res.state[:, 1]) - 0.5
    present = res.time < 40.0
    assert np.min(near[present]) >= sonar.safety_distance
    assert np.min(res.clearance) >= sonar.safety_distance
    assert abs(res.lateness) < 0.1  # delay compensated later
    assert res.delay.max() > 20.0  # it did wait


def test_scenario_rejects_a_sonar_too_short_for_circle_obstacles():
    import tomllib
    from importlib import resources

    from mecanum.scenario.problems import ScenarioError
    from mecanum.scenario.schema import parse_scenario

    doc = tomllib.loads(resources.files("mecanum").joinpath("scenarios").joinpath("paper.toml").read_text("utf-8"))
    doc["obstacles"] = [{"kind": "circle", "center": [20.0, 0.0], "radius": 0.5, "appear": 0.0, "disappear": 40.0}]
    doc["sonar"]["range"] = 2.0
    with pytest.raises(ScenarioError, match=r"sonar\.range: must be at least"):
        parse_scenario(doc)


def test_blockage_only_interrupts_within_its_window(paper_obstacles):
    sc = paper_obstacles.with_changes(
        obstacles=(Blockage(10.0, 0.3, "short"),), sensor=PoseSensor(np.zeros((3, 3)))
    )
    res = simulate(sc)
    assert [e.kind for e in res.events] == ["blocked", "clear"]
    assert [e.time for e in res.events] == pytest.approx([10.0, 10.3])
    assert abs(res.lateness) < 1e-6


def test_delay_is_frozen_at_the_arrival_once_the_global_mission_is_over(paper_obstacles):
    sc = paper_obstacles.with_changes(sensor=PoseSensor(np.zeros((3, 3))), horizon=150.0)
    res = simulate(sc, policy="none")
    arrival = res.arrival_times()[-1]
    after = res.time >= arrival
    assert res.time[-1] == pytest.approx(150.0)
    np.testing.assert_allclose(res.delay[after], arrival - res.plan.missions[-1].nominal_end, atol=1e-5)
    assert res.final_delay == pytest.approx(res.lateness, abs=1e-5)  # sqrt-sensitive near rest


# --- re-planning from a reference braking to rest exactly at a mission goal ------------------------
# Regression: paper-random seed 2744 re-planned at 123.93 s from (99.998775 m, 0.035 m/s, −0.5 m/s²),
# braking to rest at the goal (100 m) of the last mission; the distance left, rounded relative to
# 100 m, came out 2e-14 m short of v²/(2d) and the re-plan raised InfeasibleProfileError.


def _check_replanned(progress, nominal, lim):
    """Within the limits, forward only, every mission's goal reached at rest, the path's end too."""
    kt, kp, kv = np.array(progress._kt), np.array(progress._kp), np.array(progress._kv)
    assert np.all(np.diff(kt) >= 0.0) and all(d >= 0.0 for d in progress.durations)
    assert np.all(kv >= -1e-12) and np.all(kv <= lim.v_max * (1 + 1e-9))
    assert all(-lim.d_max * (1 + 1e-9) <= a <= lim.a_max * (1 + 1e-9) for a in progress.accelerations)
    assert np.all(np.diff(kp) >= -1e-9 * max(1.0, nominal.path.length))
    t = np.linspace(progress.t0, progress.t_end + 1.0, 4001)
    s, v, _ = progress.sample(t)
    assert np.all(np.diff(s) >= -1e-9 * max(1.0, nominal.path.length)) and np.all(v <= lim.v_max * (1 + 1e-9))
    for pm in nominal.missions:
        at_goal = np.abs(kp - pm.s_end) <= 1e-9 * max(1.0, pm.s_end)
        assert np.any(at_goal & (np.abs(kv) <= 1e-9 * lim.v_max)), pm.mission.name
    assert progress.p_end == pytest.approx(nominal.path.length, rel=1e-9)
    assert progress.v_end == pytest.approx(0.0, abs=1e-12 * lim.v_max)  # the nominal's own rounding


def _braking_into(progress, goal, lim):
    """(start, end) times of the phase in which ``progress`` brakes at d_max to rest at ``goal``."""
    kt, kp, kv = progress._kt, progress._kp, progress._kv
    for k in range(1, len(kt)):
        if (
            abs(kp[k] - goal) <= 1e-9 * max(1.0, goal) and kv[k] == pytest.approx(0.0, abs=1e-12)
            and progress.accelerations[k - 1] == -lim.d_max and kt[k] > kt[k - 1]
        ):
            return kt[k - 1], kt[k]
    raise AssertionError(f"no braking phase into {goal}")


@settings(max_examples=150, deadline=None)
@given(
    policy=st.sampled_from(POLICIES),
    lim=st.builds(MotionLimits, st.floats(0.2, 3.0), st.floats(0.2, 3.0), st.floats(0.3, 3.0)),
    legs=st.lists(st.tuples(st.floats(0.5, 60.0), st.floats(1.0, 2.0)), min_size=1, max_size=3),
    start=st.floats(0.0, 1e3),
    which=st.integers(0, 2),
    late=st.one_of(st.just(0.0), st.floats(1e-3, 20.0)),
    frac=st.one_of(st.floats(0.0, 1.0, exclude_max=True), st.floats(0.99, 1.0, exclude_max=True)),
)
def test_replan_from_a_reference_braking_to_rest_exactly_at_a_mission_goal(policy, lim, legs, start, which, late, frac):
    """The reference brakes at d_max to rest at a mission's goal — on time, or late by ``late`` s, when
    catch-up finds no rendezvous and must go to the goal in minimum time: a distance left equal to the
    stopping distance up to rounding. Every policy re-plans, within the limits, ending at the goal."""
    from mecanum.model.missions import GlobalMission, Mission
    from mecanum.model.profiles import t_min

    x, missions = start, []
    for D, stretch in legs:
        missions.append(Mission((x, 0.0), (x + D, 0.0), t_min(D, lim) * stretch))
        x += D
    nominal = plan(GlobalMission(tuple(missions), start_time=start / 7.0), lim)
    which = min(which, len(missions) - 1)
    reference = nominal.progress.shifted(late)
    t_a, t_b = _braking_into(reference, nominal.missions[which].s_end, lim)
    t = t_a + frac * (t_b - t_a)
    out = replan(policy, reference, t, nominal)
    _check_replanned(out, nominal, lim)
    assert out.state(t) == pytest.approx(reference.state(t), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("policy", POLICIES)
def test_replan_of_the_paper_random_seed_2744_state(paper_obstacles, policy):
    nominal = plan(paper_obstacles.global_mission, paper_obstacles.limits)
    lim = nominal.limits
    t, s, v = 123.93, 99.99877500000002, 0.034999999999999254  # the reference state, braking to 100 m
    braking = PiecewiseProfile(t, s, v, (v / lim.d_max,), (-lim.d_max,))
    out = replan(policy, braking, t, nominal)
    assert out.p_end == pytest.approx(100.0, rel=1e-12) and out.v_end == pytest.approx(0.0, abs=1e-12)
    assert out.t_end == pytest.approx(124.0, abs=1e-9)
    assert all(d >= 0.0 for d in out.durations) and out.peak_speed <= v
