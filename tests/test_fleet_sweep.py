"""Fleet studies on Dask (issue 27): `mecanum sweep FLEETFILE --grid KEY=…` with the fleet file's own
keys, sweep.nc per grid key, run and robot, and `mecanum montecarlo FLEETFILE --scheduler`.

The oracle of every figure is the in-process `simulate_fleet_batch` of the point's fleet (built from
the document with the key set, as a user would edit the file); the cluster is a real one: a
`dask scheduler` and a `dask worker` started as processes by the test.
"""

from __future__ import annotations

import copy
import csv
import json
import os
import shutil
import subprocess
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("distributed")
xr = pytest.importorskip("xarray")

from mecanum import sweep as sw  # noqa: E402
from mecanum.cli.app import app  # noqa: E402
from mecanum.fleet.schema import parse_fleet  # noqa: E402
from mecanum.fleet.tracking import simulate_fleet_batch  # noqa: E402
from mecanum.scenario.problems import ScenarioError  # noqa: E402

runner = CliRunner()


def _doc(name: str = "fleet-handoff") -> dict:
    return tomllib.loads(resources.files("mecanum").joinpath(f"scenarios/{name}.toml").read_text(encoding="utf-8"))


def _by_hand(doc: dict, **edits) -> dict:
    """The document edited the way a user edits the file (no code of the sweep involved)."""
    out = copy.deepcopy(doc)
    for key, value in edits.items():
        if key == "latency":
            out["fleet"]["message_latency"] = value
        elif key == "policy":
            out["fleet"]["policy"] = value
        elif key == "b_v_max":
            out["robots"][1].setdefault("robot", {})["v_max"] = value
        elif key == "b_start":
            out["robots"][1]["start_time"] = value
    return out


# --- the grid of a fleet document ------------------------------------------------------------

def test_fleet_grid_points_are_the_file_edited_by_hand():
    doc = _doc()
    axes = [sw.parse_grid("fleet.policy=shared,none"), sw.parse_grid("robots[1].robot.v_max=1.5,1.8"),
            sw.parse_grid("robots[1].start_time=35,36.5")]
    points = sw.expand_fleet_grid(doc, axes, 3)
    assert len(points) == 8
    for p in points:
        policy, v, start = p.values
        expected = parse_fleet(_by_hand(doc, policy=policy, b_v_max=v, b_start=start))
        assert p.scenario == expected
        assert p.scenario.robots[1].scenario.limits.v_max == v and p.scenario.robots[0].scenario.limits.v_max == 1.8
    assert len({p.digest for p in points}) == 8


def test_fleet_grid_problems_name_the_key_and_the_point():
    doc = _doc()
    with pytest.raises(ScenarioError) as err:
        sw.expand_fleet_grid(doc, [sw.parse_grid("fleet.margin=0.2,-1"), sw.parse_grid("fleet.polcy=none")], 2)
    text = "\n".join(err.value.problems)
    assert "fleet.margin" in text and "fleet.margin=-1" in text
    assert "fleet.polcy" in text and "did you mean" in text


def test_a_point_that_would_deadlock_is_refused_before_anything_runs():
    # B's hand-off after A's mission 1 while A starts only once B's first mission is done: a cycle
    doc = _doc()
    doc["robots"][0]["missions"][0]["after"] = "B.1"
    axes = [sw.parse_grid("fleet.message_latency=0,0.5")]
    with pytest.raises(ScenarioError) as err:
        sw.expand_fleet_grid(doc, axes, 2)
    assert any(p.startswith("dependencies:") for p in err.value.problems), err.value.problems


# --- the batch's views ---------------------------------------------------------------------

def test_fleet_batch_to_xarray_and_to_dataframe_hold_every_run_and_robot():
    fleet = parse_fleet(_doc())
    b = simulate_fleet_batch(fleet, range(3))
    ds = b.to_xarray()
    assert ds.sizes == {"run": 3, "robot": 2}
    assert list(ds["robot"].values) == ["A", "B"] and list(ds["seed"].values) == [0, 1, 2]
    np.testing.assert_array_equal(ds["lateness"].values, b.lateness)
    np.testing.assert_array_equal(ds["zone_held"].values, b.zone_wait)
    np.testing.assert_array_equal(ds["handoff_held"].values, b.handoff_wait)
    assert ds["lateness"].attrs["units"] == "s" and ds["zone_held"].attrs["units"] == "s"
    df = b.to_dataframe()
    assert len(df) == 6 and df.index.names == ["seed", "robot"]
    assert df.loc[(1, "B"), "robot_lateness"] == b.robot_lateness[1, 1]
    assert df.loc[(2, "A"), "lateness"] == b.lateness[2]
    both = sw.concat_batches([simulate_fleet_batch(fleet, [0]), simulate_fleet_batch(fleet, [1, 2])])
    for name in type(b).ARRAYS:
        np.testing.assert_array_equal(getattr(both, name), getattr(b, name))


# --- a real cluster: a `dask scheduler` and a `dask worker` as processes ----------------------

def _dask(*args: str) -> list[str]:
    exe = Path(sys.executable).parent / "dask"
    return [str(exe), *args] if exe.exists() else [shutil.which("dask") or "dask", *args]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dask")
    info = tmp / "scheduler.json"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    scheduler = subprocess.Popen(_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                       "--scheduler-file", str(info)), env=env, cwd=tmp,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    procs = [scheduler]
    try:
        for _ in range(300):
            if info.exists() and info.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        worker = subprocess.Popen(_dask("worker", "--scheduler-file", str(info), "--nthreads", "1", "--nworkers", "1",
                                        "--no-dashboard", "--host", "127.0.0.1"), env=env, cwd=tmp,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(worker)
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(1, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def _montecarlo_rows(path: Path) -> dict[tuple[str, int], dict[str, str]]:
    with open(path, newline="") as fh:
        return {(r["policy"], int(r["seed"])): r for r in csv.DictReader(fh)}


def test_sweep_points_are_montecarlo_bit_for_bit_through_a_dask_scheduler_and_worker(cluster, tmp_path):
    runs = 4
    sweep = runner.invoke(app, ["sweep", "fleet-handoff", "--grid", "fleet.policy=shared,none", "--grid",
                                "fleet.message_latency=0,0.5", "--runs", str(runs), "--block", "3",
                                "--scheduler", cluster, "--out", str(tmp_path / "s")])
    assert sweep.exit_code == 0, sweep.output
    ds = xr.open_dataset(tmp_path / "s" / "sweep.nc", engine="h5netcdf")
    assert ds["lateness"].dims == ("fleet.policy", "fleet.message_latency", "run")
    assert ds["robot_lateness"].dims == ("fleet.policy", "fleet.message_latency", "run", "robot")
    assert ds["lateness"].attrs["units"] == "s" and ds["fleet.message_latency"].attrs.get("units") == "s"
    doc = _doc()
    for latency in (0.0, 0.5):
        edited = tmp_path / f"latency-{latency}.toml"
        text = resources.files("mecanum").joinpath("scenarios/fleet-handoff.toml").read_text(encoding="utf-8")
        edited.write_text(text.replace("message_latency = 0.0", f"message_latency = {latency}"), encoding="utf-8")
        # in process (the oracle) and on the cluster: the same rows, bit for bit
        local = runner.invoke(app, ["montecarlo", str(edited), "--runs", str(runs), "--no-plots",
                                    "--out", str(tmp_path / f"m{latency}")])
        remote = runner.invoke(app, ["montecarlo", str(edited), "--runs", str(runs), "--no-plots", "--block", "3",
                                     "--scheduler", cluster, "--out", str(tmp_path / f"r{latency}")])
        assert local.exit_code == 0 and remote.exit_code == 0, (local.output, remote.output)
        rows = _montecarlo_rows(tmp_path / f"m{latency}" / "montecarlo_runs.csv")
        assert rows == _montecarlo_rows(tmp_path / f"r{latency}" / "montecarlo_runs.csv")
        for policy in ("shared", "none"):
            sel = ds.sel({"fleet.policy": policy, "fleet.message_latency": latency})
            for k in range(runs):
                row = rows[(policy, k)]
                assert float(sel["lateness"].values[k]) == float(row["lateness"])  # repr round trip: exact
                assert float(sel["zone_held"].values[k].sum()) == float(row["zone_wait"])
                assert int(sel["collision"].values[k]) == int(row["collision"])
            oracle = simulate_fleet_batch(parse_fleet(_by_hand(doc, policy=policy, latency=latency)), range(runs))
            np.testing.assert_array_equal(sel["robot_lateness"].values, oracle.robot_lateness)
            np.testing.assert_array_equal(sel["handoff_held"].values, oracle.handoff_wait)
            assert float(sel["on_time"]) == float(np.mean(oracle.on_time()))
    # the CSV: one row per grid point, no per-run columns
    with open(tmp_path / "s" / "sweep.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4 and "lateness" not in table[0] and "on_time_low" in table[0]
    # resume: the same command again reads every point back, bit for bit the same Dataset
    again = runner.invoke(app, ["sweep", "fleet-handoff", "--grid", "fleet.policy=shared,none", "--grid",
                                "fleet.message_latency=0,0.5", "--runs", str(runs), "--block", "3",
                                "--scheduler", cluster, "--out", str(tmp_path / "s")])
    assert again.exit_code == 0 and "4 point(s) resumed" in again.output, again.output
    ds2 = xr.open_dataset(tmp_path / "s" / "sweep.nc", engine="h5netcdf")
    for name in ("lateness", "robot_lateness", "zone_held", "on_time", "on_time_low"):
        np.testing.assert_array_equal(ds2[name].values, ds[name].values)


def test_a_fleet_sweep_through_the_cli_refuses_what_validate_refuses(tmp_path):
    res = runner.invoke(app, ["sweep", "fleet-handoff", "--grid", "fleet.message_loss=0,1.5", "--runs", "2",
                              "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "fleet.message_loss" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o").exists()
    res = runner.invoke(app, ["sweep", "fleet-handoff", "--grid", "robots[5].robot.v_max=1", "--runs", "2",
                              "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "robots[5]" in res.output
    res = runner.invoke(app, ["sweep", "fleet-handoff", "--grid", "fleet.policy=catch-up", "--runs", "2",
                              "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "fleet.policy" in res.output
    res = runner.invoke(app, ["montecarlo", "fleet-handoff", "--runs", "2", "--scheduler", "udp://x:1"])
    assert res.exit_code == 2 and "--scheduler" in res.output
    res = runner.invoke(app, ["montecarlo", "fleet-handoff", "--runs", "2", "--block", "5", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "--block" in res.output and "--scheduler" in res.output and not (tmp_path / "o").exists()
    res = runner.invoke(app, ["montecarlo", "fleet-handoff", "--runs", "2", "--scheduler", "tcp://127.0.0.1:1",
                              "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "cannot connect" in res.output and not (tmp_path / "o").exists()


def test_a_single_robot_montecarlo_on_the_scheduler_is_the_in_process_one(cluster, tmp_path):
    args = ["montecarlo", "paper-random", "--runs", "7", "--no-plots"]
    local = runner.invoke(app, [*args, "--out", str(tmp_path / "l")])
    remote = runner.invoke(app, [*args, "--scheduler", cluster, "--block", "3", "--out", str(tmp_path / "r")])
    assert local.exit_code == 0 and remote.exit_code == 0, (local.output, remote.output)
    for name in ("montecarlo_runs.csv", "montecarlo.json"):
        assert (tmp_path / "l" / name).read_bytes() == (tmp_path / "r" / name).read_bytes(), name
