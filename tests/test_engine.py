"""The engine (System/Context): runs resolved once, each mission's own limits, failures per run,
the reference evaluated from knots, delays computed in the loop — through the library and the CLI."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import mecanum.kernel.loop as kernel
from mecanum.cli.app import app
from mecanum.model.kinematics import MecanumGeometry
from mecanum.model.missions import plan, plan_arrays
from mecanum.model.profiles import ProfileError
from mecanum.reconfig.policies import delay
from mecanum.scenario.files import dump_scenario, load_scenario
from mecanum.sim.lanes import profile_knots
from mecanum.sim.simulate import resolve, simulate, simulate_batch

runner = CliRunner()


def test_the_result_records_the_policy_and_seed_it_ran_with():
    """Bug: simulate(sc, policy="none") recorded the scenario's own policy, so re-running
    result.scenario gave another run (lateness 0 instead of 15 s)."""
    sc = load_scenario("paper")
    res = simulate(sc, policy="none", seed=5)
    assert res.scenario.policy == "none" and res.policy == "none" and res.scenario.seed == 5
    assert res.lateness == pytest.approx(15.0, abs=0.02)
    again = simulate(res.scenario)
    np.testing.assert_array_equal(again.state, res.state)
    assert again.lateness == res.lateness


def test_resolve_draws_random_obstacles_once_and_validates():
    sc = load_scenario("paper-random")
    spec = resolve(sc, 11, "deadline")
    assert spec.random_obstacles is None and spec.seed == 11 and spec.policy == "deadline"
    np.testing.assert_array_equal(simulate(spec).state, simulate(sc, seed=11, policy="deadline").state)
    with pytest.raises(ValueError, match="policy"):
        resolve(sc, 0, "sideways")
    with pytest.raises(ValueError, match="seed"):
        resolve(sc, -1)


@pytest.fixture(scope="module")
def wheel_limited():
    sc = load_scenario("paper")
    return sc.with_changes(geometry=replace(sc.geometry, max_wheel_speed=15.0))


def _mission_speeds(res):
    """Per mission, the largest reference path speed on its segment (m/s)."""
    out = []
    for pm in res.plan.missions:
        on = (res.progress >= pm.s_start) & (res.progress < pm.s_end)
        speed = np.linalg.norm(res.reference_velocity[on, :2], axis=1)
        out.append(float(speed.max()) if on.any() else 0.0)
    return out


@pytest.mark.parametrize("policy", ["catch-up", "deadline", "none"])
def test_replanning_keeps_each_missions_own_speed_limit(wheel_limited, policy):
    """Bug: re-planning used the robot's v_max (1.8 m/s) instead of each mission's (lowered by the
    wheel limit to 1.5/1.5/1.06 m/s): the reference outran the wheels, 60 % of samples saturated and
    the robot fell 5 m behind."""
    res = simulate(wheel_limited, policy=policy)
    caps = [pm.limits.v_max for pm in res.plan.missions]
    assert caps[2] < caps[0] < 1.8  # the limit binds, harder on the diagonal
    for got, cap in zip(_mission_speeds(res), caps):
        assert got <= cap * (1 + 1e-9), (got, cap)
    # with the bug the robot fell 5 m behind (mean error 0.51 m); re-planned at the cap it lags by
    # what the noisy feedback loses to saturation while cruising there (see docs/extensions.md)
    assert max(res.tracking_statistics().mean_abs[:2]) < 0.3
    assert max(res.tracking_statistics().max_abs[:2]) < 1.5


def test_wheel_limited_scenario_through_the_cli(wheel_limited, tmp_path):
    path = tmp_path / "limited.toml"
    path.write_text(dump_scenario(wheel_limited))
    caps = [pm.limits.v_max for pm in plan(wheel_limited.global_mission, wheel_limited.limits, wheel_limited.geometry).missions]
    out = tmp_path / "sim"
    result = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["peak_speed"] <= max(caps) * (1 + 1e-9)
    assert all(isinstance(m["feasible"], bool) for m in summary["missions"])
    out = tmp_path / "cmp"
    result = runner.invoke(app, ["compare", str(path), "--no-plots", "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "compare.json").read_text())
    rows = doc if isinstance(doc, list) else doc.get("runs", doc.get("policies", []))
    peaks = [r["peak_speed"] for r in (rows.values() if isinstance(rows, dict) else rows)]
    assert peaks and max(peaks) <= max(caps) * (1 + 1e-9)


def _fail_replans(monkeypatch) -> None:
    """Make every re-plan fail with "cannot go forward (injected)": the supervisor's own (looks
    between kernel calls) and the compiled lane decisions' (reported at the lane's first re-plan)."""
    import mecanum.kernel.replan as kernel_replan
    import mecanum.reconfig.policies as reconfig
    import mecanum.reconfig.supervisor as supervisor

    def broken(*args, **kwargs):
        raise ProfileError("cannot go forward (injected)")

    real = kernel_replan.decide_lane

    def decide(looks, actions, *args):  # the looks up to the first re-plan, then that one fails
        first = np.flatnonzero(np.asarray(actions) == 2)
        if first.size:
            j = int(first[0])
            which, m, looked, n_end, code = real(looks[:j], actions[:j], *args)
            if looked == j and looks[j] <= n_end:
                return which, m, j + 1, n_end, -2
        return real(looks, actions, *args)

    monkeypatch.setattr(supervisor, "replan", broken)
    monkeypatch.setattr(kernel_replan, "decide_lane", decide)
    monkeypatch.setattr(reconfig, "replan_error", lambda code, info, t: ProfileError("cannot go forward (injected)"))


def test_a_failed_replan_is_reported_per_run_and_the_batch_goes_on(monkeypatch):
    """A run whose re-plan fails is listed with its seed and reason; the other runs are unchanged."""
    sc = load_scenario("paper-random")
    seeds = list(range(12))
    clean = simulate_batch(sc, seeds)
    met = {int(s) for s, n in zip(clean.seeds, clean.obstacles_met) if n > 0}
    assert met and len(met) < len(seeds)

    _fail_replans(monkeypatch)
    batch = simulate_batch(sc, seeds)
    assert {f.seed for f in batch.failures} == met
    assert all("injected" in f.reason and "t =" in f.reason for f in batch.failures)
    kept = [seeds.index(int(s)) for s in batch.seeds]
    np.testing.assert_array_equal(batch.mean_abs, clean.mean_abs[kept])
    with pytest.raises(ProfileError, match="seed"):
        simulate(sc, seed=min(met))


def test_paper_random_seeds_0_to_3000_all_complete():
    """Bug: seed 2744 raised InfeasibleProfileError in a re-plan (a braking distance equal to the
    distance left, up to rounding) and killed a 2,745-run Monte Carlo."""
    batch = simulate_batch(load_scenario("paper-random"), range(3001), workers=2)
    assert not batch.failures
    assert len(batch) == 3001 and batch.completed.all()
    i = int(np.nonzero(batch.seeds == 2744)[0][0])
    single = simulate(load_scenario("paper-random"), seed=2744)
    assert batch.lateness[i] == single.lateness


def test_reference_from_knots_equals_the_profile_and_path():
    """The kernel's reference (knots + segments) against PiecewiseProfile.sample and GlobalPath.pose."""
    sc = load_scenario("fab-bay")
    nominal = plan(sc.global_mission, sc.limits, sc.geometry)
    pa = plan_arrays(nominal, sc.controller.sample_time)
    kn = profile_knots([nominal.progress])
    t = np.concatenate(([-1.0], np.linspace(0.0, nominal.end_time + 5.0, 997), nominal.progress.knot_times))
    s, v, a = nominal.progress.sample(t)
    pose = nominal.path.pose(s)
    ci, si = 0, 0
    for i, ti in enumerate(np.sort(t)):
        k = np.searchsorted(np.sort(t), ti)
        p, vel, acc, ci = kernel.profile_at(kn, 0, float(ti), ci)
        order = np.argsort(t)[i]
        assert p == pytest.approx(s[order], abs=1e-12) and vel == pytest.approx(v[order], abs=1e-12)
        x, y, th, si = kernel.path_pose(pa, p, si)
        np.testing.assert_allclose([x, y, th], pose[order], atol=1e-12)
        assert k >= 0


def test_delays_in_the_loop_equal_the_numpy_definition():
    """δ computed by the loop (the lane's pass) against reconfig.delay on the stored progress."""
    res = simulate(load_scenario("paper"))
    ref = delay(res.plan.progress, res.time, res.progress)
    done = np.nonzero(res.progress >= res.plan.path.length - 1e-9)[0]
    ref[done[0]:] = ref[done[0]]  # frozen once the global mission is done
    np.testing.assert_allclose(res.delay, ref, atol=1e-9)
    assert res.final_delay == res.delay[-1] and res.outcome.max_delay == res.delay.max()


@settings(max_examples=12, deadline=None)
@given(
    blockages=st.lists(st.tuples(st.floats(0.0, 120.0), st.floats(0.05, 25.0)), max_size=4),
    policy=st.sampled_from(["catch-up", "deadline", "none"]),
)
def test_lane_figures_from_few_samples_equal_those_of_every_sample(blockages, policy):
    """The reference's figures (max δ, final δ, arrivals, peak speed) come from a few samples per
    piece of the reference (kernel._lane_candidates); against the every-sample definition on the
    stored trace: equal, the maximum δ to rounding."""
    from mecanum.model.sensors import Blockage

    obstacles = tuple(Blockage(t, d, f"b{i}") for i, (t, d) in enumerate(blockages))
    sc = load_scenario("paper").with_changes(obstacles=obstacles, policy=policy)
    res = simulate(sc)
    f = res.outcome
    assert f.final_delay == res.delay[-1]
    assert f.max_delay == pytest.approx(float(res.delay.max()), abs=1e-12)
    rv = res.reference_velocity
    assert f.peak_speed == pytest.approx(float(np.hypot(rv[:, 0], rv[:, 1]).max()), rel=1e-12)
    for goal, arrival in zip((pm.s_end for pm in res.plan.missions), f.arrival_times):
        reached = np.nonzero(res.progress >= goal - 1e-9)[0]
        assert arrival == res.time[reached[0]] if reached.size else math.isnan(arrival)


def test_nominal_pose_and_robot_delay_computed_when_read_equal_their_numpy_definitions():
    """Computed from the stored run when first read (kernel.trace_extras): the nominal pose is the
    path at the nominal's progress; the robot's δ is δ of the robot projected on the path (away
    from the path's corners, where the loop's local search and the global nearest point agree),
    frozen once the robot is at the end. Pickled, the result carries the computed arrays."""
    import pickle

    res = simulate(load_scenario("paper"))
    plan_ = res.plan
    s_nom, _, _ = plan_.progress.sample(res.time)
    np.testing.assert_allclose(res.nominal_pose, plan_.path.pose(s_nom), rtol=0, atol=1e-9)
    s_robot = plan_.path.project(res.state[:, :2])
    ref = delay(plan_.progress, res.time, s_robot)
    done = np.nonzero(s_robot >= plan_.path.length - 1e-9)[0]
    if done.size:
        ref[done[0]:] = ref[done[0]]
    corners = plan_.path.points[1:-1]
    far = np.min(np.hypot(res.state[:, None, 0] - corners[None, :, 0], res.state[:, None, 1] - corners[None, :, 1]),
                 axis=1) > 0.5
    assert far.mean() > 0.9
    np.testing.assert_allclose(res.robot_delay[far], ref[far], rtol=0, atol=1e-9)
    again = pickle.loads(pickle.dumps(res.extras))
    assert np.array_equal(again.value[0], res.nominal_pose) and np.array_equal(again.value[1], res.robot_delay)


def test_batch_equals_single_runs_exactly_whatever_the_threads():
    sc = load_scenario("fab-bay")  # circles: every run its own lane, events from its own motion
    seeds = [0, 5, 9]
    for workers in (1, 2):
        batch = simulate_batch(sc, seeds, keep_runs=True, workers=workers)
        for run, seed in zip(batch.runs, seeds):
            single = simulate(sc, seed=seed)
            for name in ("state", "measurement", "wheel_speeds", "delay", "robot_delay", "reference_pose"):
                np.testing.assert_array_equal(getattr(run, name), getattr(single, name), err_msg=name)
            assert run.outcome == single.outcome


def test_lane_figures_equal_the_stored_samples():
    """The loop's own figures (sums, arrivals, peak speed, effort) against the stored samples."""
    res = simulate(load_scenario("paper"), seed=4)
    e = np.abs(res.errors())
    f = res.outcome
    np.testing.assert_allclose(f.tracking.mean_abs, e.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(f.tracking.std_abs, e.std(axis=0, ddof=1), rtol=1e-6)
    np.testing.assert_allclose(f.tracking.max_abs, e.max(axis=0), rtol=1e-12)
    for pm, arrival in zip(res.plan.missions, f.arrival_times):
        assert arrival == res.time[np.nonzero(res.progress >= pm.s_end - 1e-9)[0][0]]
    assert f.peak_speed == np.max(np.abs(res.reference.speed(res.time)))
    u = res.wheel_speeds[:-1]
    assert f.effort == pytest.approx(float(np.sum(u * u)) * 0.01, rel=1e-12)
    assert f.samples == res.time.size and math.isfinite(f.max_wheel_speed)


def test_long_horizons_do_not_allocate_ahead():
    """Without stored samples a block of runs holds a few kB per run, whatever the horizon."""
    sc = load_scenario("paper").with_changes(horizon=2000.0)
    batch = simulate_batch(sc, range(3))
    assert (batch.samples == 200_001).all() and batch.completed.all()


def test_the_wheel_limit_of_the_loop_is_inf_without_a_limit():
    sc = load_scenario("paper")
    from mecanum.sim.lanes import loop_params

    assert loop_params(sc).law.wmax == math.inf
    limited = loop_params(sc.with_changes(geometry=MecanumGeometry(0.1, 0.25, 0.3, 12.0)))
    assert limited.law.wmax == 12.0


@pytest.mark.parametrize("jerk", [None, 0.8])
def test_compiled_profile_evaluation_and_inversion_equal_the_numpy_oracle(jerk):
    """PiecewiseProfile.sample/time_at (compiled) against an independent numpy implementation, on the
    nominal of fab-bay (stations where the plan waits) and on a stop-and-re-plan reference."""
    import oracles

    from mecanum.reconfig.policies import replan as replan_
    from mecanum.reconfig.policies import stop as stop_

    sc = load_scenario("fab-bay")
    limits = replace(sc.limits, j_max=jerk)
    nominal = plan(sc.global_mission, limits, sc.geometry)
    prof = replan_("catch-up", stop_(nominal.progress, 9.0, limits), 14.0, nominal)
    rng = np.random.default_rng(0)
    for p in (nominal.progress, prof):
        t = np.concatenate((rng.uniform(p.t0 - 3, p.t_end + 3, 2000), p.knot_times))
        for got, want in zip(p.sample(t), oracles.sample(p, t)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        q = np.concatenate((rng.uniform(-1.0, p.p_end + 1.0, 2000), p._kp))
        first, last = p.time_at(q)
        np.testing.assert_allclose(first, oracles.invert(p, q, "left"), atol=1e-9)
        finite = np.isfinite(last)
        np.testing.assert_allclose(last[finite], oracles.invert(p, q[finite], "right"), atol=1e-9)


def test_the_planners_scalar_evaluation_equals_the_kernels():
    """PiecewiseProfile.state3 (Python floats, used by the planner) against the compiled evaluation."""
    sc = load_scenario("paper")
    nominal = plan(sc.global_mission, replace(sc.limits, j_max=0.7), sc.geometry)
    prof = nominal.progress
    t = np.random.default_rng(1).uniform(prof.t0 - 2, prof.t_end + 2, 500)
    pos, vel, acc = prof.sample(t)
    for i, ti in enumerate(t):
        p, v, a = prof.state3(float(ti))
        assert p == pytest.approx(pos[i], abs=1e-12) and v == pytest.approx(vel[i], abs=1e-12)
        assert a == pytest.approx(acc[i], abs=1e-12)


def test_montecarlo_cli_reports_failed_runs_and_goes_on(monkeypatch, tmp_path):
    _fail_replans(monkeypatch)
    out = tmp_path / "mc"
    result = runner.invoke(app, ["montecarlo", "paper-random", "--runs", "12", "--no-plots", "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "montecarlo.json").read_text())
    assert doc["failures"] and all("injected" in f["reason"] for f in doc["failures"])
    assert doc["runs"] + len(doc["failures"]) == 12
    out2 = tmp_path / "all"
    result = runner.invoke(app, ["montecarlo", "paper", "--runs", "3", "--no-plots", "--out", str(out2)])
    assert result.exit_code == 2 and "every run failed" in result.output
    assert not out2.exists()


@pytest.mark.parametrize("command", ["simulate", "compare", "animate"])
def test_a_run_that_cannot_be_completed_is_an_error_not_a_traceback(monkeypatch, tmp_path, command):
    _fail_replans(monkeypatch)
    out = tmp_path / ("run.gif" if command == "animate" else "out")
    result = runner.invoke(app, [command, "paper", "--out", str(out)] + ([] if command == "animate" else ["--no-plots"]))
    assert result.exit_code == 2, result.output
    assert "cannot be completed" in result.output and "injected" in result.output
    assert not out.exists()


def _disc_ahead(gap: float, radius: float = 0.3, at: float = 10.0):
    """paper-clear with a disc appearing at ``at`` s, ``gap`` m (edge) ahead of the robot then."""
    from mecanum.model.sensors import CircleObstacle

    sc = load_scenario("paper-clear").with_changes(horizon=20.0)
    free = simulate(sc)
    k = int(round(at / sc.controller.sample_time))
    x, y = free.state[k, :2]
    disc = CircleObstacle((float(x + gap + radius), float(y)), radius, at, 15.0, "pillar")
    return sc.with_changes(obstacles=(disc,))


def test_contact_with_a_disc_is_found_and_equals_the_stored_clearance():
    sc = _disc_ahead(0.05)  # appears under the robot's footprint: it cannot stop in time
    res = simulate(sc)
    foot = sc.geometry.footprint_radius
    assert res.outcome.min_clearance == pytest.approx(float(np.min(res.clearance)), abs=0.0)
    inside = res.clearance < foot
    assert inside.any() and res.outcome.contacts
    first = res.outcome.contacts[0]
    assert first.obstacle == "pillar"
    assert first.time == pytest.approx(float(res.time[np.argmax(inside)]), abs=1e-9)
    assert first.depth == pytest.approx(foot - float(np.min(res.clearance)), rel=1e-12)
    batch = simulate_batch(sc, [sc.seed, sc.seed + 1])
    assert batch.contact[0] and batch.min_clearance[0] == res.outcome.min_clearance


def test_no_contact_when_the_disc_is_seen_far_enough_ahead():
    sc = _disc_ahead(4.0)
    res = simulate(sc)
    assert res.events, "the sonar must see the disc"
    assert not res.outcome.contacts and res.outcome.min_clearance == float(np.min(res.clearance))
    assert res.outcome.min_clearance > sc.geometry.footprint_radius
    assert not simulate_batch(sc, [sc.seed]).contact.any()
    free = simulate_batch(load_scenario("paper-clear"), [0])
    assert free.min_clearance[0] == math.inf and not free.contact[0]


def _short_first_mission(jerk: bool = False):
    """Two missions, the first shorter than its t_min (30 m in 15 s at 1.8 m/s, 0.5 m/s²)."""
    from mecanum.model.missions import GlobalMission, Mission
    from mecanum.model.sensors import PoseSensor

    sc = load_scenario("paper-clear")
    m1 = Mission.along((0.0, 0.0), 0.0, 30.0, 15.0, name="short")
    m2 = Mission.along(m1.goal, math.pi / 2, 10.0, 30.0, name="next")
    sc = sc.with_changes(global_mission=GlobalMission((m1, m2)), sensor=PoseSensor(np.zeros((3, 3))), obstacles=())
    if jerk:
        sc = sc.with_changes(limits=replace(sc.limits, j_max=1.0))
    return sc


@pytest.mark.parametrize("jerk", [False, True])
def test_delay_shows_the_lateness_of_a_mission_shorter_than_its_t_min(jerk):
    sc = _short_first_mission(jerk)
    res = simulate(sc)
    pm = res.plan.missions[0]
    assert pm.t_min > pm.mission.duration  # the premise
    k = int(np.argmax(res.progress >= pm.s_end - 1e-9))  # the reference reaches the first goal
    ts = sc.controller.sample_time
    assert res.delay[k] == pytest.approx(pm.planned_end - pm.nominal_end, abs=ts)
    assert res.outcome.max_delay == pytest.approx(pm.planned_end - pm.nominal_end, abs=ts)
    assert res.delay[0] == pytest.approx(0.0, abs=1e-9)  # late only as time goes by
    assert np.all(np.diff(res.delay[: k + 1]) >= -1e-9)  # the deficit grows through the mission
    assert res.delays_at_arrival()[0] == pytest.approx(pm.planned_end - pm.nominal_end, abs=ts)


def test_the_schedule_is_the_plan_where_the_plan_keeps_it():
    from mecanum.model.missions import schedule_profile

    nominal = plan(load_scenario("paper").global_mission, load_scenario("paper").limits)
    assert schedule_profile(nominal) is nominal.progress
    late = plan(_short_first_mission().global_mission, _short_first_mission().limits)
    sched = schedule_profile(late)
    for pm in late.missions:  # at each nominal end the schedule is at the mission's goal, at rest
        s, v, _ = sched.state3(pm.nominal_end)
        assert s == pytest.approx(pm.s_end, abs=1e-9) and v == pytest.approx(0.0, abs=1e-9)
    assert sched.peak_speed > late.progress.peak_speed  # the schedule asks for more than t_min allows


def test_the_robots_own_arrival_equals_the_stored_trajectory():
    """The loop's robot arrival against the stored samples: goal j is open while the reference
    heads for it or the next one (the last from then on); the first such sample within tolerance."""
    from dataclasses import replace as dc_replace

    from mecanum.model.missions import GOAL_TOLERANCE

    lagging = load_scenario("paper-clear")
    lagging = lagging.with_changes(geometry=dc_replace(lagging.geometry, max_wheel_speed=9.8), horizon=400.0)
    for sc in (load_scenario("paper"), load_scenario("fab-bay"), lagging):
        res = simulate(sc)
        s_end = np.array([pm.s_end for pm in res.plan.missions])
        reached = np.sum(res.progress[:, None] >= s_end[None, :] - 1e-9, axis=1)  # goals the reference reached
        nm = s_end.size
        for j, m in enumerate(res.plan.global_mission.missions):
            d = np.hypot(res.state[:, 0] - m.goal[0], res.state[:, 1] - m.goal[1])
            open_ = (reached == j) | (reached == j + 1) | ((j == nm - 1) & (reached == nm))
            hits = np.nonzero(open_ & (d <= GOAL_TOLERANCE))[0]
            want = float(res.time[hits[0]]) if hits.size else math.nan
            got = res.outcome.robot_arrival_times[j]
            assert (math.isnan(want) and math.isnan(got)) or got == want, (sc.name, j, got, want)
        batch = simulate_batch(sc, [sc.seed])
        np.testing.assert_array_equal(batch.robot_arrival_times[0], res.outcome.robot_arrival_times)
    assert math.isfinite(res.outcome.robot_arrival_times[-1])  # the lagging robot ends at its last goal


def test_a_robot_that_lags_arrives_after_its_reference():
    """A wheel limit far below what the plan asks: the reference arrives, the robot does not keep up."""
    sc = load_scenario("paper-clear")
    slow = sc.with_changes(geometry=replace(sc.geometry, max_wheel_speed=10.0))
    res = simulate(slow, policy="none")
    ref, robot = res.outcome.arrival_times[0], res.outcome.robot_arrival_times[0]
    assert math.isnan(robot) or robot > ref + 0.1
    k = int(np.argmax(res.time >= ref))
    goal = res.plan.global_mission.missions[0].goal
    assert math.hypot(res.state[k, 0] - goal[0], res.state[k, 1] - goal[1]) > 1.0  # metres behind
    ok = simulate(sc)
    assert abs(ok.outcome.robot_arrival_times[0] - ok.outcome.arrival_times[0]) < 1.0  # keeps up: close
