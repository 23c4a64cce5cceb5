"""Report layer: ``summary.json``, ``trajectory.csv`` and ``compare.json`` from simulation results.

Files are written atomically (to a temporary file in the same folder, then renamed), so an interrupted
run never leaves a half-written output. JSON goes through :func:`dumps_json`, which turns numpy
scalars and arrays into plain numbers, booleans and lists wherever they appear. CSV numbers are the
shortest decimals that parse back to the very float64 (see :mod:`mecanum.report.csvtext`).
"""

from __future__ import annotations

import json
import math
import os  # noqa: F401 - tests patch report.files.os to interrupt a write
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mecanum.model.metrics import ON_TIME_TOLERANCE, PAPER_TABLE2
from mecanum.report.outputs import atomic_file

if TYPE_CHECKING:
    from mecanum.scenario.spec import Scenario
    from mecanum.sim.simulate import BatchResult, SimulationResult

__all__ = [
    "FIGURE_NAMES",
    "contacts",
    "contact_lines",
    "run_options",
    "contact_count",
    "summary",
    "compare_row",
    "dumps_json",
    "write_json",
    "write_montecarlo",
    "write_text_atomic",
    "write_summary",
    "write_trajectory_csv",
    "TRAJECTORY_COLUMNS",
    "ESTIMATE_COLUMNS",
    "TRAJECTORY_UNITS",
    "trajectory_columns",
]

#: Columns of ``trajectory.csv``: time (s), poses (m, m, rad), wheel speeds (rad/s), reference
#: progress (m), delay δ of the reference and of the robot (s), whether the wheel-speed limit scaled
#: the command (0/1); with the Kalman filter on, :data:`ESTIMATE_COLUMNS` follow.
TRAJECTORY_COLUMNS = (
    "time",
    "ref_x", "ref_y", "ref_theta",
    "x", "y", "theta",
    "meas_x", "meas_y", "meas_theta",
    "w_fl", "w_fr", "w_rl", "w_rr",
    "progress", "delay", "robot_delay",
    "saturated",
)
#: The filter's estimate (m, m, rad), the last columns of ``trajectory.csv`` when the filter is on.
ESTIMATE_COLUMNS = ("est_x", "est_y", "est_theta")
#: The unit of every column of ``trajectory.csv`` (also in ``summary.json``, ``trajectory_units``).
TRAJECTORY_UNITS = {
    "time": "s", **{c: "m" for c in ("ref_x", "ref_y", "x", "y", "meas_x", "meas_y", "est_x", "est_y")},
    **{c: "rad" for c in ("ref_theta", "theta", "meas_theta", "est_theta")},
    **{c: "rad/s" for c in ("w_fl", "w_fr", "w_rl", "w_rr")},
    "progress": "m", "delay": "s", "robot_delay": "s", "saturated": "1 when the wheel-speed limit scaled the command, else 0",
}


def trajectory_columns(result: SimulationResult) -> tuple[str, ...]:
    """The columns of ``trajectory.csv`` for ``result`` (the estimate's only with the filter on)."""
    return TRAJECTORY_COLUMNS + (ESTIMATE_COLUMNS if result.estimate is not None else ())


#: Stems of the figures ``mecanum simulate`` writes (``<stem>.png``), in order; equal to the keys of
#: :data:`mecanum.report.figures.FIGURES` (here, so the command line knows them without matplotlib).
FIGURE_NAMES = (
    "fig04_profile",
    "fig05_path",
    "fig06_velocity_reference",
    "fig07_tracking",
    "fig08_updated_positions",
    "fig09_updated_velocity",
    "fig10_updated_tracking",
    "fig11_delay",
    "wheels",
    "errors",
    "heading",
)


def contacts(result: SimulationResult) -> list[dict[str, Any]]:
    """The geometric obstacles the robot touched, in order of first contact (the engine's record,
    :class:`mecanum.sim.results.Contact`): ``obstacle`` (name), ``time`` (s, first sample of the contact)
    and ``depth`` (m, the deepest overlap of the robot's footprint — the disc of radius
    √(l_x² + l_y²) about its centre — with the obstacle's disc)."""
    return [{"obstacle": c.obstacle, "time": float(c.time), "depth": float(c.depth)} for c in result.outcome.contacts]


def contact_lines(result: SimulationResult, name: Callable[[str], str] = str) -> list[str]:
    """One line per obstacle the robot touched (see :func:`contacts`); ``name`` formats the
    obstacle's name (the Markdown report escapes it)."""
    r = result.scenario.geometry.footprint_radius
    return [
        f"contact with {name(c['obstacle'])} at t = {c['time']:.2f} s: the robot's footprint (radius {r:.3f} m) "
        f"overlapped it by {c['depth']:.3f} m"
        for c in contacts(result)
    ]


def compensated_text(o) -> str:  # type: ignore[no-untyped-def]
    """When an obstacle's delay was compensated (s), as every report says it: ``—`` for an obstacle
    the run never met (nothing to compensate), "not compensated" for a delay still there at the next
    obstacle or the end."""
    if o.met_at is None:
        return "—"
    return "not compensated" if o.compensated_at is None else f"{o.compensated_at:.2f}"


def outcome_lines(result: SimulationResult, name: Callable[[str], str] = str) -> list[tuple[str, str]]:
    """What the run achieved, as (level, line): ``"info"`` how well the robot followed (wheel
    saturation, largest position error, m) — always; ``"fail"`` each mission whose goal the robot
    never came within the goal tolerance of, and the run not completed (distance left, m);
    ``"warn"`` a robot that could not follow its reference, with what to change. ``name`` formats
    a mission's name (the Markdown report escapes it)."""
    sc = result.scenario
    out = [("info", f"tracking: wheel commands saturated in {100 * result.outcome.saturated_fraction:.1f} % of the "
                    f"samples, largest position error {result.max_position_error:.3g} m")]
    for pm, ok, arrival, off in zip(result.plan.missions, result.reached(), result.arrival_times(),
                                     result.goal_errors_at_arrival()):
        if not ok and arrival is not None:
            out.append(("fail", f"{name(pm.mission.name)} not reached: the robot never came within "
                                f"{sc.goal_tolerance:g} m of its goal ({off:.3g} m from it when the reference "
                                f"arrived, {arrival:.2f} s)"))
    if not result.completed:
        left = result.distance_left()
        cut = result.arrival_times()[-1] is None
        why = (f"the run ended at {result.time[-1]:.2f} s (its horizon or sample budget) before the last goal" if cut
               else f"the robot did not reach the last goal by the end, {result.time[-1]:.2f} s")
        if left is not None:
            why += f" ({left:.3g} m from it)"
        out.append(("fail", f"not completed: {why}; the lateness is a lower bound"))
    if (problem := result.following_problem()) is not None:
        out.append(("warn", problem))
    return out


def contact_count(batch: BatchResult) -> int:
    """How many runs of ``batch`` touched a geometric obstacle (``batch.contact``)."""
    return int(np.count_nonzero(batch.contact))


def run_options(scenario: Scenario) -> dict[str, Any]:
    """The options a run was made with, for every JSON output: estimator, profile kind and j_max
    (m/s³), wheel-speed limit (rad/s), policy, seed, sample time (s), horizon (s; None: until the
    mission is done)."""
    return {
        "estimator": scenario.estimator.kind,
        "profile": "jerk-limited" if scenario.limits.jerk_limited else "trapezoid",
        "j_max": scenario.limits.j_max,
        "max_wheel_speed": scenario.geometry.max_wheel_speed,
        "policy": scenario.policy,
        "seed": scenario.seed,
        "sample_time": scenario.controller.sample_time,
        "horizon": scenario.horizon,
    }


def json_number(x: float | None) -> float | None:
    """A figure as summary.json writes it: a float, or None (JSON null) when missing or not finite."""
    return None if x is None or not math.isfinite(x) else float(x)


def mission_rows(result: SimulationResult) -> list[dict[str, Any]]:
    """Per mission of the run, the ``missions`` rows of summary.json (times in s, distances in m,
    speeds in m/s)."""
    arrivals = result.arrival_times()
    lateness = result.delays_at_arrival()
    missions = []
    for pm, arrival, late, robot, goal_error, ok in zip(result.plan.missions, arrivals, lateness,
                                                         result.robot_arrival_times(), result.goal_errors_at_arrival(),
                                                         result.reached()):
        missions.append(
            {
                "name": pm.mission.name,
                "start": list(pm.mission.start),
                "goal": list(pm.mission.goal),
                "distance": pm.mission.distance,
                "duration": pm.mission.duration,
                "v_max": pm.limits.v_max,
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
                "robot_arrival_time": robot,
                "position_error_at_arrival": goal_error,
                "reached": ok,
            }
        )
    return missions


def summary(result: SimulationResult) -> dict[str, Any]:
    """The run summary as a JSON-ready dict (times in s, distances in m, speeds in m/s)."""
    arrivals = result.arrival_times()
    missions = mission_rows(result)
    sc = result.scenario

    def stats(against: str) -> dict[str, Any]:
        st = result.tracking_statistics(against)
        return {"mean_abs": list(st.mean_abs), "std_abs": list(st.std_abs), "max_abs": list(st.max_abs)}

    return {
        "scenario": sc.name,
        "options": run_options(sc),
        "trajectory_units": {c: TRAJECTORY_UNITS[c] for c in trajectory_columns(result)},
        "saturated_fraction": result.outcome.saturated_fraction,
        "policy": result.policy,
        "seed": sc.seed,
        "sample_time": sc.controller.sample_time,
        "samples": int(result.time.size),
        "start_time": float(result.time[0]),
        "end_time": float(result.time[-1]),
        "completed": result.completed,
        "distance_left": result.distance_left(),
        "max_position_error": result.max_position_error,
        "follow_warning": result.following_problem(),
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
            "robot_arrival_time": result.robot_arrival_times()[-1],
            "robot_lateness": result.robot_lateness,
        },
        "on_time": {
            "basis": sc.on_time_basis,
            "tolerance": ON_TIME_TOLERANCE,
            "goal_tolerance": sc.goal_tolerance,
            "on_time": result.on_time(),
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
        "min_clearance": json_number(float(np.min(result.clearance))),
        "contacts": contacts(result),
        "peak_speed": result.peak_speed,
        "effort": result.effort,
        "peak_wheel_speed": float(np.max(np.abs(result.wheel_speeds))),
    }


def compare_row(result: SimulationResult, label: str | None = None) -> dict[str, Any]:
    """The figures ``mecanum compare`` shows for one run (s, m/s, rad²/s, m)."""
    return {
        "label": label or result.policy,
        "policy": result.policy,
        "estimator": result.scenario.estimator.kind,
        "max_wheel_speed": result.scenario.geometry.max_wheel_speed,
        "j_max": result.scenario.limits.j_max,
        "saturated_fraction": result.outcome.saturated_fraction,
        "final_delay": result.final_delay,
        "max_delay": float(np.max(result.delay)),
        "nominal_end": result.plan.missions[-1].nominal_end,
        "end": result.arrival_times()[-1],
        "lateness": result.lateness,
        "peak_speed": result.peak_speed,
        "effort": result.effort,
        "tracking_mean_abs": list(result.tracking_statistics().mean_abs),
    }


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` as a whole: through a temporary file in the same folder,
    created with the umask's permissions and ``fsync``'d, then renamed
    (:func:`mecanum.report.outputs.atomic_file`)."""
    target = Path(path)
    with atomic_file(target) as fh:
        fh.write(text.encode("utf-8"))
    return target


def _json_default(obj: object) -> object:
    """``json`` hook for what it cannot write itself: numpy scalars (``np.bool_``, ``np.int64``, …)
    become Python scalars, numpy arrays nested lists."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def dumps_json(doc: Any) -> str:
    """``doc`` as indented, strict JSON (no NaN or infinity), numpy values converted; ends with a newline."""
    return json.dumps(doc, indent=2, allow_nan=False, default=_json_default) + "\n"


def write_json(path: str | Path, doc: Any) -> Path:
    """Write :func:`dumps_json` of ``doc`` to ``path`` (atomically)."""
    return write_text_atomic(path, dumps_json(doc))


def write_summary(result: SimulationResult, path: str | Path) -> Path:
    """Write :func:`summary` as JSON to ``path``."""
    return write_json(path, summary(result))


#: Rows formatted at a time when a CSV file is written: the text held in memory is bounded by it
#: (≈ 11 MB at the peak for trajectory.csv), whatever the number of samples.
CSV_BLOCK_ROWS = 8192


def write_trajectory_csv(result: SimulationResult, path: str | Path) -> Path:
    """Write one row per sample with the columns :data:`TRAJECTORY_COLUMNS`, in blocks of
    :data:`CSV_BLOCK_ROWS` rows (memory does not grow with the run's length).

    Times are printed as t0 + k·Ts exactly (``123.99``, not the float sum ``123.99000000000001``);
    every other number is the shortest decimal that parses back to the float64 of the result.
    """
    from mecanum.report.csvtext import sample_times_text

    time = np.asarray(result.time, dtype=float)
    n = time.size
    ts = float(result.scenario.controller.sample_time)
    t0 = float(time[0]) if n else 0.0
    exact = bool(
        n
        and np.allclose(time, t0 + ts * np.arange(n), rtol=1e-12, atol=1e-9)
        and sample_times_text(t0, ts, 1, first=n - 1) is not None
    )
    blocks = [
        np.asarray(b, dtype=float)
        for b in (result.reference_pose, result.state, result.measurement, result.wheel_speeds,
                  result.progress, result.delay, result.robot_delay)
    ]
    saturated = np.asarray(result.saturation) < 1.0
    estimate = None if result.estimate is None else np.asarray(result.estimate, dtype=float)

    def columns(a: int, b: int) -> list[Sequence[str] | np.ndarray]:
        times = sample_times_text(t0, ts, b - a, first=a) if exact else None
        cols: list[Sequence[str] | np.ndarray] = [time[a:b] if times is None else times]
        for block in blocks:
            part = block[a:b]
            cols += [part] if part.ndim == 1 else list(part.T)
        cols.append(saturated[a:b].astype(np.int8))
        if estimate is not None:
            cols += list(estimate[a:b].T)
        return cols

    return _write_csv_blocks(path, trajectory_columns(result), n, columns)


def _write_csv_blocks(
    path: str | Path, header: Sequence[str], rows: int, columns: Callable[[int, int], Sequence[Sequence[str] | np.ndarray]]
) -> Path:
    """A CSV of ``rows`` rows under ``header``, written atomically block by block: ``columns(a, b)``
    gives the columns of rows a … b−1."""
    from mecanum.report.csvtext import csv_rows

    target = Path(path)
    with atomic_file(target) as fh:
        fh.write((",".join(header) + "\n").encode("utf-8"))
        for a in range(0, rows, CSV_BLOCK_ROWS):
            cols = columns(a, min(a + CSV_BLOCK_ROWS, rows))
            if len(cols) != len(header):
                raise ValueError(f"header: {len(header)} names for {len(cols)} columns")
            fh.write(csv_rows(cols).encode("utf-8"))
    return target


def _write_csv(path: str | Path, header: Sequence[str], columns: Sequence[Sequence[str] | np.ndarray]) -> Path:
    """``columns`` under ``header``, numbers that round-trip exactly, written atomically."""
    rows = len(columns[0]) if columns else 0
    return _write_csv_blocks(path, header, rows, lambda a, b: [c[a:b] for c in columns])


def write_montecarlo(batch: BatchResult, folder: str | Path, tolerance: float) -> tuple[Path, Path]:
    """Write ``montecarlo.json`` (statistics across runs) and ``montecarlo_runs.csv`` (one row per
    run: seed, lateness, final and max delay, delay at arrival per mission (s), Table-2 statistics
    (m, m, rad), peak speed (m/s), effort (rad²/s), obstacles met)."""
    folder = Path(folder)
    sc = batch.scenario
    doc = {
        "scenario": sc.name,
        "options": {**run_options(sc), "policy": batch.policy, "seed": None},
        "saturated_fraction": {
            "mean": float(np.mean(batch.saturated_fraction)) if len(batch) else None,
            "max": float(np.max(batch.saturated_fraction)) if len(batch) else None,
        },
        "policy": batch.policy,
        "seeds": [int(batch.seeds[0]), int(batch.seeds[-1])],
        "nominal_end": float(batch.nominal_ends[-1]),
        **batch.summary(tolerance),
        "missions": [m.name for m in sc.global_mission.missions],
        "failures": [{"seed": f.seed, "reason": f.reason} for f in batch.failures],
        "runs_with_contact": contact_count(batch),
    }
    js = write_json(folder / "montecarlo.json", doc)
    m = len(sc.global_mission.missions)
    header = (
        ["seed", "lateness", "final_delay", "max_delay"]
        + [f"delay_at_arrival_{i + 1}" for i in range(m)]
        + ["m_x", "m_y", "m_theta", "s_x", "s_y", "s_theta", "peak_speed", "effort", "obstacles_met"]
    )
    arrival = np.asarray(batch.delays_at_arrival, dtype=float).reshape(len(batch), m)
    mean_abs = np.asarray(batch.mean_abs, dtype=float).reshape(len(batch), 3)
    std_abs = np.asarray(batch.std_abs, dtype=float).reshape(len(batch), 3)
    columns = (
        [np.asarray(batch.seeds, dtype=np.int64)]
        + [np.asarray(a, dtype=float) for a in (batch.lateness, batch.final_delay, batch.max_delay)]
        + list(arrival.T)
        + list(mean_abs.T)
        + list(std_abs.T)
        + [np.asarray(batch.peak_speed, dtype=float), np.asarray(batch.effort, dtype=float)]
        + [np.asarray(batch.obstacles_met, dtype=np.int64)]
    )
    return js, _write_csv(folder / "montecarlo_runs.csv", header, columns)
