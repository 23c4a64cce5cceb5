"""Benchmarks of mecanum: prints one table of figures and ratios.

Run from the repository root after ``pip install '.[test]'`` (Ruckig is the reference):

    python bench/bench.py
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Callable

import numpy as np

from mecanum.control import FeedbackLinearizingController
from mecanum.profiles import MotionLimits, rest_to_rest, t_min
from mecanum.scenario import load_scenario
from mecanum.simulation import simulate


def per_call(fn: Callable[[], object], min_time: float = 0.5) -> float:
    """Best-of-5 mean time of one call (s)."""
    n = 1
    while True:
        t = time.perf_counter()
        for _ in range(n):
            fn()
        if time.perf_counter() - t > min_time / 5:
            break
        n *= 2
    best = math.inf
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t) / n)
    return best


def main() -> None:
    rows: list[tuple[str, str, str]] = []
    lim = MotionLimits(0.5, 0.5, 1.8)

    def ours() -> None:
        tm = t_min(40.0, lim)
        rest_to_rest(40.0, lim, max(35.0, tm))

    t_ours = per_call(ours)
    try:
        from ruckig import InputParameter, Ruckig, Trajectory

        inp = InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
        inp.target_position, inp.target_velocity, inp.target_acceleration = [40.0], [0.0], [0.0]
        inp.max_velocity, inp.max_acceleration, inp.min_acceleration = [1.8], [0.5], [-0.5]
        inp.max_jerk = [math.inf]
        inp.minimum_duration = 35.0
        otg, traj = Ruckig(1), Trajectory(1)
        t_ruckig = per_call(lambda: otg.calculate(inp, traj))
        rows.append(("trapezoid plan (t_min + fit to 35 s)", f"{t_ours * 1e6:.2f} µs", f"Ruckig {t_ruckig * 1e6:.2f} µs, ratio {t_ruckig / t_ours:.2f}x"))
    except ImportError:
        rows.append(("trapezoid plan (t_min + fit to 35 s)", f"{t_ours * 1e6:.2f} µs", "Ruckig not installed"))

    sc = load_scenario("paper").with_changes(obstacles=())
    ctrl = FeedbackLinearizingController(sc.geometry, sc.controller)
    y, r0, r1 = np.array([1.0, 0.1, 0.01]), np.array([1.02, 0.1, 0.0]), np.array([1.03, 0.1, 0.0])
    t_step = per_call(lambda: ctrl.command(y, r0, r1))
    rows.append(("controller step (public API)", f"{t_step * 1e6:.2f} µs", "target ≤ 20 µs"))

    t = time.perf_counter()
    res = simulate(sc)
    wall = time.perf_counter() - t
    span = res.time[-1] - res.time[0]
    rows.append(("paper run, Ts = 0.01 s (12,401 steps)", f"{wall * 1e3:.0f} ms", f"{span / wall:.0f}x real time"))

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}")
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(f"{'benchmark':<{w0}}  {'figure':>{w1}}  comparison")
    for name, fig, cmp in rows:
        print(f"{name:<{w0}}  {fig:>{w1}}  {cmp}")


if __name__ == "__main__":
    main()
