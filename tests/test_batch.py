"""Batch simulation, random obstacles and Monte Carlo: equal to single runs, reproducible."""

from __future__ import annotations

import json
import math

import numpy as np
import oracles
import pytest
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.model.control import ControllerParams
from mecanum.model.kinematics import MecanumGeometry, body_jacobian, wrap_angle
from mecanum.model.sensors import Blockage, RandomBlockages
from mecanum.scenario.files import load_scenario
from mecanum.scenario.problems import ScenarioError
from mecanum.scenario.schema import parse_scenario
from mecanum.sim.simulate import resolve, run_obstacles, simulate, simulate_batch

runner = CliRunner()


@pytest.mark.parametrize("discretization", ["exact", "paper"])
@pytest.mark.parametrize("wmax", [None, 12.0])
def test_compiled_loop_equals_the_numpy_oracle_step_by_step(discretization, wmax):
    """Each stored sample of a run against the oracle's control law and SE(2) step: the wheel speeds
    from (Y_k, Y_ref(t_k), Y_ref(t_k+1)), the next true state from the held wheel speeds, and the
    measurement Y_k = X_k + L z_k with z the run's default_rng(seed) stream."""
    geom = MecanumGeometry(0.1, 0.25, 0.3, wmax)
    sc = load_scenario("fab-bay").with_changes(  # rotations (θ wraps past π) and circles
        geometry=geom, controller=ControllerParams((-2.5, -4.0, -20.0), 0.01, discretization), seed=3
    )
    res = simulate(sc)
    n = res.time.size
    ref_next = np.vstack((res.reference_pose[1:], res.reference.pose(res.time[-1:] + 0.01)))
    u, _, scale = oracles.command(geom, sc.controller.poles, 0.01, discretization, res.measurement, res.reference_pose, ref_next)
    np.testing.assert_allclose(res.wheel_speeds, u, atol=1e-9)
    np.testing.assert_allclose(res.saturation, scale, atol=1e-12)
    nxt = oracles.se2_exp(res.state[:-1], res.wheel_speeds[:-1] @ body_jacobian(geom).T, 0.01)
    np.testing.assert_allclose(nxt[:, :2], res.state[1:, :2], atol=1e-12)
    assert np.max(np.abs(wrap_angle(nxt[:, 2] - res.state[1:, 2]))) < 1e-12
    e = oracles.noise(sc.sensor.matrix, np.random.default_rng(3), n)
    np.testing.assert_allclose(res.measurement - res.state, e, atol=1e-12)
    if wmax is not None:
        assert np.any(res.saturation < 1) and np.max(np.abs(res.wheel_speeds)) <= wmax * (1 + 1e-12)


def _assert_same(batch_run, single):
    for name in ("time", "progress", "reference_pose", "state", "measurement", "wheel_speeds", "delay", "robot_delay"):
        a, b = getattr(batch_run, name), getattr(single, name)
        assert a.shape == b.shape, name
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=name)
    assert batch_run.events == single.events
    assert batch_run.scenario == single.scenario


@pytest.mark.parametrize("name", ["paper", "paper-random", "fab-bay"])
def test_batch_reproduces_single_runs(name):
    sc = load_scenario(name)
    seeds = [0, 3, 11, 12]
    batch = simulate_batch(sc, seeds, keep_runs=True)
    for i, seed in enumerate(seeds):
        single = simulate(sc, seed=seed)
        _assert_same(batch.runs[i], single)
        st = single.tracking_statistics()
        np.testing.assert_allclose(batch.mean_abs[i], st.mean_abs, rtol=1e-12)
        np.testing.assert_allclose(batch.std_abs[i], st.std_abs, rtol=1e-9)
        np.testing.assert_allclose(batch.max_abs[i], st.max_abs, rtol=1e-12)
        assert batch.lateness[i] == pytest.approx(single.lateness, abs=1e-12)
        assert batch.final_delay[i] == pytest.approx(single.final_delay, abs=1e-12)
        assert batch.peak_speed[i] == pytest.approx(single.peak_speed, rel=1e-12)
        assert batch.effort[i] == pytest.approx(single.effort, rel=1e-12)
        arr = [np.nan if a is None else a for a in single.arrival_times()]
        np.testing.assert_allclose(batch.arrival_times[i], arr, atol=1e-12)


def test_random_obstacles_differ_between_runs_and_follow_the_seed():
    sc = load_scenario("paper-random")
    drawn = [run_obstacles(sc, s) for s in range(40)]
    assert len({d for d in drawn}) > 30
    assert run_obstacles(sc, 7) == run_obstacles(sc, 7)
    assert all(isinstance(o, Blockage) for d in drawn for o in d)
    explicit = resolve(sc, 7)
    assert explicit.random_obstacles is None and explicit.obstacles == run_obstacles(sc, 7)
    a, b = simulate(sc, seed=7), simulate(explicit)
    np.testing.assert_array_equal(a.state, b.state)


def test_poisson_arrivals_have_the_expected_count_and_durations():
    model = RandomBlockages(rates=(0.05, 0.0, 0.2), distribution="exponential", mean=3.0)
    windows = [(0.0, 40.0), (40.0, 60.0), (60.0, 110.0)]
    rng = np.random.default_rng(0)
    draws = [model.draw(rng, windows) for _ in range(4000)]
    counts = np.array([len(d) for d in draws])
    expected = 0.05 * 40 + 0.2 * 50  # λ of the Poisson count
    assert counts.mean() == pytest.approx(expected, abs=5 * math.sqrt(expected / counts.size))
    assert counts.var() == pytest.approx(expected, rel=0.1)  # Poisson: variance = mean
    starts = np.array([o.start for d in draws for o in d])
    assert not np.any((starts >= 40.0) & (starts < 60.0))  # rate 0 in mission 2
    durations = np.array([o.duration for d in draws for o in d])
    assert durations.mean() == pytest.approx(3.0, rel=0.03)
    uniform = RandomBlockages((1.0,), "uniform", low=2.0, high=5.0).draw(rng, [(0.0, 500.0)])
    d = np.array([o.duration for o in uniform])
    assert d.min() >= 2.0 and d.max() <= 5.0 and d.mean() == pytest.approx(3.5, abs=0.15)
    logn = RandomBlockages((1.0,), "lognormal", mean=4.0, sigma=0.4).draw(rng, [(0.0, 3000.0)])
    assert np.mean([o.duration for o in logn]) == pytest.approx(4.0, rel=0.05)


def test_monte_carlo_is_reproducible_and_independent_of_workers_and_blocks():
    sc = load_scenario("paper-random")
    a = simulate_batch(sc, range(60), workers=1, block=64)
    b = simulate_batch(sc, range(60), workers=2, block=7)
    for name in ("mean_abs", "std_abs", "lateness", "final_delay", "effort", "arrival_times"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.summary() == b.summary()


def test_random_obstacles_without_compensation_are_late_more_often():
    sc = load_scenario("paper-random")
    catch = simulate_batch(sc, range(150), workers=2)
    none = simulate_batch(sc, range(150), policy="none", workers=2)
    assert none.summary()["on_time"] < catch.summary()["on_time"] - 0.3
    assert np.all(none.lateness >= catch.lateness - 1e-9)


def test_summary_statistics_match_the_per_run_arrays():
    sc = load_scenario("paper-random")
    batch = simulate_batch(sc, range(40))
    stats = batch.summary(0.1)
    assert stats["runs"] == 40
    assert stats["on_time"] == pytest.approx(np.mean(batch.lateness <= 0.1))
    assert stats["lateness"]["p90"] == pytest.approx(np.percentile(batch.lateness, 90))
    assert stats["table2"]["mean_abs_mean"] == pytest.approx(batch.mean_abs.mean(axis=0).tolist())


def test_random_obstacles_in_scenario_files():
    doc = {
        "robot": {"wheel_radius": 0.1, "lx": 0.25, "ly": 0.3, "a_max": 0.5, "d_max": 0.5, "v_max": 1.8},
        "noise": {"covariance": [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.001]]},
        "missions": [{"start": [0, 0], "goal": [10, 0], "duration": 20}, {"goal": [10, 10], "duration": 20}],
    }
    ok = parse_scenario({**doc, "random_obstacles": {"rates": [0.1, 0.0], "distribution": "fixed", "mean": 2.0}})
    assert ok.random_obstacles.rates == (0.1, 0.0)
    for bad, field in [
        ({"rates": [0.1]}, "random_obstacles.rates: need one rate per mission"),
        ({"rate": 0.1, "rates": [0.1, 0.1]}, "random_obstacles.rate: give rate"),
        ({"rate": -1.0}, "random_obstacles.rate: must be >= 0"),
        ({"rate": 0.1, "distribution": "gamma"}, "random_obstacles.distribution: must be one of"),
        ({"rate": 0.1, "distribution": "uniform", "low": 5.0, "high": 2.0}, "random_obstacles.high: must be >= low"),
        ({"rate": 0.1, "meen": 2.0}, "random_obstacles.meen: unknown key, did you mean 'mean'?"),
    ]:
        with pytest.raises(ScenarioError) as info:
            parse_scenario({**doc, "random_obstacles": bad})
        assert any(p.startswith(field) for p in info.value.problems), info.value.problems


def test_cli_montecarlo_writes_its_files_the_same_for_any_worker_count(tmp_path):
    outs = []
    for w in ("1", "2"):
        out = tmp_path / f"w{w}"
        result = runner.invoke(app, ["montecarlo", "paper-random", "--runs", "30", "--workers", w, "--out", str(out)])
        assert result.exit_code == 0, result.output
        outs.append(out)
        assert "global mission on time" in result.output
    a, b = (json.loads((o / "montecarlo.json").read_text()) for o in outs)
    assert a == b and a["runs"] == 30
    assert set(a) >= {"on_time", "missions_on_time", "lateness", "final_delay", "table2"}
    rows = (outs[0] / "montecarlo_runs.csv").read_text().strip().splitlines()
    assert len(rows) == 31 and rows[0].startswith("seed,lateness")
    assert (outs[0] / "montecarlo.png").stat().st_size > 10_000


def test_a_run_cut_by_its_horizon_is_not_on_time():
    sc = load_scenario("paper").with_changes(horizon=60.0)
    single = simulate(sc)
    assert not single.completed and single.lateness == 0.0  # a lower bound: it may still be late
    batch = simulate_batch(sc, range(3))
    assert not batch.completed.any() and not batch.on_time(0.1).any()
    stats = batch.summary()
    assert stats["completed"] == 0.0 and stats["on_time"] == 0.0


def test_single_runs_can_run_in_parallel_threads():
    from concurrent.futures import ThreadPoolExecutor

    sc = load_scenario("paper")
    sequential = [simulate(sc, seed=s).state for s in range(4)]
    with ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(lambda s: simulate(sc, seed=s).state, range(4)))
    for a, b in zip(sequential, threaded):
        np.testing.assert_array_equal(a, b)
