"""Command line: ``mecanum simulate [SCENARIO] [--out DIR] [--seed N] [--no-obstacles]``.

Exit codes: 0 success, 2 bad input (scenario, options, unwritable output folder).
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from .report import mission_table, table2, write_summary, write_trajectory_csv
from .scenario import ScenarioError, builtin_scenarios, load_scenario
from .simulation import simulate

__all__ = ["app", "main"]

app = typer.Typer(
    name="mecanum",
    help="Plan, track and re-plan time-constrained missions of 4-mecanum-wheeled robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

EXIT_BAD_INPUT = 2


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


@app.command("simulate")
def simulate_cmd(
    scenario: Annotated[
        str, typer.Argument(help="Scenario file (TOML) or built-in name.", show_default=True)
    ] = "paper",
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("mecanum-out"),
    seed: Annotated[Optional[int], typer.Option("--seed", help="Noise seed (default: the scenario's).", min=0)] = None,
    no_obstacles: Annotated[bool, typer.Option("--no-obstacles", help="Ignore the scenario's obstacles.")] = False,
) -> None:
    """Simulate a scenario: print the mission table and Table 2, write summary.json and trajectory.csv."""
    console, err = Console(), Console(stderr=True)
    try:
        sc = load_scenario(scenario)
    except ScenarioError as exc:
        _fail(err, "\n  ".join([f"scenario {exc.source or scenario!r} is invalid:"] + exc.problems))
    if seed is not None:
        sc = sc.with_changes(seed=seed)
    if no_obstacles:
        sc = sc.with_changes(obstacles=())
    _prepare_out(err, out)
    if sc.obstacles:
        err.print(
            f"note: the scenario has {len(sc.obstacles)} obstacle(s); this version does not act on "
            "obstacles yet and tracks the nominal plan",
            highlight=False,
        )
    result = simulate(sc)
    console.print(f"scenario [bold]{sc.name}[/bold] — {sc.description}", highlight=False)
    console.print(
        f"seed {sc.seed}, Ts = {sc.controller.sample_time:g} s, poles {sc.controller.poles} rad/s, "
        f"{result.time.size} samples",
        highlight=False,
    )
    console.print(mission_table(result))
    console.print(table2(result))
    write_summary(result, out / "summary.json")
    write_trajectory_csv(result, out / "trajectory.csv")
    console.print(f"wrote {out / 'summary.json'} and {out / 'trajectory.csv'}", highlight=False)


@app.command("scenarios")
def scenarios_cmd() -> None:
    """List the built-in scenarios."""
    console = Console()
    for name, description in builtin_scenarios().items():
        console.print(f"[bold]{name}[/bold]  {description}", highlight=False)


def main() -> None:
    """Entry point of the ``mecanum`` console script."""
    app(prog_name="mecanum")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
