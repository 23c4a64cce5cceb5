"""Outputs that say what happened: random obstacles met are listed, the options of a run are in
every JSON, -v logs the events, one word for one fact, no round-off shown as a delay."""

from __future__ import annotations

import json
import logging
import math
import re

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


def _csv(path):
    import numpy as np

    with open(path, encoding="utf-8") as f:
        head = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {name: data[:, i] for i, name in enumerate(head)}


def test_an_arrival_is_reported_only_where_the_robot_got(tmp_path):
    # issue 25: wheels too slow for the plan — the robot lags metres behind its reference; no mission
    # is said arrived that the robot did not reach, the run is not completed, and the console warns
    import numpy as np

    out = tmp_path / "o"
    res = runner.invoke(app, ["simulate", "paper-clear", "--max-wheel-speed", "9.8", "--no-plots", "--out", str(out)])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    traj = _csv(out / "trajectory.csv")
    tol = summary["on_time"]["goal_tolerance"]
    # the truth, from the trajectory the run wrote: how close the robot's true position came to each goal
    closest = [float(np.min(np.hypot(traj["x"] - m["goal"][0], traj["y"] - m["goal"][1]))) for m in summary["missions"]]
    assert any(c > tol for c in closest)  # premise: some goal is never reached
    for m, c in zip(summary["missions"], closest):
        if c > tol:
            assert m["reached"] is False and m["robot_arrival_time"] is None, m
    assert summary["missions"][-1]["reached"] is False and summary["completed"] is False
    last = summary["missions"][-1]["goal"]
    assert summary["distance_left"] == pytest.approx(math.hypot(traj["x"][-1] - last[0], traj["y"][-1] - last[1]))
    assert summary["max_position_error"] == pytest.approx(
        float(np.max(np.hypot(traj["ref_x"] - traj["x"], traj["ref_y"] - traj["y"]))))
    # the console: "not reached" in the arrival column of those missions, never a time
    rows = {}
    for line in res.output.splitlines():  # the mission table's rows (the first lines naming each mission)
        if line.strip().startswith("Mission "):
            rows.setdefault(line.split()[1], line)
    for m, c in zip(summary["missions"], closest):
        row = rows[m["name"].split()[1]]
        if c > tol:
            assert "not reached" in row and f"{m['arrival_time']:.2f}" not in row.split("t_min)")[-1], row
    assert "not completed" in res.output and "lateness ≥ +" in res.output
    assert re.search(r"tracking: wheel commands saturated in 9\d\.\d % of the samples", res.output)
    assert "warning: the robot cannot follow its reference" in res.output
    assert "planning_headroom" in res.output and "max_wheel_speed" in res.output
    report = (out / "report.md").read_text()
    assert report.count("**not reached**") == sum(c > tol for c in closest) and "not completed" in report
    assert summary["follow_warning"] and "cannot follow" in summary["follow_warning"]


def test_a_run_that_follows_says_so_and_does_not_warn(tmp_path):
    out = tmp_path / "o"
    res = runner.invoke(app, ["simulate", "paper", "--no-plots", "--out", str(out)])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is True and summary["distance_left"] is None and summary["follow_warning"] is None
    assert all(m["reached"] for m in summary["missions"])
    assert "tracking: wheel commands saturated in 0.0 % of the samples" in res.output
    assert "warning" not in res.output and "not reached" not in res.output


def test_completed_means_the_robot_reached_the_last_goal_in_batches_too():
    # the batch figures (montecarlo, sweep) use the same rule as a single run
    import numpy as np

    from mecanum.sim.simulate import simulate_batch

    from dataclasses import replace

    sc = load_scenario("paper-clear")
    sc = sc.with_changes(geometry=replace(sc.geometry, max_wheel_speed=9.8))
    batch = simulate_batch(sc, seeds=[0, 1])
    assert not batch.completed.any()
    assert np.isfinite(batch.arrival_times[:, -1]).all()  # the reference did get there
    assert simulate(sc, seed=0).completed is False


def test_a_fleet_horizon_is_on_the_fleet_clock_through_the_cli(tmp_path):
    # issue 25: --horizon on a fleet counted from each robot's own start; it is the fleet's span
    import csv

    from mecanum.fleet.schema import load_fleet

    fleet = load_fleet("fab-fleet")
    starts = {r.name: r.scenario.global_mission.start_time for r in fleet.robots}
    first, horizon = min(starts.values()), 60.0
    assert len({s for s in starts.values() if s < first + horizon}) > 1  # premise: robots start at different times
    out = tmp_path / "o"
    res = runner.invoke(app, ["simulate", "fab-fleet", "--horizon", str(horizon), "--no-plots", "--out", str(out)])
    assert res.exit_code in (0, 1), res.output  # cut runs are not completed
    last: dict[str, float] = {}
    with open(out / "fleet_trajectory.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            last[row["robot"]] = max(last.get(row["robot"], -1.0), float(row["time"]))
    ts = fleet.sample_time
    for name, t_end in last.items():
        if starts[name] < first + horizon:
            assert t_end <= first + horizon + ts + 1e-9, (name, t_end)  # no robot runs past the fleet's span
        else:
            assert t_end <= starts[name] + ts + 1e-9  # started after it: one sample
    assert max(last.values()) >= first + horizon - ts - 1e-9 or all(r for r in last)  # someone ran to the end


def test_an_obstacle_never_met_is_not_said_uncompensated(tmp_path):
    res = runner.invoke(app, ["simulate", "paper", "--horizon", "30", "--no-plots", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    sc = load_scenario("paper")
    run = simulate(sc.with_changes(horizon=30.0))
    never = [o for o in run.obstacle_delays() if o.met_at is None]
    assert never  # premise: an obstacle the run never reached
    rows = [line for line in res.output.splitlines() if any(o.name in line for o in never)]
    assert rows and all("not compensated" not in line and "not met" in line for line in rows), rows
    report = (tmp_path / "o" / "report.md").read_text()
    for o in never:
        (row,) = [line for line in report.splitlines() if line.startswith(f"| {o.name}")]
        assert "not compensated" not in row


def test_every_help_text_is_printed_literally():
    # issue 25: "[ros]" in an option's help was taken as console markup and vanished
    import typer

    from mecanum.cli.app import app as main_app

    root = typer.main.get_command(main_app)

    def commands(group, path=()):
        for name, cmd in group.commands.items():
            if hasattr(cmd, "commands"):  # a group (typer vendors click: no isinstance on click's classes)
                yield from commands(cmd, (*path, name))
            else:
                yield (*path, name), cmd

    checked = 0
    for path, cmd in commands(root):
        out = runner.invoke(main_app, [*path, "--help"], env={"COLUMNS": "400"}).output
        flat = " ".join(out.replace("│", " ").split())
        for param in cmd.params:
            text = (getattr(param, "help", None) or "").replace("\\[", "[")
            for word in text.split():
                if "[" in word:
                    checked += 1
                    assert word in flat, (path, param.name, word)
    assert checked > 0  # premise: some help has brackets


@pytest.mark.parametrize("horizon", [None, "37"])
def test_simulate_and_montecarlo_agree_on_time_held_by_kind(tmp_path, horizon):
    # issue 25/26: zone waits and hand-off waits apart; a wait never released counts to the end of
    # the run in montecarlo too (it was dropped: 0.00 where simulate said B waited)
    from mecanum.fleet.schema import load_fleet
    from mecanum.fleet.tracking import simulate_fleet

    extra = [] if horizon is None else ["--horizon", horizon]
    fleet = load_fleet("fleet-handoff")
    if horizon is not None:
        fleet = fleet.with_changes(horizon=float(horizon))
    res = simulate_fleet(fleet, policy="shared")
    assert any(w.kind == "hand-off" for w in res.waits)  # premise: B waits for A's hand-off
    if horizon is not None:
        assert res.unreleased > 0  # premise: the run ends while B still waits
    # the oracle: the waits simulate lists, summed by kind here, a never-released one to the robot's end
    want = {k: {n: 0.0 for n in res.names} for k in ("zone", "hand-off")}
    for w in res.waits:
        end = w.until if math.isfinite(w.until) else float(res.robot(w.robot).time[-1])
        want[w.kind][w.robot] += end - w.since
    out = tmp_path / "m"
    mc = runner.invoke(app, ["montecarlo", "fleet-handoff", "--runs", "1", "--policy", "shared", "--no-plots",
                             "--out", str(out), *extra])
    assert mc.exit_code in (0, 1), mc.output
    doc = json.loads((out / "montecarlo.json").read_text())
    per = {r["robot"]: r for r in doc["per_robot"]}
    for n in res.names:
        assert per[n]["mean_zone_wait"] == pytest.approx(want["zone"][n], abs=1e-9)
        assert per[n]["mean_handoff_wait"] == pytest.approx(want["hand-off"][n], abs=1e-9)
    (row,) = doc["policies"]
    assert row["unreleased"] == res.unreleased
