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
from rich.table import Table

from .metrics import PAPER_TABLE2
from .simulation import SimulationResult

__all__ = [
    "summary",
    "mission_table",
    "table2",
    "write_text_atomic",
    "write_summary",
    "write_trajectory_csv",
    "TRAJECTORY_COLUMNS",
]

#: Columns of ``trajectory.csv``: time (s), poses (m, m, rad) and wheel speeds (rad/s).
TRAJECTORY_COLUMNS = (
    "time",
    "ref_x", "ref_y", "ref_theta",
    "x", "y", "theta",
    "meas_x", "meas_y", "meas_theta",
    "w_fl", "w_fr", "w_rl", "w_rr",
)


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def summary(result: SimulationResult) -> dict[str, Any]:
    """The run summary as a JSON-ready dict (times in s, distances in m, speeds in m/s)."""
    arrivals = result.arrival_times()
    missions = []
    for pm, arrival in zip(result.plan.missions, arrivals):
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
                "position_error_at_arrival": goal_error,
            }
        )
    sc = result.scenario

    def stats(against: str) -> dict[str, Any]:
        st = result.tracking_statistics(against)
        return {"mean_abs": list(st.mean_abs), "std_abs": list(st.std_abs), "max_abs": list(st.max_abs)}

    return {
        "scenario": sc.name,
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
        "peak_wheel_speed": float(np.max(np.abs(result.wheel_speeds))),
    }


def mission_table(result: SimulationResult) -> Table:
    """Per mission: distance, duration, t_min, cruise speed, nominal start/end and arrival."""
    table = Table(title="Missions", title_justify="left")
    for col in ("mission", "dist m", "dur s", "t_min s", "v_c m/s", "start s", "end s", "arrive s"):
        table.add_column(col, justify="left" if col == "mission" else "right", no_wrap=True)
    for pm, arrival in zip(result.plan.missions, result.arrival_times()):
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
        )
    return table


def table2(result: SimulationResult) -> Table:
    """The paper's Table 2 beside ours (against the true state and against the measurement)."""
    ours = result.tracking_statistics("state")
    meas = result.tracking_statistics("measurement")
    table = Table(title="Table 2 — |e| = |y_ref − x| (m, m, rad)", title_justify="left")
    for col in ("error", "m ours", "m paper", "s ours", "s paper", "m vs Y", "s vs Y"):
        table.add_column(col, justify="left" if col == "error" else "right", no_wrap=True)
    for i, name in enumerate(("e_x", "e_y", "e_θ")):
        table.add_row(
            name,
            f"{ours.mean_abs[i]:.2e}",
            f"{PAPER_TABLE2.mean_abs[i]:.1e}",
            f"{ours.std_abs[i]:.2e}",
            f"{PAPER_TABLE2.std_abs[i]:.1e}",
            f"{meas.mean_abs[i]:.2e}",
            f"{meas.std_abs[i]:.2e}",
        )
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
        (result.time, result.reference_pose, result.state, result.measurement, result.wheel_speeds)
    )
    buf = io.StringIO()
    np.savetxt(buf, data, fmt="%.17g", delimiter=",", header=",".join(TRAJECTORY_COLUMNS), comments="")
    return write_text_atomic(path, buf.getvalue())
