"""``mecanum sweep``: a grid of Monte Carlo studies on Dask (registered on :data:`mecanum.cli.app.app`).

Only the standard library and typer are imported here; Dask, xarray, rich, numpy and the package's
own modules are imported when the command runs (see :mod:`mecanum.sweep` for the library side).
Exit codes: 0 when at least one grid point succeeded, 2 for bad input (scenario, grid, options,
unreachable scheduler, missing extra) or when every grid point failed, 1 when a fleet's run had a
deadlock or a collision (the outputs are written first).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from mecanum.cli.common import RUNS_MAX, WORKERS_MAX, out_path

__all__ = ["sweep_cmd"]

#: Shown as the default of ``--block``; equal to ``mecanum.sweep.DEFAULT_BLOCK`` (a test holds it).
BLOCK_DEFAULT = 250
#: The files ``mecanum sweep`` writes into ``--out`` (with ``sweep.manifest.json``).
OUTPUTS = ("sweep.nc", "sweep.csv", "sweep.png")


def sweep_cmd(
    scenario: Annotated[str, typer.Argument(help="Scenario file (TOML) or built-in name.")] = "paper",
    grid: Annotated[
        Optional[list[str]],
        typer.Option(
            "--grid",
            help="KEY=V1,V2,... : a scenario field path (as validate names it: policy, robot.v_max, "
            "random_obstacles.rate, controller.poles, estimator, ...; in a fleet file fleet.policy, "
            "fleet.message_latency, robots[1].robot.v_max, ...) and its values as TOML "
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

    The scenario may be a fleet file: its keys as validate names them (fleet.policy, fleet.margin,
    fleet.message_latency, robot.v_max, robots[2].robot.v_max, robots[0].start_time, ...); sweep.nc then
    holds each run and each robot too. Every grid point is validated before anything runs; a point
    that fails is reported and the sweep goes on; rerunning the same command resumes (finished
    points are kept in DIR/sweep-points/). A fleet run with a deadlock or a collision exits 1.
    """
    from mecanum.cli.common import (
        TOLERANCE_MAX,
        check_finite,
        check_scheduler,
        check_seed,
        dask_client,
        fail,
        need_sweep_extra,
        warm_dask_worker,
        header,
        load_checked,
        make_console,
        output_folder,
        plain,
        wrote,
    )

    console, err = make_console(), make_console(stderr=True)
    check_seed(err, seed, runs)
    check_scheduler(err, scheduler)
    check_finite(err, "--tolerance", tolerance, 0.0, TOLERANCE_MAX, " s")
    from mecanum.cli.fleet import is_fleet

    fleet_file = is_fleet(scenario)
    document = None
    if fleet_file:
        sc, fplan, document = _fleet_base(err, scenario, seed, policy)
    else:
        sc = load_checked(err, scenario, seed, policy, False, command="mecanum sweep")
    if not grid:
        example = "fleet.message_latency=0,0.5" if fleet_file else "robot.v_max=1.2,1.8"
        fail(err, f"--grid: give at least one KEY=V1,V2,... (e.g. --grid {example})")
    need_sweep_extra(err, "mecanum sweep")
    from mecanum.sweep import CACHE_FOLDER, fleet_sweep_dataset, pending, run_sweep, sweep_dataset

    axes, points = _grid_points(err, sc, grid, runs, document)
    if tolerance is None:
        from mecanum.model.metrics import ON_TIME_TOLERANCE

        tolerance = ON_TIME_TOLERANCE
    n_workers = workers or (os.cpu_count() or 1)

    with output_folder(err, out, "sweep", OUTPUTS) as o:
        stage = o.stage
        from contextlib import nullcontext

        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from mecanum.report.sweep import write_sweep

        needed = bool(pending(points, out / CACHE_FOLDER))  # every point in its file: no cluster needed

        def report(outcome) -> None:
            label = points[outcome.point].label(axes)
            if not outcome.ok:
                plain(err, f"grid point {label} failed: {outcome.reason}", "yellow")
            elif outcome.failed:
                plain(err, f"grid point {label}: {outcome.failed} run(s) failed, left out; the first: {outcome.reason}", "yellow")

        with dask_client(err, scheduler, n_workers) if needed else nullcontext() as client, Progress(
            TextColumn("sweeping"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err, transient=True
        ) as bar:
            task = bar.add_task("tasks", total=None)
            outcomes, kept = run_sweep(
                points, client, block=block, tolerance=tolerance, cache=out / CACHE_FOLDER,
                progress=lambda done, total: bar.update(task, completed=done, total=total),
                on_point=report, warm=warm_dask_worker, keep=fleet_file,
            )
        good = [o for o in outcomes if o.ok]
        if not good:
            fail(err, f"every grid point failed ({len(outcomes)}); the first: {outcomes[0].reason}")
        where = f"scheduler {scheduler}" if scheduler else f"{n_workers} local worker(s)"
        attrs = {"workers": where, "block": block, "policy": sc.policy}
        if fleet_file:
            from mecanum.cli.fleet import header as fleet_header

            ds = fleet_sweep_dataset(axes, points, outcomes, kept, tolerance=tolerance, attrs=attrs)
            fleet_header(console, sc, fplan)
        else:
            ds = sweep_dataset(axes, points, outcomes, tolerance=tolerance, attrs=attrs)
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
    if fleet_file:  # a fleet run never exits 0 with a deadlock or a collision
        import numpy as np

        from mecanum.cli.fleet import _fail_runs

        bad = [f"grid point {points[p].label(axes)}: seed {int(b.seeds[k])}: "
               + " and ".join(w for w, hit in (("deadlock", b.deadlock[k]), ("collision", b.collision[k])) if hit)
               for p, b in sorted(kept.items()) for k in np.flatnonzero(b.deadlock | b.collision).tolist()]
        if bad:
            _fail_runs(err, bad, f"{len(bad)} run(s) failed (simulate the point's fleet with the seed to see why)")


def _fleet_base(err, scenario: str, seed: int | None, policy: str | None):  # type: ignore[no-untyped-def]
    """A fleet sweep's base: the fleet checked with ``--seed`` and ``--policy`` (exit 2 listing its
    problems), its plan, and its file's document with them set (the grid points are made from it)."""
    from mecanum.cli.common import fail
    from mecanum.cli.fleet import load_fleet_checked
    from mecanum.scenario.files import read_document
    from mecanum.scenario.problems import ScenarioError
    from mecanum.sweep import set_field

    fleet, fplan = load_fleet_checked(err, scenario, seed=seed, policy=policy)
    try:
        document, _ = read_document(scenario, "fleet")
    except ScenarioError as exc:  # pragma: no cover - it was just read
        fail(err, "\n  ".join([f"scenario {scenario!r} is invalid:"] + list(exc.problems)))
    if seed is not None:
        set_field(document, "seed", seed)
    if policy is not None:
        set_field(document, "fleet.policy", policy)
    return fleet, fplan, document


def _grid_points(err, sc, grid: list[str], runs: int, document=None):  # type: ignore[no-untyped-def]
    """The ``--grid`` axes and every grid point of ``runs`` runs of ``sc`` (a fleet: of its file's
    ``document``); exit 2 listing every problem of the grid (its keys, its values, the scenarios they
    make) before anything runs."""
    from mecanum.cli.common import fail
    from mecanum.scenario.problems import ScenarioError
    from mecanum.sweep import expand_fleet_grid, expand_grid, parse_grid

    axes, problems, points = [], [], []
    for option in grid:
        try:
            axes.append(parse_grid(option))
        except ScenarioError as exc:
            problems += exc.problems
    if not problems:
        try:
            points = expand_grid(sc, axes, runs) if document is None else expand_fleet_grid(document, axes, runs)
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
    fleet = any(o.ok and "collisions" in o.summary for o in outcomes)  # a fleet's points: its failures too
    for a in axes:
        table.add_column(Text(a.key))
    for name in ("runs", "failed", "P(on time) [95 %]", "lateness p50 (s)", "p90 (s)", "max (s)") + (
            ("collisions", "deadlocks") if fleet else ()):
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
            ] + ([str(s["collisions"]), str(s["deadlocks"])] if fleet else [])
        else:
            cells += ["0", str(outcome.failed), "failed", "", "", ""] + (["", ""] if fleet else [])
        table.add_row(*(Text(c) for c in cells))  # literal: values may hold brackets
    return table
