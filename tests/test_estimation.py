"""State estimation: the compiled EKF equals the numpy reference, and it beats raw feedback."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from oracles import ekf_predict, ekf_update

from mecanum.model.estimation import EstimatorError, EstimatorParams, ekf_initial
from mecanum.model.kinematics import ActuationModel
from mecanum.scenario.files import dump_scenario, load_scenario
from mecanum.scenario.problems import ScenarioError
from mecanum.scenario.schema import parse_scenario
from mecanum.sim.simulate import simulate, simulate_batch


@pytest.mark.parametrize("slip_std,act", [(0.0, ActuationModel()), (0.05, ActuationModel(0.05, 0.02))])
def test_compiled_filter_equals_the_numpy_reference(slip_std, act):
    sc = load_scenario("paper").with_changes(
        estimator=EstimatorParams("kalman", slip_std=slip_std), actuation=act, horizon=40.0
    )
    res = simulate(sc)
    est = sc.estimator
    xh, P = ekf_initial(res.reference_pose[0], est)
    W = sc.sensor.matrix
    for k in range(res.time.size):
        xh, P = ekf_update(xh, P, res.measurement[k], W)
        np.testing.assert_allclose(xh[:3], res.estimate[k], atol=1e-9)
        xh, P = ekf_predict(xh, P, res.wheel_speeds[k], sc.geometry, 0.01, est)
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_filter_is_consistent_with_its_covariance():
    """On the ideal plant the estimate's errors match the filter's own uncertainty (normalised)."""
    sc = load_scenario("paper-clear").with_changes(estimator=EstimatorParams("kalman"))
    res = simulate(sc)
    est = sc.estimator
    xh, P = ekf_initial(res.reference_pose[0], est)
    z = []
    for k in range(res.time.size):
        xh, P = ekf_update(xh, P, res.measurement[k], sc.sensor.matrix)
        e = res.estimate[k] - res.state[k]
        z.append(e[:2] / np.sqrt(np.diag(P)[:2]))
        xh, P = ekf_predict(xh, P, res.wheel_speeds[k], sc.geometry, 0.01, est)
    z = np.array(z)[1000:]
    assert 0.3 < np.std(z) < 2.0  # neither overconfident nor useless


CASES = {
    "ideal wheels": (ActuationModel(), EstimatorParams("kalman")),
    "wheel noise 0.05 rad/s": (ActuationModel(0.05, 0.0), EstimatorParams("kalman")),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_kalman_feedback_is_three_times_better_than_raw_measurements(case):
    act, est = CASES[case]
    sc = load_scenario("paper").with_changes(actuation=act)
    raw = simulate(sc).tracking_statistics().mean_abs  # the scenario's seed
    kf = simulate(sc.with_changes(estimator=est)).tracking_statistics().mean_abs
    assert raw[0] / kf[0] >= 3.0 and raw[1] / kf[1] >= 3.0, (raw, kf)
    seeds = range(1, 21)  # and on average over other seeds
    r = simulate_batch(sc, seeds).mean_abs.mean(axis=0)
    k = simulate_batch(sc.with_changes(estimator=est), seeds).mean_abs.mean(axis=0)
    assert r[0] / k[0] >= 3.0 and r[1] / k[1] >= 3.0, (r, k)
    assert simulate(sc.with_changes(estimator=est)).lateness < 0.1


def test_slip_without_estimating_it_makes_the_filter_lag_and_with_it_not():
    sc = load_scenario("paper").with_changes(actuation=ActuationModel(0.05, 0.05))
    blind = simulate(sc.with_changes(estimator=EstimatorParams("kalman"))).tracking_statistics().mean_abs
    aware = simulate(sc.with_changes(estimator=EstimatorParams("kalman", slip_std=0.05))).tracking_statistics().mean_abs
    raw = simulate(sc).tracking_statistics().mean_abs
    assert blind[0] > raw[0]  # a filter that trusts slipping wheels lags behind the robot
    assert aware[0] < raw[0] / 2 and aware[1] < raw[1] / 2  # estimating the efficiency removes it


def test_actuation_model_changes_the_plant_not_the_noise_stream():
    sc = load_scenario("paper-clear")
    a = simulate(sc)
    b = simulate(sc.with_changes(actuation=ActuationModel(0.05, 0.0)))
    np.testing.assert_allclose(a.measurement - a.state, b.measurement - b.state, atol=1e-12)
    assert not np.array_equal(a.state, b.state)


def test_scenario_keys_and_round_trip():
    doc = tomllib.loads(dump_scenario(load_scenario("paper")))
    doc["estimator"] = "kalman"
    doc["kalman"]["slip_std"] = 0.05
    doc["actuation"] = {"wheel_speed_noise": 0.05, "slip": 0.02}
    sc = parse_scenario(doc)
    assert sc.estimator.enabled and sc.estimator.slip_std == 0.05 and sc.actuation.slip == 0.02
    assert parse_scenario(tomllib.loads(dump_scenario(sc))) == sc
    for mutate, message in [
        (lambda d: d.update(estimator="particle"), "estimator: must be one of"),
        (lambda d: d["actuation"].update(slip=1.0), "actuation.slip: must be < 1"),
        (lambda d: d["kalman"].update(wheel_speed_std=0.0), "kalman.wheel_speed_std: must be > 0"),
        (lambda d: d["kalman"].update(slip_sdt=0.1), "kalman.slip_sdt: unknown key, did you mean 'slip_std'?"),
    ]:
        bad = tomllib.loads(dump_scenario(sc))
        mutate(bad)
        with pytest.raises(ScenarioError) as info:
            parse_scenario(bad)
        assert any(p.startswith(message) for p in info.value.problems), info.value.problems
    with pytest.raises(EstimatorError):
        EstimatorParams("kalman", wheel_speed_std=-1.0)
    with pytest.raises(ValueError, match="slip"):
        ActuationModel(0.0, 1.5)
