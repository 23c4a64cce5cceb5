"""Report layer: the tables the command line prints (rich)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rich import box
from rich.table import Table
from rich.text import Text

from mecanum.model.metrics import PAPER_TABLE2
from mecanum.report.files import compensated_text

if TYPE_CHECKING:
    from mecanum.model.missions import NominalPlan
    from mecanum.sim.simulate import BatchResult, SimulationResult

__all__ = ["user_cell", "mission_table", "plan_table", "obstacle_table", "compare_table", "table2", "montecarlo_table"]


def user_cell(text: str) -> Text:
    """A table cell holding user text (a name) literally: never read as console markup."""
    return Text(str(text))


def mission_table(result: SimulationResult) -> Table:
    """Per mission: distance, duration, t_min, cruise speed, nominal start/end and arrival — the
    reference's arrival time (s), shown only when the robot itself reached the goal (within the
    goal tolerance); "not reached" when it did not."""
    table = Table(title="Missions", title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("mission", "dist m", "dur s", "t_min s", "v_c m/s", "start s", "end s", "arrive s", "late s"):
        table.add_column(col, justify="left" if col == "mission" else "right", no_wrap=True)
    for pm, arrival, late, ok in zip(result.plan.missions, result.arrival_times(), result.delays_at_arrival(),
                                     result.reached()):
        flag = "" if pm.feasible else " [red](< t_min)[/red]"
        if not ok:
            arrival = late = None
        table.add_row(
            user_cell(pm.mission.name),
            f"{pm.mission.distance:.3f}",
            f"{pm.mission.duration:.3f}{flag}",
            f"{pm.t_min:.3f}",
            f"{pm.cruise_speed:.4f}",
            f"{pm.nominal_start:.2f}",
            f"{pm.nominal_end:.2f}",
            ("—" if ok else "[bold yellow]not reached[/bold yellow]") if arrival is None else f"{arrival:.2f}",
            "—" if late is None else f"{late:.2f}",
        )
    return table


def plan_table(nominal: NominalPlan) -> Table:
    """The nominal plan: per mission distance, duration, speed limit (``*``: lowered by the
    wheel-speed limit), t_min, slack, cruise speed and times; a mission shorter than its t_min is
    marked with the delay it causes."""
    table = Table(title="Plan", title_justify="left", box=box.SIMPLE_HEAD)
    cols = ("mission", "dist m", "dur s", "v_max m/s", "t_min s", "slack s", "v_c m/s", "start s", "end s", "plan end s", "")
    for col in cols:
        table.add_column(col, justify="left" if col in ("mission", "") else "right", no_wrap=True)
    for pm in nominal.missions:
        mark = "" if pm.feasible else f"[bold red]INFEASIBLE: +{pm.planned_end - pm.nominal_end:.2f} s late[/bold red]"
        if pm.feasible and pm.planned_delay > 1e-9:
            mark = f"[yellow]starts late: +{pm.planned_delay:.2f} s[/yellow]"
        table.add_row(
            user_cell(pm.mission.name),
            f"{pm.mission.distance:.3f}",
            f"{pm.mission.duration:.3f}",
            f"{pm.limits.v_max:.4f}" + ("*" if pm.limits.v_max < nominal.limits.v_max else ""),
            f"{pm.t_min:.3f}",
            f"{pm.slack:+.3f}",
            f"{pm.cruise_speed:.4f}",
            f"{pm.nominal_start:.2f}",
            f"{pm.nominal_end:.2f}",
            f"{pm.planned_end:.2f}",
            mark,
        )
    if any(pm.limits.v_max < nominal.limits.v_max for pm in nominal.missions):
        table.caption = (f"* v_max lowered from {nominal.limits.v_max:g} m/s by the wheel-speed limit "
                         "(the slowest direction of that leg)")
        table.caption_justify = "left"
    return table


def obstacle_table(result: SimulationResult) -> Table:
    """Per obstacle: when it was met, the peak delay and when the delay was compensated."""
    table = Table(title=f"Obstacles — policy {result.policy}", title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("obstacle", "met s", "peak delay s", "at s", "compensated s"):
        table.add_column(col, justify="left" if col == "obstacle" else "right", no_wrap=True)
    for o in result.obstacle_delays():
        table.add_row(
            user_cell(o.name),
            "not met" if o.met_at is None else f"{o.met_at:.2f}",
            f"{o.peak_delay:.3f}",
            "—" if o.peak_at is None else f"{o.peak_at:.2f}",
            compensated_text(o),
        )
    return table


def compare_table(rows: list[dict[str, Any]]) -> Table:
    """One row per run, from :func:`compare_row`."""
    table = Table(
        title="Same scenario and seed — δ, end, lateness in s; peak v in m/s; effort ∫‖u‖²dt in rad²/s; m in mm",
        title_justify="left",
        box=box.SIMPLE_HEAD,
    )
    cols = ("run", "final δ", "max δ", "end", "late", "peak v", "effort", "m_x", "m_y", "saturated %")
    for col in cols:
        table.add_column(col, justify="left" if col == "run" else "right", no_wrap=True)
    for r in rows:
        table.add_row(
            user_cell(r["label"]),
            f"{r['final_delay']:.3f}",
            f"{r['max_delay']:.3f}",
            "—" if r["end"] is None else f"{r['end']:.2f}",
            f"{r['lateness']:+.2f}",
            f"{r['peak_speed']:.3f}",
            f"{r['effort']:.0f}",
            f"{1000 * r['tracking_mean_abs'][0]:.2f}",
            f"{1000 * r['tracking_mean_abs'][1]:.2f}",
            f"{100 * r['saturated_fraction']:.1f}",
        )
    return table


def table2(result: SimulationResult, *, paper: bool | None = None) -> Table:
    """Table 2 (against the true state and against the measurement), beside the paper's when
    ``paper`` (default: for the built-in paper scenarios)."""
    if paper is None:
        paper = result.scenario.name in ("paper", "paper-clear")
    ours = result.tracking_statistics("state")
    meas = result.tracking_statistics("measurement")
    table = Table(title="Table 2 — |e| = |y_ref − x| (m, m, rad)", title_justify="left", box=box.SIMPLE_HEAD)
    cols = ["error", "m ours"] + (["m paper"] if paper else []) + ["s ours"] + (["s paper"] if paper else [])
    for col in cols + ["m vs Y", "s vs Y"]:
        table.add_column(col, justify="left" if col == "error" else "right", no_wrap=True)
    for i, name in enumerate(("e_x", "e_y", "e_θ")):
        row = [name, f"{ours.mean_abs[i]:.2e}"]
        row += [f"{PAPER_TABLE2.mean_abs[i]:.1e}"] if paper else []
        row += [f"{ours.std_abs[i]:.2e}"]
        row += [f"{PAPER_TABLE2.std_abs[i]:.1e}"] if paper else []
        table.add_row(*row, f"{meas.mean_abs[i]:.2e}", f"{meas.std_abs[i]:.2e}")
    return table


def montecarlo_table(batch: BatchResult, stats: dict[str, Any]) -> Table:
    """On-time probabilities, delay percentiles (s) and Table 2 across runs (m, m, rad)."""
    table = Table(
        title=f"Monte Carlo — {stats['runs']} runs, policy {batch.policy}, on time ≤ {stats['tolerance']:g} s"
        + (f" (the robot within {batch.scenario.goal_tolerance:g} m of the goal)"
           if stats.get("on_time_basis") == "robot" else " (the reference at the goal)"),
        title_justify="left",
        box=box.SIMPLE_HEAD,
    )
    table.add_column("figure", no_wrap=True)
    table.add_column("value", justify="right", no_wrap=True)
    table.add_row("global mission on time", f"{100 * stats['on_time']:.1f} %")
    if stats["completed"] < 1.0:
        table.add_row("  finished within the horizon", f"{100 * stats['completed']:.1f} %")
    for m, p in zip(batch.scenario.global_mission.missions, stats["missions_on_time"]):
        table.add_row(user_cell(f"  {m.name} on time"), f"{100 * p:.1f} %")
    for key, label in (("lateness", "lateness"), ("final_delay", "final delay")):
        q = stats[key]
        table.add_row(
            f"{label} p50 / p90 / p99 / max",
            f"{q['p50']:.3f} / {q['p90']:.3f} / {q['p99']:.3f} / {q['max']:.3f} s",
        )
    from mecanum.model.sensors import CircleObstacle
    from mecanum.report.files import contact_count

    hit = contact_count(batch)
    if hit or any(isinstance(o, CircleObstacle) for o in batch.scenario.obstacles):
        table.add_row("runs with contact (an obstacle touched)", f"{hit} of {len(batch)}")
    t2 = stats["table2"]
    for i, name in enumerate(("e_x", "e_y", "e_θ")):
        table.add_row(
            f"m, s of |{name}| (mean ± std over runs)",
            f"{t2['mean_abs_mean'][i]:.2e} ± {t2['mean_abs_std'][i]:.1e}, {t2['std_abs_mean'][i]:.2e} ± {t2['std_abs_std'][i]:.1e}",
        )
    return table
