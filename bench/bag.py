"""Benchmark: rosbag2 (MCAP) export of the paper run, against writing its trajectory.csv.

Run from the repository root after ``pip install '.[test]'``:

    python bench/bag.py            # 7 repetitions of each
    python bench/bag.py --quick    # 3

Target: the export of the paper run (12,401 samples, 7 fixed-size topics + /plan ≈ 87k messages)
≤ 1 s. Printed: medians (s) of the block writer with zstd chunks (the default), without compression,
rosbags' own writer one message at a time (the same bytes: tests/test_bag.py), the message building
alone, and trajectory.csv of the same run; the ratios to trajectory.csv; the bag's size. Timings are
interleaved (one of each per round) so a shared machine's load falls on all alike.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from mecanum.report.files import write_trajectory_csv
from mecanum.ros2.bag import BagOptions, bag_messages, write_bag
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate

TARGET = 1.0  # s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 repetitions instead of 7")
    args = ap.parse_args()
    repeats = 3 if args.quick else 7
    result = simulate(load_scenario("paper"))
    n = len(result.time)
    cases = {
        "bag (blocks, zstd chunks)": lambda d: write_bag(result, d / "bag"),
        "bag (blocks, uncompressed)": lambda d: write_bag(result, d / "bag", BagOptions(compress=False)),
        "bag (rosbags one by one, zstd)": lambda d: write_bag(result, d / "bag", bulk=False),
        "messages only (CDR from numpy)": lambda d: bag_messages(result),
        "trajectory.csv": lambda d: write_trajectory_csv(result, d / "trajectory.csv"),
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    sizes: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            for name, fn in cases.items():
                d = Path(tempfile.mkdtemp(dir=tmp))
                t = time.perf_counter()
                fn(d)
                times[name].append(time.perf_counter() - t)
                sizes[name] = sum(p.stat().st_size for p in d.rglob("*") if p.is_file())
                shutil.rmtree(d)
    csv = statistics.median(times["trajectory.csv"])
    print(f"paper run: {n:,} samples; median of {repeats}")
    print(f"{'what':34} {'time (s)':>9} {'x csv':>7} {'size (MB)':>10}")
    for name in cases:
        m = statistics.median(times[name])
        size = f"{sizes[name] / 1e6:10.2f}" if sizes[name] else f"{'':10}"
        print(f"{name:34} {m:9.3f} {m / csv:7.1f} {size}")
    best = statistics.median(times["bag (blocks, zstd chunks)"])
    print(f"export (default) {best:.3f} s: target <= {TARGET:g} s {'met' if best <= TARGET else 'MISSED'}; "
          f"{best / csv:.1f}x trajectory.csv")


if __name__ == "__main__":
    main()
