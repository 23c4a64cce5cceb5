"""Fleets at fab scale (issue 27): ``fab-fleet-200`` planned and simulated, ``conflict_zones`` as fleets
grow, the fleet trajectory as CSV and as Parquet, and a Monte Carlo of ``fab-fleet-200`` on Dask.

    python bench/fab_scale.py                        # medians of 3; Monte Carlo of 20 runs on 2 workers
    python bench/fab_scale.py --mc-runs 100          # the target's 100 runs (≈ 5 min on 2 cores)

Printed, side by side in one run:

1. ``plan_fleet`` and ``simulate_fleet`` of ``fab-fleet-200`` (200 robots, ≈ 612 s, 12 M robot-steps):
   medians, the deciding pass (the coordinator) and the tracking pass apart, the tracking with 1 and 2
   threads, against the floor of the same 200 robots simulated alone (``simulate`` per robot, no
   fleet, figures only: ``simulate_batch``); peak memory of ``mecanum simulate fab-fleet-200 --no-plots`` (a process of its own);
2. ``conflict_zones`` on fab-fleet-200, and on "long legs crossing everywhere" (fleet-50's hall: n/2
   robots along rows, n/2 along columns, 8 legs of 100 m; every row crosses every column) at n = 50,
   100, 200 robots — the growth exponent between sizes;
3. the fleet trajectory of fleet-50 and of fab-fleet-200 as CSV and as Parquet: size and write time;
4. a Monte Carlo of ``--mc-runs`` runs of fab-fleet-200 (its policy) in tasks of 5 runs on a local
   Dask cluster of 2 workers (``mecanum montecarlo fab-fleet-200 --scheduler …``): wall time.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from floor import median_time  # noqa: E402 - the benchmarks' one timing helper

from mecanum.fleet.coordinator import decide_fleet  # noqa: E402
from mecanum.fleet.scenario import FleetRobot, FleetScenario, plan_fleet  # noqa: E402
from mecanum.fleet.schema import load_fleet  # noqa: E402
from mecanum.fleet.tracking import simulate_fleet  # noqa: E402
from mecanum.fleet.zones import conflict_zones  # noqa: E402
from mecanum.sim.simulate import simulate_batch  # noqa: E402


def crossing_hall(n: int, base: FleetScenario) -> FleetScenario:
    """``n`` robots like fleet-50's: n/2 along rows y = c, n/2 along columns x = c of a square hall,
    8 legs each across it (the spacing 4 m; the hall grows with n)."""
    from mecanum.model.missions import GlobalMission, Mission

    from dataclasses import replace

    template = base.robots[0].scenario  # zones only: the budget of a run is not what is measured
    template = template.with_changes(budget=replace(template.budget, max_fleet_samples=500_000_000))
    side = 4.0 * (n // 2 + 1)
    robots = []
    for k in range(n):
        c = 4.0 * (k // 2 + 1)
        ends = [(0.0, c), (side, c)] if k % 2 == 0 else [(c, 0.0), (c, side)]
        missions = tuple(Mission(ends[j % 2], ends[(j + 1) % 2], side / 1.2 * 1.3 + 2.0, None, f"leg {j + 1}")
                         for j in range(8))
        robots.append(FleetRobot(f"R{k:03d}", template.with_changes(
            global_mission=GlobalMission(missions), name=f"R{k:03d}", obstacles=(), random_obstacles=None)))
    return FleetScenario(f"crossing-{n}", tuple(robots))


def zones_of(fleet: FleetScenario) -> tuple[float, int]:
    from mecanum.fleet.scenario import _routes

    _, routes, radii = _routes(fleet)
    conflict_zones(routes, radii, fleet.margin, fleet.zones)
    t = median_time(lambda: conflict_zones(routes, radii, fleet.margin, fleet.zones), 3)
    return t, len(conflict_zones(routes, radii, fleet.margin, fleet.zones))


def peak_rss(args: list[str]) -> tuple[float, float]:
    """Wall time (s) and peak resident memory (MiB) of ``mecanum ARGS`` in a process of its own."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "mecanum", *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(after, before) / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mc-runs", type=int, default=20)
    ap.add_argument("--skip-montecarlo", action="store_true")
    ap.add_argument("--parts", default="simulate,zones,files,montecarlo", help="which tables (comma-separated)")
    args = ap.parse_args()
    rep = args.repeats
    print(f"# fleets at fab scale, medians of {rep}; {platform.machine()} ({os.cpu_count()} cores), "
          f"Python {platform.python_version()}, load {os.getloadavg()[0]:.1f}, {time.strftime('%Y-%m-%d')}")

    parts = set(args.parts.split(","))
    fleet = load_fleet("fab-fleet-200")
    steps = sum(round((r.scenario.global_mission.nominal_ends[-1] - r.scenario.global_mission.start_time)
                      / fleet.sample_time) for r in fleet.robots)
    fp = plan_fleet(fleet)
    simulate_fleet(fleet, fplan=fp)  # compiled loops loaded
    if "simulate" in parts:
        simulation_table(fleet, fp, steps, rep)
    if "zones" in parts:
        zones_table(fleet)
    if "files" in parts:
        files_table()
    if "montecarlo" in parts and not args.skip_montecarlo:
        montecarlo_line(fleet, args.mc_runs)


def simulation_table(fleet: FleetScenario, fp, steps: int, rep: int) -> None:  # type: ignore[no-untyped-def]
    t_plan = median_time(lambda: plan_fleet(fleet), rep)
    t_sim1 = median_time(lambda: simulate_fleet(fleet, fplan=fp, workers=1), rep)
    t_sim2 = median_time(lambda: simulate_fleet(fleet, fplan=fp, workers=2), rep)
    t_decide = median_time(lambda: decide_fleet(fleet, fleet.seed, fleet.policy, fp), rep)
    alone = [r.scenario for r in fleet.robots]
    t_floor = median_time(lambda: [simulate_batch(sc, [sc.seed], workers=1) for sc in alone], rep)
    with tempfile.TemporaryDirectory() as tmp:
        wall, rss = peak_rss(["simulate", "fab-fleet-200", "--no-plots", "--out", str(Path(tmp) / "o")])
    print()
    print("| fab-fleet-200 (200 robots, ≈ 612 s, {:.1f} M robot-steps) | time (s) | note |".format(steps / 1e6))
    print("|---|---|---|")
    print(f"| plan_fleet (zones, graph) | {t_plan:.2f} | |")
    print(f"| simulate_fleet, 1 thread | {t_sim1:.2f} | plan + simulate {t_plan + t_sim1:.2f} s (target ≤ 3 s) |")
    print(f"| simulate_fleet, 2 threads | {t_sim2:.2f} | plan + simulate {t_plan + t_sim2:.2f} s |")
    print(f"| &nbsp; of which the deciding pass (coordinator) | {t_decide:.2f} | {t_decide / t_sim1:.0%} of 1 thread |")
    print(f"| floor: the 200 robots simulated alone, one after the other | {t_floor:.2f} | "
          f"fleet / floor {t_sim1 / t_floor:.2f}× |")
    print(f"| `mecanum simulate fab-fleet-200 --no-plots` (process) | {wall:.2f} | peak RSS {rss:,.0f} MiB |")



def zones_table(fleet: FleetScenario) -> None:
    print()
    print("| conflict_zones | robots | zones | time (ms) | growth |")
    print("|---|---|---|---|---|")
    t_fab, z_fab = zones_of(fleet)
    print(f"| fab-fleet-200 (20 bays) | 200 | {z_fab} | {t_fab * 1e3:.0f} | target ≤ 500 ms |")
    prev = None
    for n in (50, 100, 200):
        t, z = zones_of(crossing_hall(n, fleet))
        growth = "" if prev is None else f"×{t / prev[1]:.1f} for ×2 robots (exponent {math.log2(t / prev[1]):.2f})"
        print(f"| long legs crossing everywhere | {n} | {z} | {t * 1e3:.0f} | {growth} |")
        prev = (n, t)



def files_table() -> None:
    print()
    print("| trajectory file | rows | CSV MB | CSV write s | Parquet MB | Parquet write s | CSV / Parquet |")
    print("|---|---|---|---|---|---|---|")
    from mecanum.report.fleet.files import trajectory_rows, write_fleet_trajectory, write_fleet_trajectory_parquet

    for name in ("fleet-50", "fab-fleet-200"):
        f = load_fleet(name)
        res = simulate_fleet(f)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            c = write_fleet_trajectory(res, Path(tmp) / "t.csv")
            tc = time.perf_counter() - t0
            t0 = time.perf_counter()
            p = write_fleet_trajectory_parquet(res, Path(tmp) / "t.parquet")
            tp = time.perf_counter() - t0
            sc, sp = c.stat().st_size / 1e6, p.stat().st_size / 1e6
        print(f"| {name} | {trajectory_rows(res):,} | {sc:,.0f} | {tc:.1f} | {sp:,.0f} | {tp:.1f} | {sc / sp:.1f}× |")


def montecarlo_line(fleet: FleetScenario, runs: int) -> None:
    from distributed import Client, LocalCluster

    from mecanum import sweep as sw

    import dask

    point = sw.SweepPoint((0,), (fleet.policy,), fleet, runs, sw.point_digest(fleet, runs))
    with dask.config.set({"distributed.worker.profile.enabled": False}):  # as mecanum starts its workers
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                               silence_logs=logging.ERROR)
    with cluster, Client(cluster) as client:
        t0 = time.perf_counter()
        outcomes, kept = sw.run_sweep([point], client, block=5, keep=True)
        wall = time.perf_counter() - t0
    b = kept[0]
    print()
    print(f"Monte Carlo of fab-fleet-200, {runs} runs ({fleet.policy}), 2 local Dask workers, tasks of 5 "
          f"runs: {wall:.0f} s, the workers' warm-up included ({wall / runs:.2f} s per run; "
          f"{wall * 100 / runs:.0f} s for 100 runs at this rate, "
          f"target ≤ 300 s); on time {np.mean(b.on_time()):.2f}, collisions {int(b.collision.sum())}, "
          f"deadlocks {int(b.deadlock.sum())}")


if __name__ == "__main__":
    main()
