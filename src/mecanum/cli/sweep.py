"""``mecanum sweep``: a grid of Monte Carlo studies on Dask (registered on :data:`mecanum.cli.app.app`).

Only the standard library and typer are imported here; Dask, xarray, rich, numpy and the package's
own modules are imported when the command runs (see :mod:`mecanum.sweep` for the library side).
Exit codes: 0 when at least one grid point succeeded, 2 for bad input (scenario, grid, options,
unreachable scheduler, missing extra) or when every grid point failed.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

from mecanum.cli.common import RUNS_MAX, WORKERS_MAX, out_path

if TYPE_CHECKING:
    from mecanum.scenario.spec import Scenario

__all__ = ["sweep_cmd"]

#: Shown as the default of ``--block``; equal to ``mecanum.sweep.DEFAULT_BLOCK`` (a test holds it).
BLOCK_DEFAULT = 250
#: The files ``mecanum sweep`` writes into ``--out`` (with ``sweep.manifest.json``).
OUTPUTS = ("sweep.nc", "sweep.csv", "sweep.png")


def _warm(scenarios: Sequence[Scenario]) -> int:
    """Run on each Dask worker once: numba's registries, then the compiled loop from its cache."""
    from mecanum.cli.common import lean_cache_loads
    from mecanum.sweep import warm_worker

    lean_cache_loads(announce=False)
    return warm_worker(scenarios)


def sweep_cmd(
    scenario: Annotated[str, typer.Argument(help="Scenario file (TOML) or built-in name.")] = "paper",
    grid: Annotated[
        Optional[list[str]],
        typer.Option(
            "--grid",
            help="KEY=V1,V2,... : a scenario field path (as validate names it: policy, robot.v_max, "
            "random_obstacles.rate, controller.poles, estimator, ...) and its values as TOML "
            "(1.5, catch-up or \"catch-up\", [-2,-2,-20]); repeat for more axes.",
        ),
    ] = None,
    runs: Annotated[int, typer.Option("--runs", help=f"Runs per grid point (seeds seed … seed+runs−1), 1 … {RUNS_MAX:,}.",
                                      min=1, max=RUNS_MAX)] = 100,
    workers: Annotated[
        int, typer.Option("--workers", help=f"Worker processes of the local Dask cluster (0: every core; at most "
                                            f"{WORKERS_MAX}).", min=0, max=WORKERS_MAX)
    ] = 0,
    scheduler: Annotated[
        Optional[str], typer.Option("--scheduler", help="Use this running Dask scheduler (tcp://host:port) instead.")
    ] = None,
    seed: Annotated[Optional[int], typer.Option("--seed", help="First seed (default: the scenario's).", min=0)] = None,
    policy: Annotated[
        Optional[str], typer.Option("--policy", help="Base policy (a 'policy' grid axis overrides it).")
    ] = None,
    tolerance: Annotated[
        Optional[float], typer.Option("--tolerance", help="On time means at most this late (s).", show_default="0.1")
    ] = None,
    block: Annotated[int, typer.Option("--block", help="Runs per Dask task.", min=1)] = BLOCK_DEFAULT,
    out: Annotated[Path, typer.Option("--out", help="Output folder.", parser=out_path)] = Path("mecanum-out"),
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Do not write sweep.png.")] = False,
) -> None:
    """A grid of Monte Carlo studies on Dask: write sweep.nc (xarray Dataset), sweep.csv, sweep.png.

    Every grid point is validated before anything runs; a point that fails is reported and the sweep
    goes on; rerunning the same command resumes (finished points are kept in DIR/sweep-points/).
    """
    from mecanum.cli.common import (
        TOLERANCE_MAX,
        check_finite,
        check_seed,
        fail,
        header,
        load_checked,
        make_console,
        output_folder,
        plain,
        wrote,
    )

    console, err = make_console(), make_console(stderr=True)
    check_seed(err, seed, runs)
    if scheduler is not None and not re.fullmatch(r"(tcp://[^\s/]+:\d{1,5}|inproc://\S+)", scheduler):
        fail(err, f"--scheduler: must be a Dask scheduler address tcp://HOST:PORT (or inproc://…), got {scheduler!r}")
    check_finite(err, "--tolerance", tolerance, 0.0, TOLERANCE_MAX, " s")
    sc = load_checked(err, scenario, seed, policy, False, command="mecanum sweep")
    if not grid:
        fail(err, "--grid: give at least one KEY=V1,V2,... (e.g. --grid robot.v_max=1.2,1.8)")
    _need_the_sweep_extra(err)
    from mecanum.sweep import CACHE_FOLDER, pending, run_sweep, sweep_dataset

    axes, points = _grid_points(err, sc, grid, runs)
    if tolerance is None:
        from mecanum.model.metrics import ON_TIME_TOLERANCE

        tolerance = ON_TIME_TOLERANCE
    n_workers = workers or (os.cpu_count() or 1)

    with output_folder(err, out, "sweep", OUTPUTS) as o:
        stage = o.stage
        from distributed import Client, LocalCluster
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from mecanum.report.sweep import write_sweep

        # Dask's own INFO lines (scheduler, nanny) only with ``mecanum -v``; errors always.
        verbose = logging.getLogger().getEffectiveLevel() <= logging.INFO
        logging.getLogger("distributed").setLevel(logging.INFO if verbose else logging.ERROR)
        cluster = client = None
        if not pending(points, out / CACHE_FOLDER):
            pass  # every point is in its file: no cluster needed
        elif scheduler is not None:
            try:
                client = Client(scheduler, timeout="15s")
            except (OSError, TimeoutError, ValueError) as exc:
                fail(err, f"--scheduler: cannot connect to {scheduler!r}: {exc}")
        else:
            cluster = LocalCluster(
                n_workers=n_workers, threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address="127.0.0.1:0",
                silence_logs=logging.INFO if verbose else logging.ERROR,
            )
            client = Client(cluster)

        def report(outcome) -> None:
            label = points[outcome.point].label(axes)
            if not outcome.ok:
                plain(err, f"grid point {label} failed: {outcome.reason}", "yellow")
            elif outcome.failed:
                plain(err, f"grid point {label}: {outcome.failed} run(s) failed, left out; the first: {outcome.reason}", "yellow")

        try:
            with Progress(
                TextColumn("sweeping"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err, transient=True
            ) as bar:
                task = bar.add_task("tasks", total=None)
                outcomes, _ = run_sweep(
                    points, client, block=block, tolerance=tolerance, cache=out / CACHE_FOLDER,
                    progress=lambda done, total: bar.update(task, completed=done, total=total),
                    on_point=report, warm=_warm,
                )
        finally:
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
        good = [o for o in outcomes if o.ok]
        if not good:
            fail(err, f"every grid point failed ({len(outcomes)}); the first: {outcomes[0].reason}")
        where = f"scheduler {scheduler}" if scheduler else f"{n_workers} local worker(s)"
        ds = sweep_dataset(
            axes, points, outcomes, tolerance=tolerance,
            attrs={"workers": where, "block": block, "policy": sc.policy},
        )
        header(console, sc)
        resumed = sum(o.resumed for o in outcomes)
        plain(
            console,
            f"{len(points)} grid point(s) × {runs} run(s) on {where}"
            + (f"; {resumed} point(s) resumed from {out / CACHE_FOLDER}" if resumed else ""),
        )
        console.print(_sweep_table(axes, points, outcomes, ds))
        write_sweep(ds, stage, plots=not no_plots)
    wrote(console, out, o.written)
    failed = len(outcomes) - len(good)
    plain(console, f"point files in {out / CACHE_FOLDER}/" + (f"; {failed} grid point(s) failed" if failed else ""))


def _need_the_sweep_extra(err) -> None:  # type: ignore[no-untyped-def]
    """Exit 2 naming the missing modules unless the sweep extra is installed."""
    from mecanum.cli.common import fail

    missing = []
    for module in ("distributed", "xarray", "h5netcdf", "h5py"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    if missing:
        fail(err, f"mecanum sweep needs the sweep extra (pip install 'mecanum[sweep]'); missing: {', '.join(missing)}")


def _grid_points(err, sc, grid: list[str], runs: int):  # type: ignore[no-untyped-def]
    """The ``--grid`` axes and every grid point of ``runs`` runs of ``sc``; exit 2 listing every
    problem of the grid (its keys, its values, the scenarios they make) before anything runs."""
    from mecanum.cli.common import fail
    from mecanum.scenario.problems import ScenarioError
    from mecanum.sweep import expand_grid, parse_grid

    axes, problems, points = [], [], []
    for option in grid:
        try:
            axes.append(parse_grid(option))
        except ScenarioError as exc:
            problems += exc.problems
    if not problems:
        try:
            points = expand_grid(sc, axes, runs)
        except ScenarioError as exc:
            problems += exc.problems
    if problems:
        fail(err, "\n  ".join(["the grid is invalid:"] + problems))
    return axes, points


def _sweep_table(axes, points, outcomes, ds):  # type: ignore[no-untyped-def]
    """The console table of a sweep: per grid point its values, runs, failures, P(on time) with its
    95 % Wilson interval and the lateness percentiles (s)."""
    from rich.table import Table
    from rich.text import Text

    from mecanum.sweep import grid_dimension, value_label

    table = Table(title="sweep")
    for a in axes:
        table.add_column(Text(a.key))
    for name in ("runs", "failed", "P(on time) [95 %]", "lateness p50 (s)", "p90 (s)", "max (s)"):
        table.add_column(name, justify="right")
    for point, outcome in zip(points, outcomes):
        cells = [value_label(v) for v in point.values]
        if outcome.ok:
            sel = dict(zip([grid_dimension(a.key) for a in axes], point.index))
            lo = float(ds["on_time_low"].isel(sel))
            hi = float(ds["on_time_high"].isel(sel))
            s = outcome.summary
            cells += [
                str(outcome.runs), str(outcome.failed), f"{s['on_time']:.3f} [{lo:.3f}, {hi:.3f}]",
                f"{s['lateness']['p50']:.3f}", f"{s['lateness']['p90']:.3f}", f"{s['lateness']['max']:.3f}",
            ]
        else:
            cells += ["0", str(outcome.failed), "failed", "", "", ""]
        table.add_row(*(Text(c) for c in cells))  # literal: values may hold brackets
    return table
