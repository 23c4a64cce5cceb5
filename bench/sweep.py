"""Overhead of ``mecanum sweep`` (Dask) against in-process ``mecanum montecarlo`` for the same runs.

Run from the repository root after ``pip install '.[test]'`` (the sweep extra comes with it):

    python bench/sweep.py                 # paper-random, 2 points (policy catch-up, deadline) x 1,000 runs
    python bench/sweep.py --runs 2000 --repeats 5
    python bench/sweep.py --scenario fab-fleet-delays --runs 200 --block 25   # a fleet: fleet.policy=shared,reorder

For the same grid points and seeds it measures (medians of ``--repeats``):

* **in-process montecarlo**: ``simulate_batch(point, seeds, workers=1, block=64)`` per point, one after
  the other — what ``mecanum montecarlo --runs N`` does for each point (and with ``workers=2``
  threads, the in-process way to use both cores); for a fleet ``simulate_fleet_batch(point, seeds,
  workers=…)`` (its threads track each run's robots), what ``mecanum montecarlo FLEET --policy P`` does;
* **sweep, 1 worker / 2 workers**: :func:`mecanum.sweep.run_sweep` on a ``LocalCluster`` of 1 or 2
  worker processes (1 thread each), blocks of ``--block`` runs, no point files. The cluster is
  started once per row and the workers warmed with one untimed sweep first: the start-up (spawning
  the workers, importing numpy/numba and loading the compiled loop) is a one-off per command and is
  shown on its own line. The four measurements are interleaved in each repeat.

Overhead = sweep time / in-process time − 1 (1 worker); the 2-worker line is a speed-up. The
results of every sweep are checked equal (bit for bit) to the in-process ones.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from floor import median_time  # noqa: E402

from mecanum import sweep as sw  # noqa: E402
from mecanum.scenario.files import load_scenario  # noqa: E402
from mecanum.sim.simulate import simulate_batch  # noqa: E402


def _same(a, b) -> bool:
    names = type(a).ARRAYS if hasattr(type(a), "ARRAYS") else sw._ARRAYS  # a FleetBatchResult's, or a BatchResult's
    return all(np.array_equal(getattr(a, n), getattr(b, n), equal_nan=getattr(a, n).dtype.kind == "f") for n in names)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-random")
    ap.add_argument("--grid", action="append", default=None, help="KEY=V1,V2 (default: policy=catch-up,deadline)")
    ap.add_argument("--runs", type=int, default=1000, help="runs per point (the target is for >= 1,000)")
    ap.add_argument("--block", type=int, default=sw.DEFAULT_BLOCK)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    from distributed import Client, LocalCluster

    from mecanum.scenario.files import is_fleet_source, read_document

    fleet = is_fleet_source(args.scenario)
    axes = [sw.parse_grid(g) for g in (args.grid or (["fleet.policy=shared,reorder"] if fleet else
                                                      ["policy=catch-up,deadline"]))]
    if fleet:  # a fleet file's points: simulate_fleet_batch per point in process (montecarlo --policy P)
        from mecanum.fleet.tracking import simulate_fleet_batch

        points = sw.expand_fleet_grid(read_document(args.scenario, "fleet")[0], axes, args.runs)
    else:
        points = sw.expand_grid(load_scenario(args.scenario), axes, args.runs)
    total = len(points) * args.runs
    print(f"# mecanum sweep overhead: {args.scenario}, {len(points)} point(s) x {args.runs} runs = {total} runs, "
          f"block {args.block}, medians of {args.repeats}")
    print(f"# {platform.machine()} ({os.cpu_count()} cores), Python {platform.python_version()}, "
          f"numpy {np.__version__}, {time.strftime('%Y-%m-%d')}")

    def in_process(threads: int):
        if fleet:
            return [simulate_fleet_batch(p.scenario, list(p.seeds), workers=threads) for p in points]
        return [simulate_batch(p.scenario, list(p.seeds), workers=threads, block=64) for p in points]

    reference = in_process(1)  # also loads the compiled loop in this process
    clusters, startup = {}, {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        import dask

        with dask.config.set({"distributed.worker.profile.enabled": False}):  # as mecanum sweep starts them
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
        client = Client(cluster)
        _, kept = sw.run_sweep(points, client, block=args.block, keep=True)  # warms the workers
        startup[workers] = time.perf_counter() - t0
        same = all(_same(kept[i], reference[i]) for i in range(len(points)))
        print(f"# {workers} worker(s): runs equal to in-process bit for bit: {same}")
        clusters[workers] = (cluster, client)
    # interleaved, so that the machine's load moves every figure alike
    times = {"mc1": [], "mc2": [], "sw1": [], "sw2": []}
    try:
        for _ in range(max(args.repeats, 1)):
            for name, fn in (
                ("mc1", lambda: in_process(1)),
                ("sw1", lambda: sw.run_sweep(points, clusters[1][1], block=args.block)),
                ("sw2", lambda: sw.run_sweep(points, clusters[2][1], block=args.block)),
                ("mc2", lambda: in_process(2)),
            ):
                times[name].append(median_time(fn, 1))
    finally:
        for cluster, client in clusters.values():
            client.close()
            cluster.close()
    med = {k: statistics.median(v) for k, v in times.items()}
    over = statistics.median(s1 / m1 - 1 for s1, m1 in zip(times["sw1"], times["mc1"]))
    rows = [
        ("in-process montecarlo, 1 thread", med["mc1"], "1.00×", ""),
        ("in-process montecarlo, 2 threads", med["mc2"], f"{med['mc1'] / med['mc2']:.2f}× faster", ""),
        (f"sweep, 1 worker (block {args.block})", med["sw1"], f"overhead {over:+.1%} (median of pairs)", "target ≤ +10 %"),
        (f"sweep, 2 workers (block {args.block})", med["sw2"],
         f"{med['mc1'] / med['sw2']:.2f}× in-process 1 thread, {med['mc2'] / med['sw2']:.2f}× 2 threads", ""),
        ("  one-off: start 1 worker + first sweep", startup[1], "", "per command"),
        ("  one-off: start 2 workers + first sweep", startup[2], "", "per command"),
    ]

    print()
    print(f"| {'what':<46} | {'time (s)':>9} | {'ratio':<44} | {'note':<14} |")
    print(f"|{'-' * 48}|{'-' * 11}|{'-' * 46}|{'-' * 16}|")
    for what, t, ratio, note in rows:
        print(f"| {what:<46} | {t:9.2f} | {ratio:<44} | {note:<14} |")
    print(f"\n{total / rows[0][1]:.0f} runs/s in-process; per repeat (s): " + ", ".join(f"{k} {v}" for k, v in
          ((k, [round(x, 2) for x in v]) for k, v in times.items())))


if __name__ == "__main__":
    main()
