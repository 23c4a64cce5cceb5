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
from matplotlib.text import Text
from matplotlib.ticker import MaxNLocator

from mecanum.model.metrics import PAPER_TABLE2
from mecanum.model.profiles import plan_rest_to_rest
from mecanum.model.sensors import CircleObstacle
from mecanum.report.outputs import atomic_file

if TYPE_CHECKING:
    from mecanum.sim.simulate import BatchResult, SimulationResult

__all__ = [
    "FIGURES",
    "profile_figure",
    "path_figure",
    "velocity_reference_figure",
    "heading_figure",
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
    "thin_labels",
    "heading_samples",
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


def thin_labels(fig: Figure, texts: Sequence[Text], *, within_axes: bool = True, pad: float = 2.0) -> list[Text]:
    """Hide the labels of ``texts`` that would overlap an earlier kept one (or a legend), or leave
    their axes (``within_axes``) or the figure; returns the labels kept, in order.

    The figure is laid out first (``draw_without_rendering``), so the test is made in display
    pixels on the figure as it will be saved; ``pad`` (px) is the smallest gap kept between two
    labels. Labels should be ``in_layout=False`` so that hiding them does not move the axes.
    """
    if not texts:
        return []
    fig.draw_without_rendering()
    canvas = fig.bbox
    taken = [leg.get_window_extent() for ax in fig.axes if (leg := ax.get_legend()) is not None]
    taken += [leg.get_window_extent() for leg in fig.legends]
    kept: list[Text] = []
    for t in texts:
        box = t.get_window_extent().padded(pad)
        frame = t.axes.bbox if within_axes and t.axes is not None else canvas
        inside = (
            box.x0 >= frame.x0 - 0.5 and box.x1 <= frame.x1 + 0.5 and box.y0 >= frame.y0 - 0.5 and box.y1 <= frame.y1 + 0.5
            and box.x0 >= canvas.x0 and box.x1 <= canvas.x1 and box.y0 >= canvas.y0 and box.y1 <= canvas.y1
        )
        if inside and not any(box.overlaps(other) for other in taken):
            taken.append(box)
            kept.append(t)
        else:
            t.set_visible(False)
    return kept


def _legend_beside(ax: Axes) -> None:
    """The axes' legend to the right of the plot, outside it: it never covers a curve (and needs
    no search for the "best" place, slow on runs of many samples)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)


def _context(ax: Axes, result: SimulationResult, *, legend: bool = True, blocked: bool = True) -> list[Text]:
    """Nominal mission ends as dotted lines, blocked intervals shaded and named; returns the name
    labels (thin them with :func:`thin_labels` once the figure is complete)."""
    ends = result.plan.missions
    lw = 1.0 if len(ends) <= 20 else 0.5  # a hundred mission ends stay a light texture
    for i, pm in enumerate(ends):
        ax.axvline(pm.nominal_end, color="0.3", ls=":", lw=lw, label="nominal mission end" if i == 0 else None)
    labels: list[Text] = []
    for i, (a, b, names) in enumerate(blocked_intervals(result) if blocked else []):
        ax.axvspan(a, b, color="tab:orange", alpha=0.18, lw=0, label="way blocked" if i == 0 else None)
        labels.append(ax.annotate(
            _names(names), xy=(a, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -12),
            textcoords="offset points", fontsize=8, color="tab:orange", annotation_clip=False, in_layout=False,
        ))
    if legend:
        _legend_beside(ax)
    return labels


def _thin_context(fig: Figure, labels: Sequence[Text]) -> Figure:
    thin_labels(fig, labels)
    return fig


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


def _station_label(indices: Sequence[int]) -> str:
    """"S0/S2" for a few visits of one place, "S0/S4/…/S96 (25 visits)" for many."""
    if len(indices) <= 3:
        return "/".join(f"S{i}" for i in indices)
    return f"S{indices[0]}/S{indices[1]}/…/S{indices[-1]} ({len(indices)} visits)"


def heading_samples(result: SimulationResult, count: int = 60) -> np.ndarray:
    """Indices of about ``count`` samples spread evenly over the robot's motion, translation (m)
    and rotation (rad × the chassis' half-diagonal l, m) together, so that turns on the spot get
    arrows too; always the first and last sample."""
    xy, th = result.state[:, :2], np.unwrap(result.state[:, 2])
    step = np.hypot(*np.diff(xy, axis=0).T) + result.scenario.geometry.l * np.abs(np.diff(th))
    run = np.concatenate(([0.0], np.cumsum(step)))
    if run[-1] <= 0:
        return np.array([0, len(run) - 1])
    marks = np.linspace(0.0, run[-1], max(count, 2))
    idx = np.searchsorted(run, marks, side="left").clip(0, len(run) - 1)
    return np.unique(np.concatenate(([0], idx, [len(run) - 1])))


def path_figure(result: SimulationResult) -> Figure:
    """Fig. 5: the global mission in the plane (m): stations, planned path, the robot's path with
    arrows for its heading θ, obstacles and where the robot stopped.

    A place visited several times gets one label naming its station indices (shortened past three
    visits); labels that would overlap another or leave the axes are left out.
    """
    fig, (ax,) = _figure(1, size=(9.0, 7.0))
    path = result.plan.path
    ax.plot(path.points[:, 0], path.points[:, 1], color=NOMINAL, ls="--", lw=1.5, label="planned path")
    ax.plot(result.state[:, 0], result.state[:, 1], color=ROBOT, lw=1.0, label="robot (true)")
    ax.plot(path.points[:, 0], path.points[:, 1], "ks", ms=6, label="stations")
    span = max(float(np.ptp(path.points[:, 0])), float(np.ptp(path.points[:, 1])), 1.0)
    k = heading_samples(result)
    arrow = 0.04 * span
    th = result.state[k, 2]
    ax.quiver(
        result.state[k, 0], result.state[k, 1], arrow * np.cos(th), arrow * np.sin(th), angles="xy",
        scale_units="xy", scale=1.0, color=ROBOT, width=0.003, alpha=0.8, label="heading θ (robot)", zorder=3,
    )
    places: dict[tuple[float, float], list[int]] = {}
    for i, (x, y) in enumerate(path.points):
        places.setdefault((round(float(x), 6), round(float(y), 6)), []).append(i)
    mid_x = float(path.points[:, 0].min() + path.points[:, 0].max()) / 2
    labels: list[Text] = []
    for (x, y), indices in places.items():
        right = x > mid_x  # labels toward the middle of the plot
        labels.append(ax.annotate(
            _station_label(indices), (x, y), xytext=(-5 if right else 5, 5), textcoords="offset points",
            ha="right" if right else "left", fontsize=9, in_layout=False, annotation_clip=False,
        ))
    for j, ob in enumerate(o for o in result.scenario.obstacles if isinstance(o, CircleObstacle)):
        ax.add_patch(Circle(ob.center, ob.radius, color="tab:orange", alpha=0.5, label="obstacle" if j == 0 else None))
        labels.append(ax.annotate(  # under the disc
            f"{user_text(ob.name)} ({ob.appear:g}–{ob.disappear:g} s)", (ob.center[0], ob.center[1] - ob.radius),
            xytext=(0, -3), textcoords="offset points", ha="center", va="top", fontsize=8, color="tab:orange",
            in_layout=False, annotation_clip=False,
        ))
    stops = [e for e in result.events if e.kind == "clear"]
    if stops:
        xy = np.array([np.interp(e.time, result.time, c) for e in stops for c in (result.state[:, 0], result.state[:, 1])])
        xy = xy.reshape(-1, 2)
        ax.plot(xy[:, 0], xy[:, 1], "x", color="tab:orange", ms=10, mew=2, label="stopped (way blocked)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"Global mission — {user_text(result.scenario.name)}")
    thin_labels(fig, labels)
    return fig


def _nominal_velocity(result: SimulationResult) -> np.ndarray:
    s, v, _ = result.plan.progress.sample(result.time)
    return result.plan.path.tangent(s) * v[:, None]


def velocity_reference_figure(result: SimulationResult) -> Figure:
    """Fig. 6: the nominal reference velocity (m/s) on x and y, one panel each (on a diagonal the
    two are equal and one line would hide the other), without delay, against time (s)."""
    vel = _nominal_velocity(result)
    fig, axes = _figure(2, size=(10.0, 6.0))
    axes[1].sharey(axes[0])  # one scale: equal speeds look equal
    for i, (ax, name, color) in enumerate(zip(axes, ("v_x", "v_y"), ("tab:blue", "tab:green"))):
        ax.plot(result.time, vel[:, i], color=color, lw=1.5, label=f"{name} reference")
        _context(ax, result, legend=False, blocked=False)
        ax.set_ylabel(f"{name} (m/s)")
        _legend_beside(ax)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Reference velocity without delay (nominal plan)")
    return fig


def _wrapped_deg(theta: np.ndarray) -> np.ndarray:
    """θ (rad) as degrees in [−180, 180), NaN inserted where it wraps so no line crosses the plot."""
    deg = (np.degrees(np.asarray(theta, dtype=float)) + 180.0) % 360.0 - 180.0
    jump = np.abs(np.diff(deg)) > 180.0
    out = deg.copy()
    out[1:][jump] = np.nan
    return out


def heading_figure(result: SimulationResult) -> Figure:
    """Heading: the reference's θ_ref and the robot's θ (degrees, wrapped to [−180°, 180°)) against
    time (s), and the heading error e_θ = θ_ref − θ (degrees), with mission ends and blocked
    intervals."""
    fig, (ax_h, ax_e) = _figure(2, size=(10.0, 6.0))
    ax_h.plot(result.time, _wrapped_deg(result.reference_pose[:, 2]), color=REF, lw=4, alpha=0.45, label="θ_ref (reference)")
    ax_h.plot(result.time, _wrapped_deg(result.state[:, 2]), color=ROBOT, lw=1, label="θ (robot)")
    ax_h.set_ylim(-190.0, 190.0)
    ax_h.set_yticks([-180, -90, 0, 90, 180])
    ax_h.set_ylabel("heading (°)")
    labels = _context(ax_h, result)
    e = np.degrees(result.errors()[:, 2])
    ax_e.plot(result.time, e, color=ROBOT, lw=0.6, label="e_θ")
    ax_e.axhline(0.0, color="k", lw=0.8)
    labels += _context(ax_e, result, legend=False)
    _legend_beside(ax_e)
    ax_e.set_ylabel("e_θ (°)")
    ax_e.set_xlabel("time (s)")
    fig.suptitle(f"Heading — |e_θ| mean {np.mean(np.abs(e)):.2f}°, max {np.max(np.abs(e)):.2f}°")
    return _thin_context(fig, labels)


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
    labels: list[Text] = []
    for i, ax in enumerate(axes):
        ax.plot(result.time, result.reference_pose[:, i], color=REF, lw=2, label="reference")
        ax.plot(result.time, result.state[:, i], color=ROBOT, lw=1, label="robot")
        labels += _context(ax, result)
    return _thin_context(fig, labels)


def updated_positions_figure(result: SimulationResult) -> Figure:
    """Fig. 8: planned (nominal) and updated reference positions x, y (m) against time (s)."""
    fig, axes = _xy_axes(result, "Planned and updated reference positions")
    labels: list[Text] = []
    for i, ax in enumerate(axes):
        ax.plot(result.time, result.nominal_pose[:, i], color=NOMINAL, ls="--", label="planned")
        ax.plot(result.time, result.reference_pose[:, i], color=REF, lw=2, label="updated")
        labels += _context(ax, result)
    return _thin_context(fig, labels)


def updated_velocity_figure(result: SimulationResult) -> Figure:
    """Fig. 9: updated reference velocities v_x, v_y (m/s) against time (s), the planned ones dashed."""
    fig, axes = _figure(2)
    nominal = _nominal_velocity(result)
    labels: list[Text] = []
    for i, (ax, name) in enumerate(zip(axes, ("v_x", "v_y"))):
        ax.plot(result.time, nominal[:, i], color=NOMINAL, ls="--", label=f"{name} planned")
        ax.plot(result.time, result.reference_velocity[:, i], color=REF, lw=2, label=f"{name} updated")
        ax.set_ylabel(f"{name} (m/s)")
        labels += _context(ax, result)
    axes[1].set_xlabel("time (s)")
    fig.suptitle(f"Updated reference velocities — policy {result.policy}")
    return _thin_context(fig, labels)


def updated_tracking_figure(result: SimulationResult) -> Figure:
    """Fig. 10: updated reference positions (m) with the robot's trajectory against time (s)."""
    fig, axes = _xy_axes(result, f"Updated reference tracking — policy {result.policy}")
    labels: list[Text] = []
    for i, ax in enumerate(axes):
        ax.plot(result.time, result.nominal_pose[:, i], color=NOMINAL, ls="--", lw=1, label="planned")
        ax.plot(result.time, result.reference_pose[:, i], color=REF, lw=2, label="updated reference")
        ax.plot(result.time, result.state[:, i], color=ROBOT, lw=1, label="robot")
        labels += _context(ax, result)
    return _thin_context(fig, labels)


def delay_figure(result: SimulationResult) -> Figure:
    """Fig. 11: the delay δ(t) (s), with mission ends and the intervals the way was blocked."""
    fig, (ax,) = _figure(1, size=(10.0, 5.0))
    ax.plot(result.time, result.robot_delay, color=ROBOT, lw=0.6, alpha=0.5, label="delay of the robot (noisy)")
    ax.plot(result.time, result.delay, color=REF, lw=2, label="delay δ(t) of the reference")
    ax.axhline(0.0, color="k", lw=0.8)
    labels = _context(ax, result)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("delay (s)")
    ax.set_title(f"Delay — policy {result.policy}, final {result.final_delay:.3f} s, max {result.delay.max():.3f} s")
    return _thin_context(fig, labels)


def _reference_wheel_speeds(result: SimulationResult) -> np.ndarray:
    """Wheel speeds (rad/s, shape (N+1, 4)) the reference alone asks for: B⁺(θ_ref) Ẏ_ref."""
    from mecanum.model.kinematics import inverse_kinematics

    return inverse_kinematics(result.scenario.geometry, result.reference_pose[:, 2], result.reference_velocity)


def wheels_figure(result: SimulationResult) -> Figure:
    """One panel per wheel (FL, FR, RL, RR): the speed commanded and held (rad/s), what the
    controller asked for where the wheel-speed limit cut it, the reference's own wheel speed
    (feed-forward B⁺(θ_ref) Ẏ_ref) and the limit ±ω_max (rad/s) if set, against time (s)."""
    fig = Figure(figsize=(10.0, 7.0), dpi=100, layout="constrained")
    axes = list(fig.subplots(2, 2, sharex=True, sharey=True).ravel())
    wmax = result.scenario.geometry.max_wheel_speed
    ff = _reference_wheel_speeds(result)
    cut = result.saturation < 1.0
    scale = np.where(cut, result.saturation, 1.0)
    labels: list[Text] = []
    for i, (ax, name) in enumerate(zip(axes, WHEEL_NAMES)):
        ax.grid(True, alpha=0.3)
        ax.plot(result.time, result.wheel_speeds[:, i], color=ROBOT, lw=0.5, alpha=0.8, label=name)
        if cut.any():
            asked = np.where(cut, result.wheel_speeds[:, i] / scale, np.nan)
            ax.plot(result.time, asked, color="tab:purple", lw=0.5, label="asked (before the limit)")
        ax.plot(result.time, ff[:, i], color=REF, lw=1.5, label="reference (feed-forward)")
        if wmax is not None:
            ax.axhline(wmax, color="k", ls="--", lw=1, label=f"limit ±{wmax:g} rad/s")
            ax.axhline(-wmax, color="k", ls="--", lw=1)
        labels += _context(ax, result, legend=False)
        ax.set_title(f"{i + 1}: {name} ({('front', 'front', 'rear', 'rear')[i]}-{('left', 'right')[i % 2]})", fontsize=9)
        ax.set_ylabel(f"ω_{name} (rad/s)")
        if i >= 2:
            ax.set_xlabel("time (s)")
    handles, names = axes[0].get_legend_handles_labels()
    names = ["command (held)" if n == WHEEL_NAMES[0] else n for n in names]
    fig.legend(handles, names, loc="outside lower center", ncols=min(len(names), 4), fontsize=8)
    share = float(np.mean(cut))
    fig.suptitle("Wheel speeds" + (f" — limit reached in {100 * share:.1f} % of samples" if wmax is not None else " — no limit set"))
    return _thin_context(fig, labels)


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
    """δ(t) (s) of several runs (e.g. one per policy) on one axis, and their reference speeds (m/s),
    against time (s). The legends stand beside the axes, and each curve is drawn thinner and on top
    of the one before, so a curve equal to another (catch-up and deadline with nothing to catch up)
    still shows, as a thin line inside a thick one."""
    fig, (ax_d, ax_v) = _figure(2)
    names: list[Text] = []
    for i, r in enumerate(results):
        label = user_text(r.policy if labels is None else labels[i], TEXT_LIMIT, legend=True)
        line = ax_d.plot(r.time, r.delay, lw=max(3.2 - 1.0 * i, 0.8), zorder=2 + i, label=label)[0]
        ax_v.plot(r.time, r.reference.speed(r.time), lw=max(2.4 - 0.7 * i, 0.7), zorder=2 + i, color=line.get_color(),
                  label=label)
    if results:
        names = _context(ax_d, results[0], legend=False)
        ax_v.axhline(results[0].plan.limits.v_max, color="k", ls=":", lw=1, label="v_max")
    ax_d.set_ylabel("delay (s)")
    _legend_beside(ax_d)
    ax_v.set_ylabel("reference speed (m/s)")
    ax_v.set_xlabel("time (s)")
    _legend_beside(ax_v)
    fig.suptitle("Reconfiguration policies compared")
    return _thin_context(fig, names)


#: Most missions named on the x axis of :func:`montecarlo_figure`; more are numbered.
NAMED_MISSIONS = 12


def _ecdf(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted values and the share (%) of them at or below each: the steps of an ECDF."""
    x = np.sort(values)
    return x, 100.0 * np.arange(1, x.size + 1) / x.size


def montecarlo_figure(batch: BatchResult, tolerance: float) -> Figure:
    """Across runs: the ECDF of the global mission's lateness (s) — the share of runs at most that
    late, so the tail shows however many runs are on time —, each mission's delay at arrival (s:
    median, 5–95 % and the largest), and each mission's on-time share (%).

    The on-time shares are the batch's own (:meth:`BatchResult.on_time`,
    :meth:`BatchResult.missions_on_time`): a run cut by its horizon is never on time, whatever its
    lateness bound. Missions are named on the x axis up to :data:`NAMED_MISSIONS`, numbered past.
    """
    fig, (ax_g, ax_m, ax_s) = _figure(3, size=(10.0, 9.0), sharex=False)
    late = np.asarray(batch.lateness, dtype=float)
    on_time = float(np.mean(batch.on_time(tolerance)))
    unfinished = 1.0 - float(np.mean(batch.completed))
    x, share = _ecdf(late)
    ax_g.step(np.concatenate(([min(x[0], 0.0)], x)), np.concatenate(([0.0], share)), where="post", color=REF, lw=2,
              label=f"global mission ({len(batch)} runs)")
    ax_g.plot(x, share, "o", color=REF, ms=3)
    label = f"on time ≤ {tolerance:g} s: {100 * on_time:.1f} %"
    if unfinished > 0:
        label += f" ({100 * unfinished:.1f} % unfinished within the horizon)"
    ax_g.axvline(tolerance, color="k", ls="--", lw=1, label=label)
    ax_g.set_ylim(-3.0, 103.0)
    ax_g.set_xlabel("lateness of the global mission (s)")
    ax_g.set_ylabel("runs at most this late (%)")
    ax_g.legend(loc="lower right", fontsize=8)
    missions = batch.scenario.global_mission.missions
    n = len(missions)
    idx = np.arange(1, n + 1)
    d = np.asarray(batch.delays_at_arrival, dtype=float).reshape(len(batch), n)
    stats = np.full((4, n), np.nan)  # 5 %, median, 95 %, max
    for i in range(n):
        col = d[:, i][np.isfinite(d[:, i])]
        if col.size:
            stats[:, i] = [*np.percentile(col, [5.0, 50.0, 95.0]), col.max()]
    ax_m.vlines(idx, stats[0], stats[2], color=REF, lw=3 if n <= 30 else 1.5, alpha=0.5, label="5–95 % of runs")
    ax_m.plot(idx, stats[1], "o", color=REF, ms=4 if n <= 30 else 2, label="median")
    ax_m.plot(idx, stats[3], "v", color=ROBOT, ms=4 if n <= 30 else 2, label="largest")
    ax_m.axhline(tolerance, color="k", ls="--", lw=1, label=f"tolerance {tolerance:g} s")
    ax_m.set_ylabel("delay at arrival (s)")
    _legend_beside(ax_m)
    missions_on_time = 100.0 * np.mean(batch.missions_on_time(tolerance), axis=0)
    ax_s.bar(idx, missions_on_time, width=0.8, color=REF, alpha=0.8, label="on time")
    ax_s.set_ylim(0.0, 105.0)
    ax_s.set_ylabel("runs on time (%)")
    for ax in (ax_m, ax_s):
        ax.set_xlim(0.4, n + 0.6)
    if n <= NAMED_MISSIONS:
        ax_m.set_xticks(idx, [""] * n)
        ax_s.set_xticks(idx, [user_text(m.name, 18) or str(i) for i, m in zip(idx, missions)], rotation=25, ha="right",
                        fontsize=8)
        ax_s.set_xlabel("mission")
    else:
        for ax in (ax_m, ax_s):
            ax.xaxis.set_major_locator(MaxNLocator(integer=True, nbins=20))
        ax_s.set_xlabel("mission (number, in order)")
    fig.suptitle(f"Monte Carlo — {user_text(batch.scenario.name)}, policy {batch.policy}, {len(batch)} runs")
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
    "heading": heading_figure,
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
