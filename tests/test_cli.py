"""The command line: outputs, printed tables, exit codes."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest
from typer.testing import CliRunner

from mecanum.cli import app
from mecanum.metrics import PAPER_TABLE2
from mecanum.report import TRAJECTORY_COLUMNS

runner = CliRunner()


@pytest.fixture(scope="module")
def clear_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    result = runner.invoke(app, ["simulate", "--no-obstacles", "--out", str(out)])
    return result, out


def test_simulate_writes_summary_and_trajectory(clear_run):
    result, out = clear_run
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["missions"]) == 3
    for m in summary["missions"]:
        for key in ("t_min", "cruise_speed", "nominal_start", "nominal_end", "arrival_time"):
            assert isinstance(m[key], float)
    assert [m["nominal_end"] for m in summary["missions"]] == [35.0, 72.0, 124.0]
    te = summary["tracking_error"]
    assert len(te["mean_abs"]) == 3 and len(te["std_abs"]) == 3
    for i in (0, 1):
        assert 0.5 < te["mean_abs"][i] / PAPER_TABLE2.mean_abs[i] < 2.0
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == TRAJECTORY_COLUMNS
    assert len(rows) - 1 == summary["samples"]
    data = np.array(rows[1:], dtype=float)
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(124.0)


def test_simulate_prints_the_tables_beside_the_paper(clear_run):
    result, out = clear_run
    summary = json.loads((out / "summary.json").read_text())
    text = result.output
    assert "Table 2" in text and "Mission 3" in text
    assert f"{summary['tracking_error']['mean_abs'][0]:.2e}" in text
    assert f"{PAPER_TABLE2.mean_abs[1]:.1e}" in text
    assert f"{summary['missions'][0]['cruise_speed']:.4f}" in text


def test_seed_option_changes_the_noise(tmp_path, clear_run):
    _, out0 = clear_run
    result = runner.invoke(app, ["simulate", "--no-obstacles", "--seed", "5", "--out", str(tmp_path)])
    assert result.exit_code == 0
    a = json.loads((out0 / "summary.json").read_text())
    b = json.loads((tmp_path / "summary.json").read_text())
    assert b["seed"] == 5 and a["tracking_error"]["mean_abs"] != b["tracking_error"]["mean_abs"]


def test_bad_scenario_exits_2_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n")
    out = tmp_path / "out"
    result = runner.invoke(app, ["simulate", str(bad), "--out", str(out)])
    assert result.exit_code == 2
    assert "robot: required key is missing" in result.output
    assert not out.exists()


def test_missing_scenario_exits_2(tmp_path):
    result = runner.invoke(app, ["simulate", "no-such-scenario", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "not a built-in scenario" in result.output


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_out_exits_2(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    result = runner.invoke(app, ["simulate", "--out", str(locked / "sub")])
    assert result.exit_code == 2 and "--out" in result.output


def test_out_that_is_a_file_exits_2(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    result = runner.invoke(app, ["simulate", "--out", str(f)])
    assert result.exit_code == 2 and "--out" in result.output


def test_scenarios_lists_paper():
    result = runner.invoke(app, ["scenarios"])
    assert result.exit_code == 0 and "paper" in result.output


@pytest.fixture(scope="module")
def obstacle_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("obst")
    result = runner.invoke(app, ["simulate", "--out", str(out)])
    return result, out


def test_default_run_has_the_obstacles_and_the_delay(obstacle_run):
    result, out = obstacle_run
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policy"] == "catch-up"
    assert set(summary["delay"]) >= {"max", "final"}
    lateness = [m["delay_at_arrival"] for m in summary["missions"]]
    assert lateness[0] > 1.0 and lateness[1] > 1.0 and abs(lateness[2]) < 0.1
    names = [o["name"] for o in summary["obstacles"]]
    assert names == ["Obstacle 1", "Obstacle 2"]
    for o in summary["obstacles"]:
        assert f"{o['peak_delay']:.3f}" in result.output and f"{o['compensated_at']:.2f}" in result.output
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    delays = np.array([float(r["delay"]) for r in rows])
    assert delays.max() == pytest.approx(summary["delay"]["max"])
    assert delays[-1] == pytest.approx(summary["delay"]["final"])


def test_compare_runs_the_three_policies(tmp_path):
    result = runner.invoke(app, ["compare", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "compare.json").read_text())
    rows = {r["policy"]: r for r in doc["policies"]}
    assert set(rows) == {"catch-up", "deadline", "none"}
    assert rows["none"]["lateness"] > 10.0 and abs(rows["catch-up"]["lateness"]) < 0.1
    assert rows["deadline"]["peak_speed"] < rows["catch-up"]["peak_speed"]
    for r in rows.values():
        assert r["effort"] > 0 and f"{r['max_delay']:.3f}" in result.output


def test_bad_policy_exits_2(tmp_path):
    result = runner.invoke(app, ["simulate", "--policy", "hurry", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "--policy" in result.output
    assert not (tmp_path / "o").exists()


def test_compare_shows_the_estimator_and_wheel_limit_variants(tmp_path):
    result = runner.invoke(app, ["compare", "paper-clear", "--out", str(tmp_path), "--no-plots"])
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "compare.json").read_text())
    labels = [v["label"] for v in doc["variants"]]
    assert labels[0] == "catch-up, estimator kalman" and labels[1].startswith("catch-up, wheel limit")
    kalman, limited, jerk = doc["variants"]
    assert jerk["j_max"] > 0 and abs(jerk["lateness"]) < 0.1
    base = next(r for r in doc["policies"] if r["policy"] == "catch-up")
    assert kalman["estimator"] == "kalman" and kalman["tracking_mean_abs"][0] < base["tracking_mean_abs"][0] / 3
    assert limited["max_wheel_speed"] > 0 and limited["saturated_fraction"] > 0
    for label in labels:
        assert label in result.output


def test_estimator_and_jerk_options(tmp_path):
    result = runner.invoke(app, ["simulate", "paper", "--estimator", "kalman", "--jerk", "0.5", "--no-plots", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "jerk-limited (j_max 0.5 m/s³), Kalman estimator" in result.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["tracking_error"]["mean_abs"][0] < 5e-3 and abs(summary["global_mission"]["lateness"]) < 0.1
    for args, message in [(["--estimator", "ukf"], "--estimator"), (["--jerk", "0"], "--jerk")]:
        bad = runner.invoke(app, ["simulate", "--out", str(tmp_path / "x")] + args)
        assert bad.exit_code == 2 and message in bad.output


def test_scenarios_show_prints_a_loadable_file(tmp_path):
    result = runner.invoke(app, ["scenarios", "--show", "fab-bay"])
    assert result.exit_code == 0
    path = tmp_path / "mine.toml"
    path.write_text(result.output, encoding="utf-8")
    from mecanum.scenario import load_scenario

    assert load_scenario(path) == load_scenario("fab-bay")
    assert runner.invoke(app, ["scenarios", "--show", "nope"]).exit_code == 2


def test_out_folder_without_write_permission_exits_2(tmp_path, monkeypatch):
    """As root the permission test above cannot run; the same path, with the OS refusing the write."""
    from pathlib import Path

    real = Path.write_bytes

    def refuse(self, data):
        if self.name == ".mecanum-write-test":
            raise PermissionError(13, "Permission denied")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", refuse)
    result = runner.invoke(app, ["simulate", "paper-clear", "--out", str(tmp_path / "ro")])
    assert result.exit_code == 2 and "--out" in result.output and "not writable" in result.output
    assert not (tmp_path / "ro" / "summary.json").exists()
