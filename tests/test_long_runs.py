"""Long runs in bounded memory: trajectory.csv is written in blocks, and the blocks make the same file."""

from __future__ import annotations

import tracemalloc

import numpy as np

from mecanum.missions import GlobalMission, Mission
from mecanum.report import files
from mecanum.report.csvtext import csv_text, sample_times_text
from mecanum.scenario import load_scenario
from mecanum.simulation import simulate


def _long(duration: float):
    sc = load_scenario("paper-clear")
    return sc.with_changes(global_mission=GlobalMission((Mission.along((0.0, 0.0), 0.0, 50.0, duration, name="long"),)))


def _whole_text(res) -> str:
    """trajectory.csv as one text, the way it was written before blocks (the oracle)."""
    cols = [sample_times_text(float(res.time[0]), res.scenario.controller.sample_time, res.time.size)]
    for block in (res.reference_pose, res.state, res.measurement, res.wheel_speeds, res.progress, res.delay, res.robot_delay):
        block = np.asarray(block, dtype=float)
        cols += [block] if block.ndim == 1 else list(block.T)
    return csv_text(files.TRAJECTORY_COLUMNS, cols)


def test_trajectory_written_in_blocks_is_the_whole_text(tmp_path, monkeypatch):
    res = simulate(_long(60.0))
    monkeypatch.setattr(files, "CSV_BLOCK_ROWS", 997)  # blocks that do not divide the rows
    path = files.write_trajectory_csv(res, tmp_path / "t.csv")
    assert path.read_text(encoding="utf-8") == _whole_text(res)
    assert res.time.size > 3 * 997


def test_writing_a_long_trajectory_holds_a_block_not_the_file(tmp_path):
    res = simulate(_long(3000.0))  # 300,001 samples, ≈ 85 MB of text
    tracemalloc.start()
    try:
        files.write_trajectory_csv(res, tmp_path / "t.csv")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    size = (tmp_path / "t.csv").stat().st_size
    assert size > 60e6
    assert peak < size / 3, f"peak {peak / 1e6:.1f} MB for a {size / 1e6:.1f} MB file"
