"""Command line: ``mecanum simulate | compare | montecarlo | animate | plan | validate | scenarios``.

Exit codes: 0 success, 2 bad input (scenario, options, unwritable output folder).
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import sys
import tempfile
import types
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

# Only the standard library and typer are imported here: numpy, numba, pydantic, rich, matplotlib
# and the package's own modules are imported inside the commands that use them, so ``mecanum --help``
# and ``mecanum validate`` start in a fraction of the time a simulation needs.
if TYPE_CHECKING:
    from rich.console import Console

    from .scenario import Scenario

__all__ = ["app", "main"]

app = typer.Typer(
    name="mecanum",
    help="Plan, track and re-plan time-constrained missions of 4-mecanum-wheeled robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

EXIT_BAD_INPUT = 2
#: Shown as the default of ``montecarlo --tolerance`` (s); a test holds it equal to
#: ``mecanum.metrics.ON_TIME_TOLERANCE``, which is imported only when the command runs.
TOLERANCE_DEFAULT_TEXT = "0.1"


def _console(stderr: bool = False) -> Console:
    """A console; 140 columns wide when writing to a pipe or file (rich's default there is 80)."""
    from rich.console import Console

    console = Console(stderr=stderr)
    return console if console.is_terminal else Console(stderr=stderr, width=140)


def _fail(console: Console, message: str) -> None:
    console.print(f"[bold red]error:[/bold red] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def _missing_parents(folder: Path) -> list[Path]:
    """``folder`` and those of its parents that do not exist yet, outermost first."""
    missing = []
    for p in (folder, *folder.parents):
        if p.exists():
            break
        missing.append(p)
    return missing[::-1]


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders this command created, innermost first, as far as they are empty."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:
            break


def _prepare_out(err: Console, out: Path) -> list[Path]:
    """Create the output folder (exit 2 when that fails or it is not writable); returns the folders
    created, for :func:`_remove_empty` should the command fail later."""
    created = _missing_parents(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _remove_empty(created)
        _fail(err, f"--out: cannot create folder {str(out)!r}: {exc.strerror}")
    probe = out / ".mecanum-write-test"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        _remove_empty(created)
        _fail(err, f"--out: folder {str(out)!r} is not writable: {exc.strerror}")
    return created


@contextmanager
def _output(err: Console, out: Path) -> Iterator[Path]:
    """The folder a command writes its files into: a hidden staging folder inside ``out``.

    When the command's body completes, the files are moved into ``out`` (each ``os.replace``, same
    file system); when it fails — an exception or an exit — the staging folder is removed, and so is
    ``out`` (and any parent) if this command created it, so a failed run leaves no half-written or
    empty output behind and the files of an earlier run untouched.
    """
    created = _prepare_out(err, out)
    try:
        stage = Path(tempfile.mkdtemp(prefix=".mecanum-", dir=out))
    except OSError as exc:
        _remove_empty(created)
        _fail(err, f"--out: folder {str(out)!r} is not writable: {exc.strerror}")
    try:
        yield stage
        for entry in sorted(stage.iterdir()):
            os.replace(entry, out / entry.name)
        stage.rmdir()
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        _remove_empty(created)
        raise


@contextmanager
def _created_folders(err: Console, folder: Path) -> Iterator[None]:
    """Create ``folder`` for a command writing one file atomically; remove it again (if this command
    created it and it is still empty) when the command fails."""
    created = _prepare_out(err, folder)
    try:
        yield
    except BaseException:
        _remove_empty(created)
        raise


def _load_numba_registries() -> None:
    """Load numba's CPU implementations now, without running the ``scipy.linalg`` package.

    The first call of a cached numba function — loading it from the cache, not compiling —
    refreshes numba's CPU target, which imports ``numba.np.arraymath``. At import, that module asks
    whether BLAS is there (``import scipy.linalg.cython_blas``), only to choose how it would compile
    ``np.dot``-like code later; importing the extension first runs the whole ``scipy.linalg``
    package (0.15–0.3 s), which the compiled loop never uses. When the extension is installed, a
    stand-in module under its name answers that question during the refresh, and is removed right
    after: a later real import (say, to compile ``np.linalg`` code) loads the real one. Without
    scipy, or with numba internals other than expected, this does nothing special.
    """
    name = "scipy.linalg.cython_blas"
    if name in sys.modules or "numba.np.arraymath" in sys.modules:
        return
    try:
        import importlib.machinery
        import importlib.util

        from numba.core.registry import cpu_target

        scipy_spec = importlib.util.find_spec("scipy")
    except (ImportError, ValueError):
        return
    stand_in = None
    if scipy_spec is not None and scipy_spec.submodule_search_locations:
        dirs = [os.path.join(d, "linalg") for d in scipy_spec.submodule_search_locations]
        if importlib.machinery.PathFinder.find_spec("cython_blas", dirs) is not None:
            stand_in = sys.modules[name] = types.ModuleType(name)
    try:
        cpu_target.target_context.refresh()
    except Exception:  # pragma: no cover - numba will refresh itself on the first call
        pass
    finally:
        if stand_in is not None and sys.modules.get(name) is stand_in:
            del sys.modules[name]


def _simulation() -> types.ModuleType:
    """:mod:`mecanum.simulation`, with numba's registries loaded (see :func:`_load_numba_registries`)."""
    from . import simulation

    _load_numba_registries()
    return simulation


def _simulate_one(err: Console, sc: Scenario, **kwargs: object):
    """``simulate(sc)``; a re-plan the limits cannot satisfy is reported (exit 2), not a traceback."""
    from .profiles import ProfileError

    try:
        return _simulation().simulate(sc, **kwargs)
    except ProfileError as exc:
        _fail(err, f"the run cannot be completed: {exc}")


@app.callback()
def _root(verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Log progress.")] = False) -> None:
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(message)s")


PolicyOption = Annotated[
    Optional[str],
    typer.Option("--policy", help="Reconfiguration policy: catch-up, deadline or none (default: the scenario's)."),
]
SeedOption = Annotated[Optional[int], typer.Option("--seed", help="Noise seed (default: the scenario's).", min=0)]
OutOption = Annotated[Path, typer.Option("--out", help="Output folder.")]
ScenarioArg = Annotated[str, typer.Argument(help="Scenario file (TOML) or built-in name.", show_default=True)]
NoObstaclesOption = Annotated[bool, typer.Option("--no-obstacles", help="Ignore the scenario's obstacles.")]
NoPlotsOption = Annotated[bool, typer.Option("--no-plots", help="Do not write figures.")]
EstimatorOption = Annotated[
    Optional[str], typer.Option("--estimator", help="What the controller uses: none (raw measurements) or kalman.")
]
JerkOption = Annotated[
    Optional[float], typer.Option("--jerk", help="Jerk-limited profiles with this j_max (m/s³).")
]


def _load(
    err: Console,
    scenario: str,
    seed: int | None,
    policy: str | None,
    no_obstacles: bool,
    estimator: str | None = None,
    jerk: float | None = None,
) -> Scenario:
    from .reconfig import POLICIES
    from .scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(scenario)
    except ScenarioError as exc:
        _fail(err, "\n  ".join([f"scenario {exc.source or scenario!r} is invalid:"] + exc.problems))
    if estimator is not None:
        if estimator not in ("none", "kalman"):
            _fail(err, f"--estimator: must be none or kalman, got {estimator!r}")
        sc = sc.with_changes(estimator=replace(sc.estimator, kind=estimator))
    if jerk is not None:
        if not (math.isfinite(jerk) and jerk > 0):
            _fail(err, f"--jerk: must be a finite number > 0 (m/s³), got {jerk!r}")
        sc = sc.with_changes(limits=replace(sc.limits, j_max=jerk))
    if policy is not None:
        if policy not in POLICIES:
            _fail(err, f"--policy: must be one of {', '.join(POLICIES)}, got {policy!r}")
        sc = sc.with_changes(policy=policy)
    if seed is not None:
        sc = sc.with_changes(seed=seed)
    if no_obstacles:
        sc = sc.with_changes(obstacles=())
    return sc


def _header(console: Console, sc: Scenario) -> None:
    console.print(f"scenario [bold]{sc.name}[/bold] — {sc.description}", highlight=False)
    console.print(
        f"seed {sc.seed}, Ts = {sc.controller.sample_time:g} s, poles {sc.controller.poles} rad/s, "
        f"policy {sc.policy}, {len(sc.obstacles)} obstacle(s)"
        + (f", jerk-limited (j_max {sc.limits.j_max:g} m/s³)" if sc.limits.jerk_limited else "")
        + (", Kalman estimator" if sc.estimator.enabled else ""),
        highlight=False,
    )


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
) -> None:
    """Simulate a scenario: print the missions, the obstacles' delays and Table 2; write summary.json,
    trajectory.csv, report.md and the figures."""
    console, err = _console(), _console(stderr=True)
    sc = _load(err, scenario, seed, policy, no_obstacles, estimator, jerk)
    with _output(err, out) as stage:
        result = _simulate_one(err, sc)
        from .report.files import write_summary, write_trajectory_csv
        from .report.markdown import write_report
        from .report.tables import mission_table, obstacle_table, table2

        _header(console, sc)
        console.print(mission_table(result))
        if sc.obstacles:
            console.print(obstacle_table(result))
        console.print(table2(result))
        console.print(
            f"global mission: nominal end {result.plan.missions[-1].nominal_end:.2f} s, "
            f"lateness {result.lateness:+.3f} s, max delay {result.delay.max():.3f} s",
            highlight=False,
        )
        write_summary(result, stage / "summary.json")
        write_trajectory_csv(result, stage / "trajectory.csv")
        written = ["summary.json", "trajectory.csv"]
        figures: dict[str, Path] = {}
        if not no_plots:
            from .report.figures import save_all

            figures = {name: path.relative_to(stage) for name, path in save_all(result, stage).items()}
            written += [f"{name}.png" for name in figures]
        write_report(result, stage / "report.md", figures)
        written.append("report.md")
    console.print(f"wrote into {out}/: {', '.join(written)}", highlight=False)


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
    console, err = _console(), _console(stderr=True)
    sc = _load(err, scenario, seed, None, False)
    with _output(err, out) as stage:
        import numpy as np

        from .kinematics import inverse_kinematics
        from .reconfig import POLICIES
        from .report.files import compare_row, write_json
        from .report.tables import compare_table

        def simulate(scenario: Scenario, **kwargs: object):
            return _simulate_one(err, scenario, **kwargs)

        results = [simulate(sc, policy=p) for p in POLICIES]
        rows = [compare_row(r) for r in results]
        base = results[POLICIES.index(sc.policy)]
        other = "none" if sc.estimator.enabled else "kalman"
        variants = [(f"{sc.policy}, estimator {other}", sc.with_changes(estimator=replace(sc.estimator, kind=other)))]
        g = sc.geometry
        if g.max_wheel_speed is None:
            planned = inverse_kinematics(g, base.reference_pose[:, 2], base.reference_velocity)
            limit = round(0.8 * float(np.max(np.abs(planned))), 1)  # 80 % of what the reference needs
            variants.append((f"{sc.policy}, wheel limit {limit:g} rad/s", sc.with_changes(geometry=replace(g, max_wheel_speed=limit))))
        else:
            variants.append((f"{sc.policy}, no wheel limit", sc.with_changes(geometry=replace(g, max_wheel_speed=None))))
        if sc.limits.jerk_limited:
            variants.append((f"{sc.policy}, trapezoid", sc.with_changes(limits=replace(sc.limits, j_max=None))))
        else:
            jerk = sc.limits.a_max  # full acceleration in one second
            variants.append((f"{sc.policy}, jerk-limited {jerk:g} m/s³", sc.with_changes(limits=replace(sc.limits, j_max=jerk))))
        extra = [(label, simulate(v)) for label, v in variants]
        extra_rows = [compare_row(r, label) for label, r in extra]
        _header(console, sc)
        console.print(compare_table(rows + extra_rows))
        doc = {"scenario": sc.name, "seed": sc.seed, "policies": rows, "variants": extra_rows}
        write_json(stage / "compare.json", doc)
        written = ["compare.json"]
        if not no_plots:
            from .report.figures import compare_figure, save_figure

            save_figure(
                compare_figure(results + [r for _, r in extra], list(POLICIES) + [label for label, _ in extra]),
                stage / "compare.png",
            )
            written.append("compare.png")
    console.print(f"wrote into {out}/: {', '.join(written)}", highlight=False)


@app.command("montecarlo")
def montecarlo_cmd(
    scenario: ScenarioArg = "paper",
    runs: Annotated[int, typer.Option("--runs", help="Number of runs (seeds seed … seed+runs−1).", min=1)] = 1000,
    policy: PolicyOption = None,
    workers: Annotated[int, typer.Option("--workers", help="Threads (0: every core).", min=0)] = 1,
    seed: SeedOption = None,
    tolerance: Annotated[
        Optional[float],
        typer.Option("--tolerance", help="On time means at most this late (s).", min=0.0, show_default=TOLERANCE_DEFAULT_TEXT),
    ] = None,
    out: OutOption = Path("mecanum-out"),
    no_plots: NoPlotsOption = False,
    estimator: EstimatorOption = None,
    jerk: JerkOption = None,
) -> None:
    """Many noisy runs (with the scenario's random obstacles): on-time probabilities, delay
    percentiles, Table 2 across runs; write montecarlo.json, montecarlo_runs.csv, montecarlo.png."""
    console, err = _console(), _console(stderr=True)
    sc = _load(err, scenario, seed, policy, False, estimator, jerk)
    if tolerance is None:
        from .metrics import ON_TIME_TOLERANCE

        tolerance = ON_TIME_TOLERANCE
    with _output(err, out) as stage:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from .report.files import write_montecarlo
        from .report.tables import montecarlo_table

        simulate_batch = _simulation().simulate_batch
        seeds = range(sc.seed, sc.seed + runs)
        with Progress(
            TextColumn("simulating"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err, transient=True
        ) as bar:
            task = bar.add_task("runs", total=runs)
            batch = simulate_batch(
                sc, seeds, workers=workers, block=64, progress=lambda done, total: bar.update(task, completed=done)
            )
        for failure in batch.failures:
            err.print(f"[yellow]run with seed {failure.seed} failed, left out:[/yellow] {failure.reason}", highlight=False)
        if len(batch) == 0:
            _fail(err, f"every run failed; the first: seed {batch.failures[0].seed}: {batch.failures[0].reason}")
        _header(console, sc)
        stats = batch.summary(tolerance)
        console.print(montecarlo_table(batch, stats))
        write_montecarlo(batch, stage, tolerance)
        written = ["montecarlo.json", "montecarlo_runs.csv"]
        if not no_plots:
            from .report.figures import montecarlo_figure, save_figure

            save_figure(montecarlo_figure(batch, tolerance), stage / "montecarlo.png")
            written.append("montecarlo.png")
    console.print(f"wrote into {out}/: {', '.join(written)}", highlight=False)


@app.command("animate")
def animate_cmd(
    scenario: ScenarioArg = "paper",
    out: Annotated[Path, typer.Option("--out", help="GIF file to write.")] = Path("mecanum-out/run.gif"),
    fps: Annotated[float, typer.Option("--fps", help="Frames per second of the GIF.", min=0.1, max=60)] = 10.0,
    speed: Annotated[float, typer.Option("--speed", help="Speed-up: seconds of the run per second of GIF.", min=0.01)] = 10.0,
    width: Annotated[int, typer.Option("--width", help="Width in pixels.", min=100, max=4000)] = 960,
    height: Annotated[int, typer.Option("--height", help="Height in pixels.", min=100, max=4000)] = 540,
    seed: SeedOption = None,
    policy: PolicyOption = None,
    no_obstacles: NoObstaclesOption = False,
) -> None:
    """Animate a run as a GIF: the chassis and wheels, the reference as a ghost, obstacles, a clock and the delay."""
    console, err = _console(), _console(stderr=True)
    sc = _load(err, scenario, seed, policy, no_obstacles)
    if out.suffix.lower() != ".gif":
        _fail(err, f"--out: must name a .gif file, got {str(out)!r}")
    with _created_folders(err, out.parent):
        result = _simulate_one(err, sc)
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from .report.animation import animate, frame_times

        n = len(frame_times(result, fps, speed))
        with Progress(
            TextColumn("rendering"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err, transient=True
        ) as bar:
            task = bar.add_task("frames", total=n)
            animate(
                result, out, fps=fps, speed=speed, width=width, height=height,
                progress=lambda i, total: bar.update(task, completed=i + 1),
            )
    console.print(f"wrote {out}: {n} frames, {width}x{height} px, {fps:g} fps, {speed:g}x", highlight=False)


@app.command("validate")
def validate_cmd(scenario: Annotated[str, typer.Argument(help="Scenario file (TOML) or built-in name.")]) -> None:
    """Check a scenario: print every problem, one line each naming the field (exit 2), or "ok"."""
    from .scenario import ScenarioError, load_scenario

    # plain lines, no markup: no need to load rich
    try:
        sc = load_scenario(scenario)
    except ScenarioError as exc:
        for problem in exc.problems:
            typer.echo(problem, err=True)
        typer.echo(f"{len(exc.problems)} problem(s) in {exc.source or scenario}", err=True)
        raise typer.Exit(EXIT_BAD_INPUT) from None
    n = len(sc.global_mission.missions)
    typer.echo(f"ok: {sc.name} ({n} mission(s), {len(sc.obstacles)} obstacle(s))")


@app.command("plan")
def plan_cmd(
    scenario: ScenarioArg = "paper",
    strict: Annotated[bool, typer.Option("--strict", help="Exit 1 when a mission is shorter than its t_min.")] = False,
    jerk: JerkOption = None,
) -> None:
    """Show the nominal plan without simulating: t_min, slack, cruise speed and times per mission."""
    from .missions import plan
    from .report.tables import plan_table

    console, err = _console(), _console(stderr=True)
    sc = _load(err, scenario, None, None, False, None, jerk)
    nominal = plan(sc.global_mission, sc.limits, sc.geometry)
    _header(console, sc)
    console.print(plan_table(nominal))
    late = [pm for pm in nominal.missions if not pm.feasible]
    console.print(
        f"global mission: nominal end {nominal.missions[-1].nominal_end:.2f} s, "
        f"planned end {nominal.end_time:.2f} s"
        + (f"; {len(late)} mission(s) shorter than t_min" if late else "; every mission feasible"),
        highlight=False,
    )
    if strict and late:
        raise typer.Exit(1)


@app.command("scenarios")
def scenarios_cmd(
    show: Annotated[
        Optional[str], typer.Option("--show", help="Print this built-in scenario's TOML (to start a file of your own).")
    ] = None,
) -> None:
    """List the built-in scenarios, or print one."""
    from importlib import resources

    from .scenario import builtin_scenarios

    console, err = _console(), _console(stderr=True)
    names = builtin_scenarios()
    if show is not None:
        if show not in names:
            _fail(err, f"--show: no built-in scenario {show!r} (built-ins: {', '.join(names)})")
        text = resources.files("mecanum").joinpath("scenarios").joinpath(f"{show}.toml").read_text("utf-8")
        sys.stdout.write(text)
        return
    for name, description in names.items():
        console.print(f"[bold]{name}[/bold]  {description}", highlight=False)


def main() -> None:
    """Entry point of the ``mecanum`` console script."""
    app(prog_name="mecanum")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
