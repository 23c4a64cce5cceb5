"""Start-up benchmark of the command line: whole-process times, and the CSV writer.

Run from the repository root after ``pip install -e '.[test]'``:

    python bench/startup.py              # medians of 7 runs
    python bench/startup.py --repeats 3  # quicker
    python bench/startup.py --cold 3     # and the cold start: 3 first runs, each with an empty numba cache

Each command runs once untimed first (numba's cache and Python's bytecode warm), then ``repeats``
times as a fresh process; the figure is the median wall time, with the median CPU time (user + system)
of the process beside it — steadier than wall time on a busy machine. When PYTHONDONTWRITEBYTECODE is
set (some sandboxes and CI images), Python compiles the package's sources again in every process:
that cost (tens of ms) is part of the figures.
"""

from __future__ import annotations

import argparse
import io
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence

import numpy as np

#: Whole-process target of ``mecanum simulate --no-plots`` (s), from the issue.
SIMULATE_TARGET = 0.5
#: Cold-start targets (issue 25): the first ``simulate`` with an empty numba cache (s), and the
#: time to the line on stderr saying it compiles (s).
COLD_TARGET, NOTICE_TARGET = 15.0, 1.0
#: Shape of the CSV benchmark: a trajectory's samples (124 s at Ts = 0.01 s) × 20 columns.
CSV_SHAPE = (12_401, 20)


def _mecanum() -> list[str]:
    """How to start the command line: the ``mecanum`` script beside this interpreter, else ``python -c``."""
    script = shutil.which("mecanum", path=os.path.dirname(sys.executable)) or shutil.which("mecanum")
    return [script] if script else [sys.executable, "-c", "from mecanum.cli.app import main; main()"]


def _run(argv: Sequence[str]) -> tuple[float, float]:
    """Wall and CPU time (s) of one process running ``argv`` (its output discarded; it must succeed)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(list(argv), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} exited {proc.returncode}:\n{proc.stderr.decode(errors='replace')}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def process_time(make_argv: Callable[[], Sequence[str]], repeats: int) -> tuple[float, float]:
    """Median wall and CPU time (s) over ``repeats`` fresh processes, after one untimed warm-up."""
    _run(make_argv())
    runs = [_run(make_argv()) for _ in range(repeats)]
    return statistics.median(w for w, _ in runs), statistics.median(c for _, c in runs)


def imports_numba(code: str) -> bool:
    """Whether running ``code`` in a fresh interpreter imports numba."""
    probe = f"import sys\n{code}\nprint('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    return out.stdout.strip().splitlines()[-1:] == ["True"]


def _cli_code(*args: str) -> str:
    return (
        f"import sys\nsys.argv = ['mecanum', *{list(args)!r}]\nfrom mecanum.cli.app import main\n"
        "try:\n    main()\nexcept SystemExit:\n    pass"
    )


def csv_times(repeats: int, shape: tuple[int, int] = CSV_SHAPE) -> tuple[float, float]:
    """Median time (s) to make the CSV text of a ``shape`` float array: mecanum's writer, np.savetxt
    (``%.17g``). Checks that the writer's numbers parse back to the very same floats."""
    from mecanum.report.csvtext import csv_text

    rng = np.random.default_rng(0)
    data = rng.standard_normal(shape) * np.logspace(-3, 2, shape[1])  # m, rad, rad/s, s: mixed scales
    header = [f"c{j}" for j in range(shape[1])]
    columns = list(data.T)
    text = csv_text(header, columns)  # also loads the compiled formatter from numba's cache
    back = np.array([line.split(",") for line in text.splitlines()[1:]], dtype=float)
    if not np.array_equal(back.view(np.uint64), data.view(np.uint64)):
        raise AssertionError("the CSV writer does not round-trip")

    def savetxt() -> None:
        np.savetxt(io.StringIO(), data, fmt="%.17g", delimiter=",", header=",".join(header), comments="")

    def ours() -> None:
        csv_text(header, columns)

    def median(fn: Callable[[], None]) -> float:
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return statistics.median(times)

    return median(ours), median(savetxt)


def rows(repeats: int) -> list[tuple[str, str, str, str]]:
    """(benchmark, figure, target, comparison) rows; process figures are medians over ``repeats``."""
    cli = _mecanum()
    out: list[tuple[str, str, str, str]] = []
    scratch = tempfile.mkdtemp(prefix="mecanum-startup-")
    try:
        counter = iter(range(10**9))

        def simulate_argv() -> list[str]:
            return [*cli, "simulate", "--no-plots", "--out", os.path.join(scratch, str(next(counter)))]

        sim_wall, sim_cpu = process_time(simulate_argv, repeats)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    out.append(
        (
            "mecanum simulate --no-plots --out DIR",
            f"{sim_wall:.3f} s (CPU {sim_cpu:.3f} s)",
            f"≤ {SIMULATE_TARGET:g} s",
            f"{sim_wall / SIMULATE_TARGET:.2f}× the target",
        )
    )
    others = [
        ("mecanum --help", [*cli, "--help"], _cli_code("--help")),
        ("mecanum validate paper", [*cli, "validate", "paper"], _cli_code("validate", "paper")),
        ("python -c 'import mecanum'", [sys.executable, "-c", "import mecanum"], "import mecanum"),
    ]
    for label, argv, code in others:
        wall, cpu = process_time(lambda argv=argv: argv, repeats)
        numba = "imports numba" if imports_numba(code) else "no numba"
        out.append(
            (label, f"{wall:.3f} s (CPU {cpu:.3f} s)", "no numba import", f"{numba}; {wall / sim_wall:.2f}× simulate")
        )
    label = f"CSV text of a {CSV_SHAPE[0]:,} × {CSV_SHAPE[1]} float array"
    try:
        ours, savetxt = csv_times(repeats)
    except ImportError:  # a mecanum without mecanum.report.csvtext
        out.append((label, "n/a", "faster than np.savetxt, exact round trip", "no mecanum.report.csvtext"))
    else:
        out.append(
            (
                label,
                f"{1e3 * ours:.1f} ms",
                "faster than np.savetxt, exact round trip",
                f"{savetxt / ours:.1f}× faster than np.savetxt ({1e3 * savetxt:.1f} ms)",
            )
        )
    return out


def cold_start(repeats: int) -> list[tuple[str, str, str, str]]:
    """``mecanum simulate --no-plots`` with an empty numba cache (``NUMBA_CACHE_DIR`` a new folder),
    ``repeats`` times: median wall and CPU time, the time to its first stderr line (the compiling
    notice), peak memory (RSS, MiB); beside the warm run of the same command."""
    cli = _mecanum()
    walls, cpus, firsts = [], [], []
    scratch = tempfile.mkdtemp(prefix="mecanum-cold-")
    try:
        for i in range(repeats):
            cache = os.path.join(scratch, f"cache{i}")
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            proc = subprocess.Popen([*cli, "simulate", "--no-plots", "--out", os.path.join(scratch, f"o{i}")],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
            first = None
            for _line in proc.stderr:
                first = time.perf_counter() - t if first is None else first
            proc.wait()
            walls.append(time.perf_counter() - t)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
            firsts.append(first if first is not None else float("nan"))
            if proc.returncode != 0:
                raise RuntimeError(f"cold simulate exited {proc.returncode}")
        warm, _ = process_time(lambda: [*cli, "simulate", "--no-plots", "--out", os.path.join(scratch, "w")], 3)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    wall, cpu, first = statistics.median(walls), statistics.median(cpus), statistics.median(firsts)
    return [
        ("simulate --no-plots, empty numba cache", f"{wall:.1f} s (CPU {cpu:.1f} s; peak {peak:.0f} MiB)",
         f"≤ {COLD_TARGET:g} s", f"{wall / COLD_TARGET:.2f}× the target; {wall / warm:.0f}× the warm run ({warm:.2f} s)"),
        ("  its first line on stderr (the compiling notice)", f"{first:.2f} s", f"≤ {NOTICE_TARGET:g} s",
         f"{first / NOTICE_TARGET:.2f}× the target"),
    ]


def format_table(table: Sequence[tuple[str, str, str, str]]) -> str:
    head = ("benchmark", "figure", "target", "comparison")
    widths = [max(len(r[i]) for r in [head, *table]) for i in range(4)]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return "\n".join([line(head), line(tuple("-" * w for w in widths)), *map(line, table)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed runs per benchmark (median)")
    parser.add_argument("--cold", type=int, default=0, help="cold starts to time (each ≈ 20 s; 0: none)")
    args = parser.parse_args()
    table = rows(args.repeats)
    if args.cold > 0:
        table += cold_start(args.cold)
    print(format_table(table))
    if os.environ.get("PYTHONDONTWRITEBYTECODE"):
        print("\nnote: PYTHONDONTWRITEBYTECODE is set: every process compiles the package's sources again.")


if __name__ == "__main__":
    main()
