"""The command line: outputs, printed tables, exit codes."""

from __future__ import annotations

import csv
import json
import os
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.model.metrics import PAPER_TABLE2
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
    from mecanum.scenario.files import load_scenario

    assert load_scenario(path) == load_scenario("fab-bay")
    assert runner.invoke(app, ["scenarios", "--show", "nope"]).exit_code == 2


def test_out_folder_without_write_permission_exits_2(tmp_path, monkeypatch):
    """As root the permission test above cannot run; the same path, with the OS refusing the write."""
    from pathlib import Path

    from mecanum.report.outputs import STAGE_PREFIX

    real = Path.mkdir

    def refuse(self, *args, **kwargs):
        if self.name.startswith(STAGE_PREFIX):  # the staging folder is the first thing written
            raise PermissionError(13, "Permission denied")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", refuse)
    result = runner.invoke(app, ["simulate", "paper-clear", "--out", str(tmp_path / "ro")])
    assert result.exit_code == 2 and "--out" in result.output and "not writable" in result.output
    assert not (tmp_path / "ro" / "summary.json").exists()


# --- numpy values in JSON, failed runs, exact CSV numbers, start-up cost --------------------------


def _paper_with(tmp_path, **robot) -> str:
    """The built-in paper scenario (as ``mecanum scenarios --show paper`` prints it) with keys set
    in its [robot] table."""
    text = runner.invoke(app, ["scenarios", "--show", "paper"]).output
    head, sep, rest = text.partition("[robot]\n")
    assert sep, "no [robot] table in the paper scenario"
    extra = "".join(f"{k} = {v!r}\n" for k, v in robot.items())
    path = tmp_path / "paper-limited.toml"
    path.write_text(head + sep + extra + rest, encoding="utf-8")
    return str(path)


def test_wheel_speed_limit_scenario_writes_json_booleans(tmp_path):
    """A wheel-speed limit makes ``feasible`` a numpy bool: summary.json must still be written."""
    scenario = _paper_with(tmp_path, max_wheel_speed=15)
    out = tmp_path / "out"
    result = runner.invoke(app, ["simulate", scenario, "--no-plots", "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["missions"] and all(type(m["feasible"]) is bool for m in summary["missions"])
    assert sorted(p.name for p in out.iterdir()) == ["report.md", "simulate.manifest.json", "summary.json", "trajectory.csv"]


def test_json_writer_converts_numpy_values():
    from mecanum.report.files import dumps_json

    doc = {"b": np.bool_(True), "i": np.int64(3), "f": np.float32(0.5), "a": np.arange(3), "m": [np.zeros((2, 2), bool)]}
    assert json.loads(dumps_json(doc)) == {"b": True, "i": 3, "f": 0.5, "a": [0, 1, 2], "m": [[[False, False], [False, False]]]}
    with pytest.raises(TypeError, match="not JSON serializable"):
        dumps_json({"x": object()})
    with pytest.raises(ValueError):
        dumps_json({"x": np.float64("nan")})  # strict JSON: NaN is refused, not written


def _explode(*args, **kwargs):
    raise RuntimeError("disk on fire")


def test_a_failed_run_leaves_no_output_folder(tmp_path, monkeypatch):
    import mecanum.report.files as files

    monkeypatch.setattr(files, "write_trajectory_csv", _explode)
    out = tmp_path / "new" / "out"
    result = runner.invoke(app, ["simulate", "paper-clear", "--no-plots", "--out", str(out)])
    assert result.exit_code != 0 and isinstance(result.exception, RuntimeError)
    assert not (tmp_path / "new").exists()  # the folders this command created are gone again


def test_a_failed_run_keeps_the_previous_files(tmp_path, monkeypatch):
    import mecanum.report.files as files

    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{}\n")
    monkeypatch.setattr(files, "write_trajectory_csv", _explode)
    result = runner.invoke(app, ["simulate", "paper-clear", "--no-plots", "--out", str(out)])
    assert result.exit_code != 0
    assert [p.name for p in out.iterdir()] == ["summary.json"]  # no staging folder, no partial file
    assert (out / "summary.json").read_text() == "{}\n"  # not replaced by the failed run's


@pytest.fixture(scope="module")
def paper_run():
    from mecanum.scenario.files import load_scenario
    from mecanum.sim.simulate import simulate

    return simulate(load_scenario("paper"))


def test_trajectory_csv_numbers_round_trip_exactly(paper_run, tmp_path):
    from mecanum.report.files import write_trajectory_csv

    r = paper_run
    path = write_trajectory_csv(r, tmp_path / "t.csv")
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == TRAJECTORY_COLUMNS
    data = np.array(rows[1:], dtype=float)
    expected = np.column_stack(
        (r.reference_pose, r.state, r.measurement, r.wheel_speeds, r.progress, r.delay, r.robot_delay,
         (r.saturation < 1.0).astype(float))
    )
    np.testing.assert_array_equal(data[:, 1:], expected)  # every float64 exactly, not to a tolerance
    assert all(len(v) <= 24 for row in rows[1:] for v in row)  # shortest decimals, not %.17g padding
    ts = r.scenario.controller.sample_time
    times = [row[0] for row in rows[1:]]
    assert times == [repr(round(float(r.time[0]) + k * ts, 12)) for k in range(len(times))]
    assert times[12399] == "123.99" and times[-1] == "124.0"
    np.testing.assert_allclose(data[:, 0], r.time, rtol=0, atol=1e-9)


def _significant_digits(text: str) -> int:
    mantissa = text.split("e")[0].replace("-", "").replace(".", "")
    return len(mantissa.strip("0")) if mantissa.strip("0") else 1


def test_float_formatter_round_trips_awkward_doubles():
    from mecanum.report.csvtext import format_rows

    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**63, 60_000, dtype=np.uint64) | (rng.integers(0, 2, 60_000, dtype=np.uint64) << np.uint64(63))
    x = bits.view(np.float64)
    special = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 2.225073858507201e-308, 1.7976931348623157e308,
               1e-5, 1e-4, 0.1, 0.3, 1e16, 1e22, 1e23, 9007199254740993.0, 123.99000000000001, 2.0**-1074 * 3]
    data = np.concatenate([x[np.isfinite(x)], special, rng.standard_normal(20_000)])
    data = data[: data.size // 10 * 10].reshape(-1, 10)
    rows = format_rows(data)
    back = np.array([r.split(",") for r in rows], dtype=float)
    assert np.array_equal(back.view(np.uint64), data.view(np.uint64))  # bit for bit, signed zeros too
    text = [v for r in rows for v in r.split(",")]
    shortest = [repr(v) for v in data.ravel().tolist()]
    assert sum(a == b for a, b in zip(text, shortest)) / len(text) > 0.99  # Python's repr, nearly always
    assert all(len(a) >= len(b) and _significant_digits(a) <= 17 for a, b in zip(text, shortest))
    assert format_rows(np.array([[np.nan, np.inf, -np.inf, 1.0, 1e-5, 1.5e300, -0.0]])) == ["nan,inf,-inf,1.0,1e-05,1.5e+300,-0.0"]


def test_montecarlo_csv_has_integer_seeds_and_exact_numbers(tmp_path):
    from mecanum.report.files import write_montecarlo
    from mecanum.scenario.files import load_scenario
    from mecanum.sim.simulate import simulate_batch

    batch = simulate_batch(load_scenario("paper-random").with_changes(horizon=40.0), [3, 4, 5])
    _, path = write_montecarlo(batch, tmp_path, 0.1)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["seed"] for r in rows] == ["3", "4", "5"]
    assert [float(r["lateness"]) for r in rows] == batch.lateness.tolist()
    for i in range(batch.delays_at_arrival.shape[1]):
        np.testing.assert_array_equal([float(r[f"delay_at_arrival_{i + 1}"]) for r in rows], batch.delays_at_arrival[:, i])
    assert [int(r["obstacles_met"]) for r in rows] == batch.obstacles_met.tolist()
    assert json.loads((tmp_path / "montecarlo.json").read_text())["runs"] == 3


def _fresh(code: str) -> list[str]:
    """Modules (of a few heavy packages) a fresh interpreter has imported after running ``code``."""
    import subprocess
    import sys

    probe = (
        f"import sys\n{code}\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'numba', 'numpy', 'pydantic', 'matplotlib', 'scipy'}))\n"
        "print('scipy.linalg' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-2:]


def test_import_mecanum_and_help_load_no_heavy_package():
    assert _fresh("import mecanum")[0] == "[]"
    cli = "sys.argv = ['mecanum', '--help']\nfrom mecanum.cli.app import main\ntry:\n    main()\nexcept SystemExit:\n    pass"
    assert _fresh(cli)[0] == "[]"
    assert _every_public_name_resolves()


def _every_public_name_resolves() -> bool:
    import mecanum

    return all(getattr(mecanum, name) is not None for name in mecanum.__all__) and "simulate" in dir(mecanum)


def test_simulate_does_not_import_scipy_linalg_nor_matplotlib(tmp_path):
    """The run loads its compiled loops from the cache without numba's compile-only implementations
    (arraymath, and the scipy.linalg it asks about); a compile later in the same process still works
    — with BLAS when scipy is installed — and the run's results are the library's."""
    import subprocess
    import sys

    probe = (
        f"import sys, json\nsys.argv = ['mecanum', 'simulate', 'paper-clear', '--no-plots', '--out', {str(tmp_path / 'o')!r}]\n"
        "from mecanum.cli.app import main\ntry:\n    main()\nexcept SystemExit:\n    pass\n"
        "seen = {m: m in sys.modules for m in ('numba', 'matplotlib', 'numba.np.arraymath', 'scipy.linalg')}\n"
        "import numpy as np, numba, importlib.util\n"
        "x = np.arange(6.0).reshape(2, 3)\n"
        "seen['compiles'] = bool(np.array_equal(numba.njit(lambda a, b: np.dot(a, b))(x, x.T), x @ x.T))\n"
        "import numba.np.arraymath as am\n"
        "seen['blas_as_installed'] = am._HAVE_BLAS == (importlib.util.find_spec('scipy') is not None)\n"
        "print(json.dumps(seen))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen == {"numba": True, "matplotlib": False, "numba.np.arraymath": False, "scipy.linalg": False,
                    "compiles": True, "blas_as_installed": True}
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    from mecanum.scenario.files import load_scenario
    from mecanum.sim.simulate import simulate

    library = simulate(load_scenario("paper-clear"))
    assert (summary["samples"], summary["effort"]) == (library.time.size, library.outcome.effort)
    assert (tmp_path / "o" / "trajectory.csv").exists()


def test_tolerance_default_shown_in_help_is_the_library_default():
    from mecanum.cli.app import TOLERANCE_DEFAULT_TEXT
    from mecanum.model.metrics import ON_TIME_TOLERANCE

    assert float(TOLERANCE_DEFAULT_TEXT) == ON_TIME_TOLERANCE
    result = runner.invoke(app, ["montecarlo", "--help"])
    assert result.exit_code == 0
    option = result.output.split("--tolerance", 1)[1].split("--out", 1)[0]
    assert re.search(rf"default:\s+\(?{re.escape(TOLERANCE_DEFAULT_TEXT)}\)?\]", option), option
