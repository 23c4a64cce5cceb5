"""Controller: pole validation, exact discrete-time error dynamics, exact tracking without noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from oracles import velocity_command

from mecanum.model.control import ControllerError, ControllerParams, FeedbackLinearizingController
from mecanum.model.kinematics import MecanumGeometry, body_jacobian, se2_exp_step, wrap_angle
from mecanum.model.missions import GlobalMission, Mission
from mecanum.sim.simulate import simulate

GEOM = MecanumGeometry(0.1, 0.25, 0.3)


@pytest.mark.parametrize("poles", [(0.0, -1, -1), (-1, 1.0, -1), (-1, -1, math.nan), (-200.0, -1, -1), (-1, -1)])
def test_bad_poles_are_rejected_naming_the_axis(poles):
    with pytest.raises(ControllerError, match="poles"):
        ControllerParams(poles, 0.01)


def test_pole_at_the_stability_edge_is_rejected_and_just_inside_accepted():
    with pytest.raises(ControllerError, match="unstable"):
        ControllerParams((-2.5, -2.5, -200.0), 0.01)  # 1 + p Ts = -1
    ControllerParams((-2.5, -2.5, -199.0), 0.01)


@pytest.mark.parametrize("ts", [0.0, -0.01, math.inf])
def test_bad_sample_time(ts):
    with pytest.raises(ControllerError, match="sample_time"):
        ControllerParams((-1, -1, -1), ts)


@pytest.mark.parametrize("discretization", ["exact", "paper"])
def test_error_decays_geometrically_with_1_plus_p_ts(discretization):
    """A robot started off a still reference: e_k = (1 + p Ts)^k e_0 on each axis (no rotation)."""
    params = ControllerParams((-2.0, -5.0, -3.0), 0.02, discretization)
    ctrl = FeedbackLinearizingController(GEOM, params)
    ref = np.array([1.0, 2.0, 0.4])
    x = ref + np.array([0.3, -0.2, 0.0])
    jt = body_jacobian(GEOM).T
    e0 = ref - x
    for k in range(1, 60):
        u = ctrl.command(x, ref, ref).wheel_speeds
        x = se2_exp_step(x, u @ jt, params.sample_time)
        expected = e0 * (1 + np.array(params.poles) * params.sample_time) ** k
        np.testing.assert_allclose(ref - x, expected, atol=1e-12)


def test_exact_discretization_reaches_its_target_in_one_sample_even_when_rotating():
    params = ControllerParams((-2.0, -2.0, -2.0), 0.05)
    ctrl = FeedbackLinearizingController(GEOM, params)
    x = np.array([0.0, 0.0, 0.3])
    ref0, ref1 = np.array([0.01, -0.02, 0.31]), np.array([0.08, 0.03, 0.45])
    v = velocity_command(params.gains, params.sample_time, x, ref0, ref1)
    u = ctrl.command(x, ref0, ref1).wheel_speeds
    x1 = se2_exp_step(x, u @ body_jacobian(GEOM).T, params.sample_time)
    target = x + v * params.sample_time
    np.testing.assert_allclose(x1[:2], target[:2], atol=1e-14)
    assert wrap_angle(x1[2] - target[2]) == pytest.approx(0.0, abs=1e-14)


def test_noiseless_paper_run_tracks_exactly(paper_noiseless):
    res = simulate(paper_noiseless)
    assert np.max(np.abs(res.errors()[:, :2])) < 1e-6
    assert np.max(np.abs(res.errors()[:, 2])) < 1e-9


def test_noiseless_rotating_mission_tracks_exactly_only_with_exact_discretization(paper_noiseless):
    gm = GlobalMission(
        (
            Mission((0, 0), (6, 0), 20.0, final_heading=math.pi / 2),
            Mission((6, 0), (6, 6), 20.0, final_heading=-math.pi / 2),
        )
    )
    exact = simulate(paper_noiseless.with_changes(global_mission=gm))
    assert np.max(np.abs(exact.errors())) < 1e-9
    paper_ctrl = ControllerParams(paper_noiseless.controller.poles, 0.01, "paper")
    printed = simulate(paper_noiseless.with_changes(global_mission=gm, controller=paper_ctrl))
    err = np.max(np.abs(printed.errors()[:, :2]))
    assert 1e-9 < err < 1e-3  # first-order agreement, not exact


def test_wheel_limit_saturation_is_recorded_and_respected(paper_noiseless):
    limited = paper_noiseless.with_changes(geometry=MecanumGeometry(0.1, 0.25, 0.3, max_wheel_speed=10.0))
    res = simulate(limited)
    assert np.max(np.abs(res.wheel_speeds)) <= 10.0 * (1 + 1e-12)
    assert np.any(res.saturation < 1.0)
    free = simulate(paper_noiseless)
    assert np.all(free.saturation == 1.0) and np.max(np.abs(free.wheel_speeds)) > 10.0


def test_controller_is_vectorised_over_runs():
    ctrl = FeedbackLinearizingController(GEOM, ControllerParams((-2.5, -2.5, -20.0), 0.01))
    rng = np.random.default_rng(1)
    y = rng.normal(size=(5, 3))
    r0, r1 = rng.normal(size=3), rng.normal(size=3)
    batch = ctrl.command(y, r0, r1).wheel_speeds
    for i in range(5):
        np.testing.assert_allclose(batch[i], ctrl.command(y[i], r0, r1).wheel_speeds, atol=1e-13)
