"""Benchmarks of mecanum: one table of figures, targets and ratios, measured side by side in one run.

Run from the repository root after ``pip install '.[test]'`` (Ruckig is the planner's peer):

    python bench/bench.py            # the full table (a few minutes)
    python bench/bench.py --quick    # fewer repetitions and runs

Every figure is the median of several repetitions (the machine is shared and noisy: ratios between
figures measured in the same run are the numbers to read). The peers and floors: Ruckig's Python
call for the planner, the simulator's own compiled loop for ``simulate``, a batch run for a single
run, a minimal kernel doing the same per-step arithmetic (``bench/floor.py``) for the batch.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import floor  # noqa: E402
import planner  # noqa: E402
from floor import median_time  # noqa: E402

import mecanum.sim.lanes as lanes  # noqa: E402
import mecanum.sim.simulate as simulation  # noqa: E402
from mecanum.model.control import FeedbackLinearizingController  # noqa: E402
from mecanum.model.missions import plan  # noqa: E402
from mecanum.reconfig.policies import replan, stop  # noqa: E402
from mecanum.scenario.files import load_scenario  # noqa: E402

Row = tuple[str, str, str, str]


def median_per_call(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean time of one call (s) over ``calls`` calls."""
    def many() -> None:
        for _ in range(calls):
            fn()

    return median_time(many, repeats) / calls


def interleaved(fns: list[Callable[[], object]], repeats: int) -> list[float]:
    """Median wall time (s) of each of ``fns``, called in turn ``repeats`` times: the ratios of
    figures measured side by side, on a machine whose load moves during the run."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(max(repeats, 1)):
        for fn, out in zip(fns, times):
            t = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t)
    return [statistics.median(t) for t in times]


def kernel_share(sc, repeats: int) -> tuple[float, float]:
    """(whole ``simulate`` time, time inside the compiled loop) of one run, medians (s)."""
    inner = lanes.advance
    spent = [0.0]

    def timed(*args):
        t = time.perf_counter()
        inner(*args)
        spent[0] += time.perf_counter() - t

    lanes.advance = timed
    try:
        totals, kernels = [], []
        for _ in range(repeats):
            spent[0] = 0.0
            t = time.perf_counter()
            simulation.simulate(sc)
            totals.append(time.perf_counter() - t)
            kernels.append(spent[0])
    finally:
        lanes.advance = inner
    return statistics.median(totals), statistics.median(kernels)


def peak_memory(runs: int, block: int) -> float:
    """Peak resident memory (MiB) of a process running ``montecarlo paper-random`` (one worker)."""
    code = (
        "import resource, sys\n"
        "from mecanum.scenario.files import load_scenario\n"
        "from mecanum.sim.simulate import simulate_batch\n"
        f"simulate_batch(load_scenario('paper-random'), range({runs}), block={block})\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions and runs")
    args = parser.parse_args()
    reps = 3 if args.quick else 7
    runs = 300 if args.quick else 1000
    rows: list[Row] = []

    paper, rand = load_scenario("paper"), load_scenario("paper-random")
    simulation.simulate(paper)
    simulation.simulate_batch(rand, range(8), workers=2)
    simulation.simulate_batch(rand, range(8), workers=1)

    # 1. a single run against its own compiled loop, and against a run of a batch
    total, inside = kernel_share(paper, 3 * reps)
    rows.append(("simulate(paper), Ts = 0.01 s, 12,401 samples", f"{total * 1e3:.2f} ms", "≤ 2x its own kernel",
                 f"kernel {inside * 1e3:.2f} ms → {total / inside:.2f}x; {124.0 / total:,.0f}x real time"))
    # 2. random obstacles: every run its own reference and events (the two batches interleaved, so
    #    that the machine's load moves both alike)
    singles = 50 if not args.quick else 20

    def single_runs() -> None:  # one result alive at a time, as a caller of simulate() would hold
        for _ in range(singles):
            simulation.simulate(paper)

    t_single, t_paper, t_rand = interleaved(
        [single_runs,
         lambda: simulation.simulate_batch(paper, range(runs), workers=1),
         lambda: simulation.simulate_batch(rand, range(runs), workers=1)], reps)
    t_single, t_paper, t_rand = t_single / singles, t_paper / runs, t_rand / runs
    rows.append(("  a batch run of the same (1 worker, per run)", f"{t_paper * 1e3:.2f} ms", "single ≤ 3x a batch run",
                 f"single run ({t_single * 1e3:.2f} ms alongside) {t_single / t_paper:.2f}x a batch run"))
    rows.append(("paper-random batch run (1 worker, per run)", f"{t_rand * 1e3:.2f} ms", "≤ 1.3x paper's",
                 f"{t_rand / t_paper:.2f}x a paper batch run"))
    t1000 = t_rand * 1000
    rows.append(("1,000 paper-random runs, 1 worker", f"{t1000:.2f} s", "≤ 2 s", ""))

    # 3. against the compute floor (same runs x steps, one thread)
    seeds = floor.run_seeds(runs)
    floor.floor_kernel_serial(2, 10, seeds[:2], 0.0, 0.0)
    clear = paper.with_changes(obstacles=())
    t_floor, t_clear = (t / runs for t in interleaved(
        [lambda: floor.floor_kernel_serial(runs, 12401, seeds, 0.0, 0.0),
         lambda: simulation.simulate_batch(clear, range(runs), workers=1)], reps))
    rows.append(("paper-clear batch run vs the compute floor (1 thread)", f"{t_clear * 1e3:.2f} ms",
                 "≤ 1.5x the floor", f"floor {t_floor * 1e3:.2f} ms → {t_clear / t_floor:.2f}x "
                 f"({t_clear / 12401 * 1e9:.0f} vs {t_floor / 12401 * 1e9:.0f} ns per robot-step)"))

    # 4. threads: 2 workers against 1, on the same batch
    for name, sc in (("paper", paper), ("paper-random", rand)):
        one, two = interleaved([lambda: simulation.simulate_batch(sc, range(runs), workers=1),
                                lambda: simulation.simulate_batch(sc, range(runs), workers=2)], reps)
        rows.append((f"{runs:,} {name} runs, 2 workers", f"{two:.2f} s", "≥ 1.0x (≥ 1.6x idle)",
                     f"1 worker {one:.2f} s → {one / two:.2f}x"))

    # 5. memory: a long Monte Carlo holds one block at a time
    small = peak_memory(1000 if not args.quick else 300, 256)
    big = peak_memory(10000 if not args.quick else 3000, 256)
    rows.append((f"peak memory, montecarlo paper-random ({'10,000' if not args.quick else '3,000'} runs, block 256)",
                 f"{big:.0f} MiB", "bounded by the block", f"{small:.0f} MiB for a tenth of the runs"))

    # 6. δ of a reference against the nominal, per sample (the lane and trace passes' inner loop),
    #    and the lane pass of paper-random from a few samples per piece against every sample
    import mecanum.kernel.loop as kernel

    nom_paper = plan(paper.global_mission, paper.limits, paper.geometry)
    tt = np.arange(12401) * paper.controller.sample_time
    ss = np.empty_like(tt)
    kernel.sample_profile(nom_paper.progress.knots, tt, ss, np.empty_like(tt), np.empty_like(tt))
    lag, out = np.maximum(ss - 3.0, 0.0), np.empty_like(tt)
    per = median_per_call(lambda: kernel.delays(nom_paper.progress.knots, True, tt, lag, out), 50, reps) / tt.size
    rows.append(("δ(t) per sample (kernel.delays, 12,401 samples)", f"{per * 1e9:.1f} ns", "",
                 f"{per * 12401 * 1e3:.3f} ms a paper run"))

    # 7. re-planning and one controller step through the public API
    nominal = plan(paper.global_mission, paper.limits)
    stopped = stop(nominal.progress, 28.0, paper.limits)
    rows.append(("catch-up re-plan (paper obstacle 1, at rest)",
                 f"{median_per_call(lambda: replan('catch-up', stopped, 33.0, nominal), 500, reps) * 1e6:.1f} µs", "≤ 50 µs", ""))
    ctrl = FeedbackLinearizingController(paper.geometry, paper.controller)
    y, r0, r1 = np.array([1.0, 0.1, 0.01]), np.array([1.02, 0.1, 0.0]), np.array([1.03, 0.1, 0.0])
    ctrl.command(y, r0, r1)
    rows.append(("controller step, one pose (FeedbackLinearizingController.command)",
                 f"{median_per_call(lambda: ctrl.command(y, r0, r1), 5000, reps) * 1e6:.2f} µs", "≤ 20 µs", ""))

    # 8. the planner against Ruckig, and whole-process start-up
    rows.extend(planner.rows(reps))
    try:
        import startup

        rows.extend(startup.rows(reps))
    except ImportError:  # pragma: no cover - bench/startup.py is optional
        pass

    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores; "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    head = ("benchmark", "figure", "target", "comparison")
    widths = [max(len(r[i]) for r in rows + [head]) for i in range(4)]
    print("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join([r[0].ljust(widths[0]), r[1].rjust(widths[1]), r[2].ljust(widths[2]), r[3]]))


if __name__ == "__main__":
    main()
