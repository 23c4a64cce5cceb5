"""Closed-loop simulation: the paper's first run end to end, statistics against the analytic law."""

from __future__ import annotations

import math

import numpy as np
import oracles
import pytest
from scipy.integrate import solve_ivp

from mecanum.model.kinematics import body_twist
from mecanum.model.metrics import PAPER_TABLE2
from mecanum.sim.simulate import simulate, simulate_batch


@pytest.fixture(scope="module")
def run(paper):
    return simulate(paper)


def test_paper_table2_within_a_factor_two(run):
    ours = run.tracking_statistics()
    for i in (0, 1):  # m_x ≈ 1e-2 and m_y ≈ 9e-3 in the paper
        ratio = ours.mean_abs[i] / PAPER_TABLE2.mean_abs[i]
        assert 0.5 < ratio < 2.0, (i, ours.mean_abs[i])
    # s/m is the half-normal ratio sqrt(π/2 − 1) ≈ 0.755 when |e| is half-normal
    for i in range(3):
        assert ours.std_abs[i] / ours.mean_abs[i] == pytest.approx(math.sqrt(math.pi / 2 - 1), rel=0.1)


def test_result_shapes_and_times(run, paper):
    n = run.time.size
    assert n == round(124.0 / paper.controller.sample_time) + 1
    assert run.time[0] == 0.0 and run.time[-1] == pytest.approx(124.0)
    for arr, width in [(run.reference_pose, 3), (run.state, 3), (run.measurement, 3), (run.wheel_speeds, 4)]:
        assert arr.shape == (n, width)
    assert run.completed
    np.testing.assert_allclose(run.arrival_times(), [35.0, 72.0, 124.0], atol=paper.controller.sample_time)


def test_measurement_is_state_plus_seeded_gaussian_noise(run, paper):
    noise = oracles.noise(paper.sensor.matrix, np.random.default_rng(paper.seed), run.time.size)
    np.testing.assert_allclose(run.measurement - run.state, noise, atol=1e-12)


def test_same_seed_same_run_other_seed_other_run(paper, run):
    again = simulate(paper)
    np.testing.assert_array_equal(again.state, run.state)
    other = simulate(paper, seed=paper.seed + 1)
    assert not np.array_equal(other.state, run.state)


def test_true_state_is_the_exact_solution_of_the_held_wheel_speeds(run, paper):
    """Each sample's state follows from the previous one by the ODE ẋ = B(θ) u with u held."""
    ts = paper.controller.sample_time
    for k in np.random.default_rng(0).integers(0, run.time.size - 1, size=25):
        xi = body_twist(paper.geometry, run.wheel_speeds[k])

        def rhs(_t, x, xi=xi):
            c, s = math.cos(x[2]), math.sin(x[2])
            return [c * xi[0] - s * xi[1], s * xi[0] + c * xi[1], xi[2]]

        sol = solve_ivp(rhs, (0, ts), run.state[k], method="DOP853", rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(sol.y[:2, -1], run.state[k + 1, :2], atol=1e-9)
        assert math.remainder(sol.y[2, -1] - run.state[k + 1, 2], 2 * math.pi) == pytest.approx(0, abs=1e-9)


def test_error_statistics_follow_the_discrete_closed_loop_law(paper):
    """e_{k+1} = (1 − g) e_k + g n_k with g = |p| Ts gives Var e = g σ² / (2 − g) in steady state,
    so m = sqrt(2/π) sqrt(Var e) and s = sqrt(1 − 2/π) sqrt(Var e). Checked over 64 seeded runs."""
    clear = paper.with_changes(obstacles=())
    batch = simulate_batch(clear, range(64))
    ts = paper.controller.sample_time
    g = -np.asarray(paper.controller.poles) * ts
    sigma = np.sqrt(np.diag(paper.sensor.covariance))
    sd = sigma * np.sqrt(g / (2 - g))
    np.testing.assert_allclose(batch.mean_abs.mean(axis=0), math.sqrt(2 / math.pi) * sd, rtol=0.03)
    np.testing.assert_allclose(batch.std_abs.mean(axis=0), math.sqrt(1 - 2 / math.pi) * sd, rtol=0.04)


def test_errors_against_measurement_are_larger(run):
    st, meas = run.tracking_statistics("state"), run.tracking_statistics("measurement")
    assert all(a < b for a, b in zip(st.mean_abs, meas.mean_abs))
    with pytest.raises(ValueError, match="against"):
        run.errors("nonsense")


def test_pose_sensor_factor_reproduces_W(paper):
    f = paper.sensor.factor
    np.testing.assert_allclose(f @ f.T, paper.sensor.matrix, atol=1e-15)
