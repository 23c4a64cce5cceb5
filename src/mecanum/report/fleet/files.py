"""Fleet outputs without plotting: ``fleet_summary.json``, ``fleet_trajectory.csv``,
``fleet_report.md``, the Markdown table of fleet batches, and a run's fleet outputs written together.

Everything here only reads a :class:`~mecanum.fleet.results.FleetResult` (or
:class:`~mecanum.fleet.results.FleetBatchResult`). The single-robot writers are reused: each robot's
``missions`` are those of ``summary.json`` (:func:`mecanum.report.files.mission_rows`), JSON goes through
:func:`mecanum.report.files.dumps_json` (strict: no NaN or infinity), CSV numbers through
:mod:`mecanum.report.csvtext` (shortest decimals that parse back to the float64, sample times as exact
decimals), files through :func:`mecanum.report.outputs.atomic_file`, and a run's files appear
together through :class:`mecanum.report.outputs.OutputFolder` (the protocol ``mecanum simulate``
uses). Figures (matplotlib) are in :mod:`mecanum.report.fleet.figures`; a run's files and figures
are written together by :mod:`mecanum.report.fleet.outputs`.

Times are in s, distances in m, angles in rad.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import mecanum.report.files as _files
from mecanum.report.markdown import md_text
from mecanum.report.outputs import atomic_file

if TYPE_CHECKING:
    from mecanum.fleet.results import FleetBatchResult, FleetResult
    from mecanum.sim.results import SimulationResult

__all__ = [
    "FLEET_FIGURE_NAMES",
    "FLEET_OUTPUTS",
    "FLEET_REPORT",
    "FLEET_SUMMARY",
    "FLEET_TRAJECTORY",
    "FLEET_TRAJECTORY_PARQUET",
    "PARQUET_ROWS",
    "PARQUET_FROM_ROWS",
    "trajectory_rows",
    "write_fleet_trajectory_parquet",
    "FLEET_TRAJECTORY_COLUMNS",
    "FLEET_TRAJECTORY_UNITS",
    "fleet_batch_rows",
    "fleet_batch_table",
    "fleet_report_markdown",
    "fleet_summary",
    "json_time",
    "mission_started",
    "write_fleet_report",
    "write_fleet_summary",
    "write_fleet_trajectory",
]

FLEET_SUMMARY = "fleet_summary.json"
FLEET_TRAJECTORY = "fleet_trajectory.csv"
FLEET_TRAJECTORY_PARQUET = "fleet_trajectory.parquet"
FLEET_REPORT = "fleet_report.md"
#: Stems of the fleet figures (``<stem>.png``), in the order they are written; equal to the keys of
#: :data:`mecanum.report.fleet.figures.FLEET_FIGURES` (here, so the command line knows them
#: without matplotlib).
FLEET_FIGURE_NAMES = ("fleet_gantt", "fleet_zones", "fleet_delay", "fleet_paths")
#: Every file a fleet run may write into its output folder (the ``outputs`` of its
#: :class:`~mecanum.report.outputs.OutputFolder`).
FLEET_OUTPUTS = (FLEET_SUMMARY, FLEET_TRAJECTORY, FLEET_TRAJECTORY_PARQUET, FLEET_REPORT) + tuple(
    f"{n}.png" for n in FLEET_FIGURE_NAMES)

#: Columns of ``fleet_trajectory.csv``: one row per robot per sample of its own run.
FLEET_TRAJECTORY_COLUMNS = ("time", "robot", "x", "y", "theta", "ref_x", "ref_y", "ref_theta", "delay")
#: The unit of every column of ``fleet_trajectory.csv``.
FLEET_TRAJECTORY_UNITS = {
    "time": "s", "robot": "name", "x": "m", "y": "m", "theta": "rad",
    "ref_x": "m", "ref_y": "m", "ref_theta": "rad", "delay": "s",
}


def json_time(x: float | None) -> float | str | None:
    """A time or distance for JSON: the float when finite, ``None`` (null) for NaN or None (never
    happened), the string ``"inf"`` / ``"-inf"`` for an infinity (e.g. the exit of a robot that
    ends its route inside a zone). Finite values and NaN are what ``summary.json`` writes too."""
    if x is None:
        return None
    x = float(x)
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return _files.json_number(x)


def mission_started(run: SimulationResult) -> list[float | None]:
    """Per mission of ``run``, when its reference left the station (s): the last sample at which
    its progress was still at the mission's start (the first sample whose progress exceeds
    ``s_start``, minus one); None when it never left within the run."""
    progress = np.asarray(run.progress, dtype=float)
    time = np.asarray(run.time, dtype=float)
    out: list[float | None] = []
    for pm in run.plan.missions:
        k = int(np.searchsorted(progress, pm.s_start, side="right"))
        out.append(None if k >= progress.size else float(time[max(k - 1, 0)]))
    return out


# --- fleet_summary.json -----------------------------------------------------------------------


def fleet_summary(result: FleetResult) -> dict[str, Any]:
    """The fleet run as a JSON-ready dict (times in s, distances in m; see docs/fleet.md,
    "Figures and outputs"): ``robots``, ``global_mission``, ``policy``, ``seed``,
    ``footprint_radius`` (the largest), ``min_separation``, ``min_separation_at``, ``zones``,
    ``waits``, ``messages``, ``swaps`` (visits re-ordered at run time: ``time``, ``zone``,
    ``first``, ``then``, ``predicted_gain``), ``unfinished`` (per robot that did not complete: ``robot``, ``reason``),
    ``failures`` (a deadlock or a collision, one line each: the run failed). NaN is written as null,
    an infinity as ``"inf"`` (:func:`json_time`)."""
    robots = []
    for name, run, radius in zip(result.names, result.runs, result.footprint_radius):
        robots.append(
            {
                "name": name,
                "lateness": json_time(run.lateness),
                "arrival_time": json_time(run.arrival_times()[-1]),
                "nominal_end": json_time(run.plan.missions[-1].nominal_end),
                "footprint_radius": float(radius),
                "missions": _files.mission_rows(run),
            }
        )
    t_sep, a, b = result.min_separation_at
    return {
        "robots": robots,
        "global_mission": {
            "nominal_end": json_time(result.nominal_end),
            "arrival_time": json_time(result.arrival_time),
            "lateness": json_time(result.lateness),
            "on_time": result.on_time(),
        },
        "policy": result.policy,
        "seed": int(result.scenario.seed),
        "footprint_radius": float(max(result.footprint_radius)) if result.footprint_radius else None,
        "min_separation": json_time(result.min_separation),
        "min_separation_at": {"time": json_time(t_sep), "robots": [r for r in (a, b) if r]},
        "unfinished": [{"robot": name, "reason": why} for name, why in result.unfinished],
        "failures": list(result.failures),
        "zones": [
            {
                "name": z.name,
                "sources": list(z.sources),
                "visits": [
                    {
                        "robot": v.robot,
                        "enter": json_time(v.enter),
                        "exit": json_time(v.exit),
                        "nominal_enter": json_time(v.nominal_enter),
                        "nominal_exit": json_time(v.nominal_exit),
                    }
                    for v in z.visits
                ],
            }
            for z in result.zones
        ],
        "waits": [
            {"robot": w.robot, "gate": w.gate, "waits_for": list(w.waits_for), "since": json_time(w.since),
             "until": json_time(w.until)}
            for w in result.waits
        ],
        "messages": [
            {"time": json_time(m.time), "from": m.robot, "delay": json_time(m.delay), "event": m.event,
             "delivered": json_time(m.delivered)}
            for m in result.messages
        ],
        "swaps": [
            {"time": json_time(sw.time), "zone": sw.zone, "first": sw.first, "then": sw.then,
             "predicted_gain": json_time(sw.predicted_gain)}
            for sw in result.swaps
        ],
    }


def write_fleet_summary(result: FleetResult, path: str | Path) -> Path:
    """Write :func:`fleet_summary` as strict JSON to ``path`` (atomically)."""
    return _files.write_json(path, fleet_summary(result))


# --- fleet_trajectory.csv ---------------------------------------------------------------------


def _csv_field(text: str) -> str:
    """A CSV field holding ``text`` literally (RFC 4180: quoted when it has a comma, a quote, a
    line break or surrounding spaces)."""
    if any(c in text for c in ',"\n\r') or text != text.strip():
        return '"' + text.replace('"', '""') + '"'
    return text


def _exact_times(run: SimulationResult) -> bool:
    """Whether ``run``'s times are printed as exact decimals t0 + k·Ts (the rule of
    :func:`mecanum.report.files.write_trajectory_csv`)."""
    from mecanum.report.csvtext import sample_times_text

    time = np.asarray(run.time, dtype=float)
    n = time.size
    ts = float(run.scenario.controller.sample_time)
    t0 = float(time[0]) if n else 0.0
    return bool(
        n
        and np.allclose(time, t0 + ts * np.arange(n), rtol=1e-12, atol=1e-9)
        and sample_times_text(t0, ts, 1, first=n - 1) is not None
    )


def _windows(result: FleetResult, rows: int) -> Iterator[tuple[list[tuple[int, int, int]], np.ndarray]]:
    """The fleet's trajectory in windows of time of about ``rows`` rows: per window the slices
    ``(robot i, first sample, end sample)`` of each robot's samples in it, and the order that
    sorts the window's rows (the slices' samples concatenated) by time, then by the fleet's order."""
    runs = result.runs
    times = [np.asarray(r.time, dtype=float) for r in runs]
    ts = float(runs[0].scenario.controller.sample_time) if runs else 1.0
    starts = [float(t[0]) for t in times if t.size]
    t0 = min(starts) if starts else 0.0
    per_window = max(1, rows // max(len(runs), 1))
    span = per_window * ts
    done = [0] * len(runs)
    j = 0
    while any(d < t.size for d, t in zip(done, times)):
        j += 1
        edge = t0 + (j * per_window - 0.5) * ts  # half a sample off the grid: ties never straddle it
        slices: list[tuple[int, int, int]] = []
        keys: list[np.ndarray] = []
        for i, t in enumerate(times):
            a = done[i]
            if a >= t.size:
                continue
            b = int(np.searchsorted(t, edge, side="left"))
            if b <= a:
                continue
            done[i] = b
            slices.append((i, a, b))
            keys.append(np.round((t[a:b] - t0) / ts, 6))
        if not keys:  # a gap in time with no robot's samples: on to the next sample
            nxt = min(float(t[d]) for d, t in zip(done, times) if d < t.size)
            j = max(j, math.floor((nxt - t0) / span))
            continue
        yield slices, np.argsort(np.concatenate(keys), kind="stable")  # robots in fleet order at one time


def _columns(run: SimulationResult, a: int, b: int) -> tuple[np.ndarray, ...]:
    """Samples ``a`` … ``b`` − 1 of a robot's x, y, θ, reference x, y, θ and δ (m, rad, s)."""
    state, ref = np.asarray(run.state, dtype=float), np.asarray(run.reference_pose, dtype=float)
    delay = np.asarray(run.delay, dtype=float)
    return (state[a:b, 0], state[a:b, 1], state[a:b, 2], ref[a:b, 0], ref[a:b, 1], ref[a:b, 2], delay[a:b])


def write_fleet_trajectory(result: FleetResult, path: str | Path) -> Path:
    """Write ``fleet_trajectory.csv``: the columns :data:`FLEET_TRAJECTORY_COLUMNS` (units
    :data:`FLEET_TRAJECTORY_UNITS`), one row per robot per sample of its own run (a robot has rows
    from its first sample to its last only), in order of time and, at one sample time, of the
    fleet's robots.

    Written in windows of time holding about :data:`mecanum.report.files.CSV_BLOCK_ROWS` rows (the
    text in memory does not grow with the fleet or the run). Times are printed as in
    ``trajectory.csv`` (t0 + k·Ts exactly when the run's times are on that grid); every other number
    is the shortest decimal that parses back to the float64 of the result; a robot name is quoted
    when CSV needs it.
    """
    from mecanum.report.csvtext import csv_rows, format_rows, sample_times_text

    runs = result.runs
    names = [_csv_field(n) for n in result.names]
    exact = [_exact_times(r) for r in runs]
    target = Path(path)
    with atomic_file(target) as fh:
        fh.write((",".join(FLEET_TRAJECTORY_COLUMNS) + "\n").encode("utf-8"))
        for slices, order in _windows(result, _files.CSV_BLOCK_ROWS):
            text: list[str] = []
            robot: list[str] = []
            cols: list[list[np.ndarray]] = [[] for _ in range(7)]
            for i, a, b in slices:
                t = np.asarray(runs[i].time, dtype=float)
                if exact[i]:
                    piece = sample_times_text(float(t[0]), float(runs[i].scenario.controller.sample_time), b - a, first=a)
                    assert piece is not None
                else:
                    piece = format_rows(t[a:b, None])
                text += piece
                robot += [names[i]] * (b - a)
                for c, col in enumerate(_columns(runs[i], a, b)):
                    cols[c].append(col)
            block: list[Sequence[str] | np.ndarray] = [
                [text[k] for k in order], [robot[k] for k in order],
            ] + [np.concatenate(c)[order] for c in cols]
            fh.write(csv_rows(block).encode("utf-8"))
    return target


#: Rows per Parquet row group of ``fleet_trajectory.parquet`` (about 19 MB of columns in memory).
PARQUET_ROWS = 1 << 18
#: ``--format auto`` writes the fleet trajectory as Parquet past this many rows (about 100 MB of CSV).
PARQUET_FROM_ROWS = 1_000_000


def trajectory_rows(result: FleetResult) -> int:
    """Rows of the fleet trajectory: every robot's samples."""
    return int(sum(np.asarray(r.time).size for r in result.runs))


def write_fleet_trajectory_parquet(result: FleetResult, path: str | Path) -> Path:
    """Write ``fleet_trajectory.parquet``: the rows and columns of :func:`write_fleet_trajectory`
    (same order), as Apache Parquet — float64 columns (time in s, x, y, ref_x, ref_y in m, θ in rad,
    δ in s; each field's ``unit`` in its metadata), ``robot`` dictionary-encoded, the floats
    byte-stream split, zstd-compressed, row groups of :data:`PARQUET_ROWS` rows — atomically. pandas, polars and DuckDB read it as is.
    Needs pyarrow (the ``parquet`` extra)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    runs = result.runs
    fields = [pa.field("time", pa.float64()), pa.field("robot", pa.dictionary(pa.int32(), pa.string()))]
    fields += [pa.field(c, pa.float64()) for c in FLEET_TRAJECTORY_COLUMNS[2:]]
    schema = pa.schema([f.with_metadata({"unit": FLEET_TRAJECTORY_UNITS[f.name]}) for f in fields],
                       metadata={"scenario": result.scenario.name, "policy": result.policy,
                                 "seed": str(result.scenario.seed), "rows": "one per robot per sample of its own run"})
    names = pa.array(list(result.names), pa.string())
    target = Path(path)
    with atomic_file(target) as fh:
        floats = [c for c in FLEET_TRAJECTORY_COLUMNS if c != "robot"]  # byte-stream split: 340 → 85 MB on fleet-50
        with pq.ParquetWriter(fh, schema, compression="zstd", use_dictionary=["robot"],
                              use_byte_stream_split=floats) as writer:
            for slices, order in _windows(result, PARQUET_ROWS):
                index = np.concatenate([np.full(b - a, i, dtype=np.int32) for i, a, b in slices])[order]
                time = np.concatenate([np.asarray(runs[i].time, dtype=float)[a:b] for i, a, b in slices])[order]
                cols = [np.concatenate(c)[order] for c in zip(*(_columns(runs[i], a, b) for i, a, b in slices))]
                robot = pa.DictionaryArray.from_arrays(pa.array(index, pa.int32()), names)
                writer.write_table(pa.Table.from_arrays([pa.array(time), robot, *map(pa.array, cols)], schema=schema),
                                   row_group_size=PARQUET_ROWS)
    return target


# --- fleet_report.md --------------------------------------------------------------------------

_CAPTIONS = {
    "fleet_gantt": "Missions per robot: nominal (light) and actual (solid), waits hatched, who waited for whom",
    "fleet_zones": "Zone occupancy over time, one bar per visit",
    "fleet_delay": "Delay δ(t) per robot, delay messages marked",
    "fleet_paths": "The fleet's paths, the zones on them, the robots' trajectories",
}


def _f(x: float | None, fmt: str) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _t(x: float) -> str:
    """A time (s) for a table: "—" for NaN (never), "end" for inf."""
    return "end" if math.isinf(x) and x > 0 else _f(x, ".2f")


def fleet_report_markdown(result: FleetResult, figures: Mapping[str, str | Path] | None = None) -> str:
    """The fleet report as Markdown: the run's settings, the global mission, a table per robot
    (lateness, arrival, waits, messages), the zones and their visits, and ``figures`` (name → path
    relative to the report)."""
    sc = result.scenario
    late = result.lateness
    lines = [
        f"# mecanum fleet run — {md_text(sc.name)}",
        "",
        md_text(sc.description),
        "",
        "| setting | value |",
        "|---|---|",
        f"| robots | {len(result.runs)} |",
        f"| policy | {md_text(result.policy)} |",
        f"| seed | {sc.seed} |",
        f"| messages | latency {sc.message_latency:g} s, loss {sc.message_loss:g} |",
        f"| zone margin | {sc.margin:g} m |",
        f"| footprint radius | {max(result.footprint_radius):.3f} m (largest) |",
        "",
        "## Global mission",
        "",
        (
            f"Nominal end {result.nominal_end:.2f} s, arrival {_t(result.arrival_time)} s, lateness "
            f"{'≥ ' if not result.completed else ''}{late:+.3f} s — "
            f"{'on time' if result.on_time() else 'late' if result.completed else 'not completed'}."
        ),
        "",
    ]
    if len(result.runs) > 1:
        t_sep, a, b = result.min_separation_at
        lines += [
            f"Smallest centre distance of two robots: {result.min_separation:.3f} m "
            f"({md_text(a)} and {md_text(b)} at {_t(t_sep)} s).",
            "",
        ]
    if result.unfinished:
        lines += ["**Not completed:**", ""] + [f"- {md_text(name)}: {md_text(why)}" for name, why in result.unfinished] + [""]
    if result.failures:
        lines += ["**The run failed:**", ""] + [f"- {md_text(line)}" for line in result.failures] + [""]
    lines += [
        "## Robots",
        "",
        "| robot | missions | nominal end (s) | arrival (s) | lateness (s) | waits | waited (s) | messages sent |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, run in zip(result.names, result.runs):
        waits = [w for w in result.waits if w.robot == name]
        held = sum((w.until if math.isfinite(w.until) else float(run.time[-1])) - w.since for w in waits)
        sent = sum(1 for m in result.messages if m.robot == name)
        lines.append(
            f"| {md_text(name)} | {len(run.plan.missions)} | {run.plan.missions[-1].nominal_end:.2f} | "
            f"{_f(run.arrival_times()[-1], '.2f')} | {'≥ ' if not run.completed else ''}{run.lateness:+.3f} | "
            f"{len(waits)} | {held:.2f} | {sent} |"
        )
    lines += ["", "## Zones", ""]
    if result.zones:
        lines += ["| zone | from user zones | visits: robot enter–exit (nominal) s |", "|---|---|---|"]
        for z in result.zones:
            visits = "; ".join(
                f"{md_text(v.robot)} {_t(v.enter)}–{_t(v.exit)} ({_t(v.nominal_enter)}–{_t(v.nominal_exit)})"
                for v in z.visits
            )
            lines.append(f"| {md_text(z.name)} | {', '.join(md_text(s) for s in z.sources) or '—'} | {visits} |")
    else:
        lines.append("No conflict zones.")
    lines += ["", "## Waits", ""]
    if result.waits:
        lines += ["| robot | at | for | kind | since (s) | until (s) |", "|---|---|---|---|---|---|"]
        for w in result.waits:
            lines.append(
                f"| {md_text(w.robot)} | {md_text(w.gate)} | {', '.join(md_text(r) for r in w.waits_for)} | "
                f"{w.kind} | {_t(w.since)} | {'never' if math.isnan(w.until) else _t(w.until)} |"
            )
    else:
        lines.append("No robot waited at a dependency.")
    if result.policy == "reorder" or result.swaps:
        lines += ["", "## Re-ordered visits", ""]
        if result.swaps:
            lines += ["| time (s) | zone | granted | predicted gain (s) |", "|---|---|---|---|"]
            for sw in result.swaps:
                lines.append(f"| {_t(sw.time)} | {md_text(sw.zone)} | {md_text(sw.first)} before {md_text(sw.then)} | "
                             f"{sw.predicted_gain:.2f} |")
        else:
            lines.append("No visit was re-ordered: every zone was granted in its nominal order.")
    lost = sum(1 for m in result.messages if math.isnan(m.delivered))
    lines += ["", "## Delay messages", "",
              f"{len(result.messages)} sent, {lost} lost." if result.messages else "No delay messages.", ""]
    if figures:
        lines += ["## Figures", ""]
        for name, path in figures.items():
            caption = _CAPTIONS.get(name, name)
            lines += [f"### {caption}", "", f"![{caption}]({Path(path).as_posix()})", ""]
    return "\n".join(lines)


def write_fleet_report(result: FleetResult, path: str | Path, figures: Mapping[str, str | Path] | None = None) -> Path:
    """Write :func:`fleet_report_markdown` to ``path`` (atomically)."""
    return _files.write_text_atomic(path, fleet_report_markdown(result, figures))


# --- batches ----------------------------------------------------------------------------------


def fleet_batch_rows(batches: Mapping[str, FleetBatchResult], tolerance: float | None = None) -> list[dict[str, Any]]:
    """Per label (e.g. policy): ``runs``, ``on_time`` (share of runs whose global mission was on
    time), ``mean_lateness`` and ``p95_lateness`` (s, over all runs: an unfinished run counts with
    its lower bound), ``mean_zone_wait`` and ``mean_handoff_wait`` (s, time one robot was held at
    zone gates / at hand-offs, averaged over runs and robots; a wait never released counted to the
    end of its run), ``unreleased`` (waits never released, over all runs), ``collisions`` (runs in which two footprints overlapped), ``deadlocks`` (runs
    in which robots were held for ever), ``unfinished``; None for a statistic of no runs."""
    from mecanum.model.metrics import ON_TIME_TOLERANCE

    tol = ON_TIME_TOLERANCE if tolerance is None else tolerance
    rows = []
    for label, b in batches.items():
        n = len(b)
        late = np.asarray(b.lateness, dtype=float)
        wait = np.asarray(b.zone_wait, dtype=float)
        hand = np.asarray(b.handoff_wait, dtype=float)
        rows.append(
            {
                "label": label,
                "policy": b.policy,
                "runs": n,
                "on_time": float(np.mean(b.on_time(tol))) if n else None,
                "mean_lateness": float(np.mean(late)) if n else None,
                "p95_lateness": float(np.percentile(late, 95.0)) if n else None,
                "mean_zone_wait": float(np.mean(wait)) if wait.size else None,
                "mean_handoff_wait": float(np.mean(hand)) if hand.size else None,
                "unreleased": int(np.sum(b.unreleased)),
                "collisions": int(np.count_nonzero(b.collision)),
                "deadlocks": int(np.count_nonzero(b.deadlock)),
                "unfinished": int(n - np.count_nonzero(b.completed)),
            }
        )
    return rows


def fleet_batch_table(batches: Mapping[str, FleetBatchResult], tolerance: float | None = None) -> str:
    """A Markdown table of fleet batches, one row per label (policy): runs, on-time probability
    (%), mean and 95th-percentile lateness (s), mean time held per robot at zones and at hand-offs
    (s), waits never released, runs with a collision, with a deadlock, and unfinished runs (see
    :func:`fleet_batch_rows`); ends with a newline."""
    lines = [
        "| policy | runs | on time (%) | mean lateness (s) | p95 lateness (s) | mean zone wait (s) | "
        "mean hand-off wait (s) | never released | collisions | deadlocks | unfinished |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in fleet_batch_rows(batches, tolerance):
        pct = None if r["on_time"] is None else 100.0 * r["on_time"]
        lines.append(
            f"| {md_text(r['label'])} | {r['runs']} | {_f(pct, '.1f')} | {_f(r['mean_lateness'], '+.3f')} | "
            f"{_f(r['p95_lateness'], '+.3f')} | {_f(r['mean_zone_wait'], '.3f')} | {_f(r['mean_handoff_wait'], '.3f')} | "
            f"{r['unreleased']} | {r['collisions']} | {r['deadlocks']} | {r['unfinished']} |"
        )
    return "\n".join(lines) + "\n"
