"""Outputs that say what happened: random obstacles met are listed, the options of a run are in
every JSON, -v logs the events, one word for one fact, no round-off shown as a delay."""

from __future__ import annotations

import json
import logging

import pytest
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate

runner = CliRunner()


def _seed_meeting_a_random_obstacle() -> int:
    sc = load_scenario("paper-random")
    for seed in range(50):
        if simulate(sc, seed=seed).events:
            return seed
    raise AssertionError("premise: some seed meets a random blockage")


def test_the_console_lists_the_random_obstacles_a_run_met(tmp_path):
    seed = _seed_meeting_a_random_obstacle()
    res = runner.invoke(app, ["simulate", "paper-random", "--seed", str(seed), "--no-plots", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    run = simulate(load_scenario("paper-random"), seed=seed).scenario
    assert f"{len(run.obstacles)} obstacle(s) ({len(run.obstacles)} drawn at random)" in res.output
    assert "Obstacles — policy" in res.output
    for o in run.obstacles:
        assert o.name in res.output
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert [o["name"] for o in summary["obstacles"]] == [o.name for o in run.obstacles]
    mc = runner.invoke(app, ["montecarlo", "paper-random", "--runs", "3", "--no-plots", "--out", str(tmp_path / "m")])
    assert "random blockages (0.02 /s, exponential durations)" in mc.output


@pytest.mark.parametrize("command,file", [("simulate", "summary.json"), ("compare", "compare.json"),
                                          ("montecarlo", "montecarlo.json")])
def test_every_json_records_the_options_of_the_run(tmp_path, command, file):
    args = [command, "paper", "--no-plots", "--out", str(tmp_path / "o")]
    if command != "compare":
        args += ["--jerk", "0.8", "--estimator", "kalman"]
    if command == "montecarlo":
        args += ["--runs", "2"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "o" / file).read_text())
    opts = doc["options"]
    assert set(opts) >= {"estimator", "profile", "j_max", "max_wheel_speed", "policy", "seed"}
    if command != "compare":
        assert opts["profile"] == "jerk-limited" and opts["j_max"] == 0.8 and opts["estimator"] == "kalman"
    else:
        assert opts["profile"] == "trapezoid" and opts["estimator"] == "none"
    assert "saturated_fraction" in doc or all("saturated_fraction" in row for row in doc["policies"])


def test_verbose_logs_the_events(caplog):
    with caplog.at_level(logging.INFO, logger="mecanum"):
        res = simulate(load_scenario("paper"))
    lines = [r.getMessage() for r in caplog.records if r.name.startswith("mecanum")]
    assert len(lines) == len(res.events)
    assert any("blocked by Obstacle 1" in ln for ln in lines) and any("clear" in ln for ln in lines)


def test_event_delays_are_never_round_off_and_one_word_says_not_compensated(tmp_path):
    res = simulate(load_scenario("paper"))
    assert all(e.delay == 0.0 or abs(e.delay) >= 1e-9 for e in res.events)
    assert res.events[0].delay == 0.0  # blocked at once: no delay yet
    from dataclasses import replace

    sc = load_scenario("paper")
    long = sc.with_changes(obstacles=(replace(sc.obstacles[0]), replace(sc.obstacles[1], duration=60.0)))
    path = tmp_path / "late.toml"
    from mecanum.scenario.files import dump_scenario

    path.write_text(dump_scenario(long), encoding="utf-8")
    out = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    report = (tmp_path / "o" / "report.md").read_text(encoding="utf-8")
    assert "not compensated" in out.output and "not compensated" in report
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["obstacles"][1]["compensated_at"] is None


def test_a_scenario_without_description_has_no_dangling_dash(tmp_path):
    sc = load_scenario("paper").with_changes(description="")
    from mecanum.scenario.files import dump_scenario

    path = tmp_path / "nodesc.toml"
    path.write_text(dump_scenario(sc), encoding="utf-8")
    res = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    assert res.output.splitlines()[0] == f"scenario {sc.name}"


def test_trajectory_has_the_saturation_flag_and_the_estimate_with_units_in_the_summary(tmp_path):
    import csv

    import numpy as np

    from mecanum.report.files import ESTIMATE_COLUMNS, TRAJECTORY_COLUMNS

    for extra, cols in (([], TRAJECTORY_COLUMNS), (["--estimator", "kalman"], TRAJECTORY_COLUMNS + ESTIMATE_COLUMNS)):
        out = tmp_path / ("k" if extra else "n")
        res = runner.invoke(app, ["simulate", "paper", "--no-plots", "--out", str(out), *extra])
        assert res.exit_code == 0, res.output
        with open(out / "trajectory.csv", newline="") as fh:
            rows = list(csv.reader(fh))
        assert tuple(rows[0]) == cols
        summary = json.loads((out / "summary.json").read_text())
        assert list(summary["trajectory_units"]) == list(cols)
        if not extra:
            run = simulate(load_scenario("paper"))
            flag = np.array([int(r[cols.index("saturated")]) for r in rows[1:]])
            np.testing.assert_array_equal(flag, (run.saturation < 1.0).astype(int))
        else:
            from mecanum.model.estimation import EstimatorParams

            est = np.array([[float(v) for v in r[-3:]] for r in rows[1:]])
            kal = simulate(load_scenario("paper").with_changes(estimator=EstimatorParams(kind="kalman")))
            np.testing.assert_array_equal(est, kal.estimate)


def test_the_summary_gives_the_robots_own_arrival_beside_the_references(tmp_path):
    res = runner.invoke(app, ["simulate", "paper", "--no-plots", "--out", str(tmp_path / "o")])
    doc = json.loads((tmp_path / "o" / "summary.json").read_text())
    run = simulate(load_scenario("paper"))
    for m, ref, robot in zip(doc["missions"], run.arrival_times(), run.robot_arrival_times()):
        assert m["arrival_time"] == ref and m["robot_arrival_time"] == robot


@pytest.mark.parametrize("command", ["simulate", "montecarlo"])
def test_horizon_and_wheel_limit_from_the_command_line(tmp_path, command):
    args = [command, "paper-clear", "--no-plots", "--out", str(tmp_path / "o"), "--horizon", "20", "--max-wheel-speed", "15"]
    if command == "montecarlo":
        args += ["--runs", "2"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "wheel limit 15 rad/s" in res.output
    doc = json.loads((tmp_path / "o" / ("summary.json" if command == "simulate" else "montecarlo.json")).read_text())
    assert doc["options"]["horizon"] == 20.0 and doc["options"]["max_wheel_speed"] == 15.0
    if command == "simulate":
        assert doc["samples"] == 2001 and doc["completed"] is False
    bad = runner.invoke(app, [command, "paper", "--horizon", "-1", "--out", str(tmp_path / "b")])
    assert bad.exit_code == 2 and "--horizon" in bad.output and not (tmp_path / "b").exists()
    bad = runner.invoke(app, [command, "paper", "--max-wheel-speed", "inf", "--out", str(tmp_path / "b")])
    assert bad.exit_code == 2 and "--max-wheel-speed" in bad.output


def test_on_time_judged_on_the_robots_own_arrival_when_the_scenario_says_so(tmp_path):
    """A robot that lags its reference (a tight wheel limit): on time by the reference, not by the
    robot; the basis and the tolerance are in every output."""
    from dataclasses import replace

    import numpy as np

    from mecanum.sim.simulate import simulate_batch

    sc = load_scenario("paper-clear")
    lag = sc.with_changes(geometry=replace(sc.geometry, max_wheel_speed=11.5), horizon=400.0)
    ref = simulate(lag, policy="none")
    assert ref.on_time() and np.isfinite(ref.outcome.robot_arrival_times[-1])
    assert ref.robot_lateness > ref.lateness + 1.0  # premise: the robot arrives well after its reference
    assert not ref.on_time(basis="robot")
    robot = lag.with_changes(on_time_basis="robot")
    batch = simulate_batch(robot, [0, 1, 2], policy="none")
    done, late, delays = batch.judged("robot")
    np.testing.assert_array_equal(delays, batch.robot_arrival_times - batch.nominal_ends)
    np.testing.assert_array_equal(late, delays[:, -1])
    assert batch.on_time(basis="reference").all()
    assert not batch.on_time().any()  # the scenario's basis: the robot
    assert batch.summary()["on_time_basis"] == "robot"
    from mecanum.scenario.files import dump_scenario

    path = tmp_path / "robot.toml"
    path.write_text(dump_scenario(robot), encoding="utf-8")
    assert 'on_time = "robot"' in path.read_text(encoding="utf-8")
    res = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    doc = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert doc["on_time"]["basis"] == "robot" and doc["on_time"]["goal_tolerance"] == 0.05
    assert doc["global_mission"]["robot_lateness"] >= doc["global_mission"]["lateness"]
    mc = runner.invoke(app, ["montecarlo", str(path), "--runs", "2", "--no-plots", "--out", str(tmp_path / "m")])
    assert "the robot within 0.05 m of the goal" in " ".join(mc.output.split())  # the title may wrap
    assert json.loads((tmp_path / "m" / "montecarlo.json").read_text())["on_time_basis"] == "robot"
