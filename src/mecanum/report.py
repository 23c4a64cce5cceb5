"""Report layer: tables, ``summary.json`` and ``trajectory.csv`` from a simulation result.

Files are written atomically (to a temporary file in the same folder, then renamed), so an interrupted
run never leaves a half-written output.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from rich import box
from rich.table import Table

from .metrics import PAPER_TABLE2
from .missions import NominalPlan
from .simulation import SimulationResult

__all__ = [
    "summary",
    "mission_table",
    "table2",
    "obstacle_table",
    "plan_table",
    "compare_row",
    "compare_table",
    "write_text_atomic",
    "write_summary",
    "write_trajectory_csv",
    "TRAJECTORY_COLUMNS",
]

#: Columns of ``trajectory.csv``: time (s), poses (m, m, rad), wheel speeds (rad/s), reference
#: progress (m), delay δ of the reference and of the robot (s).
TRAJECTORY_COLUMNS = (
    "time",
    "ref_x", "ref_y", "ref_theta",
    "x", "y", "theta",
    "meas_x", "meas_y", "meas_theta",
    "w_fl", "w_fr", "w_rl", "w_rr",
    "progress", "delay", "robot_delay",
)


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def summary(result: SimulationResult) -> dict[str, Any]:
    """The run summary as a JSON-ready dict (times in s, distances in m, speeds in m/s)."""
    arrivals = result.arrival_times()
    lateness = result.delays_at_arrival()
    missions = []
    for pm, arrival, late in zip(result.plan.missions, arrivals, lateness):
        k = None if arrival is None else int(np.searchsorted(result.time, arrival))
        goal_error = None
        if k is not None:
            goal_error = float(math.hypot(*(np.asarray(pm.mission.goal) - result.state[k, :2])))
        missions.append(
            {
                "name": pm.mission.name,
                "start": list(pm.mission.start),
                "goal": list(pm.mission.goal),
                "distance": pm.mission.distance,
                "duration": pm.mission.duration,
                "t_min": pm.t_min,
                "slack": pm.slack,
                "feasible": pm.feasible,
                "cruise_speed": pm.cruise_speed,
                "nominal_start": pm.nominal_start,
                "nominal_end": pm.nominal_end,
                "planned_start": pm.planned_start,
                "planned_end": pm.planned_end,
                "arrival_time": arrival,
                "delay_at_arrival": late,
                "position_error_at_arrival": goal_error,
            }
        )
    sc = result.scenario

    def stats(against: str) -> dict[str, Any]:
        st = result.tracking_statistics(against)
        return {"mean_abs": list(st.mean_abs), "std_abs": list(st.std_abs), "max_abs": list(st.max_abs)}

    return {
        "scenario": sc.name,
        "policy": result.policy,
        "seed": sc.seed,
        "sample_time": sc.controller.sample_time,
        "samples": int(result.time.size),
        "start_time": float(result.time[0]),
        "end_time": float(result.time[-1]),
        "completed": result.completed,
        "missions": missions,
        "tracking_error": {
            **stats("state"),
            "against": "true state",
            "units": ["m", "m", "rad"],
            "measurement": stats("measurement"),
        },
        "paper_table2": {"mean_abs": list(PAPER_TABLE2.mean_abs), "std_abs": list(PAPER_TABLE2.std_abs)},
        "delay": {
            "max": float(np.max(result.delay)),
            "final": result.final_delay,
            "max_robot": float(np.max(result.robot_delay)),
            "units": "s",
        },
        "global_mission": {
            "nominal_end": result.plan.missions[-1].nominal_end,
            "arrival_time": arrivals[-1],
            "lateness": result.lateness,
        },
        "obstacles": [
            {
                "name": o.name,
                "met_at": o.met_at,
                "peak_delay": o.peak_delay,
                "peak_at": o.peak_at,
                "compensated_at": o.compensated_at,
            }
            for o in result.obstacle_delays()
        ],
        "events": [
            {"time": e.time, "kind": e.kind, "obstacles": list(e.obstacles), "progress": e.progress, "delay": e.delay}
            for e in result.events
        ],
        "min_clearance": _num(float(np.min(result.clearance))),
        "peak_speed": result.peak_speed,
        "effort": result.effort,
        "peak_wheel_speed": float(np.max(np.abs(result.wheel_speeds))),
    }


def mission_table(result: SimulationResult) -> Table:
    """Per mission: distance, duration, t_min, cruise speed, nominal start/end and arrival."""
    table = Table(title="Missions", title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("mission", "dist m", "dur s", "t_min s", "v_c m/s", "start s", "end s", "arrive s", "late s"):
        table.add_column(col, justify="left" if col == "mission" else "right", no_wrap=True)
    for pm, arrival, late in zip(result.plan.missions, result.arrival_times(), result.delays_at_arrival()):
        flag = "" if pm.feasible else " [red](< t_min)[/red]"
        table.add_row(
            pm.mission.name,
            f"{pm.mission.distance:.3f}",
            f"{pm.mission.duration:.3f}{flag}",
            f"{pm.t_min:.3f}",
            f"{pm.cruise_speed:.4f}",
            f"{pm.nominal_start:.2f}",
            f"{pm.nominal_end:.2f}",
            "—" if arrival is None else f"{arrival:.2f}",
            "—" if late is None else f"{late:.2f}",
        )
    return table


def plan_table(nominal: NominalPlan) -> Table:
    """The nominal plan: per mission distance, duration, t_min, slack, cruise speed and times; a
    mission shorter than its t_min is marked with the delay it causes."""
    table = Table(title="Plan", title_justify="left", box=box.SIMPLE_HEAD)
    cols = ("mission", "dist m", "dur s", "t_min s", "slack s", "v_c m/s", "start s", "end s", "plan end s", "")
    for col in cols:
        table.add_column(col, justify="left" if col in ("mission", "") else "right", no_wrap=True)
    for pm in nominal.missions:
        mark = "" if pm.feasible else f"[bold red]INFEASIBLE: +{pm.planned_end - pm.nominal_end:.2f} s late[/bold red]"
        if pm.feasible and pm.planned_delay > 1e-9:
            mark = f"[yellow]starts late: +{pm.planned_delay:.2f} s[/yellow]"
        table.add_row(
            pm.mission.name,
            f"{pm.mission.distance:.3f}",
            f"{pm.mission.duration:.3f}",
            f"{pm.t_min:.3f}",
            f"{pm.slack:+.3f}",
            f"{pm.cruise_speed:.4f}",
            f"{pm.nominal_start:.2f}",
            f"{pm.nominal_end:.2f}",
            f"{pm.planned_end:.2f}",
            mark,
        )
    return table


def obstacle_table(result: SimulationResult) -> Table:
    """Per obstacle: when it was met, the peak delay and when the delay was compensated."""
    table = Table(title=f"Obstacles — policy {result.policy}", title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("obstacle", "met s", "peak delay s", "at s", "compensated s"):
        table.add_column(col, justify="left" if col == "obstacle" else "right", no_wrap=True)
    for o in result.obstacle_delays():
        table.add_row(
            o.name,
            "not met" if o.met_at is None else f"{o.met_at:.2f}",
            f"{o.peak_delay:.3f}",
            "—" if o.peak_at is None else f"{o.peak_at:.2f}",
            "no" if o.compensated_at is None else f"{o.compensated_at:.2f}",
        )
    return table


def compare_row(result: SimulationResult) -> dict[str, Any]:
    """The figures ``mecanum compare`` shows for one run (s, m/s, rad²/s)."""
    return {
        "policy": result.policy,
        "final_delay": result.final_delay,
        "max_delay": float(np.max(result.delay)),
        "nominal_end": result.plan.missions[-1].nominal_end,
        "end": result.arrival_times()[-1],
        "lateness": result.lateness,
        "peak_speed": result.peak_speed,
        "effort": result.effort,
        "tracking_mean_abs": list(result.tracking_statistics().mean_abs),
    }


def compare_table(rows: list[dict[str, Any]]) -> Table:
    """One row per policy, from :func:`compare_row`."""
    table = Table(title="Reconfiguration policies", title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("policy", "final δ s", "max δ s", "end s", "vs nominal s", "peak v m/s", "∫‖u‖²dt rad²/s"):
        table.add_column(col, justify="left" if col == "policy" else "right", no_wrap=True)
    for r in rows:
        table.add_row(
            r["policy"],
            f"{r['final_delay']:.3f}",
            f"{r['max_delay']:.3f}",
            "—" if r["end"] is None else f"{r['end']:.2f}",
            f"{r['lateness']:+.2f}",
            f"{r['peak_speed']:.3f}",
            f"{r['effort']:.0f}",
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


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file in the same folder, then rename."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def write_summary(result: SimulationResult, path: str | Path) -> Path:
    """Write :func:`summary` as JSON to ``path``."""
    return write_text_atomic(path, json.dumps(summary(result), indent=2, allow_nan=False) + "\n")


def write_trajectory_csv(result: SimulationResult, path: str | Path) -> Path:
    """Write one row per sample with the columns :data:`TRAJECTORY_COLUMNS`."""
    data = np.column_stack(
        (
            result.time,
            result.reference_pose,
            result.state,
            result.measurement,
            result.wheel_speeds,
            result.progress,
            result.delay,
            result.robot_delay,
        )
    )
    buf = io.StringIO()
    np.savetxt(buf, data, fmt="%.17g", delimiter=",", header=",".join(TRAJECTORY_COLUMNS), comments="")
    return write_text_atomic(path, buf.getvalue())
