"""Command line: ``mecanum simulate | compare | montecarlo | animate | plan | validate | scenarios``.

Exit codes: 0 success, 2 bad input (scenario, options, unwritable output folder).
"""

from __future__ import annotations

import json
import logging
import math
import sys
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.console import Console

from .kinematics import inverse_kinematics
from .metrics import ON_TIME_TOLERANCE
from .missions import plan
from .reconfig import POLICIES
from .report import (
    compare_row,
    compare_table,
    mission_table,
    montecarlo_table,
    obstacle_table,
    plan_table,
    table2,
    write_montecarlo,
    write_summary,
    write_text_atomic,
    write_trajectory_csv,
)
from .scenario import Scenario, ScenarioError, builtin_scenarios, load_scenario
from .simulation import simulate, simulate_batch

__all__ = ["app", "main"]

app = typer.Typer(
    name="mecanum",
    help="Plan, track and re-plan time-constrained missions of 4-mecanum-wheeled robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

EXIT_BAD_INPUT = 2


def _console(stderr: bool = False) -> Console:
    """A console; 140 columns wide when writing to a pipe or file (rich's default there is 80)."""
    console = Console(stderr=stderr)
    return console if console.is_terminal else Console(stderr=stderr, width=140)


def _fail(console: Console, message: str) -> None:
    console.print(f"[bold red]error:[/bold red] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def _prepare_out(err: Console, out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _fail(err, f"--out: cannot create folder {str(out)!r}: {exc.strerror}")
    probe = out / ".mecanum-write-test"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        _fail(err, f"--out: folder {str(out)!r} is not writable: {exc.strerror}")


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
    _prepare_out(err, out)
    result = simulate(sc)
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
    write_summary(result, out / "summary.json")
    write_trajectory_csv(result, out / "trajectory.csv")
    written = ["summary.json", "trajectory.csv"]
    figures: dict[str, Path] = {}
    if not no_plots:
        from .report.figures import save_all

        figures = {name: path.relative_to(out) for name, path in save_all(result, out).items()}
        written += [f"{name}.png" for name in figures]
    from .report.markdown import write_report

    write_report(result, out / "report.md", figures)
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
    _prepare_out(err, out)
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
    write_text_atomic(out / "compare.json", json.dumps(doc, indent=2, allow_nan=False) + "\n")
    written = ["compare.json"]
    if not no_plots:
        from .report.figures import compare_figure, save_figure

        save_figure(
            compare_figure(results + [r for _, r in extra], list(POLICIES) + [label for label, _ in extra]),
            out / "compare.png",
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
        float, typer.Option("--tolerance", help="On time means at most this late (s).", min=0.0)
    ] = ON_TIME_TOLERANCE,
    out: OutOption = Path("mecanum-out"),
    no_plots: NoPlotsOption = False,
    estimator: EstimatorOption = None,
    jerk: JerkOption = None,
) -> None:
    """Many noisy runs (with the scenario's random obstacles): on-time probabilities, delay
    percentiles, Table 2 across runs; write montecarlo.json, montecarlo_runs.csv, montecarlo.png."""
    console, err = _console(), _console(stderr=True)
    sc = _load(err, scenario, seed, policy, False, estimator, jerk)
    _prepare_out(err, out)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    seeds = range(sc.seed, sc.seed + runs)
    with Progress(
        TextColumn("simulating"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err, transient=True
    ) as bar:
        task = bar.add_task("runs", total=runs)
        batch = simulate_batch(
            sc, seeds, workers=workers, block=64, progress=lambda done, total: bar.update(task, completed=done)
        )
    _header(console, sc)
    stats = batch.summary(tolerance)
    console.print(montecarlo_table(batch, stats))
    write_montecarlo(batch, out, tolerance)
    written = ["montecarlo.json", "montecarlo_runs.csv"]
    if not no_plots:
        from .report.figures import montecarlo_figure, save_figure

        save_figure(montecarlo_figure(batch, tolerance), out / "montecarlo.png")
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
    _prepare_out(err, out.parent)
    result = simulate(sc)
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
    console, err = _console(), _console(stderr=True)
    try:
        sc = load_scenario(scenario)
    except ScenarioError as exc:
        for problem in exc.problems:
            err.print(problem, highlight=False, markup=False, soft_wrap=True)
        err.print(f"{len(exc.problems)} problem(s) in {exc.source or scenario}", highlight=False, markup=False)
        raise typer.Exit(EXIT_BAD_INPUT) from None
    n = len(sc.global_mission.missions)
    console.print(f"ok: {sc.name} ({n} mission(s), {len(sc.obstacles)} obstacle(s))", highlight=False)


@app.command("plan")
def plan_cmd(
    scenario: ScenarioArg = "paper",
    strict: Annotated[bool, typer.Option("--strict", help="Exit 1 when a mission is shorter than its t_min.")] = False,
    jerk: JerkOption = None,
) -> None:
    """Show the nominal plan without simulating: t_min, slack, cruise speed and times per mission."""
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
