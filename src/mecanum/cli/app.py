"""Command line: ``mecanum simulate | compare | montecarlo | animate | plan | validate | scenarios``.

Every command but ``scenarios`` also takes a fleet scenario (``[[robots]]``): its branch is in
:mod:`mecanum.cli.fleet`; a single-robot scenario runs as it always did.

Exit codes: 0 success, 2 bad input (scenario, options, unwritable output folder), 130 interrupted
(Ctrl-C), 143 terminated (SIGTERM), 129 hang-up: an interrupted command removes what it was writing
and leaves the files of an earlier run as they were.

Every option is checked before any work; every piece of user text printed (names, descriptions,
paths, values echoed in errors) is printed literally, never as console markup. The files of one run
appear in ``--out`` together (see :mod:`mecanum.report.outputs`).
"""

from __future__ import annotations

import logging
import math
import os
import signal
import sys
import types
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

# Only the standard library, typer and the light helpers of mecanum.cli.common are imported here:
# numpy, numba, pydantic, rich, matplotlib and the rest of the package are imported inside the
# commands that use them, so ``mecanum --help`` and ``mecanum validate`` start in a fraction of the
# time a simulation needs.
from mecanum.cli.common import (
    EXIT_BAD_INPUT,
    RUNS_MAX,
    SPEED_RANGE,
    TOLERANCE_DEFAULT_TEXT,
    TOLERANCE_MAX,
    WORKERS_MAX,
    EstimatorOption,
    HorizonOption,
    JerkOption,
    NoObstaclesOption,
    NoPlotsOption,
    OutOption,
    PolicyOption,
    ScenarioArg,
    SeedOption,
    WheelLimitOption,
    batches_on_dask,
    check_finite,
    check_scheduler,
    check_seed,
    contacts,
    echo,
    fail,
    header,
    load_checked,
    make_console,
    out_path,
    outcome,
    output_folder,
    plain,
    simulate_one,
    simulation_module,
    wrote,
)

if TYPE_CHECKING:
    from mecanum.scenario.spec import Scenario

__all__ = ["app", "main"]

app = typer.Typer(
    name="mecanum",
    help="Plan, track and re-plan time-constrained missions of 4-mecanum-wheeled robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts print literally: "[ros]", "[budget]" are words, not markup
)


def _fleet(scenario: str) -> bool:
    """Whether the scenario is a fleet (``[[robots]]``): the command's fleet branch runs (see
    :mod:`mecanum.cli.fleet`)."""
    from mecanum.cli.fleet import is_fleet

    return is_fleet(scenario)


def _fleet_cli() -> types.ModuleType:
    """:mod:`mecanum.cli.fleet`, the fleet branches of the commands."""
    import mecanum.cli.fleet as fleet_cli

    return fleet_cli


@app.callback()
def _root(verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Log progress.")] = False) -> None:
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(message)s")


SIMULATE_FILES = ("summary.json", "trajectory.csv", "report.md")


@app.command("simulate")
def simulate_cmd(
    scenario: ScenarioArg = "paper",
    out: OutOption = Path("mecanum-out"),
    seed: SeedOption = None,
    policy: PolicyOption = None,
    no_obstacles: NoObstaclesOption = False,
    no_plots: NoPlotsOption = False,
    estimator: EstimatorOption = None,
    jerk: JerkOption = None,
    horizon: HorizonOption = None,
    max_wheel_speed: WheelLimitOption = None,
    bag: Annotated[
        bool, typer.Option("--bag", help="Also write the run as a rosbag2 folder (MCAP) --out/bag (needs mecanum[ros]).")
    ] = False,
    trajectory_format: Annotated[
        str, typer.Option("--format", help="A fleet's trajectory file: parquet (fleet_trajectory.parquet, needs "
                                           "mecanum[parquet]), csv, or auto: Parquet past 1,000,000 rows when pyarrow "
                                           "is installed.")
    ] = "auto",
) -> None:
    """Simulate a scenario: print the missions, the obstacles' delays and Table 2; write summary.json,
    trajectory.csv, report.md and the figures (and with --bag the rosbag2 folder bag/)."""
    console, err = make_console(), make_console(stderr=True)
    if trajectory_format not in ("auto", "csv", "parquet"):
        fail(err, f"--format: must be auto, csv or parquet, got {echo(trajectory_format)}")
    if _fleet(scenario):
        return _fleet_cli().simulate_fleet_cmd(
            console, err, scenario, out, seed=seed, policy=policy, no_obstacles=no_obstacles, no_plots=no_plots,
            estimator=estimator, jerk=jerk, horizon=horizon, max_wheel_speed=max_wheel_speed, bag=bag,
            trajectory=trajectory_format,
        )
    if trajectory_format == "parquet":
        fail(err, "--format parquet: written for fleet trajectories; a single robot's trajectory.csv has one row per "
                  "sample (a few MB)")
    if bag:  # checked before any work: rosbags is there, and --out/bag is not someone else's folder
        import importlib.util

        from mecanum.report.outputs import read_manifest

        if importlib.util.find_spec("rosbags") is None:
            fail(err, "--bag: needs the rosbags package: pip install 'mecanum[ros]'")
        ours = {f.get("name") for f in (read_manifest(out, "simulate") or {"files": []})["files"] if isinstance(f, dict)}
        if ((out / "bag").exists() or (out / "bag").is_symlink()) and "bag" not in ours:
            fail(err, f"--bag: {str(out / 'bag')!r} exists and is not the bag of an earlier simulate run; remove it or choose another --out")
    sc = load_checked(err, scenario, seed, policy, no_obstacles, estimator, jerk, horizon, max_wheel_speed)
    from mecanum.report.files import FIGURE_NAMES

    outputs = SIMULATE_FILES + tuple(f"{name}.png" for name in FIGURE_NAMES)
    with output_folder(err, out, "simulate", outputs) as o:
        stage = o.stage
        result = simulate_one(err, sc)
        from mecanum.report.files import write_summary, write_trajectory_csv
        from mecanum.report.markdown import write_report
        from mecanum.report.tables import mission_table, obstacle_table, table2

        run = result.scenario  # the run's own: its random obstacles drawn and explicit
        header(console, run, drawn=len(run.obstacles) - len(sc.obstacles))
        console.print(mission_table(result))
        if run.obstacles:
            console.print(obstacle_table(result))
        console.print(table2(result))
        plain(
            console,
            f"global mission: nominal end {result.plan.missions[-1].nominal_end:.2f} s, "
            f"lateness {'≥ ' if not result.completed else ''}{result.lateness:+.3f} s, max delay {result.delay.max():.3f} s",
        )
        outcome(console, err, result)
        contacts(console, result)
        write_summary(result, stage / "summary.json")
        write_trajectory_csv(result, stage / "trajectory.csv")
        if bag:
            from mecanum.ros2.bag import BAG_DIR, write_bag

            write_bag(result, stage / BAG_DIR)
        figures: dict[str, Path] = {}
        if not no_plots:
            from mecanum.report.figures import save_all

            figures = {name: path.relative_to(stage) for name, path in save_all(result, stage).items()}
        write_report(result, stage / "report.md", figures)
    wrote(console, out, o.written)


def _wheel_limit(peak: float) -> float | None:
    """80 % of the peak wheel speed ``peak`` (rad/s) the reference needs, to two significant digits
    and within the scenario's range [1e-3, 1e5] rad/s; None when the reference needs none (or an
    unusable amount)."""
    if not (math.isfinite(peak) and peak > 0):
        return None
    limit = float(f"{0.8 * peak:.2g}")
    return min(max(limit, 1e-3), 1e5)


@app.command("compare")
def compare_cmd(
    scenario: ScenarioArg = "paper",
    out: OutOption = Path("mecanum-out"),
    seed: SeedOption = None,
    no_plots: NoPlotsOption = False,
) -> None:
    """Run every reconfiguration policy on the same scenario and seed, then the scenario's policy with
    the estimator switched, the wheel-speed limit switched and the profile kind switched; print one
    table, write compare.json and compare.png."""
    console, err = make_console(), make_console(stderr=True)
    if _fleet(scenario):
        return _fleet_cli().compare_fleet_cmd(console, err, scenario, out, seed=seed, no_plots=no_plots)
    sc = load_checked(err, scenario, seed, None, False)
    with output_folder(err, out, "compare", ("compare.json", "compare.png")) as o:
        stage = o.stage
        import numpy as np

        from mecanum.model.kinematics import inverse_kinematics
        from mecanum.reconfig.policies import POLICIES
        from mecanum.report.files import compare_row, write_json
        from mecanum.report.tables import compare_table

        def simulate(scenario: Scenario, **kwargs: object):
            return simulate_one(err, scenario, **kwargs)

        results = [simulate(sc, policy=p) for p in POLICIES]
        rows = [compare_row(r) for r in results]
        base = results[POLICIES.index(sc.policy)]
        from mecanum.scenario.problems import ScenarioError

        variants: list[tuple[str, Scenario]] = []

        def variant(label: str, **changes: object) -> None:
            """A variant of the scenario; one its own checks refuse is left out, saying why."""
            try:
                variants.append((label, sc.with_changes(**changes)))
            except (ScenarioError, ValueError) as exc:
                reason = "; ".join(getattr(exc, "problems", None) or [str(exc)])
                plain(err, f"variant {label!r} left out: {reason}", "yellow")

        other = "none" if sc.estimator.enabled else "kalman"
        variant(f"{sc.policy}, estimator {other}", estimator=replace(sc.estimator, kind=other))
        g = sc.geometry
        if g.max_wheel_speed is None:
            planned = inverse_kinematics(g, base.reference_pose[:, 2], base.reference_velocity)
            limit = _wheel_limit(float(np.max(np.abs(planned))))  # 80 % of what the reference needs
            if limit is not None:
                variant(f"{sc.policy}, wheel limit {limit:g} rad/s", geometry=replace(g, max_wheel_speed=limit))
        else:
            variant(f"{sc.policy}, no wheel limit", geometry=replace(g, max_wheel_speed=None))
        if sc.limits.jerk_limited:
            variant(f"{sc.policy}, trapezoid", limits=replace(sc.limits, j_max=None))
        else:
            from mecanum.scenario.problems import RANGES

            jerk = min(max(sc.limits.a_max, RANGES["jerk"].lo), RANGES["jerk"].hi)  # full acceleration in one second
            variant(f"{sc.policy}, jerk-limited {jerk:g} m/s³", limits=replace(sc.limits, j_max=jerk))
        extra = [(label, simulate(v)) for label, v in variants]
        extra_rows = [compare_row(r, label) for label, r in extra]
        header(console, sc)
        console.print(compare_table(rows + extra_rows))
        for label, r in [(p, r) for p, r in zip(POLICIES, results)] + extra:
            from mecanum.report.files import contact_lines

            for line in contact_lines(r):
                plain(console, f"{label}: {line}", "bold red")
        from mecanum.report.files import run_options

        doc = {"scenario": sc.name, "seed": sc.seed, "options": {**run_options(sc), "policy": None},
               "policies": rows, "variants": extra_rows}
        write_json(stage / "compare.json", doc)
        if not no_plots:
            from mecanum.report.figures import compare_figure, save_figure

            save_figure(
                compare_figure(results + [r for _, r in extra], list(POLICIES) + [label for label, _ in extra]),
                stage / "compare.png",
            )
    wrote(console, out, o.written)


@app.command("montecarlo")
def montecarlo_cmd(
    scenario: ScenarioArg = "paper",
    runs: Annotated[
        int, typer.Option("--runs", help=f"Number of runs (seeds seed … seed+runs−1), 1 … {RUNS_MAX:,}.", min=1)
    ] = 1000,
    policy: Annotated[
        Optional[str],
        typer.Option(
            "--policy",
            help="Reconfiguration policy: catch-up, deadline or none (default: the scenario's); for a fleet none, "
            "independent, shared or reorder (default: all four).",
        ),
    ] = None,
    workers: Annotated[
        int, typer.Option("--workers", help="Threads (0: every core); for a fleet, the threads that track each run's robots.", min=0)
    ] = 1,
    seed: SeedOption = None,
    tolerance: Annotated[
        Optional[float],
        typer.Option("--tolerance", help="On time means at most this late (s).", show_default=TOLERANCE_DEFAULT_TEXT),
    ] = None,
    out: OutOption = Path("mecanum-out"),
    no_plots: NoPlotsOption = False,
    estimator: EstimatorOption = None,
    jerk: JerkOption = None,
    horizon: HorizonOption = None,
    max_wheel_speed: WheelLimitOption = None,
    scheduler: Annotated[
        Optional[str],
        typer.Option("--scheduler", help="Run on this Dask scheduler (tcp://HOST:PORT) in tasks of --block runs; the "
                                         "figures are the in-process ones, bit for bit (needs the sweep extra)."),
    ] = None,
    block: Annotated[Optional[int], typer.Option("--block", help="Runs per Dask task (with --scheduler), 1 … 100,000.",
                                                 min=1, max=100_000, show_default="25")] = None,
) -> None:
    """Many noisy runs (with the scenario's random obstacles): on-time probabilities, delay
    percentiles, Table 2 across runs, runs with contact; write montecarlo.json, montecarlo_runs.csv,
    montecarlo.png. With --scheduler the runs go to a Dask cluster."""
    console, err = make_console(), make_console(stderr=True)
    if not 1 <= runs <= RUNS_MAX:
        fail(err, f"--runs: must be an integer in [1, {RUNS_MAX}], got {echo(runs)}")
    if not 0 <= workers <= WORKERS_MAX:
        fail(err, f"--workers: must be an integer in [0, {WORKERS_MAX}] (0: every core), got {echo(workers)}")
    check_finite(err, "--tolerance", tolerance, 0.0, TOLERANCE_MAX, " s")
    check_seed(err, seed, runs)
    check_scheduler(err, scheduler)
    if block is not None and scheduler is None:
        fail(err, "--block: the runs per Dask task, only with --scheduler (in process the runs go in one batch)")
    block = 25 if block is None else block
    if _fleet(scenario):
        return _fleet_cli().montecarlo_fleet_cmd(
            console, err, scenario, out, runs=runs, policy=policy, seed=seed, tolerance=tolerance, no_plots=no_plots,
            estimator=estimator, jerk=jerk, horizon=horizon, max_wheel_speed=max_wheel_speed,
            workers=(os.cpu_count() or 1) if workers == 0 else workers, scheduler=scheduler, block=block,
        )
    sc = load_checked(err, scenario, seed, policy, False, estimator, jerk, horizon, max_wheel_speed)
    check_seed(err, sc.seed, runs, "--seed" if seed is not None else "seed (the scenario's)")
    if tolerance is None:
        from mecanum.model.metrics import ON_TIME_TOLERANCE

        tolerance = ON_TIME_TOLERANCE
    with output_folder(err, out, "montecarlo", ("montecarlo.json", "montecarlo_runs.csv", "montecarlo.png")) as o:
        stage = o.stage
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from mecanum.report.files import write_montecarlo
        from mecanum.report.tables import montecarlo_table

        if scheduler is not None:
            batch = batches_on_dask(err, scheduler, {sc.policy: sc}, runs, block)[sc.policy]
        else:
            simulate_batch = simulation_module().simulate_batch
            seeds = range(sc.seed, sc.seed + runs)
            with Progress(
                TextColumn("simulating"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err,
                transient=True,
            ) as bar:
                task = bar.add_task("runs", total=runs)
                batch = simulate_batch(
                    sc, seeds, workers=workers, block=64, progress=lambda done, total: bar.update(task, completed=done)
                )
        for failure in batch.failures:
            plain(err, f"run with seed {failure.seed} failed, left out: {failure.reason}", "yellow")
        if len(batch) == 0:
            fail(err, f"every run failed; the first: seed {batch.failures[0].seed}: {batch.failures[0].reason}")
        header(console, sc)
        stats = batch.summary(tolerance)
        console.print(montecarlo_table(batch, stats))
        from mecanum.report.files import contact_count

        hit = contact_count(batch)
        if hit:
            plain(console, f"{hit} of {len(batch)} runs had contact with an obstacle", "bold red")
        write_montecarlo(batch, stage, tolerance)
        if not no_plots:
            from mecanum.report.figures import montecarlo_figure, save_figure

            save_figure(montecarlo_figure(batch, tolerance), stage / "montecarlo.png")
    wrote(console, out, o.written)


@app.command("animate")
def animate_cmd(
    scenario: ScenarioArg = "paper",
    out: Annotated[Path, typer.Option("--out", help="GIF file to write.", parser=out_path)] = Path("mecanum-out/run.gif"),
    fps: Annotated[float, typer.Option("--fps", help="Frames per second of the GIF (0.1 … 60).")] = 10.0,
    speed: Annotated[
        float, typer.Option("--speed", help="Speed-up: seconds of the run per second of GIF (0.01 … 1e6).")
    ] = 10.0,
    width: Annotated[int, typer.Option("--width", help="Width in pixels.", min=100, max=4000)] = 960,
    height: Annotated[int, typer.Option("--height", help="Height in pixels.", min=100, max=4000)] = 540,
    max_frames: Annotated[
        Optional[int],
        typer.Option(
            "--max-frames",
            help="Most frames of the GIF (default: the scenario's [budget] max_frames, 3,000 unless set).",
            min=1,
        ),
    ] = None,
    seed: SeedOption = None,
    policy: PolicyOption = None,
    no_obstacles: NoObstaclesOption = False,
) -> None:
    """Animate a run as a GIF: the chassis and wheels, the reference as a ghost, obstacles, a clock and the delay."""
    console, err = make_console(), make_console(stderr=True)
    check_finite(err, "--fps", fps, 0.1, 60.0)
    check_finite(err, "--speed", speed, *SPEED_RANGE)
    if max_frames is not None:
        from mecanum.scenario.problems import RANGES

        problem = RANGES["max_frames"].problem(max_frames)
        if problem is not None:
            fail(err, f"--max-frames: {problem}")
    if out.suffix.lower() != ".gif":
        fail(err, f"--out: must name a .gif file, got {str(out)!r}")
    if _fleet(scenario):
        return _fleet_cli().animate_fleet_cmd(
            console, err, scenario, out, fps=fps, speed=speed, width=width, height=height, max_frames=max_frames,
            seed=seed, policy=policy, no_obstacles=no_obstacles,
        )
    sc = load_checked(err, scenario, seed, policy, no_obstacles)
    if max_frames is None:
        max_frames = sc.budget.max_frames

    from mecanum.model.missions import plan
    from mecanum.report.animation import frame_count

    def over_budget(n: int, span: float, what: str) -> None:
        fail(
            err,
            f"--max-frames: the GIF needs {what}{n:,} frames ({span:g} s of the run at --fps {fps:g} and "
            f"--speed {speed:g}), more than --max-frames {max_frames:,}; raise --speed, lower --fps or raise --max-frames",
        )

    nominal = plan(sc.global_mission, sc.limits, sc.geometry)  # the run lasts at least this long
    t0 = sc.global_mission.start_time
    shortest = nominal.end_time - t0 if sc.horizon is None else min(sc.horizon, nominal.end_time - t0)
    if frame_count(shortest, fps, speed) > max_frames:
        over_budget(frame_count(shortest, fps, speed), shortest, "at least ")
    with output_folder(err, out.parent, None, (out.name,)) as o:
        result = simulate_one(err, sc)
        span = float(result.time[-1] - result.time[0])
        n = frame_count(span, fps, speed)
        if n > max_frames:
            over_budget(n, span, "")
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from mecanum.report.animation import animate

        contacts(console, result)
        with Progress(
            TextColumn("rendering"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err, transient=True
        ) as bar:
            task = bar.add_task("frames", total=n)
            animate(
                result, o.stage / out.name, fps=fps, speed=speed, width=width, height=height, max_frames=max_frames,
                progress=lambda i, total: bar.update(task, completed=i + 1),
            )
    plain(console, f"wrote {out}: {n} frames, {width}x{height} px, {fps:g} fps, {speed:g}x")


@app.command("validate")
def validate_cmd(
    scenario: Annotated[str, typer.Argument(help="Scenario file (TOML) or built-in name.")],
    strict: Annotated[bool, typer.Option("--strict", help="A mission shorter than its t_min is a problem (exit 2), "
                                                          "not a warning.")] = False,
    everything: Annotated[bool, typer.Option("--all", help="Print every warning (default: the first 10 and a count).")]
    = False,
) -> None:
    """Check a scenario: print every problem, one line each naming the field (exit 2), or "ok" after
    its warnings (missions shorter than t_min, values that look like another unit, ...)."""
    if _fleet(scenario):
        return _fleet_cli().validate_fleet(scenario, strict, everything)
    from mecanum.cli.common import capped_warnings
    from mecanum.scenario.files import load_scenario
    from mecanum.scenario.problems import ScenarioError
    from mecanum.scenario.spec import infeasible_missions, scenario_warnings

    # plain lines, no markup: no need to load rich
    try:
        sc = load_scenario(scenario)
        if strict and (late := infeasible_missions(sc)):
            raise ScenarioError([f"{line} (--strict)" for line in late], scenario)
    except ScenarioError as exc:
        for problem in exc.problems:
            typer.echo(problem, err=True)
        typer.echo(f"{len(exc.problems)} problem(s) in {exc.source or scenario}", err=True)
        raise typer.Exit(EXIT_BAD_INPUT) from None
    for line in capped_warnings(scenario_warnings(sc), everything, "--all lists them"):
        typer.echo(line, err=True)
    n = len(sc.global_mission.missions)
    typer.echo(f"ok: {sc.name} ({n} mission(s), {len(sc.obstacles)} obstacle(s))")


@app.command("plan")
def plan_cmd(
    scenario: ScenarioArg = "paper",
    strict: Annotated[bool, typer.Option("--strict", help="Exit 1 when a mission is shorter than its t_min.")] = False,
    jerk: JerkOption = None,
) -> None:
    """Show the nominal plan without simulating: t_min, slack, cruise speed and times per mission."""
    from mecanum.model.missions import plan
    from mecanum.report.tables import plan_table

    console, err = make_console(), make_console(stderr=True)
    if _fleet(scenario):
        return _fleet_cli().plan_fleet_cmd(console, err, scenario, strict, jerk)
    sc = load_checked(err, scenario, None, None, False, None, jerk)
    nominal = plan(sc.global_mission, sc.limits, sc.geometry)
    header(console, sc)
    console.print(plan_table(nominal))
    late = [pm for pm in nominal.missions if not pm.feasible]
    plain(
        console,
        f"global mission: nominal end {nominal.missions[-1].nominal_end:.2f} s, "
        f"planned end {nominal.end_time:.2f} s"
        + (f"; {len(late)} mission(s) shorter than t_min" if late else "; every mission feasible"),
    )
    if strict and late:
        raise typer.Exit(1)


@app.command("scenarios")
def scenarios_cmd(
    show: Annotated[
        Optional[str], typer.Option("--show", help="Print this built-in scenario's TOML (to start a file of your own).")
    ] = None,
) -> None:
    """List the built-in scenarios (fleets marked), or print one."""
    from importlib import resources

    from mecanum.scenario.files import builtin_scenarios

    console, err = make_console(), make_console(stderr=True)
    names = builtin_scenarios("all")
    fleets = set(builtin_scenarios("fleet"))
    if show is not None:
        if show not in names:
            fail(err, f"--show: no built-in scenario {echo(show)} (built-ins: {', '.join(names)})")
        text = resources.files("mecanum").joinpath("scenarios").joinpath(f"{show}.toml").read_text("utf-8")
        sys.stdout.write(text)
        return
    from rich.text import Text

    for name, description in names.items():
        console.print(Text.assemble((name, "bold"), "  ", ("(fleet) " if name in fleets else ""), description), highlight=False)


#: What ``mecanum warmup`` runs, each as a command of its own (label, arguments): between them every
#: compiled path of the command line — one run with its trace and CSV writer, re-planning, jerk and the
#: Kalman filter, batches, fleets.
WARMUP_STEPS = (
    ("one run, re-planning, trajectory.csv (simulate)", ("simulate", "paper", "--no-plots")),
    ("jerk-limited profiles, Kalman filter", ("simulate", "paper", "--jerk", "0.8", "--estimator", "kalman", "--no-plots")),
    ("batches (montecarlo, sweep)", ("montecarlo", "paper-random", "--runs", "4", "--no-plots")),
    ("batches with jerk and the filter", ("montecarlo", "paper", "--runs", "2", "--jerk", "0.8", "--estimator", "kalman",
                                          "--no-plots")),
    ("a fleet (simulate, montecarlo)", ("simulate", "fleet-handoff", "--no-plots")),
    ("the live executor (ros2 drive, ros2 fleet)", None),
)
#: The executor's step, as ``ros2 drive`` and ``ros2 fleet`` take it (no DDS needed to compile it).
_WARMUP_EXECUTOR = """
from mecanum.cli.common import announce_compiling, load_checked, make_console
from mecanum.executor import FleetExecutor, MissionExecutor
from mecanum.fleet.schema import load_fleet
announce_compiling()
err = make_console(stderr=True)
for estimator, jerk in ((None, None), ("kalman", 0.8)):
    ex = MissionExecutor(load_checked(err, "paper", None, None, False, estimator, jerk))
    for k in range(3):
        ex.step((0.0, 0.0, 0.0), stamp=0.01 * k)
fx = FleetExecutor(load_fleet("fleet-handoff"))
name, t = fx.due()[0]
fx.step(name, (0.0, 0.0, 0.0), stamp=t)
"""


@app.command("warmup")
def warmup_cmd() -> None:
    """Compile every simulation path once, ahead (numba's cache: for images and CI), so that no later
    command compiles; says how long each took. A second warmup finds everything cached."""
    import subprocess
    import tempfile
    import time

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    console, err = make_console(), make_console(stderr=True)
    rows, failed = [], []
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="mecanum-warmup-") as tmp, Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=err,
        transient=True,
    ) as bar:
        task = bar.add_task("warming up", total=len(WARMUP_STEPS))
        for i, (label, args) in enumerate(WARMUP_STEPS):
            bar.update(task, description=f"compiling: {label}")
            t0 = time.monotonic()
            argv = ["-c", _WARMUP_EXECUTOR] if args is None else ["-m", "mecanum", *args, "--out", str(Path(tmp) / str(i))]
            got = subprocess.run([sys.executable, *argv], capture_output=True, text=True,
                                 env={**os.environ, "COLUMNS": "200"})
            took = time.monotonic() - t0
            compiled = "compiling the simulator" in got.stderr
            rows.append((label, took, compiled))
            if got.returncode != 0:
                failed.append((label, got.returncode, got.stderr.strip().splitlines()[-1:] or [""]))
            bar.advance(task)
    for label, took, compiled in rows:
        plain(console, f"{took:6.1f} s  {'compiled' if compiled else 'cached  '}  {label}")
    total = time.monotonic() - start
    plain(console, f"warmup: {total:.1f} s; {sum(c for _, _, c in rows)} of {len(rows)} steps compiled "
                   + ("(everything was cached)" if not any(c for _, _, c in rows) else "(cached from now on)"))
    if failed:
        for label, code, last in failed:
            plain(err, f"warmup: {label} failed (exit {code}): {last[0]}", "red")
        raise typer.Exit(1)


class _Terminated(SystemExit):
    """SIGTERM, SIGHUP or SIGINT turned into an exception, so the command's cleanup runs (exit 128 +
    the signal's number: 143, 129, 130)."""


@contextmanager
def _signals() -> Iterator[list[int]]:
    """While the command runs, SIGTERM, SIGHUP and Ctrl-C (SIGINT) raise :class:`_Terminated`: the
    command's cleanup runs, then it exits 143, 129 or 130; the previous handlers are restored after.
    Yields the signals received: a library that turns the exception into its own (an extension
    module interrupted while it initialises raises ImportError) still ends as terminated."""
    from mecanum.report.outputs import handled_signals

    received: list[int] = []

    def on_signal(signum: int, frame: object) -> None:
        signal.signal(signum, signal.SIG_DFL)  # a second signal ends the process at once
        received.append(signum)
        raise _Terminated(128 + signum)

    try:
        previous = {s: signal.signal(s, on_signal) for s in handled_signals()}
    except ValueError:  # pragma: no cover - not the main thread
        previous = {}
    try:
        yield received
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


# ``mecanum sweep`` lives in its own module (stdlib + typer at import, the rest inside the command).
from mecanum.cli.sweep import sweep_cmd as _sweep_cmd  # noqa: E402

app.command("sweep")(_sweep_cmd)
from mecanum.cli.ros2 import ros2_app as _ros2_app  # noqa: E402

app.add_typer(_ros2_app, name="ros2")


def main() -> None:
    """Entry point of the ``mecanum`` console script."""
    with _signals() as received:
        try:
            try:
                app(prog_name="mecanum", standalone_mode=True)
            except BaseException as exc:
                if received and not isinstance(exc, _Terminated):  # the signal, wrapped by a library
                    raise _Terminated(128 + received[0]) from exc
                raise
        except _Terminated as exc:
            name = {130: "interrupted (SIGINT)", 143: "terminated (SIGTERM)", 129: "hung up (SIGHUP)"}.get(int(exc.code), "terminated")
            print(f"mecanum: {name}", file=sys.stderr)
            # the command's cleanup has run; skip the interpreter's teardown, which can crash
            # (SIGSEGV, seen under `animate`) while native threads of a killed run still work
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
            os._exit(int(exc.code))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
