"""Benchmark of the public trapezoid-planner API against Ruckig's Python call, on the same problems.

Run from the repository root after ``pip install '.[test]'`` (Ruckig is the reference planner):

    python bench/planner.py              # 1,000 problems, 15 repetitions
    python bench/planner.py --repeats 5

The problems: 1,000 rest-to-rest moves with the paper's limits (a_max = d_max = 0.5 m/s²,
v_max = 1.8 m/s), distance D uniform in [1, 80] m and duration T uniform in [1, 2] × t_min(D) —
the same draws as the trapezoid row of ``bench/bench.py``.
Each repetition times one pass of every call over all 1,000 problems (the loop, the unpacking
of (D, T) and the call itself: the same overhead for every row), the rows taking turns; a figure is
the median over the repetitions of the mean time of one call, a ratio the median of the
per-repetition ratios to Ruckig's. Ruckig's call is timed the way a caller who reuses its
objects makes it: ``inp.target_position = [D]; inp.minimum_duration = T; otg.calculate(inp, traj)``
on one ``InputParameter(1)``, ``Ruckig(1)`` and ``Trajectory(1)``, with infinite jerk (a trapezoid).
"""

from __future__ import annotations

import argparse
import gc
import math
import statistics
import time
from collections.abc import Callable

import numpy as np

from mecanum.model.profiles import MotionLimits, PiecewiseProfile, TrapezoidPlanner, cruise_speed, rest_to_rest, t_min

__all__ = ["problems", "rows"]

LIMITS = MotionLimits(0.5, 0.5, 1.8)
HEAD = ("benchmark", "figure", "target", "comparison")


def problems(n: int = 1000, seed: int = 0) -> list[tuple[float, float]]:
    """``n`` random (D, T) pairs (m, s): D uniform in [1, 80], T uniform in [1, 2] × t_min(D)."""
    rng = np.random.default_rng(seed)
    D = rng.uniform(1.0, 80.0, n)
    stretch = rng.uniform(1.0, 2.0, n)
    return [(float(d), float(s) * t_min(float(d), LIMITS)) for d, s in zip(D, stretch)]


def _interleaved(passes: list[Callable[[], None]], calls: int, repeats: int) -> list[list[float]]:
    """Per pass, ``repeats`` mean times (s) of one call in a pass of ``calls`` calls.

    The passes take turns within each repetition, so that a change of the machine's load during the
    run weighs on every row alike and the per-repetition ratios stay meaningful."""
    for one_pass in passes:
        one_pass()  # warm up (caches, first allocations)
    times: list[list[float]] = [[] for _ in passes]
    enabled = gc.isenabled()
    gc.disable()  # as timeit does: collections would land on whichever row happens to run then
    try:
        for _ in range(repeats):
            for i, one_pass in enumerate(passes):
                t = time.perf_counter_ns()
                one_pass()
                times[i].append((time.perf_counter_ns() - t) * 1e-9 / calls)
    finally:
        if enabled:
            gc.enable()
    return times


def _ruckig_pass(probs: list[tuple[float, float]]) -> Callable[[], None] | None:
    try:
        from ruckig import InputParameter, Result, Ruckig, Trajectory
    except ImportError:
        return None
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
    inp.max_velocity = [LIMITS.v_max]
    inp.max_acceleration, inp.min_acceleration = [LIMITS.a_max], [-LIMITS.d_max]
    inp.max_jerk = [math.inf]
    otg, traj = Ruckig(1), Trajectory(1)
    # the same problems are solved (and solvable): check once, outside the timing
    for D, T in probs[:50]:
        inp.target_position, inp.minimum_duration = [D], T
        if otg.calculate(inp, traj) != Result.Working or abs(traj.duration - T) > 1e-9 * T:
            raise RuntimeError(f"Ruckig disagrees on D={D}, T={T}: {traj.duration}")
    calc = otg.calculate

    def run() -> None:
        for D, T in probs:
            inp.target_position = [D]
            inp.minimum_duration = T
            calc(inp, traj)

    return run


def rows(repeats: int = 15) -> list[tuple[str, str, str, str]]:
    """The table: one row per call, (benchmark, figure, target, comparison)."""
    probs = problems()
    n = len(probs)
    lim = LIMITS
    plan = TrapezoidPlanner(lim).plan

    def run_plan() -> None:
        for D, T in probs:
            plan(D, T)

    def run_t_min() -> None:
        for D, _ in probs:
            t_min(D, lim)

    def run_cruise() -> None:
        for D, T in probs:
            cruise_speed(D, T, lim)

    def run_r2r() -> None:
        for D, T in probs:
            rest_to_rest(D, lim, T)

    knots = PiecewiseProfile._from_knots

    def run_object() -> None:  # the floor of rest_to_rest: allocating a 3-phase profile and its knots
        for D, T in probs:
            knots((D, T, D), (0.5, 0.0, -0.5), [0.0, D, T, T], [0.0, D, T, D], [0.0, T, T, 0.0])

    ours = [
        ("TrapezoidPlanner.plan(D, T) (t_min + fit, no validation of limits)", run_plan),
        ("t_min(D, limits)", run_t_min),
        ("cruise_speed(D, T, limits)", run_cruise),
        ("rest_to_rest(D, limits, T) (builds the PiecewiseProfile)", run_r2r),
        ("  of which: allocating the PiecewiseProfile (PiecewiseProfile._from_knots)", run_object),
    ]
    ruckig = _ruckig_pass(probs)
    passes = [run for _, run in ours] + ([ruckig] if ruckig is not None else [])
    times = _interleaved(passes, n, repeats)
    ref = times[-1] if ruckig is not None else None
    out = []
    for (name, _), ts in zip(ours, times):
        if ref is None:
            cmp = "Ruckig not installed"
        else:  # the median of the per-repetition ratios: robust to the load drifting during the run
            cmp = f"{statistics.median(t / r for t, r in zip(ts, ref)):.2f}× Ruckig's time"
        target = "" if name.startswith(" ") else "≤ 1× Ruckig's Python call"
        out.append((name, f"{statistics.median(ts) * 1e6:.3f} µs", target, cmp))
    if ref is not None:
        out.append(("Ruckig(1).calculate(inp, traj), reused objects (reference)", f"{statistics.median(ref) * 1e6:.3f} µs", "", "1.00×"))
    return out


def _print_table(table: list[tuple[str, str, str, str]]) -> None:
    widths = [max(len(r[i]) for r in table + [HEAD]) for i in range(4)]
    print("  ".join(h.ljust(w) for h, w in zip(HEAD, widths)))
    print("  ".join("-" * w for w in widths))
    for r in table:
        print("  ".join([r[0].ljust(widths[0]), r[1].rjust(widths[1]), r[2].ljust(widths[2]), r[3]]))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed passes over the 1,000 problems per row")
    args = parser.parse_args()
    _print_table(rows(args.repeats))
