"""The live executor: fed the simulator's measurements it gives the simulator's commands; faults and
stalls stop the reference and are flagged; the policy re-plans when the way is clear."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum.executor import MEASUREMENT_FAULT, STALL, MissionExecutor
from mecanum.model.estimation import EstimatorParams
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate


def _replay(sc, res, *, sonar: bool = False):
    ex = MissionExecutor(sc, policy=res.policy)
    steps = []
    for k in range(res.time.size):
        steps.append(ex.step(res.measurement[k], sonar_position=res.state[k, :2] if sonar else None))
    return ex, steps


@pytest.mark.parametrize("name", ["paper", "fab-bay"])
def test_fed_the_simulators_measurements_the_executor_commands_what_the_simulator_did(name):
    sc = load_scenario(name)
    res = simulate(sc)
    ex, steps = _replay(res.scenario, res, sonar=True)  # discs are seen from the true position, as simulated
    wheels = np.array([s.wheel_speeds for s in steps])
    np.testing.assert_allclose(wheels, res.wheel_speeds, rtol=0, atol=1e-9)
    np.testing.assert_allclose([s.reference for s in steps], res.reference_pose, rtol=0, atol=1e-9)
    np.testing.assert_allclose([s.progress for s in steps], res.progress, rtol=0, atol=1e-9)
    np.testing.assert_allclose([s.delay for s in steps], res.delay, rtol=0, atol=1e-9)
    np.testing.assert_allclose([s.saturation for s in steps], res.saturation, rtol=0, atol=1e-12)
    assert [(pytest.approx(t), kind, names) for t, kind, names in ex.events] == [
        (e.time, e.kind, e.obstacles) for e in res.events
    ]
    assert all(s.valid for s in steps)


def test_with_the_kalman_filter_too():
    sc = load_scenario("paper").with_changes(estimator=EstimatorParams(kind="kalman"))
    res = simulate(sc)
    _, steps = _replay(res.scenario, res)
    np.testing.assert_allclose([s.wheel_speeds for s in steps], res.wheel_speeds, rtol=0, atol=1e-9)
    np.testing.assert_allclose([s.pose_used for s in steps], res.estimate, rtol=0, atol=1e-9)


def _executor():
    return MissionExecutor(load_scenario("paper-clear"))


@settings(max_examples=30, deadline=None)
@given(bad=st.sampled_from([math.nan, math.inf, -math.inf]), axis=st.integers(0, 2), at=st.integers(50, 500))
def test_a_bad_measurement_gets_a_zero_command_stops_the_reference_and_is_flagged(bad, axis, at):
    ex = _executor()
    for _ in range(at):  # a robot on its reference
        ex.step(ex._reference(ex.t0 + ex.ts * ex.k)[0])
    y = ex._reference(ex.t0 + ex.ts * ex.k)[0].copy()
    y[axis] = bad
    out = ex.step(y)
    assert not out.valid and MEASUREMENT_FAULT in out.blocked and "not finite" in out.fault
    np.testing.assert_array_equal(out.wheel_speeds, np.zeros(4))
    assert out.replanned and ex.supervisor.stopped
    # good measurements again: the way clears and the policy re-plans
    good = ex.step(ex._reference(ex.t0 + ex.ts * ex.k)[0])
    assert good.valid and good.replanned and not ex.supervisor.stopped
    assert [kind for _, kind, _ in ex.events] == ["blocked", "clear"]


def test_a_stale_or_malformed_measurement_is_a_fault():
    ex = _executor()
    out = ex.step([0.0, 0.0, 0.0], stamp=-1.0)
    assert not out.valid and "stale" in out.fault and not np.any(out.wheel_speeds)
    ex = _executor()
    out = ex.step([0.0, 0.0])
    assert not out.valid and "(x, y, θ)" in out.fault
    ex = _executor()
    assert ex.step([0.0, 0.0, 0.0], stamp=0.0).valid  # fresh


def test_a_robot_that_does_not_move_is_treated_as_blocked_then_caught_up():
    ex = MissionExecutor(load_scenario("paper-clear"), stall_time=2.0, stall_distance=0.3)
    steps = [ex.step([0.0, 0.0, 0.0]) for _ in range(1200)]  # the robot is stuck at its start for 12 s
    first = next(i for i, s in enumerate(steps) if STALL in s.blocked)
    # the reference has moved more than 0.3 m only after ~1.1 s (½ a t² at 0.5 m/s²); stall after 2 s of that
    assert 2.0 <= steps[first].time <= 4.0
    assert steps[-1].speed == pytest.approx(0.0, abs=1e-9)  # the reference stopped for the stuck robot
    assert all(STALL in s.blocked for s in steps[first:])  # and stays stopped while the robot is stuck
    assert steps[-1].delay > 5.0
    # the robot moves again (it follows its reference from here): the way clears, the policy re-plans
    out = ex.step([1.0, 0.0, 0.0])
    assert STALL not in out.blocked and out.replanned


def test_reported_obstacles_stop_and_release_the_reference():
    ex = _executor()
    pose = lambda: ex._reference(ex.t0 + ex.ts * ex.k)[0]  # noqa: E731 - a robot on its reference
    for _ in range(1000):
        ex.step(pose())
    out = ex.step(pose(), blocked=("forklift",))
    assert out.replanned and out.blocked == ("forklift",)
    for _ in range(500):
        ex.step(pose(), blocked=("forklift",))
    t_clear = ex.t0 + ex.ts * ex.k
    out = ex.step(pose())
    assert out.replanned and ex.events[-1] == (pytest.approx(t_clear), "clear", ())
    while not ex.done:
        out = ex.step(pose())
    assert out.done and ex.delay == pytest.approx(0.0, abs=1e-6)  # caught up by the end (catch-up policy)


def test_bad_options_are_named():
    sc = load_scenario("paper-clear")
    for kwargs, field in (({"policy": "fast"}, "policy"), ({"max_age": 0.0}, "max_age"),
                          ({"stall_time": math.nan}, "stall_time"), ({"stall_distance": -1.0}, "stall_distance")):
        with pytest.raises(ValueError, match=field):
            MissionExecutor(sc, **kwargs)


@pytest.mark.parametrize("name", ["paper", "fab-bay"])
def test_a_robot_that_follows_is_never_stalled_at_stations_or_corners(name):
    """Closed loop with a stand-in robot (exact SE(2) step of the commanded twist): stall detection
    on, the mission completes with the scenario's own events only."""
    from mecanum.model.kinematics import se2_exp_step

    sc = load_scenario(name)
    ex = MissionExecutor(sc, stall_time=1.0, stall_distance=0.3)
    pose = ex.nominal.path.pose(0.0)
    while not ex.done and ex.k < 100_000:
        out = ex.step(pose)
        assert STALL not in out.blocked, (out.time, out.reference, pose)
        pose = se2_exp_step(pose, out.twist, ex.ts)
    assert ex.done
