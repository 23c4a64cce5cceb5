"""Figures of a run: the paper's Figs. 4–11 and more. Every function returns a matplotlib ``Figure``.

Figures are built with ``matplotlib.figure.Figure`` directly — no pyplot, no global state, no
``show()`` — so they render with Agg anywhere and can be restyled in a notebook before saving.
Every plotted line carries a ``label`` (shown in the legend) and the data of the result.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ..metrics import PAPER_TABLE2
from ..profiles import plan_rest_to_rest
from ..sensors import CircleObstacle
from .outputs import atomic_file

if TYPE_CHECKING:
    from ..simulation import BatchResult, SimulationResult

__all__ = [
    "FIGURES",
    "profile_figure",
    "path_figure",
    "velocity_reference_figure",
    "tracking_figure",
    "updated_positions_figure",
    "updated_velocity_figure",
    "updated_tracking_figure",
    "delay_figure",
    "wheels_figure",
    "errors_figure",
    "compare_figure",
    "montecarlo_figure",
    "blocked_intervals",
    "user_text",
    "save_figure",
    "save_all",
]

REF, ROBOT, NOMINAL = "tab:blue", "tab:red", "0.45"
WHEEL_NAMES = ("FL", "FR", "RL", "RR")
#: Longest user text (scenario, mission, obstacle names) drawn in a figure, in characters.
TEXT_LIMIT = 40


def _shorten(text: str, limit: int) -> str:
    text = " ".join(str(text).split())  # no newlines or tabs in a title
    return text if len(text) <= limit else text[: max(limit - 1, 1)].rstrip() + "…"


def user_text(text: str, limit: int = TEXT_LIMIT, *, legend: bool = False) -> str:
    """``text`` from the user (a name) as matplotlib draws it literally: on one line, shortened to
    ``limit`` characters (the end replaced by "…"), every ``$`` escaped so it is never parsed as
    mathtext, and, for a legend label (``legend=True``), a leading "_" kept visible (matplotlib
    hides such labels)."""
    text = _shorten(text, limit).replace("$", "\\$")
    return " " + text if legend and text.startswith("_") else text


def _names(names: Sequence[str], limit: int = TEXT_LIMIT) -> str:
    """Obstacle names joined for one label, each and the whole shortened (see :func:`user_text`)."""
    return user_text(", ".join(_shorten(n, limit) for n in names), 2 * limit)


def _figure(rows: int = 1, size: tuple[float, float] = (10.0, 6.0), sharex: bool = True) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=size, dpi=100, layout="constrained")
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, list(axes)


def blocked_intervals(result: SimulationResult) -> list[tuple[float, float, tuple[str, ...]]]:
    """(from, to, obstacle names) for each time the way was blocked (s); ``to`` is the clear event
    or the end of the run."""
    out: list[tuple[float, float, tuple[str, ...]]] = []
    start: float | None = None
    names: list[str] = []
    for e in result.events:
        if e.kind == "blocked":
            if start is None:
                start, names = e.time, []
            names += [n for n in e.obstacles if n not in names]
        elif e.kind == "clear" and start is not None:
            out.append((start, e.time, tuple(names)))
            start = None
    if start is not None:
        out.append((start, float(result.time[-1]), tuple(names)))
    return out


def _context(ax: Axes, result: SimulationResult, *, legend: bool = True, blocked: bool = True) -> None:
    """Nominal mission ends as dotted lines, blocked intervals shaded."""
    for i, pm in enumerate(result.plan.missions):
        ax.axvline(pm.nominal_end, color="0.3", ls=":", lw=1.0, label="nominal mission end" if i == 0 else None)
    for i, (a, b, names) in enumerate(blocked_intervals(result) if blocked else []):
        ax.axvspan(a, b, color="tab:orange", alpha=0.18, lw=0, label="way blocked" if i == 0 else None)
        ax.annotate(
            _names(names), xy=(a, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -12),
            textcoords="offset points", fontsize=8, color="tab:orange",
        )
    if legend:
        ax.legend(loc="best", fontsize=8)


def profile_figure(result: SimulationResult, mission: int = 0) -> Figure:
    """Fig. 4: velocity (m/s) and position (m) profile of one elementary mission of the plan, beside
    its time-optimal (t_min) profile."""
    pm = result.plan.missions[mission]
    lim = pm.limits
    t = np.linspace(0.0, pm.planned_end - pm.planned_start, 600)
    s, v, _ = result.plan.progress.sample(pm.planned_start + t)
    fast = plan_rest_to_rest(pm.mission.distance, lim)
    tf = np.linspace(0.0, fast.duration, 600)
    sf, vf, _ = fast.sample(tf)
    fig, (ax_v, ax_p) = _figure(2)
    ax_v.plot(t, v, color=REF, lw=2, label="planned velocity")
    ax_v.plot(tf, vf, color=NOMINAL, ls="--", label=f"time-optimal (t_min = {pm.t_min:.2f} s)")
    ax_v.axhline(lim.v_max, color="k", ls=":", lw=1, label=f"v_max = {lim.v_max:g} m/s")
    ax_v.set_ylabel("velocity (m/s)")
    ax_v.legend(loc="lower center", fontsize=8)
    ax_p.plot(t, s - pm.s_start, color=REF, lw=2, label="planned position")
    ax_p.plot(tf, sf, color=NOMINAL, ls="--", label="time-optimal")
    ax_p.set_ylabel("position along the mission (m)")
    ax_p.set_xlabel("time since the mission's start (s)")
    ax_p.legend(loc="lower right", fontsize=8)
    fig.suptitle(
        f"{user_text(pm.mission.name)}: {pm.mission.distance:g} m in {pm.mission.duration:g} s — "
        f"cruise {pm.cruise_speed:.4f} m/s, a_max {lim.a_max:g}, d_max {lim.d_max:g} m/s²"
        + (f", j_max {lim.j_max:g} m/s³" if lim.jerk_limited else "")
    )
    return fig


def path_figure(result: SimulationResult) -> Figure:
    """Fig. 5: the global mission in the plane (m): stations, planned path, the robot's path,
    obstacles and where the robot stopped."""
    fig, (ax,) = _figure(1, size=(9.0, 7.0))
    path = result.plan.path
    ax.plot(path.points[:, 0], path.points[:, 1], color=NOMINAL, ls="--", lw=1.5, label="planned path")
    ax.plot(result.state[:, 0], result.state[:, 1], color=ROBOT, lw=1.0, label="robot (true)")
    ax.plot(path.points[:, 0], path.points[:, 1], "ks", ms=6, label="stations")
    labels: dict[tuple[float, float], list[str]] = {}
    for i, (x, y) in enumerate(path.points):
        labels.setdefault((round(float(x), 6), round(float(y), 6)), []).append(f"S{i}")
    for (x, y), names in labels.items():
        ax.annotate("/".join(names), (x, y), xytext=(5, 5), textcoords="offset points", fontsize=9)
    for k, ob in enumerate(o for o in result.scenario.obstacles if isinstance(o, CircleObstacle)):
        ax.add_patch(Circle(ob.center, ob.radius, color="tab:orange", alpha=0.5, label="obstacle" if k == 0 else None))
        ax.annotate(f"{user_text(ob.name)} ({ob.appear:g}–{ob.disappear:g} s)", ob.center, xytext=(6, -12),
                    textcoords="offset points", fontsize=8, color="tab:orange")
    stops = [e for e in result.events if e.kind == "clear"]
    if stops:
        xy = np.array([np.interp(e.time, result.time, c) for e in stops for c in (result.state[:, 0], result.state[:, 1])])
        xy = xy.reshape(-1, 2)
        ax.plot(xy[:, 0], xy[:, 1], "x", color="tab:orange", ms=10, mew=2, label="stopped (way blocked)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"Global mission — {user_text(result.scenario.name)}")
    return fig


def _nominal_velocity(result: SimulationResult) -> np.ndarray:
    s, v, _ = result.plan.progress.sample(result.time)
    return result.plan.path.tangent(s) * v[:, None]


def velocity_reference_figure(result: SimulationResult) -> Figure:
    """Fig. 6: the nominal reference velocity (m/s) on x and y per mission, without delay."""
    vel = _nominal_velocity(result)
    fig, (ax,) = _figure(1, size=(10.0, 5.0))
    ax.plot(result.time, vel[:, 0], color="tab:blue", label="v_x reference")
    ax.plot(result.time, vel[:, 1], color="tab:green", label="v_y reference")
    _context(ax, result, legend=False, blocked=False)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("velocity (m/s)")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Reference velocity without delay (nominal plan)")
    return fig


def _xy_axes(result: SimulationResult, title: str) -> tuple[Figure, list[Axes]]:
    fig, axes = _figure(2)
    axes[0].set_ylabel("x (m)")
    axes[1].set_ylabel("y (m)")
    axes[1].set_xlabel("time (s)")
    fig.suptitle(title)
    return fig, axes


def tracking_figure(result: SimulationResult) -> Figure:
    """Fig. 7: x and y (m) of the reference (blue) and the robot (red) against time (s)."""
    fig, axes = _xy_axes(result, "Reference tracking")
    for i, ax in enumerate(axes):
        ax.plot(result.time, result.reference_pose[:, i], color=REF, lw=2, label="reference")
        ax.plot(result.time, result.state[:, i], color=ROBOT, lw=1, label="robot")
        _context(ax, result)
    return fig


def updated_positions_figure(result: SimulationResult) -> Figure:
    """Fig. 8: planned (nominal) and updated reference positions x, y (m) against time (s)."""
    fig, axes = _xy_axes(result, "Planned and updated reference positions")
    for i, ax in enumerate(axes):
        ax.plot(result.time, result.nominal_pose[:, i], color=NOMINAL, ls="--", label="planned")
        ax.plot(result.time, result.reference_pose[:, i], color=REF, lw=2, label="updated")
        _context(ax, result)
    return fig


def updated_velocity_figure(result: SimulationResult) -> Figure:
    """Fig. 9: updated reference velocities v_x, v_y (m/s) against time (s), the planned ones dashed."""
    fig, axes = _figure(2)
    nominal = _nominal_velocity(result)
    for i, (ax, name) in enumerate(zip(axes, ("v_x", "v_y"))):
        ax.plot(result.time, nominal[:, i], color=NOMINAL, ls="--", label=f"{name} planned")
        ax.plot(result.time, result.reference_velocity[:, i], color=REF, lw=2, label=f"{name} updated")
        ax.set_ylabel(f"{name} (m/s)")
        _context(ax, result)
    axes[1].set_xlabel("time (s)")
    fig.suptitle(f"Updated reference velocities — policy {result.policy}")
    return fig


def updated_tracking_figure(result: SimulationResult) -> Figure:
    """Fig. 10: updated reference positions (m) with the robot's trajectory against time (s)."""
    fig, axes = _xy_axes(result, f"Updated reference tracking — policy {result.policy}")
    for i, ax in enumerate(axes):
        ax.plot(result.time, result.nominal_pose[:, i], color=NOMINAL, ls="--", lw=1, label="planned")
        ax.plot(result.time, result.reference_pose[:, i], color=REF, lw=2, label="updated reference")
        ax.plot(result.time, result.state[:, i], color=ROBOT, lw=1, label="robot")
        _context(ax, result)
    return fig


def delay_figure(result: SimulationResult) -> Figure:
    """Fig. 11: the delay δ(t) (s), with mission ends and the intervals the way was blocked."""
    fig, (ax,) = _figure(1, size=(10.0, 5.0))
    ax.plot(result.time, result.robot_delay, color=ROBOT, lw=0.6, alpha=0.5, label="delay of the robot (noisy)")
    ax.plot(result.time, result.delay, color=REF, lw=2, label="delay δ(t) of the reference")
    ax.axhline(0.0, color="k", lw=0.8)
    _context(ax, result)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("delay (s)")
    ax.set_title(f"Delay — policy {result.policy}, final {result.final_delay:.3f} s, max {result.delay.max():.3f} s")
    return fig


def wheels_figure(result: SimulationResult) -> Figure:
    """The four wheel speeds (rad/s) against time (s), with the wheel-speed limit if set."""
    fig, (ax,) = _figure(1, size=(10.0, 5.0))
    for i, name in enumerate(WHEEL_NAMES):
        ax.plot(result.time, result.wheel_speeds[:, i], lw=0.8, label=name)
    wmax = result.scenario.geometry.max_wheel_speed
    if wmax is not None:
        ax.axhline(wmax, color="k", ls="--", lw=1, label=f"limit ±{wmax:g} rad/s")
        ax.axhline(-wmax, color="k", ls="--", lw=1)
    _context(ax, result)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("wheel speed (rad/s)")
    ax.set_title("Wheel speeds (1 front-left, 2 front-right, 3 rear-left, 4 rear-right)")
    return fig


def errors_figure(result: SimulationResult) -> Figure:
    """Tracking errors e = y_ref − x (m, m, rad) against time (s), with the Table-2 statistics."""
    err = result.errors()
    stats = result.tracking_statistics()
    fig, axes = _figure(3, size=(10.0, 7.5))
    units = ("m", "m", "rad")
    for i, (ax, name) in enumerate(zip(axes, ("e_x", "e_y", "e_θ"))):
        ax.plot(result.time, err[:, i], color=ROBOT, lw=0.6, label=name)
        ax.set_ylabel(f"{name} ({units[i]})")
        paper = (
            f"; paper m = {PAPER_TABLE2.mean_abs[i]:.1e}, s = {PAPER_TABLE2.std_abs[i]:.1e}"
            if result.scenario.name in ("paper", "paper-clear")
            else ""
        )
        ax.set_title(f"{name}: m = {stats.mean_abs[i]:.2e}, s = {stats.std_abs[i]:.2e} {units[i]}{paper}", fontsize=9)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Tracking errors against the true state")
    return fig


def compare_figure(results: Sequence[SimulationResult], labels: Sequence[str] | None = None) -> Figure:
    """δ(t) (s) of several runs (e.g. one per policy) on one axis, and their reference speeds (m/s)."""
    fig, (ax_d, ax_v) = _figure(2)
    for i, r in enumerate(results):
        label = user_text(r.policy if labels is None else labels[i], 2 * TEXT_LIMIT, legend=True)
        line = ax_d.plot(r.time, r.delay, lw=2, label=label)[0]
        ax_v.plot(r.time, r.reference.speed(r.time), lw=1.2, color=line.get_color(), label=label)
    if results:
        _context(ax_d, results[0], legend=False)
        ax_v.axhline(results[0].plan.limits.v_max, color="k", ls=":", lw=1, label="v_max")
    ax_d.set_ylabel("delay (s)")
    ax_d.legend(loc="best", fontsize=8)
    ax_v.set_ylabel("reference speed (m/s)")
    ax_v.set_xlabel("time (s)")
    ax_v.legend(loc="best", fontsize=8)
    fig.suptitle("Reconfiguration policies compared")
    return fig


def montecarlo_figure(batch: BatchResult, tolerance: float) -> Figure:
    """Histograms across runs: the global mission's lateness (s) and each mission's delay at arrival (s).

    The on-time shares in the legends are the batch's own (:meth:`BatchResult.on_time`,
    :meth:`BatchResult.missions_on_time`): a run cut by its horizon is never on time, whatever its
    lateness bound.
    """
    fig, (ax_g, ax_m) = _figure(2, size=(10.0, 7.0), sharex=False)
    late = batch.lateness
    on_time = float(np.mean(batch.on_time(tolerance)))
    unfinished = 1.0 - float(np.mean(batch.completed))
    bins = np.linspace(min(late.min(), 0.0), max(late.max(), tolerance) + 1e-9, 41)
    ax_g.hist(late, bins=bins, color=REF, alpha=0.8, label=f"global mission ({len(batch)} runs)")
    label = f"on time ≤ {tolerance:g} s: {100 * on_time:.1f} %"
    if unfinished > 0:
        label += f" ({100 * unfinished:.1f} % unfinished within the horizon)"
    ax_g.axvline(tolerance, color="k", ls="--", lw=1, label=label)
    ax_g.set_xlabel("lateness of the global mission (s)")
    ax_g.set_ylabel("runs (count)")
    ax_g.legend(loc="upper right", fontsize=8)
    names = [m.name for m in batch.scenario.global_mission.missions]
    d = batch.delays_at_arrival
    finite = d[np.isfinite(d)]
    edges = np.linspace(min(finite.min(), 0.0) if finite.size else 0.0, max(finite.max() if finite.size else 1.0, tolerance) + 1e-9, 41)
    missions_on_time = np.mean(batch.missions_on_time(tolerance), axis=0)
    for i, name in enumerate(names):
        col = d[:, i][np.isfinite(d[:, i])]
        ax_m.hist(col, bins=edges, histtype="step", lw=1.5, label=f"{user_text(name, legend=True)}: on time {100 * missions_on_time[i]:.1f} %")
    ax_m.axvline(tolerance, color="k", ls="--", lw=1)
    ax_m.set_xlabel("delay at arrival (s)")
    ax_m.set_ylabel("runs (count)")
    ax_m.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"Monte Carlo — {user_text(batch.scenario.name)}, policy {batch.policy}")
    return fig


#: File stem → figure function, in the order ``mecanum simulate`` writes them.
FIGURES: dict[str, Callable[[SimulationResult], Figure]] = {
    "fig04_profile": profile_figure,
    "fig05_path": path_figure,
    "fig06_velocity_reference": velocity_reference_figure,
    "fig07_tracking": tracking_figure,
    "fig08_updated_positions": updated_positions_figure,
    "fig09_updated_velocity": updated_velocity_figure,
    "fig10_updated_tracking": updated_tracking_figure,
    "fig11_delay": delay_figure,
    "wheels": wheels_figure,
    "errors": errors_figure,
}


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Save ``fig`` as PNG as a whole (a temporary file beside ``path``, with the umask's
    permissions, ``fsync``'d, then renamed: :func:`mecanum.report.outputs.atomic_file`)."""
    target = Path(path)
    with atomic_file(target) as fh:
        fig.savefig(fh, format="png")
    return target


def save_all(result: SimulationResult, folder: str | Path) -> dict[str, Path]:
    """Write every figure of :data:`FIGURES` as ``folder/<name>.png``; returns name → path."""
    out = {}
    for name, make in FIGURES.items():
        out[name] = save_figure(make(result), Path(folder) / f"{name}.png")
    return out
