"""Benchmarks of mecanum: prints one table of figures, targets and ratios.

Run from the repository root after ``pip install '.[test]'`` (Ruckig is the reference planner):

    python bench/bench.py            # the full table (about a minute)
    python bench/bench.py --quick    # fewer repetitions, 200 instead of 1,000 single runs

Times are the best of several repetitions (the machine's other load only ever slows a run down).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from collections.abc import Callable

import numba
import numpy as np

from mecanum.control import FeedbackLinearizingController
from mecanum.missions import plan
from mecanum.profiles import MotionLimits, TrapezoidPlanner
from mecanum.reconfig import replan, stop
from mecanum.scenario import load_scenario
from mecanum.simulation import simulate, simulate_batch


def best_per_call(fn: Callable[[], object], calls: int, repeats: int = 5) -> float:
    """Best over ``repeats`` of the mean time of one call (s) over ``calls`` calls."""
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t) / calls)
    return best


def best_once(fn: Callable[[], object], repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions and single runs")
    args = parser.parse_args()
    reps = 3 if args.quick else 5
    rows: list[tuple[str, str, str, str]] = []
    rng = np.random.default_rng(0)

    # 1. trapezoid planning (t_min + fit to a duration) against Ruckig on the same problems
    problems = [(float(D), float(T)) for D, T in zip(rng.uniform(1, 80, 1000), rng.uniform(1.0, 2.0, 1000))]
    planner = TrapezoidPlanner(MotionLimits(0.5, 0.5, 1.8))
    problems = [(D, T * planner.plan(D)[0]) for D, T in problems]
    it = iter(problems * 1000)
    plan_one = planner.plan

    def ours() -> None:
        D, T = next(it)
        plan_one(D, T)

    t_ours = best_per_call(ours, 20_000, reps)
    try:
        from ruckig import InputParameter, Ruckig, Trajectory

        inp = InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
        inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
        inp.max_velocity, inp.max_acceleration, inp.min_acceleration = [1.8], [0.5], [-0.5]
        inp.max_jerk = [math.inf]
        otg, traj = Ruckig(1), Trajectory(1)
        it2 = iter(problems * 1000)

        def theirs() -> None:
            D, T = next(it2)
            inp.target_position = [D]
            inp.minimum_duration = T
            otg.calculate(inp, traj)

        t_ruckig = best_per_call(theirs, 20_000, reps)
        rows.append(("trapezoid plan: t_min + fit (TrapezoidPlanner.plan)", f"{t_ours * 1e6:.3f} µs",
                     "≤ Ruckig's Python call", f"Ruckig {t_ruckig * 1e6:.3f} µs → ours {t_ruckig / t_ours:.2f}x as fast"))
    except ImportError:
        rows.append(("trapezoid plan: t_min + fit (TrapezoidPlanner.plan)", f"{t_ours * 1e6:.3f} µs", "≤ Ruckig", "Ruckig not installed"))

    # 2. one catch-up re-plan after the paper's obstacle 1 (from rest, no rendezvous in mission 1)
    sc = load_scenario("paper")
    nominal = plan(sc.global_mission, sc.limits)
    stopped = stop(nominal.progress, 28.0, sc.limits)
    t_replan = best_per_call(lambda: replan("catch-up", stopped, 33.0, nominal), 2000, reps)
    braking = stop(nominal.progress, 40.0, sc.limits)
    t_replan2 = best_per_call(lambda: replan("catch-up", braking, 41.0, nominal), 2000, reps)
    rows.append(("catch-up re-plan (paper obstacle 1, at rest)", f"{t_replan * 1e6:.1f} µs", "≤ 50 µs", ""))
    rows.append(("catch-up re-plan (while braking, mission 2)", f"{t_replan2 * 1e6:.1f} µs", "≤ 50 µs", ""))

    # 3. one controller step through the public API
    ctrl = FeedbackLinearizingController(sc.geometry, sc.controller)
    y, r0, r1 = np.array([1.0, 0.1, 0.01]), np.array([1.02, 0.1, 0.0]), np.array([1.03, 0.1, 0.0])
    ctrl.command(y, r0, r1)
    t_step = best_per_call(lambda: ctrl.command(y, r0, r1), 20_000, reps)
    yb, r0b = np.tile(y, (1000, 1)), np.tile(r0, (1000, 1))
    t_vec = best_per_call(lambda: ctrl.command(yb, r0b, r1), 200, reps)
    rows.append(("controller step, one pose (FeedbackLinearizingController.command)", f"{t_step * 1e6:.2f} µs", "≤ 20 µs", ""))
    rows.append(("controller step, 1,000 poses at once (numpy)", f"{t_vec * 1e6 / 1000:.3f} µs/pose", "", ""))

    # 4. one paper-scenario run at Ts = 0.01 s (with its two obstacles)
    simulate(sc)  # compile / load the kernel
    t_run = best_once(lambda: simulate(sc), reps * 2)
    span = 124.0
    steps = int(round(span / sc.controller.sample_time)) + 1
    rows.append(("paper run, Ts = 0.01 s, 12,401 samples (simulate)", f"{t_run * 1e3:.1f} ms",
                 "≥ 2,000x real time", f"{span / t_run:,.0f}x real time"))

    # 5. 1,000 runs of the paper scenario
    cores = numba.config.NUMBA_NUM_THREADS
    simulate_batch(sc, range(8), workers=cores)
    t_batch = best_once(lambda: simulate_batch(sc, range(1000), workers=cores), reps)
    t_batch1 = best_once(lambda: simulate_batch(sc, range(1000), workers=1), max(reps - 2, 1))
    singles = 200 if args.quick else 1000
    t0 = time.perf_counter()
    for s in range(singles):
        simulate(sc, seed=s)
    t_singles = (time.perf_counter() - t0) * 1000 / singles
    rows.append((f"1,000 runs, batch ({cores} threads)", f"{t_batch:.2f} s", "≤ 1.5 s on 2 cores",
                 f"{1000 * steps / t_batch / 1e6:.1f} M robot-steps/s"))
    rows.append(("1,000 runs, batch (1 thread)", f"{t_batch1:.2f} s", "", f"{1000 * steps / t_batch1 / 1e6:.1f} M robot-steps/s"))
    rows.append((f"1,000 single runs (simulate in a loop{', 200 measured' if args.quick else ''})", f"{t_singles:.2f} s",
                 "batch ≥ 50x faster", f"batch {t_singles / t_batch:.1f}x faster"))

    # 6. where the batch time goes: the noise draws alone
    def noise_only() -> None:
        for s in range(1000):
            np.random.default_rng(s).standard_normal((steps, 3))

    t_noise = best_once(noise_only, reps)
    rows.append(("  of which: drawing the 1,000 runs' noise (numpy, serial)", f"{t_noise:.2f} s", "", f"{100 * t_noise / t_batch:.0f} % of the batch"))

    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores; "
          f"Python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}")
    widths = [max(len(r[i]) for r in rows + [("benchmark", "figure", "target", "comparison")]) for i in range(4)]
    head = ("benchmark", "figure", "target", "comparison")
    print("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join([r[0].ljust(widths[0]), r[1].rjust(widths[1]), r[2].ljust(widths[2]), r[3]]))


if __name__ == "__main__":
    main()
