"""The fleet branches of the command line: ``simulate | compare | montecarlo | animate | plan |
validate`` on a fleet scenario (a file with ``[[robots]]``, docs/fleet.md).

:mod:`mecanum.cli.app` owns the commands and their options; when the scenario is a fleet
(:func:`is_fleet`), it hands over to the functions here. The rules are the command line's: every
option is checked before any work (exit 2 naming it), the fleet's problems
(:func:`~mecanum.fleet.scenario.fleet_problems`) are reported before anything is written, user text
is printed literally, and a run's files appear in ``--out`` together (or not at all).

Only the standard library and typer are imported here; numpy, rich and the package's own modules
are imported inside the functions. Times in s, distances in m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    from rich.console import Console
    from rich.table import Table

    from mecanum.fleet.results import FleetBatchResult, FleetResult
    from mecanum.fleet.scenario import FleetPlan, FleetScenario

__all__ = [
    "COMPARE_FILES",
    "MONTECARLO_FILES",
    "is_fleet",
    "load_fleet_checked",
    "validate_fleet",
    "plan_fleet_cmd",
    "simulate_fleet_cmd",
    "compare_fleet_cmd",
    "montecarlo_fleet_cmd",
    "animate_fleet_cmd",
]

#: What ``compare`` writes for a fleet.
COMPARE_FILES = ("compare.json", "compare.md", "compare.png")
#: What ``montecarlo`` writes for a fleet.
MONTECARLO_FILES = ("montecarlo.json", "montecarlo.md", "montecarlo_runs.csv", "montecarlo.png")
#: Waits ``simulate`` prints at most (``fleet_summary.json`` has them all).
MAX_WAITS = 20
#: Rows of the zone and dependency tables ``plan`` prints at most (the tightest dependencies first).
PLAN_ROWS = 40
#: Up to this many robots ``plan`` prints a plan table per robot; beyond, one row per robot.
PLAN_ROBOTS = 12


def is_fleet(source: str) -> bool:
    """Whether ``source`` (a path or a built-in name) is a fleet scenario (see
    :func:`mecanum.scenario.files.is_fleet_source`)."""
    from mecanum.scenario.files import is_fleet_source

    return is_fleet_source(source)


# --- loading ----------------------------------------------------------------------------------


#: Swaps of zone visits listed on the console (the rest are in fleet_report.md).
_SWAPS_SHOWN = 10


def check_fleet_policy(err: Console, policy: str | None) -> None:
    """Exit 2 unless ``policy`` (when given) is a fleet policy."""
    if policy is None:
        return
    from mecanum.cli.common import echo, fail
    from mecanum.fleet.scenario import fleet_policy_problem
    from mecanum.reconfig.policies import policy_problem

    if (problem := fleet_policy_problem(policy)) is not None:
        hint = " (a single-robot policy; this scenario is a fleet)" if policy_problem(policy) is None else ""
        fail(err, f"--policy: {problem} for a fleet, got {echo(policy)}{hint}")


def load_fleet_checked(
    err: Console,
    scenario: str,
    *,
    seed: int | None = None,
    policy: str | None = None,
    no_obstacles: bool = False,
    estimator: str | None = None,
    jerk: float | None = None,
    horizon: float | None = None,
    max_wheel_speed: float | None = None,
    warn: bool = True,
) -> tuple[FleetScenario, FleetPlan]:
    """Check the options, load the fleet (exit 2 listing its problems), apply the options to it (to
    every robot: ``--estimator``, ``--jerk`` (m/s³), ``--max-wheel-speed`` (rad/s),
    ``--no-obstacles``; to the fleet: ``--seed``, ``--policy``, ``--horizon`` (s)), report
    :func:`~mecanum.fleet.scenario.fleet_problems` (exit 2) and print the warnings. Returns the
    fleet and its plan."""
    from mecanum.cli.common import capped_warnings, check_common, fail, plain

    check_common(err, seed, None, estimator, jerk)
    check_fleet_policy(err, policy)
    from mecanum.scenario.problems import RANGES, ScenarioError

    for option, key, value in (("--horizon", "horizon", horizon), ("--max-wheel-speed", "wheel_speed", max_wheel_speed)):
        problem = None if value is None else RANGES[key].problem(value)
        if problem is not None:
            fail(err, f"{option}: {problem}")
    from mecanum.fleet.scenario import checked_plan, fleet_warnings
    from mecanum.fleet.schema import load_fleet

    try:
        fleet = load_fleet(scenario)
    except ScenarioError as exc:
        fail(err, "\n  ".join([f"scenario {exc.source or scenario!r} is invalid:"] + list(exc.problems)))
    try:
        changes: list[dict[str, Any]] = []
        for r in fleet.robots:
            sc = r.scenario
            c: dict[str, Any] = {}
            if estimator is not None:
                c["estimator"] = replace(sc.estimator, kind=estimator)
            if jerk is not None:
                c["limits"] = replace(sc.limits, j_max=jerk)
            if max_wheel_speed is not None:
                c["geometry"] = replace(sc.geometry, max_wheel_speed=max_wheel_speed)
            if no_obstacles:
                c["obstacles"] = ()
                c["random_obstacles"] = None
            changes.append(c)
        if any(changes):
            fleet = _robots_changed(fleet, changes)
        fleet_changes: dict[str, Any] = {}
        if seed is not None:
            fleet_changes["seed"] = seed
        if policy is not None:
            fleet_changes["policy"] = policy
        if horizon is not None:
            fleet_changes["horizon"] = horizon
        if fleet_changes:
            fleet = fleet.with_changes(**fleet_changes)
    except ScenarioError as exc:
        fail(err, "\n  ".join([f"scenario {scenario!r} with these options is invalid:"] + list(exc.problems)))
    problems, found = checked_plan(fleet)
    if problems or found is None:
        changed = any(changes) or bool(fleet_changes)
        fail(err, "\n  ".join([f"scenario {scenario!r}{' with these options' if changed else ''} is invalid:"] + problems))
    fplan = found
    if warn:
        for line in capped_warnings(fleet_warnings(fleet, fplan)):
            plain(err, line, "yellow")
    return fleet, fplan


def _robots_changed(fleet: FleetScenario, changes: list[dict[str, Any]]) -> FleetScenario:
    """The fleet with robot i's scenario changed by ``changes[i]`` (ScenarioError names ``robots[i]``)."""
    from mecanum.fleet.scenario import FleetRobot
    from mecanum.scenario.problems import ScenarioError

    robots = []
    for i, (r, c) in enumerate(zip(fleet.robots, changes)):
        try:
            robots.append(FleetRobot(r.name, r.scenario.with_changes(**c) if c else r.scenario))
        except ScenarioError as exc:
            raise ScenarioError([f"robots[{i}].{p}" for p in exc.problems]) from None
    return fleet.with_changes(robots=tuple(robots))


def _counts(fleet: FleetScenario, fplan: FleetPlan) -> str:
    missions = sum(len(r.scenario.global_mission.missions) for r in fleet.robots)
    return (f"{len(fleet.robots)} robot(s), {missions} mission(s), {len(fplan.zones)} zone(s), "
            f"{len(fleet.handoffs)} hand-off(s)")


def header(console: Console, fleet: FleetScenario, fplan: FleetPlan) -> None:
    """The fleet's name, size and settings."""
    from mecanum.cli.common import plain

    plain(console, f"fleet {fleet.name}" + (f" — {fleet.description}" if fleet.description else ""))
    obstacles = sum(len(r.scenario.obstacles) for r in fleet.robots)
    randoms = sum(r.scenario.random_obstacles is not None for r in fleet.robots)
    plain(
        console,
        f"{_counts(fleet, fplan)}; seed {fleet.seed}, Ts = {fleet.sample_time:g} s, policy {fleet.policy}, "
        f"margin {fleet.margin:g} m, message latency {fleet.message_latency:g} s, loss {fleet.message_loss:g}, "
        f"{obstacles} obstacle(s)" + (f" + random blockages on {randoms} robot(s)" if randoms else ""),
    )


def _run(err: Console, fleet: FleetScenario, fplan: FleetPlan, **kwargs: Any) -> FleetResult:
    """``simulate_fleet``; a re-plan the limits cannot satisfy is reported (exit 2), not a traceback."""
    from mecanum.cli.common import fail, lean_cache_loads
    from mecanum.model.profiles import ProfileError
    from mecanum.scenario.problems import ScenarioError

    lean_cache_loads()
    from mecanum.fleet.tracking import simulate_fleet

    try:
        return simulate_fleet(fleet, fplan=fplan, workers=0, **kwargs)  # robots tracked on every core
    except ProfileError as exc:
        fail(err, f"the run cannot be completed: {exc}")
    except ScenarioError as exc:
        fail(err, "\n  ".join([f"the run of seed {kwargs.get('seed', fleet.seed)} cannot be made:"] + list(exc.problems)))
    raise AssertionError("unreachable")  # pragma: no cover


# --- validate, plan ---------------------------------------------------------------------------


def validate_fleet(scenario: str, strict: bool = False, everything: bool = False) -> None:
    """``mecanum validate`` on a fleet: every problem one line each (exit 2), the warnings (at most
    :data:`~mecanum.cli.common.MAX_WARNINGS` unless ``everything``; with ``strict`` a mission shorter
    than its t_min is a problem), then ``ok: <name> (robots, missions, zones, hand-offs)``."""
    from mecanum.cli.common import EXIT_BAD_INPUT, capped_warnings
    from mecanum.fleet.scenario import checked_plan, fleet_warnings
    from mecanum.scenario.spec import infeasible_lines
    from mecanum.fleet.schema import load_fleet
    from mecanum.scenario.problems import ScenarioError

    try:
        fleet = load_fleet(scenario)
    except ScenarioError as exc:
        problems, source = list(exc.problems), exc.source or scenario
    else:
        (problems, found), source = checked_plan(fleet), scenario
        if strict and not problems and found is not None:
            problems = [f"robots[{i}].{line} (--strict)" for i, nm in enumerate(found.nominals)
                        for line in infeasible_lines(nm, fleet.robots[i].name)]
    if problems:
        for problem in problems:
            typer.echo(problem, err=True)
        typer.echo(f"{len(problems)} problem(s) in {source}", err=True)
        raise typer.Exit(EXIT_BAD_INPUT)
    fplan = found
    for line in capped_warnings(fleet_warnings(fleet, fplan), everything, "--all lists them"):
        typer.echo(line, err=True)
    typer.echo(f"ok: {fleet.name} ({_counts(fleet, fplan)})")


def _zone_table(fplan: FleetPlan, names: tuple[str, ...]) -> Table:
    from rich import box
    from rich.table import Table

    from mecanum.report.tables import user_cell

    table = Table(title="Zones — visits in the graph's order (nominal times)", title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("zone", "visit", "robot", "s enter m", "s exit m", "enter s", "exit s"):
        table.add_column(col, justify="left" if col in ("zone", "robot") else "right", no_wrap=True)
    for z in fplan.zones[:PLAN_ROWS]:
        for k, v in enumerate(z.visits):
            table.add_row(
                user_cell(z.name) if k == 0 else "", str(k + 1), user_cell(names[v.robot]),
                f"{v.s_enter:.3f}", f"{v.s_exit:.3f}", f"{v.nominal_enter:.2f}", f"{v.nominal_exit:.2f}",
            )
    return table


def _zero(text: str) -> str:
    """A rounded number without the sign of a round-off ("-0.000" → "0.000")."""
    return text[1:] if text.startswith("-") and not text.strip("-0.") else text


def dependency_rows(fleet: FleetScenario, fplan: FleetPlan) -> list[dict[str, Any]]:
    """The cross-robot dependencies (hand-offs and zone orders) of the fleet's graph: per edge its
    kind, the event waited for and the dependent event (labels), the lag (s), both nominal times (s),
    the slack of the dependent event (s) in ``propagate(graph)``, the effective slack (s: when the
    dependent robot reaches its decision point for the gate, braking with its own limits, minus when
    the event it waits for happens + lag; a robot already waiting there waits for nothing else),
    whether the nominal schedule breaks it (effective slack < 0: the robot will brake and wait), and
    ``shift``: the least start-time delay of the dependent robot that repairs it (s, a multiple of
    the sample time; 0 when not broken)."""
    from mecanum.fleet import propagate
    from mecanum.fleet.graph import EDGE_KINDS
    from mecanum.fleet.scenario import effective_slack

    g = fplan.graph
    prop = propagate(g)
    effective, shift = effective_slack(fleet, fplan)
    rows = []
    for e in range(g.src.size):
        kind = EDGE_KINDS[int(g.edge_kind[e])]
        if kind == "own":
            continue
        u, v = int(g.src[e]), int(g.dst[e])
        rows.append({
            "kind": kind, "before": g.labels[u], "after": g.labels[v], "lag": float(g.lag[e]),
            "before_nominal": float(g.nominal[u]), "after_nominal": float(g.nominal[v]),
            "slack": float(prop.slack[v]), "effective_slack": float(effective[e]), "broken": bool(shift[e] > 0),
            "shift": float(shift[e]),
        })
    return rows


def _robots_plan_table(fleet: FleetScenario, fplan: FleetPlan) -> Table:
    """One row per robot: missions, nominal start and end, planned end (s), least slack (s),
    missions shorter than their t_min."""
    from rich import box
    from rich.table import Table

    from mecanum.report.tables import user_cell

    table = Table(title="Plan — per robot", title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("robot", "missions", "start s", "end s", "plan end s", "least slack s", "< t_min"):
        table.add_column(col, justify="left" if col == "robot" else "right", no_wrap=True)
    for r, nm in zip(fleet.robots, fplan.nominals):
        table.add_row(
            user_cell(r.name), str(len(nm.missions)), f"{nm.missions[0].nominal_start:.2f}",
            f"{nm.missions[-1].nominal_end:.2f}", f"{nm.end_time:.2f}", f"{min(pm.slack for pm in nm.missions):+.3f}",
            str(sum(not pm.feasible for pm in nm.missions)),
        )
    return table


def plan_fleet_cmd(console: Console, err: Console, scenario: str, strict: bool, jerk: float | None) -> None:
    """``mecanum plan`` on a fleet: per robot its plan table, the zones, the dependencies with the
    slack of each dependent event, the dependencies the nominal schedule breaks."""
    from rich import box
    from rich.table import Table

    from rich.text import Text

    from mecanum.cli.common import plain
    from mecanum.fleet import propagate
    from mecanum.report.tables import plan_table

    fleet, fplan = load_fleet_checked(err, scenario, jerk=jerk)
    header(console, fleet, fplan)
    late = sum(not pm.feasible for nominal in fplan.nominals for pm in nominal.missions)
    if len(fleet.robots) <= PLAN_ROBOTS:
        for r, nominal in zip(fleet.robots, fplan.nominals):
            table = plan_table(nominal)
            table.title = Text(f"Plan — robot {r.name} (start {nominal.missions[0].nominal_start:.2f} s)")  # literally
            console.print(table)
    else:
        console.print(_robots_plan_table(fleet, fplan))
    if fplan.zones:
        console.print(_zone_table(fplan, fleet.names))
        if len(fplan.zones) > PLAN_ROWS:
            plain(console, f"… and {len(fplan.zones) - PLAN_ROWS} more zone(s)")
    else:
        plain(console, "no conflict zones")
    every = dependency_rows(fleet, fplan)
    rows = sorted(every, key=lambda d: d["effective_slack"])[:PLAN_ROWS] if len(every) > PLAN_ROWS else every
    if rows:
        table = Table(title="Dependencies — the later event waits for the earlier (+ lag)",
                      title_justify="left", box=box.SIMPLE_HEAD)
        for col in ("kind", "waits for", "at s", "event", "at s ", "lag s", "slack s", "effective s", ""):
            text = col in ("waits for", "event", "")  # labels wrap; numbers never do
            table.add_column(col, justify="left" if text or col == "kind" else "right", no_wrap=not text)
        from rich.text import Text

        for d in rows:
            table.add_row(
                d["kind"], Text(d["before"]), f"{d['before_nominal']:.2f}", Text(d["after"]), f"{d['after_nominal']:.2f}",
                f"{d['lag']:g}", _zero(f"{d['slack']:.3f}"), _zero(f"{d['effective_slack']:.3f}"),
                Text(f"waits: start {d['shift']:.2f} s later", "bold red") if d["broken"] else "",
            )
        console.print(table)
        plain(console, "slack: of the later event in the gated schedule; effective: at its robot's decision point "
                       "(braking with its own limits) — below 0 the robot stops and waits, even with no delay")
        if len(every) > len(rows):
            plain(console, f"… and {len(every) - len(rows)} more dependencies (the {len(rows)} with the least effective slack shown)")
    else:
        plain(console, "no dependencies between robots")
    rows = every
    end = propagate(fplan.graph).end
    nominal_end = max(nm.missions[-1].nominal_end for nm in fplan.nominals)
    broken = sum(d["broken"] for d in rows)
    plain(
        console,
        f"global mission: nominal end {nominal_end:.2f} s, gated end {end:.2f} s"
        + (f"; {late} mission(s) shorter than t_min" if late else "; every mission feasible")
        + (f"; {broken} dependency(ies) broken by the nominal schedule at the robots' decision points (robots will wait)"
           if broken else ""),
    )
    if strict and late:
        raise typer.Exit(1)


# --- simulate ---------------------------------------------------------------------------------


def _robot_table(result: FleetResult) -> Table:
    from rich import box
    from rich.table import Table

    from mecanum.report.tables import user_cell

    table = Table(title=f"Robots — policy {result.policy}", title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("robot", "missions", "nominal end s", "arrival s", "late s", "max δ s", "waits", "waited s", "messages"):
        table.add_column(col, justify="left" if col == "robot" else "right", no_wrap=True)
    waited = result.time_held()
    for name, run in zip(result.names, result.runs):
        arrival = run.outcome.arrival_times[-1]
        table.add_row(
            user_cell(name), str(len(run.plan.missions)), f"{run.plan.missions[-1].nominal_end:.2f}",
            f"{arrival:.2f}" if math.isfinite(arrival) else "—",
            ("≥ " if not run.completed else "") + f"{run.lateness:+.3f}", f"{run.outcome.max_delay:.3f}",
            str(sum(w.robot == name for w in result.waits)), f"{waited[name]:.2f}",
            str(sum(m.robot == name for m in result.messages)),
        )
    return table


def _global_line(result: FleetResult) -> str:
    arrival = result.arrival_time
    return (
        f"global mission: nominal end {result.nominal_end:.2f} s, arrival "
        + (f"{arrival:.2f} s" if math.isfinite(arrival) else "—")
        + f", lateness {'≥ ' if not result.completed else ''}{result.lateness:+.3f} s"
        + (", on time" if result.on_time() else ", late")
    )


def _separation_line(result: FleetResult) -> str:
    if len(result.runs) < 2:
        return "min separation: — (one robot)"
    t, a, b = result.min_separation_at
    ra, rb = result.footprint_radius[result.names.index(a)], result.footprint_radius[result.names.index(b)]
    line = (f"min separation {result.min_separation:.3f} m ({a} and {b} at {t:.2f} s; "
            f"footprints r_{a} + r_{b} = {ra + rb:.3f} m)")
    return line


def _report_run(console: Console, result: FleetResult) -> None:
    """The console report of one fleet run: robots, global mission, separation, messages, waits."""
    from mecanum.cli.common import plain

    console.print(_robot_table(result))
    plain(console, _global_line(result))
    if not result.completed:
        plain(console, "not completed (the lateness is a lower bound):", "bold yellow")
        for name, why in result.unfinished[:MAX_WAITS]:
            plain(console, f"  {name}: {why}", "bold red" if name in result.deadlock else "yellow")
        if len(result.unfinished) > MAX_WAITS:
            plain(console, f"  … and {len(result.unfinished) - MAX_WAITS} more (fleet_summary.json lists them all)")
    plain(console, _separation_line(result), "bold red" if result.collided else None)
    lost = sum(not math.isfinite(m.delivered) for m in result.messages)
    plain(console, f"messages: {len(result.messages)} delay message(s) sent" + (f", {lost} lost" if lost else ""))
    if result.policy == "reorder" or result.swaps:
        shown = "".join(f"\n  t = {sw.time:.2f} s, {sw.zone}: {sw.first} before {sw.then} "
                        f"(predicted gain {sw.predicted_gain:.2f} s)" for sw in result.swaps[:_SWAPS_SHOWN])
        more = f"\n  … {len(result.swaps) - _SWAPS_SHOWN} more in fleet_report.md" if len(result.swaps) > _SWAPS_SHOWN else ""
        plain(console, f"re-ordered: {len(result.swaps)} swap(s) of zone visits{shown}{more}")
    if result.waits:
        plain(console, f"waits: {len(result.waits)} (who waits for whom, at which gate)")
    for w in result.waits[:MAX_WAITS]:
        until = f"{w.until:.2f} s ({w.until - w.since:.2f} s)" if math.isfinite(w.until) else "the end (never released)"
        plain(console, f"  {w.robot} waits for {', '.join(w.waits_for)} at {w.gate}: from {w.since:.2f} s to {until}")
    if len(result.waits) > MAX_WAITS:
        plain(console, f"  … and {len(result.waits) - MAX_WAITS} more (fleet_summary.json lists them all)")
    for name, run in zip(result.names, result.runs):
        from mecanum.report.files import contact_lines

        for line in contact_lines(run):
            plain(console, f"{name}: {line}", "bold red")


#: Exit code of a fleet command whose run(s) failed: a deadlock or a collision (outputs are written).
EXIT_RUN_FAILED = 1


def _fail_runs(err: Console, lines: Sequence[str], what: str = "the run failed") -> None:
    """Say why the run(s) failed (a deadlock, a collision) and exit :data:`EXIT_RUN_FAILED`; the
    outputs are written first, so they can be read."""
    from mecanum.cli.common import plain

    plain(err, f"{what}:", "bold red")
    for line in lines[:MAX_WAITS]:
        plain(err, f"  {line}", "bold red")
    if len(lines) > MAX_WAITS:
        plain(err, f"  … and {len(lines) - MAX_WAITS} more")
    raise typer.Exit(EXIT_RUN_FAILED)


def simulate_fleet_cmd(
    console: Console, err: Console, scenario: str, out: Path, *, seed: int | None, policy: str | None,
    no_obstacles: bool, no_plots: bool, estimator: str | None, jerk: float | None, horizon: float | None,
    max_wheel_speed: float | None, bag: bool, trajectory: str = "auto",
) -> None:
    """``mecanum simulate`` on a fleet: the robots' table, the global mission, the min separation,
    the messages and who waited for whom; writes the fleet outputs
    (:data:`mecanum.report.fleet.files.FLEET_OUTPUTS`) together with ``simulate.manifest.json``;
    the trajectory as CSV or Parquet (``trajectory``: "csv", "parquet", "auto" — Parquet past
    :data:`~mecanum.report.fleet.files.PARQUET_FROM_ROWS` rows when pyarrow is installed)."""
    import importlib.util

    from mecanum.cli.common import fail, output_folder, plain, wrote

    if bag:
        fail(err, "--bag: not available for a fleet scenario yet (one bag per robot is not written); drop --bag")
    have_arrow = importlib.util.find_spec("pyarrow") is not None
    if trajectory == "parquet" and not have_arrow:
        fail(err, "--format parquet: needs pyarrow: pip install 'mecanum[parquet]'")
    fleet, fplan = load_fleet_checked(
        err, scenario, seed=seed, policy=policy, no_obstacles=no_obstacles, estimator=estimator, jerk=jerk,
        horizon=horizon, max_wheel_speed=max_wheel_speed,
    )
    from mecanum.report.fleet.files import FLEET_OUTPUTS

    with output_folder(err, out, "simulate", FLEET_OUTPUTS) as o:
        result = _run(err, fleet, fplan)
        header(console, fleet, fplan)
        _report_run(console, result)
        from mecanum.report.fleet.files import PARQUET_FROM_ROWS, trajectory_rows
        from mecanum.report.fleet.outputs import write_fleet_files

        rows = trajectory_rows(result)
        if trajectory == "auto":
            trajectory = "parquet" if rows > PARQUET_FROM_ROWS and have_arrow else "csv"
            if rows > PARQUET_FROM_ROWS and not have_arrow:
                plain(err, f"fleet_trajectory.csv: {rows:,} rows (about {rows * 100 / 1e6:,.0f} MB); pip install "
                           "'mecanum[parquet]' writes it as fleet_trajectory.parquet, several times smaller", "yellow")
        write_fleet_files(result, o.stage, plots=not no_plots, trajectory=trajectory)
    wrote(console, out, o.written)
    if result.failures:
        _fail_runs(err, result.failures)


# --- compare ----------------------------------------------------------------------------------


def compare_row(result: FleetResult) -> dict[str, Any]:
    """One policy's figures: global lateness (s), per-robot lateness (s) and its maximum, total
    wait at dependencies (s), messages sent, min separation (m), completed."""
    late = {n: float(r.lateness) for n, r in zip(result.names, result.runs)}
    top = max(late.values())
    latest = [n for n, v in late.items() if v >= top - 1e-9]  # every robot tied at the most: none is "the latest"
    return {
        "policy": result.policy,
        "lateness": float(result.lateness),
        "arrival_time": float(result.arrival_time) if math.isfinite(result.arrival_time) else None,
        "completed": bool(result.completed),
        "on_time": bool(result.on_time()),
        "robot_lateness": late,
        "max_robot_lateness": top,
        "latest_robot": None if len(latest) == len(late) > 1 else ", ".join(latest),
        "total_wait": float(sum(result.time_held().values())),
        "waits": len(result.waits),
        "messages": len(result.messages),
        "min_separation": float(result.min_separation) if math.isfinite(result.min_separation) else None,
        "failures": list(result.failures),
    }


def _compare_markdown(fleet: FleetScenario, rows: list[dict[str, Any]]) -> str:
    from mecanum.report.markdown import md_text

    lines = [
        f"# Fleet policies compared — {md_text(fleet.name)}",
        "",
        f"Seed {fleet.seed}, {len(fleet.robots)} robot(s). Lateness of the global mission and the latest robot's, "
        "total time robots were held at dependencies, delay messages sent, smallest centre distance of any pair.",
        "",
        "| policy | global lateness (s) | max robot lateness (s) | latest robot | total wait (s) | messages | min separation (m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        sep = "—" if r["min_separation"] is None else f"{r['min_separation']:.3f}"
        lines.append(
            f"| {r['policy']} | {'≥ ' if not r['completed'] else ''}{r['lateness']:+.3f} | {r['max_robot_lateness']:+.3f} | "
            f"{md_text(r['latest_robot'] or 'all tie')} | {r['total_wait']:.2f} | {r['messages']} | {sep} |"
        )
    return "\n".join(lines) + "\n"


def compare_fleet_cmd(console: Console, err: Console, scenario: str, out: Path, *, seed: int | None, no_plots: bool) -> None:
    """``mecanum compare`` on a fleet: every fleet policy on the same seed; prints one table, writes
    ``compare.json``, ``compare.md`` and (unless ``--no-plots``) ``compare.png``."""
    from rich import box
    from rich.table import Table

    from mecanum.cli.common import output_folder, plain, wrote
    from mecanum.fleet.scenario import FLEET_POLICIES

    fleet, fplan = load_fleet_checked(err, scenario, seed=seed)
    with output_folder(err, out, "compare", COMPARE_FILES) as o:
        results = [_run(err, fleet, fplan, policy=p) for p in FLEET_POLICIES]
        rows = [compare_row(r) for r in results]
        header(console, fleet, fplan)
        table = Table(title="Same fleet and seed — lateness, wait in s; separation in m", title_justify="left",
                      box=box.SIMPLE_HEAD)
        for col in ("policy", "global late", "max robot late", "latest", "total wait", "messages", "min separation"):
            table.add_column(col, justify="left" if col in ("policy", "latest") else "right", no_wrap=True)
        from rich.text import Text

        for r in rows:
            table.add_row(
                r["policy"], ("≥ " if not r["completed"] else "") + f"{r['lateness']:+.3f}", f"{r['max_robot_lateness']:+.3f}",
                Text(r["latest_robot"] or "all tie"), f"{r['total_wait']:.2f}", str(r["messages"]),
                "—" if r["min_separation"] is None else f"{r['min_separation']:.3f}",
            )
        console.print(table)
        for res in results:
            if res.collided:
                plain(console, f"{res.policy}: {_separation_line(res)}", "bold red")
        from mecanum.report.files import write_json, write_text_atomic

        write_json(o.stage / "compare.json", {"scenario": fleet.name, "fleet": True, "seed": fleet.seed,
                                               "robots": list(fleet.names), "policies": rows})
        write_text_atomic(o.stage / "compare.md", _compare_markdown(fleet, rows))
        if not no_plots:
            from mecanum.report.figures import save_figure
            from mecanum.report.fleet.figures import fleet_compare_figure

            save_figure(fleet_compare_figure(results), o.stage / "compare.png")
    wrote(console, out, o.written)
    failed = [f"{res.policy}: {line}" for res in results for line in res.failures]
    if failed:
        _fail_runs(err, failed, "a policy's run failed")


# --- montecarlo -------------------------------------------------------------------------------


def _robot_rows(batches: dict[str, FleetBatchResult], tolerance: float) -> list[dict[str, Any]]:
    """Per robot and policy: share of runs in which the robot's own missions ended on time and its
    mean time held at zone gates and at hand-offs (s)."""
    import numpy as np

    rows = []
    for label, b in batches.items():
        on = b.robots_on_time(tolerance)
        for i, name in enumerate(b.robots):
            rows.append({
                "policy": label, "robot": name,
                "on_time": float(np.mean(on[:, i])) if len(b) else None,
                "mean_lateness": float(np.mean(b.robot_lateness[:, i])) if len(b) else None,
                "mean_zone_wait": float(np.mean(b.zone_wait[:, i])) if len(b) else None,
                "mean_handoff_wait": float(np.mean(b.handoff_wait[:, i])) if len(b) else None,
            })
    return rows


def montecarlo_fleet_cmd(
    console: Console, err: Console, scenario: str, out: Path, *, runs: int, policy: str | None, seed: int | None,
    tolerance: float | None, no_plots: bool, estimator: str | None, jerk: float | None, horizon: float | None,
    max_wheel_speed: float | None, workers: int = 1, scheduler: str | None = None, block: int = 25,
) -> None:
    """``mecanum montecarlo`` on a fleet: ``runs`` seeds under each policy (``--policy``: only that
    one); prints the on-time probability per policy, per robot, zone waits and collisions; writes
    ``montecarlo.json``, ``montecarlo.md`` (the tables) and ``montecarlo_runs.csv`` (one row per
    policy and seed). Runs go one after another, ``workers`` threads tracking each run's robots —
    or, with ``scheduler``, as Dask tasks of ``block`` runs on that cluster (the same figures, bit
    for bit)."""
    from mecanum.cli.common import check_seed, fail, lean_cache_loads, output_folder, plain, wrote

    fleet, fplan = load_fleet_checked(
        err, scenario, seed=seed, policy=policy, estimator=estimator, jerk=jerk, horizon=horizon,
        max_wheel_speed=max_wheel_speed,
    )
    check_seed(err, fleet.seed, runs, "--seed" if seed is not None else "seed (the scenario's)")
    from mecanum.fleet.scenario import FLEET_POLICIES
    from mecanum.model.metrics import ON_TIME_TOLERANCE

    tol = ON_TIME_TOLERANCE if tolerance is None else tolerance
    policies = (policy,) if policy is not None else FLEET_POLICIES
    with output_folder(err, out, "montecarlo", MONTECARLO_FILES) as o:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        batches: dict[str, FleetBatchResult] = {}
        if scheduler is not None:
            from mecanum.cli.common import batches_on_dask

            found = batches_on_dask(err, scheduler, {p: fleet.with_changes(policy=p) for p in policies}, runs, block)
            batches = {p: found[p] for p in policies}  # type: ignore[misc]
        else:
            lean_cache_loads()
            from mecanum.fleet.tracking import simulate_fleet_batch

            seeds = range(fleet.seed, fleet.seed + runs)
            with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                          console=err, transient=True) as bar:
                for p in policies:
                    task = bar.add_task(f"simulating ({p})", total=runs)
                    batches[p] = simulate_fleet_batch(
                        fleet, seeds, policy=p, workers=workers,
                        progress=lambda done, total, task=task: bar.update(task, completed=done))  # type: ignore[misc]
        for p, b in batches.items():
            for failure in b.failures:
                plain(err, f"{p}: run with seed {failure.seed} failed, left out: {failure.reason}", "yellow")
        if all(len(b) == 0 for b in batches.values()):
            first = next(b.failures[0] for b in batches.values() if b.failures)
            fail(err, f"every run failed; the first: seed {first.seed}: {first.reason}")
        header(console, fleet, fplan)
        _print_batches(console, batches, tol, runs)
        _write_batches(o.stage, fleet, batches, tol, runs)
        if not no_plots:
            from mecanum.report.figures import save_figure
            from mecanum.report.fleet.figures import fleet_montecarlo_figure

            save_figure(fleet_montecarlo_figure(batches, tol), o.stage / "montecarlo.png")
    wrote(console, out, o.written)
    import numpy as np

    failed = [f"{p}: seed {int(b.seeds[k])}: " + ("deadlock" if b.deadlock[k] else "") +
              (" and " if b.deadlock[k] and b.collision[k] else "") + ("collision" if b.collision[k] else "")
              for p, b in batches.items() for k in np.flatnonzero(b.deadlock | b.collision).tolist()]
    if failed:
        _fail_runs(err, failed, f"{len(failed)} run(s) failed (simulate the seed to see why)")


def _print_batches(console: Console, batches: dict[str, FleetBatchResult], tol: float, runs: int) -> None:
    from rich import box
    from rich.table import Table
    from rich.text import Text

    from mecanum.cli.common import plain
    from mecanum.report.fleet.files import fleet_batch_rows

    def pct(x: float | None) -> str:
        return "—" if x is None else f"{100 * x:.1f} %"

    def num(x: float | None, fmt: str) -> str:
        return "—" if x is None else format(x, fmt)

    table = Table(title=f"Monte Carlo — {runs} runs per policy, global mission on time ≤ {tol:g} s", title_justify="left",
                  box=box.SIMPLE_HEAD)
    for col in ("policy", "runs", "on time", "mean late s", "p95 late s", "zone wait s", "hand-off wait s",
                "unreleased", "collisions", "deadlocks", "unfinished"):
        table.add_column(col, justify="left" if col == "policy" else "right", no_wrap=col == "policy")
    for r in fleet_batch_rows(batches, tol):
        table.add_row(r["label"], str(r["runs"]), pct(r["on_time"]), num(r["mean_lateness"], "+.3f"),
                      num(r["p95_lateness"], "+.3f"), num(r["mean_zone_wait"], ".3f"),
                      num(r["mean_handoff_wait"], ".3f"), Text(str(r["unreleased"]), "yellow" if r["unreleased"] else ""),
                      Text(str(r["collisions"]), "bold red" if r["collisions"] else ""),
                      Text(str(r["deadlocks"]), "bold red" if r["deadlocks"] else ""), str(r["unfinished"]))
    console.print(table)
    robots = Table(title="Per robot — its own missions on time / mean time held at zones + at hand-offs (s)",
                   title_justify="left",
                   box=box.SIMPLE_HEAD)
    robots.add_column("robot", no_wrap=True)
    for p in batches:
        robots.add_column(p, justify="right", no_wrap=True)
    per = _robot_rows(batches, tol)
    names = next(iter(batches.values())).robots
    for name in names:
        cells = []
        for p in batches:
            row = next(r for r in per if r["policy"] == p and r["robot"] == name)
            cells.append(f"{pct(row['on_time'])} / {num(row['mean_zone_wait'], '.2f')} + "
                         f"{num(row['mean_handoff_wait'], '.2f')}")
        robots.add_row(Text(name), *cells)
    console.print(robots)
    hit = sum(int(b.collision.sum()) for b in batches.values())
    if hit:
        plain(console, f"{hit} run(s) had two footprints overlapping", "bold red")
    stuck = sum(int(b.deadlock.sum()) for b in batches.values())
    if stuck:
        plain(console, f"{stuck} run(s) ended in a deadlock", "bold red")


def _write_batches(stage: Path, fleet: FleetScenario, batches: dict[str, FleetBatchResult], tol: float, runs: int) -> None:
    import csv
    import io

    from mecanum.report.files import write_json, write_text_atomic
    from mecanum.report.fleet.files import fleet_batch_rows, fleet_batch_table
    from mecanum.report.markdown import md_text

    per = _robot_rows(batches, tol)
    write_json(stage / "montecarlo.json", {
        "scenario": fleet.name, "fleet": True, "seed": fleet.seed, "runs": runs, "tolerance": tol,
        "robots": list(fleet.names), "policies": fleet_batch_rows(batches, tol), "per_robot": per,
        "failures": [{"policy": p, "seed": f.seed, "reason": f.reason} for p, b in batches.items() for f in b.failures],
    })
    lines = [f"# Fleet Monte Carlo — {md_text(fleet.name)}", "",
             f"{runs} runs per policy (seeds {fleet.seed} … {fleet.seed + runs - 1}); on time: at most {tol:g} s late.", "",
             fleet_batch_table(batches, tol), "## Per robot", "",
             "| policy | robot | on time (%) | mean lateness (s) | mean zone wait (s) | mean hand-off wait (s) |",
             "|---|---|---|---|---|---|"]
    for r in per:
        on = "—" if r["on_time"] is None else f"{100 * r['on_time']:.1f}"
        late = "—" if r["mean_lateness"] is None else f"{r['mean_lateness']:+.3f}"
        wait = "—" if r["mean_zone_wait"] is None else f"{r['mean_zone_wait']:.3f}"
        hand = "—" if r["mean_handoff_wait"] is None else f"{r['mean_handoff_wait']:.3f}"
        lines.append(f"| {r['policy']} | {md_text(r['robot'])} | {on} | {late} | {wait} | {hand} |")
    write_text_atomic(stage / "montecarlo.md", "\n".join(lines) + "\n")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(("policy", "seed", "lateness", "completed", "on_time", "min_separation", "collision", "deadlock", "messages",
                "zone_wait", "handoff_wait", "unreleased"))
    for p, b in batches.items():
        on = b.on_time(tol)
        for k in range(len(b)):
            w.writerow((p, int(b.seeds[k]), repr(float(b.lateness[k])), int(b.completed[k]), int(on[k]),
                        repr(float(b.min_separation[k])), int(b.collision[k]), int(b.deadlock[k]), int(b.messages[k]),
                        repr(float(b.zone_wait[k].sum())), repr(float(b.handoff_wait[k].sum())), int(b.unreleased[k])))
    write_text_atomic(stage / "montecarlo_runs.csv", buf.getvalue())


# --- animate ----------------------------------------------------------------------------------


def animate_fleet_cmd(
    console: Console, err: Console, scenario: str, out: Path, *, fps: float, speed: float, width: int, height: int,
    max_frames: int | None, seed: int | None, policy: str | None, no_obstacles: bool,
) -> None:
    """``mecanum animate`` on a fleet: every robot on one figure (paths, zones, footprints coloured
    by robot, waiting robots marked with a line to the robot they wait for), streamed to a GIF."""
    from mecanum.cli.common import fail, output_folder, plain
    from mecanum.report.animation import frame_count

    fleet, fplan = load_fleet_checked(err, scenario, seed=seed, policy=policy, no_obstacles=no_obstacles)
    if max_frames is None:
        max_frames = min(r.scenario.budget.max_frames for r in fleet.robots)

    def over_budget(n: int, span: float, what: str) -> None:
        fail(
            err,
            f"--max-frames: the GIF needs {what}{n:,} frames ({span:g} s of the run at --fps {fps:g} and "
            f"--speed {speed:g}), more than --max-frames {max_frames:,}; raise --speed, lower --fps or raise --max-frames",
        )

    t0 = min(nm.missions[0].nominal_start for nm in fplan.nominals)
    shortest = max(nm.end_time for nm in fplan.nominals) - t0
    if fleet.horizon is not None:
        shortest = min(shortest, fleet.horizon)
    if frame_count(shortest, fps, speed) > max_frames:
        over_budget(frame_count(shortest, fps, speed), shortest, "at least ")
    with output_folder(err, out.parent, None, (out.name,)) as o:
        result = _run(err, fleet, fplan)
        from mecanum.report.fleet.animation import fleet_span

        a, b = fleet_span(result)
        n = frame_count(b - a, fps, speed)
        if n > max_frames:
            over_budget(n, b - a, "")
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from mecanum.report.fleet.animation import animate_fleet

        if result.collided:
            plain(console, _separation_line(result), "bold red")
        with Progress(TextColumn("rendering"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err,
                      transient=True) as bar:
            task = bar.add_task("frames", total=n)
            animate_fleet(result, o.stage / out.name, fps=fps, speed=speed, width=width, height=height,
                          max_frames=max_frames, progress=lambda i, total: bar.update(task, completed=i + 1))
    plain(console, f"wrote {out}: {n} frames, {width}x{height} px, {fps:g} fps, {speed:g}x, {len(result.runs)} robots")
