"""mecanum sweep: grid parsing and validation, Dask tasks, per-point results equal to montecarlo,
resume, failures, the Dataset and files; BatchResult.to_xarray / to_dataframe."""

from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

pytest.importorskip("distributed")
xr = pytest.importorskip("xarray")

from mecanum import sweep as sw  # noqa: E402
from mecanum.cli.app import app  # noqa: E402
from mecanum.scenario.files import dump_scenario, load_scenario  # noqa: E402
from mecanum.scenario.problems import ScenarioError
from mecanum.scenario.schema import parse_scenario
from mecanum.sim.results import BatchResult  # noqa: E402
from mecanum.sim.simulate import simulate_batch  # noqa: E402

runner = CliRunner()

#: One short mission with random blockages: runs finish in a few seconds of simulated time, some late.
TINY = """
name = "tiny"
description = "one short mission with random blockages"
seed = 3
policy = "catch-up"

[robot]
wheel_radius = 0.1
lx = 0.25
ly = 0.30
a_max = 0.5
d_max = 0.5
v_max = 1.8

[controller]
sample_time = 0.01
poles = [-2.5, -2.5, -20.0]

[noise]
covariance = [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.001]]

[[missions]]
name = "M1"
start = [0.0, 0.0]
direction_deg = 0.0
distance = 3.0
duration = 6.0

[[missions]]
name = "M2"
direction_deg = 90.0
distance = 1.0
duration = 3.0

[random_obstacles]
rate = 0.15
distribution = "fixed"
mean = 1.0
"""

GRID = ["--grid", "policy=catch-up,deadline", "--grid", "robot.v_max=1.2,1.8"]
RUNS = 5


@pytest.fixture(scope="module")
def tiny_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sweep") / "tiny.toml"
    path.write_text(TINY, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def tiny(tiny_file):
    return load_scenario(tiny_file)


@pytest.fixture(scope="module")
def client():
    """A local Dask cluster of 2 worker processes (1 thread each) for the library tests."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0")
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def _arrays_equal(a: BatchResult, b: BatchResult) -> None:
    for name in sw._ARRAYS:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name  # bit for bit (NaN where NaN)
    assert a.failures == b.failures


# --- grid parsing and validation ---------------------------------------------------------------


def test_values_are_toml_with_commas_inside_brackets_kept():
    assert sw.split_values('1.5,[-2,-2,-20],"a,b",x') == ["1.5", "[-2,-2,-20]", '"a,b"', "x"]
    assert sw.parse_value("1.5") == 1.5 and isinstance(sw.parse_value("2"), int)
    assert sw.parse_value("[-2,-2,-20]") == [-2, -2, -20]
    assert sw.parse_value("catch-up") == "catch-up" == sw.parse_value('"catch-up"')
    assert sw.parse_value("true") is True
    for bad in ("", "[1,", "a b"):
        with pytest.raises(ValueError):
            sw.parse_value(bad)


def test_parse_grid_problems_name_the_key():
    axis = sw.parse_grid("controller.poles=[-2,-2,-20],[-3,-3,-20]")
    assert axis.key == "controller.poles" and axis.values == ([-2, -2, -20], [-3, -3, -20])
    assert sw.parse_grid("estimator.kind=none,kalman").key == "estimator"  # the spelling
    with pytest.raises(ScenarioError, match="expected KEY=V1,V2"):
        sw.parse_grid("robot.v_max")
    with pytest.raises(ScenarioError) as exc:
        sw.parse_grid("robot.v_max=1.5,[1,,1.5")
    assert any(p.startswith("robot.v_max: --grid value 2") for p in exc.value.problems)
    with pytest.raises(ScenarioError, match="robot.v_max: --grid value 1.5 given more than once"):
        sw.parse_grid("robot.v_max=1.5,1.5")


def test_a_point_is_the_file_with_the_field_changed(tiny, tiny_file):
    """apply_point equals loading a file edited by hand (an independent path to the same scenario)."""
    edited = tiny_file.read_text().replace("v_max = 1.8", "v_max = 1.5").replace('policy = "catch-up"', 'policy = "none"')
    expected = parse_scenario(__import__("tomllib").loads(edited))
    got = sw.apply_point(tiny, {"robot.v_max": 1.5, "policy": "none"})
    assert got == expected
    assert got != tiny


def test_rate_replaces_rates_and_deg_replaces_rad(tiny):
    sc = sw.apply_point(tiny, {"random_obstacles.rate": 0.5, "sonar.field_of_view_deg": 90.0})
    assert sc.random_obstacles.rates == (0.5, 0.5)
    assert sc.sonar.field_of_view == pytest.approx(np.pi / 2)


def test_every_bad_point_is_reported_before_anything_runs(tiny):
    axes = [sw.parse_grid("robot.v_max=-1,1.5"), sw.parse_grid("robot.vmax=2"), sw.parse_grid("policy=fast,none")]
    with pytest.raises(ScenarioError) as exc:
        sw.expand_grid(tiny, axes, 4)
    problems = exc.value.problems
    assert any(p.startswith("robot.v_max: ") and "got -1" in p for p in problems)
    assert any(p.startswith("robot.vmax: unknown key, did you mean 'v_max'?") for p in problems)
    assert any(p.startswith("policy: ") and "'fast'" in p for p in problems)
    assert len(problems) == len(set(problems)) == 3  # one line per problem, not per point


def test_tasks_cover_the_seeds_with_unique_keys(tiny):
    axes = [sw.parse_grid("robot.v_max=1.2,1.8"), sw.parse_grid("seed=3,4")]
    points = sw.expand_grid(tiny, axes, 7)
    tasks = sw.plan_tasks(points, block=3)
    assert len({t.key for t in tasks}) == len(tasks) == len(points) * 3
    for p, point in enumerate(points):
        seeds = [s for t in tasks if t.point == p for s in t.seeds]
        assert seeds == list(range(point.scenario.seed, point.scenario.seed + 7))
    assert points[1].seeds[0] == 4 and points[0].seeds[0] == 3
    assert len({p.digest for p in points}) == len(points)


# --- Wilson -----------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 2000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_interval_matches_scipy(kn):
    from scipy.stats import binomtest

    k, n = kn
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = sw.wilson_interval(k, n)
    assert float(lo) == pytest.approx(ci.low, abs=1e-12)
    assert float(hi) == pytest.approx(ci.high, abs=1e-12)


def test_wilson_interval_of_no_trials_is_nan():
    lo, hi = sw.wilson_interval(np.array([0, 3]), np.array([0, 10]))
    assert np.isnan(lo[0]) and np.isnan(hi[0]) and 0 < lo[1] < 0.3 < hi[1] < 1


# --- running: bit for bit ---------------------------------------------------------------------


def test_points_equal_simulate_batch_bit_for_bit_on_two_workers(tiny, client):
    axes = [sw.parse_grid("policy=catch-up,deadline"), sw.parse_grid("random_obstacles.rate=0.1,0.4")]
    points = sw.expand_grid(tiny, axes, 7)
    seen = []
    outcomes, kept = sw.run_sweep(points, client, block=3, keep=True, progress=lambda d, t: seen.append((d, t)))
    assert seen[-1] == (len(points) * 3, len(points) * 3)
    for point, outcome in zip(points, outcomes):
        direct = simulate_batch(point.scenario, list(point.seeds), block=64)
        _arrays_equal(kept[outcome.point], direct)
        assert outcome.summary["on_time"] == direct.summary()["on_time"]
        assert outcome.summary["on_time_runs"] == int(direct.on_time().sum())


def test_a_point_that_raises_fails_alone(tiny, monkeypatch):
    """In-process workers (threads) see the patched simulate_batch: v_max 1.2 raises, the rest runs."""
    from distributed import Client, LocalCluster

    import mecanum.sim.simulate as simulation

    real = simulation.simulate_batch

    def flaky(scenario, seeds, **kw):
        if scenario.limits.v_max == 1.2:
            raise ValueError("boom at v_max 1.2")
        return real(scenario, seeds, **kw)

    monkeypatch.setattr(simulation, "simulate_batch", flaky)
    points = sw.expand_grid(tiny, [sw.parse_grid("robot.v_max=1.2,1.8")], 3)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address="127.0.0.1:0") as cl, Client(cl) as c:
        outcomes, _ = sw.run_sweep(points, c, block=2, warm=None)
    assert not outcomes[0].ok and "boom at v_max 1.2" in outcomes[0].reason and outcomes[0].failed == 3
    assert outcomes[1].ok and outcomes[1].runs == 3


# --- the command ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def swept(tiny_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "sweep"
    res = runner.invoke(app, ["sweep", str(tiny_file), *GRID, "--runs", str(RUNS), "--workers", "2", "--block", "2", "--out", str(out)])
    return res, out


def test_cli_writes_the_dataset_csv_and_figure(swept, tiny):
    res, out = swept
    assert res.exit_code == 0, res.output
    assert {"sweep.nc", "sweep.csv", "sweep.png", "sweep.manifest.json"} <= {p.name for p in out.iterdir()}
    assert len(list((out / sw.CACHE_FOLDER).glob("*.npz"))) == 4
    ds = xr.open_dataset(out / "sweep.nc", engine="h5netcdf").load()
    assert ds["on_time"].dims == ("policy", "robot.v_max")
    assert list(ds["policy"].values) == ["catch-up", "deadline"] and list(ds["robot.v_max"].values) == [1.2, 1.8]
    assert ds["missions_on_time"].dims == ("policy", "robot.v_max", "mission")
    for name in ds.data_vars:
        if name != "error":
            assert ds[name].attrs["units"], name
    for policy in ("catch-up", "deadline"):
        for v in (1.2, 1.8):
            sc = sw.apply_point(tiny, {"policy": policy, "robot.v_max": v})
            direct = simulate_batch(sc, range(sc.seed, sc.seed + RUNS))
            stats = direct.summary()
            cell = ds.sel({"policy": policy, "robot.v_max": v})
            assert float(cell["on_time"]) == stats["on_time"]
            assert float(cell["lateness_p90"]) == stats["lateness"]["p90"]
            assert list(cell["m_mean"].values) == stats["table2"]["mean_abs_mean"]
            assert int(cell["runs"]) == RUNS and int(cell["failed"]) == 0
            lo, hi = sw.wilson_interval(int(direct.on_time().sum()), RUNS)
            assert float(cell["on_time_low"]) == float(lo) and float(cell["on_time_high"]) == float(hi)
    with open(out / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and rows[0]["policy"] == "catch-up" and float(rows[1]["robot.v_max"]) == 1.8
    assert float(rows[3]["on_time"]) == float(ds["on_time"].values[1, 1])


def test_cli_point_equals_montecarlo_bit_for_bit(swept, tiny, tmp_path):
    """The sweep's point (policy deadline, v_max 1.2) against `mecanum montecarlo` on that scenario."""
    _, out = swept
    sc = sw.apply_point(tiny, {"policy": "deadline", "robot.v_max": 1.2})
    path = tmp_path / "point.toml"
    path.write_text(dump_scenario(sc), encoding="utf-8")
    res = runner.invoke(app, ["montecarlo", str(path), "--runs", str(RUNS), "--no-plots", "--out", str(tmp_path / "mc")])
    assert res.exit_code == 0, res.output
    point = next(p for p in sw.expand_grid(tiny, [sw.parse_grid("policy=catch-up,deadline"), sw.parse_grid("robot.v_max=1.2,1.8")], RUNS) if p.index == (1, 0))
    batch = sw.load_point(out / sw.CACHE_FOLDER / f"{point.digest}.npz", point.scenario, point.digest)
    assert batch is not None
    with open(tmp_path / "mc" / "montecarlo_runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["seed"]) for r in rows] == list(batch.seeds)
    for col, arr in (("lateness", batch.lateness), ("max_delay", batch.max_delay), ("effort", batch.effort), ("m_x", batch.mean_abs[:, 0])):
        assert np.array_equal([float(r[col]) for r in rows], arr), col  # the CSV's numbers round-trip exactly


def test_cli_resumes_finished_points(swept, tiny_file):
    _, out = swept
    files = sorted((out / sw.CACHE_FOLDER).glob("*.npz"))
    stamps = {p: p.stat().st_mtime_ns for p in files}
    before = (out / "sweep.nc").read_bytes()
    res = runner.invoke(app, ["sweep", str(tiny_file), *GRID, "--runs", str(RUNS), "--workers", "1", "--block", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "4 point(s) resumed" in res.output
    assert {p: p.stat().st_mtime_ns for p in files} == stamps
    a = xr.open_dataset(out / "sweep.nc", engine="h5netcdf").load()
    (out / "before.nc").write_bytes(before)
    b = xr.open_dataset(out / "before.nc", engine="h5netcdf").load()
    assert a.attrs.pop("workers") == "1 local worker(s)" and b.attrs.pop("workers") == "2 local worker(s)"
    xr.testing.assert_identical(a, b)
    # a damaged point file is recomputed, the others are not
    files[0].write_bytes(b"not an npz")
    res = runner.invoke(app, ["sweep", str(tiny_file), *GRID, "--runs", str(RUNS), "--workers", "1", "--block", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "3 point(s) resumed" in res.output
    with np.load(files[0]) as data:  # rewritten whole
        assert data["lateness"].shape == (RUNS,)
    (out / "before.nc").unlink()


def test_cli_bad_grid_exits_2_naming_the_field_and_writes_nothing(tiny_file, tmp_path):
    out = tmp_path / "never"
    res = runner.invoke(app, ["sweep", str(tiny_file), "--grid", "robot.v_max=-1,1.5", "--grid", "robot.vmax=1", "--out", str(out)])
    assert res.exit_code == 2
    assert "robot.v_max: " in res.output and "robot.vmax: unknown key, did you mean 'v_max'?" in res.output
    assert not out.exists()
    res = runner.invoke(app, ["sweep", str(tiny_file), "--out", str(out)])
    assert res.exit_code == 2 and "--grid" in res.output and not out.exists()


def test_cli_failed_points_exit_0_when_one_succeeds_and_2_when_none(tiny_file, tmp_path, monkeypatch):
    """Through --scheduler of an in-process cluster (threads see the patched simulate_batch)."""
    from distributed import LocalCluster

    import mecanum.sim.simulate as simulation

    real = simulation.simulate_batch

    def flaky(scenario, seeds, **kw):
        if scenario.limits.v_max < 1.5:
            raise ValueError(f"boom at v_max {scenario.limits.v_max}")
        return real(scenario, seeds, **kw)

    monkeypatch.setattr(simulation, "simulate_batch", flaky)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address="127.0.0.1:0") as cl:
        args = ["sweep", str(tiny_file), "--runs", "2", "--scheduler", cl.scheduler_address]
        res = runner.invoke(app, [*args, "--grid", "robot.v_max=1.2,1.8", "--out", str(tmp_path / "some")])
        assert res.exit_code == 0, res.output
        assert "grid point robot.v_max=1.2 failed: ValueError: boom at v_max 1.2" in res.output
        ds = xr.open_dataset(tmp_path / "some" / "sweep.nc", engine="h5netcdf").load()
        assert np.isnan(ds["on_time"].values[0]) and int(ds["failed"].values[0]) == 2 and "boom" in str(ds["error"].values[0])
        assert not np.isnan(ds["on_time"].values[1])
        res = runner.invoke(app, [*args, "--grid", "robot.v_max=1.0,1.2", "--out", str(tmp_path / "none")])
        assert res.exit_code == 2 and "every grid point failed" in res.output
        assert not (tmp_path / "none" / "sweep.nc").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_external_scheduler_and_worker_give_the_same_runs(tiny_file, tiny, tmp_path):
    """`dask scheduler` + `dask worker` as subprocesses on 127.0.0.1 (bounded waits, cleaned up)."""
    dask = Path(sys.executable).with_name("dask")
    if not dask.exists():
        pytest.skip("the dask command is not installed beside this Python")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [
        subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", "127.0.0.1:0"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env),
    ]
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.2)
        else:
            pytest.fail("the scheduler did not start within 60 s")
        procs.append(subprocess.Popen(
            [str(dask), "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
        ))
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(1, timeout=90)
        out = tmp_path / "ext"
        res = runner.invoke(app, ["sweep", str(tiny_file), "--grid", "policy=none,catch-up", "--runs", "3", "--scheduler", address, "--out", str(out)])
        assert res.exit_code == 0, res.output
        assert f"scheduler {address}" in res.output
        for point in sw.expand_grid(tiny, [sw.parse_grid("policy=none,catch-up")], 3):
            got = sw.load_point(out / sw.CACHE_FOLDER / f"{point.digest}.npz", point.scenario, point.digest)
            _arrays_equal(got, simulate_batch(point.scenario, list(point.seeds), block=64))
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


# --- BatchResult conversions ------------------------------------------------------------------


def test_batch_to_xarray_and_dataframe(tiny):
    batch = simulate_batch(tiny, range(4))
    ds = batch.to_xarray()
    assert ds.sizes["run"] == 4 and ds.sizes["mission"] == 2 and ds.sizes["axis"] == 3
    assert np.array_equal(ds["seed"].values, batch.seeds)
    assert np.array_equal(ds["lateness"].values, batch.lateness)
    assert np.array_equal(ds["mean_abs"].values, batch.mean_abs)
    assert np.array_equal(ds["on_time"].values, batch.on_time())
    assert ds["lateness"].attrs["units"] == "s" and ds["peak_speed"].attrs["units"] == "m/s"
    df = batch.to_dataframe(tolerance=0.5)
    assert list(df.index) == list(batch.seeds) and df.index.name == "seed"
    assert np.array_equal(df["delay_at_arrival_2"].to_numpy(), batch.delays_at_arrival[:, 1], equal_nan=True)
    assert np.array_equal(df["s_theta"].to_numpy(), batch.std_abs[:, 2])
    assert np.array_equal(df["on_time"].to_numpy(), batch.on_time(0.5))


def test_results_does_not_import_xarray_at_import():
    code = "import sys, mecanum.sim.results, mecanum.sweep; print('xarray' in sys.modules, 'distributed' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    assert out.split() == ["False", "False"]


def test_block_default_shown_by_the_cli_is_the_library_default():
    import mecanum.cli.sweep as sweep_cli

    assert sweep_cli.BLOCK_DEFAULT == sw.DEFAULT_BLOCK


def test_a_grid_key_named_like_a_result_variable_gets_its_own_dimension(tiny_file, tiny, tmp_path):
    """The scenario key on_time (the basis of on-time) and the variable on_time (its probability)."""
    out = tmp_path / "sweep"
    res = runner.invoke(app, ["sweep", str(tiny_file), "--grid", "on_time=reference,robot", "--runs", "2",
                              "--workers", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    ds = xr.open_dataset(out / "sweep.nc", engine="h5netcdf").load()
    assert sw.grid_dimension("on_time") == "on_time (grid)" and sw.grid_dimension("policy") == "policy"
    assert ds["on_time"].dims == ("on_time (grid)",)
    for basis in ("reference", "robot"):
        sc = sw.apply_point(tiny, {"on_time": basis})
        direct = simulate_batch(sc, range(sc.seed, sc.seed + 2))
        assert float(ds.sel({"on_time (grid)": basis})["on_time"]) == direct.summary()["on_time"]
