"""A fleet's trajectory as Parquet (issue 27): `mecanum simulate FLEET --format parquet|csv|auto`.

The oracle is the CSV writer of the same run (a separate implementation: decimal text): the Parquet
file read back by pyarrow and by pandas holds the same rows in the same order, the same floats.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
from typer.testing import CliRunner

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from mecanum.cli.app import app  # noqa: E402
from mecanum.report.fleet import files as fleet_files  # noqa: E402

runner = CliRunner()


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_parquet_holds_the_csv_rows_bit_for_bit(tmp_path):
    a = runner.invoke(app, ["simulate", "fleet-handoff", "--no-plots", "--format", "csv", "--out", str(tmp_path / "c")])
    b = runner.invoke(app, ["simulate", "fleet-handoff", "--no-plots", "--format", "parquet", "--out", str(tmp_path / "p")])
    assert a.exit_code == 0 and b.exit_code == 0, (a.output, b.output)
    assert not (tmp_path / "p" / "fleet_trajectory.csv").exists()
    rows = _csv(tmp_path / "c" / "fleet_trajectory.csv")
    table = pq.read_table(tmp_path / "p" / "fleet_trajectory.parquet")
    assert table.column_names == list(fleet_files.FLEET_TRAJECTORY_COLUMNS)
    assert table.num_rows == len(rows)
    for name in table.column_names:  # each column's unit in its field metadata
        assert table.schema.field(name).metadata[b"unit"].decode() == fleet_files.FLEET_TRAJECTORY_UNITS[name]
    robots = table.column("robot").to_pylist()
    assert robots == [r["robot"] for r in rows]
    for name in ("x", "y", "theta", "ref_x", "ref_y", "ref_theta", "delay"):
        got = table.column(name).to_numpy()
        np.testing.assert_array_equal(got, np.array([float(r[name]) for r in rows]))  # shortest repr round trip
    t = table.column("time").to_numpy()
    assert np.all(np.abs(t - np.array([float(r["time"]) for r in rows])) < 1e-9)  # CSV prints t0 + k Ts exactly
    import pandas as pd

    df = pd.read_parquet(tmp_path / "p" / "fleet_trajectory.parquet")
    assert len(df) == len(rows) and set(df["robot"].astype(str)) == {"A", "B"}


def test_auto_is_csv_for_a_small_fleet_and_parquet_past_the_threshold(tmp_path, monkeypatch):
    small = runner.invoke(app, ["simulate", "fleet-handoff", "--no-plots", "--out", str(tmp_path / "s")])
    assert small.exit_code == 0 and (tmp_path / "s" / "fleet_trajectory.csv").exists()
    rows = sum(1 for _ in open(tmp_path / "s" / "fleet_trajectory.csv")) - 1
    monkeypatch.setattr(fleet_files, "PARQUET_FROM_ROWS", rows - 1)
    big = runner.invoke(app, ["simulate", "fleet-handoff", "--no-plots", "--out", str(tmp_path / "s")])
    assert big.exit_code == 0, big.output
    names = {p.name for p in (tmp_path / "s").iterdir() if not p.name.startswith(".")}
    assert "fleet_trajectory.parquet" in names and "fleet_trajectory.csv" not in names  # the old run's replaced
    assert pq.read_metadata(tmp_path / "s" / "fleet_trajectory.parquet").num_rows == rows


def test_without_pyarrow_auto_says_so_and_parquet_is_refused(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a))
    res = runner.invoke(app, ["simulate", "fleet-handoff", "--no-plots", "--format", "parquet", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "mecanum[parquet]" in res.output and not (tmp_path / "o").exists()
    monkeypatch.setattr(fleet_files, "PARQUET_FROM_ROWS", 10)
    res = runner.invoke(app, ["simulate", "fleet-handoff", "--no-plots", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0 and "pip install 'mecanum[parquet]'" in res.output
    assert (tmp_path / "o" / "fleet_trajectory.csv").exists()


@pytest.mark.parametrize("args,needle", [
    (["simulate", "paper-clear", "--format", "parquet"], "--format parquet: written for fleet trajectories"),
    (["simulate", "fleet-handoff", "--format", "feather"], "--format: must be auto, csv or parquet"),
])
def test_bad_formats_are_refused_before_any_work(args, needle, tmp_path):
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and needle in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o").exists()


def test_a_gap_in_time_and_robots_out_of_step_keep_the_row_order(tmp_path):
    # B starts 35 s after A (a gap for B's rows): the Parquet rows are in time, then fleet, order
    res = runner.invoke(app, ["simulate", "fleet-handoff", "--no-plots", "--format", "parquet", "--out", str(tmp_path / "p")])
    assert res.exit_code == 0
    table = pq.read_table(tmp_path / "p" / "fleet_trajectory.parquet")
    t = table.column("time").to_numpy()
    robot = np.array(table.column("robot").to_pylist())
    assert np.all(np.diff(t) >= -1e-9)
    same = np.isclose(t[1:], t[:-1], atol=1e-9)
    assert not np.any(same & (robot[1:] < robot[:-1]))  # A before B at one time
    assert (robot == "B").sum() and (robot == "A").sum()


def test_fab_fleet_200_runs_safely_and_writes_parquet_by_default(tmp_path):
    # the fab-sized built-in (issue 27): 200 robots, ≈ 612 s; a run with neither collision nor
    # deadlock, its 12 M-row trajectory as Parquet (auto), every robot's samples in it
    import json

    res = runner.invoke(app, ["simulate", "fab-fleet-200", "--no-plots", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output[-2000:]
    summary = json.loads((tmp_path / "o" / "fleet_summary.json").read_text())
    assert summary["failures"] == [] and summary["unfinished"] == []
    assert len(summary["robots"]) == 200
    meta = pq.read_metadata(tmp_path / "o" / "fleet_trajectory.parquet")
    assert meta.num_rows > fleet_files.PARQUET_FROM_ROWS and not (tmp_path / "o" / "fleet_trajectory.csv").exists()
    robots = pq.read_table(tmp_path / "o" / "fleet_trajectory.parquet", columns=["robot"]).column("robot")
    assert len(robots.unique()) == 200
