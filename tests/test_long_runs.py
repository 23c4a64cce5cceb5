"""Long runs in bounded memory: trajectory.csv is written in blocks, and the blocks make the same file."""

from __future__ import annotations

import tracemalloc

import numpy as np

from mecanum.model.missions import GlobalMission, Mission
from mecanum.report import files
from mecanum.report.csvtext import csv_text, sample_times_text
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate


def _long(duration: float):
    sc = load_scenario("paper-clear")
    return sc.with_changes(global_mission=GlobalMission((Mission.along((0.0, 0.0), 0.0, 50.0, duration, name="long"),)))


def _whole_text(res) -> str:
    """trajectory.csv as one text, the way it was written before blocks (the oracle)."""
    cols = [sample_times_text(float(res.time[0]), res.scenario.controller.sample_time, res.time.size)]
    for block in (res.reference_pose, res.state, res.measurement, res.wheel_speeds, res.progress, res.delay, res.robot_delay):
        block = np.asarray(block, dtype=float)
        cols += [block] if block.ndim == 1 else list(block.T)
    cols.append((np.asarray(res.saturation) < 1.0).astype(np.int8))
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


def test_a_run_whose_draws_exceed_the_sample_budget_is_reported_and_the_batch_goes_on():
    """The budget is checked up front on the expected run and again on each run's drawn obstacles:
    a run whose random blockages would take it over max_samples is refused with the reason (naming
    the budget), the other runs are exactly those of an unlimited batch, none over the budget."""
    from dataclasses import replace as dc_replace

    from mecanum.scenario.spec import estimate_run
    from mecanum.sim.simulate import simulate_batch

    sc = load_scenario("paper-random")
    sc = sc.with_changes(random_obstacles=dc_replace(sc.random_obstacles, distribution="lognormal", sigma=3.0))
    cap = int(estimate_run(sc).samples)  # from the mean duration: the lognormal's tail goes far beyond
    tight = sc.with_changes(budget=dc_replace(sc.budget, max_samples=cap))
    free = simulate_batch(sc, range(200))
    capped = simulate_batch(tight, range(200))
    over = set(free.seeds[free.samples > cap].tolist())
    assert over, "premise: some runs are longer than the estimate"
    assert {f.seed for f in capped.failures} == over
    assert all("max_samples" in f.reason for f in capped.failures)
    assert capped.samples.max() <= cap
    kept = np.isin(free.seeds, capped.seeds)
    np.testing.assert_array_equal(capped.lateness, free.lateness[kept])


def _shuttle(missions: int, samples: int):
    """A back-and-forth shuttle of ``missions`` 1 m legs lasting ``samples`` samples in all."""
    sc = load_scenario("paper-clear")
    ts = sc.controller.sample_time
    legs, at = [], (0.0, 0.0)
    for i in range(missions):
        m = Mission.along(at, 0.0 if i % 2 == 0 else np.pi, 1.0, samples * ts / missions, name=f"leg {i + 1}")
        legs.append(m)
        at = m.goal
    return sc.with_changes(global_mission=GlobalMission(tuple(legs)))


def test_memory_per_sample_does_not_grow_with_the_number_of_missions():
    from mecanum.sim.simulate import simulate as run

    peaks = {}
    for missions in (2, 1000):
        sc = _shuttle(missions, 300_000)
        run(_shuttle(missions, 2000))  # compiled and warm
        tracemalloc.start()
        try:
            res = run(sc)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        peaks[missions] = peak / res.time.size
    assert peaks[1000] < 1.5 * peaks[2], peaks
