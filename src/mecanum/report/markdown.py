"""``report.md``: a run's scenario, missions, Table 2, delays and figures in one Markdown document."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from mecanum.model.metrics import PAPER_TABLE2
from mecanum.report.files import compensated_text, contact_lines, outcome_lines, write_text_atomic

if TYPE_CHECKING:
    from mecanum.sim.simulate import SimulationResult

__all__ = ["md_text", "report_markdown", "write_report"]

_MD_SPECIAL = re.compile(r"([\\`*_\[\]#|~>$])")


def md_text(text: str) -> str:
    """User text (a name, a description) for Markdown, shown literally: on one line, the Markdown
    punctuation that could act inline backslash-escaped (``|`` cannot end a table cell, ``[x](y)``
    is no link — its brackets escaped, so parentheses stay as written, ``$x$`` no math, ``# x`` no heading), ``<`` and ``&`` as entities (no HTML)."""
    text = " ".join(str(text).split())
    return _MD_SPECIAL.sub(r"\\\1", text.replace("&", "&amp;").replace("<", "&lt;"))

_CAPTIONS = {
    "fig04_profile": "Fig. 4 — velocity and position profile of the first elementary mission",
    "fig05_path": "Fig. 5 — the global mission in the plane",
    "fig06_velocity_reference": "Fig. 6 — reference velocity without delay",
    "fig07_tracking": "Fig. 7 — reference (blue) and robot (red) positions",
    "fig08_updated_positions": "Fig. 8 — planned and updated reference positions",
    "fig09_updated_velocity": "Fig. 9 — updated reference velocities",
    "fig10_updated_tracking": "Fig. 10 — updated references and the robot's trajectory",
    "fig11_delay": "Fig. 11 — delay δ(t)",
    "wheels": "Wheel speeds, one panel per wheel, command against the limit",
    "errors": "Tracking errors",
    "heading": "Heading — θ_ref, θ and e_θ",
}


def _f(x: float | None, fmt: str) -> str:
    return "—" if x is None else format(x, fmt)


def report_markdown(result: SimulationResult, figures: Mapping[str, str | Path] | None = None) -> str:
    """The report as Markdown; ``figures`` maps figure names to paths relative to the report."""
    sc = result.scenario
    lines = [
        f"# mecanum run — {md_text(sc.name)}",
        "",
        md_text(sc.description),
        "",
        "| setting | value |",
        "|---|---|",
        f"| policy | {result.policy} |",
        f"| seed | {sc.seed} |",
        f"| limits | a_max {sc.limits.a_max:g} m/s², d_max {sc.limits.d_max:g} m/s², v_max {sc.limits.v_max:g} m/s"
        + (f", j_max {sc.limits.j_max:g} m/s³ (jerk-limited)" if sc.limits.jerk_limited else " (trapezoids)")
        + " |",
        f"| estimator | {sc.estimator.kind} |",
        f"| controller | Ts {sc.controller.sample_time:g} s, poles {', '.join(f'{p:g}' for p in sc.controller.poles)} rad/s ({sc.controller.discretization}) |",
        f"| noise W | diag({', '.join(f'{sc.sensor.covariance[i][i]:g}' for i in range(3))}) (m², m², rad²) |",
        f"| geometry | R_w {sc.geometry.wheel_radius:g} m, l_x {sc.geometry.lx:g} m, l_y {sc.geometry.ly:g} m |",
        f"| obstacles | {len(sc.obstacles)} |",
        f"| samples | {result.time.size} ({result.time[0]:g}–{result.time[-1]:g} s) |",
        "",
        "## Missions",
        "",
        "| mission | distance (m) | duration (s) | t_min (s) | cruise (m/s) | nominal start (s) | nominal end (s) | arrival (s) | delay at arrival (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for pm, arr, late, ok in zip(result.plan.missions, result.arrival_times(), result.delays_at_arrival(),
                                 result.reached()):
        arrived = _f(arr, '.2f') if ok else ("**not reached**" if arr is not None else "—")
        lines.append(
            f"| {md_text(pm.mission.name)} | {pm.mission.distance:.3f} | {pm.mission.duration:.3f} | {pm.t_min:.3f} | "
            f"{pm.cruise_speed:.4f} | {pm.nominal_start:.2f} | {pm.nominal_end:.2f} | {arrived} | "
            f"{_f(late if ok else None, '.3f')} |"
        )
    st = result.tracking_statistics()
    meas = result.tracking_statistics("measurement")
    lines += [
        "",
        "An arrival is the reference's, shown when the robot itself came within the goal tolerance "
        f"({result.scenario.goal_tolerance:g} m) of the goal.",
        "",
        f"Global mission: nominal end {result.plan.missions[-1].nominal_end:.2f} s, lateness "
        f"{'≥ ' if not result.completed else ''}{result.lateness:+.3f} s; peak reference speed "
        f"{result.peak_speed:.3f} m/s; effort ∫‖u‖² dt = {result.effort:.0f} rad²/s.",
        "",
        *[("**" + line + "**" if level != "info" else line) + "\n" for level, line in outcome_lines(result, md_text)],
        "",
        "## Table 2 — tracking error |y_ref − x|",
        "",
        "| error | m ours | m paper | s ours | s paper | m vs measurement | s vs measurement |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, name in enumerate(("e_x (m)", "e_y (m)", "e_θ (rad)")):
        lines.append(
            f"| {name} | {st.mean_abs[i]:.2e} | {PAPER_TABLE2.mean_abs[i]:.1e} | {st.std_abs[i]:.2e} | "
            f"{PAPER_TABLE2.std_abs[i]:.1e} | {meas.mean_abs[i]:.2e} | {meas.std_abs[i]:.2e} |"
        )
    lines += ["", "## Delay", ""]
    obstacles = result.obstacle_delays()
    if obstacles:
        lines += ["| obstacle | met (s) | peak delay (s) | at (s) | compensated (s) |", "|---|---|---|---|---|"]
        for o in obstacles:
            lines.append(
                f"| {md_text(o.name)} | {_f(o.met_at, '.2f')} | {o.peak_delay:.3f} | {_f(o.peak_at, '.2f')} | "
                f"{compensated_text(o)} |"
            )
    else:
        lines.append("No obstacles.")
    lines += ["", f"Maximum delay {result.delay.max():.3f} s, final delay {result.final_delay:.3f} s.", ""]
    touched = contact_lines(result, md_text)
    if touched:
        lines += ["## Contacts", "", "**The robot touched obstacles:**", ""]
        lines += [f"- **{line}**" for line in touched]
        lines.append("")
    if figures:
        lines += ["## Figures", ""]
        for name, path in figures.items():
            caption = _CAPTIONS.get(name, name)
            lines += [f"### {caption}", "", f"![{caption}]({Path(path).as_posix()})", ""]
    return "\n".join(lines)


def write_report(result: SimulationResult, path: str | Path, figures: Mapping[str, str | Path] | None = None) -> Path:
    """Write :func:`report_markdown` to ``path`` (atomically)."""
    return write_text_atomic(path, report_markdown(result, figures))
