"""Figures of a fleet run (matplotlib, no pyplot state): a Gantt of missions per robot, zone
occupancy over time, δ(t) per robot with the delay messages, the fleet's paths with its zones.

Every function takes a :class:`~mecanum.fleet.results.FleetResult` and returns a matplotlib ``Figure``;
:func:`fleet_figures` writes the four as PNG. They stay readable from 1 to 50 robots: robots are
named in a legend beside the plot up to :data:`LEGEND_ROBOTS`, beyond that by labels on the plot
thinned so that none overlaps another (:func:`mecanum.report.figures.thin_labels`); the heights grow
with the rows and stop at :data:`MAX_HEIGHT`. Times in s, positions in m.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon
from matplotlib.text import Text

from mecanum.report.figures import save_figure, thin_labels, user_text
from mecanum.report.fleet.files import FLEET_FIGURE_NAMES, mission_started

if TYPE_CHECKING:
    from mecanum.fleet.results import FleetBatchResult, FleetResult
    from mecanum.sim.results import SimulationResult

__all__ = [
    "FLEET_FIGURES",
    "LEGEND_ROBOTS",
    "MAX_HEIGHT",
    "fleet_compare_figure",
    "fleet_delay_figure",
    "fleet_montecarlo_figure",
    "fleet_figures",
    "fleet_paths_figure",
    "gantt_figure",
    "robot_colors",
    "zones_figure",
]

#: Most robots named in a legend; more are named by thinned labels on the plot.
LEGEND_ROBOTS = 12
#: Largest figure height (inches) however many rows (robots, zones).
MAX_HEIGHT = 14.0
HANDOFF, ZONE_DEP, WAIT, SWAP = "tab:green", "tab:purple", "0.15", "tab:orange"
ZONE_BAND = "tab:orange"
USER_ZONE = "tab:purple"
NOMINAL_BAR = "0.86"


def robot_colors(n: int) -> list[tuple[float, float, float, float]]:
    """A colour per robot: tab10 up to 10 robots, tab20 up to 20, evenly spaced turbo colours beyond."""
    if n <= 10:
        cmap = colormaps["tab10"]
        return [cmap(i) for i in range(n)]
    if n <= 20:
        cmap = colormaps["tab20"]
        return [cmap(i) for i in range(n)]
    cmap = colormaps["turbo"]
    return [cmap(x) for x in np.linspace(0.05, 0.95, n)]


def _rows_figure(rows: int, width: float = 11.0) -> tuple[Figure, Axes]:
    height = min(max(3.2, 1.6 + 0.26 * rows), MAX_HEIGHT)
    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    ax = fig.subplots()
    ax.grid(True, axis="x", alpha=0.3)
    return fig, ax


def _row_ticks(ax: Axes, names: Sequence[str], height_in: float) -> None:
    """One tick per row, labelled with its (shortened) name; past what the height holds at 7 pt,
    every k-th row only."""
    n = len(names)
    fits = max(int(height_in * 72 / 9.5), 1)  # rows of 7-pt text the axes can hold
    step = max(1, math.ceil(n / fits))
    idx = list(range(0, n, step))
    ax.set_yticks(idx, [user_text(names[i], 18) for i in idx], fontsize=7 if n > 12 else 9)
    ax.set_ylim(n - 0.5, -0.5)  # the first row on top


def _legend_beside(ax: Axes, handles: Sequence[object], title: str | None = None) -> None:
    ax.legend(handles=list(handles), loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8,
              title=title, title_fontsize=8)


def _robot_handles(names: Sequence[str], colors: Sequence[object], **line: object) -> list[Line2D]:
    return [Line2D([], [], color=c, label=user_text(n, 24, legend=True), **line) for n, c in zip(names, colors)]


def _end(run: SimulationResult) -> float:
    return float(run.time[-1])


def gantt_figure(result: FleetResult) -> Figure:
    """Per robot a row; its missions as bars against time (s): nominal [nominal start, nominal end]
    light, actual [when its reference left the station, its arrival] solid (an open end at the end of
    the run when it never arrived); waits at dependencies hatched; an arrow from the robot waited for
    to the robot that waited, at the time the gate opened (green: hand-off, purple: zone); a
    re-ordered zone visit (``reorder``) as a star on the row of the robot that went first, joined by a
    dashed line to the robot it went ahead of, at the time of the swap."""
    names, n = result.names, len(result.runs)
    colors = robot_colors(n)
    fig, ax = _rows_figure(n)
    nominal: list[tuple[int, float, float]] = []
    for i, (run, color) in enumerate(zip(result.runs, colors)):
        starts = mission_started(run)
        arrivals = run.outcome.arrival_times
        nominal += [(i, pm.nominal_start, pm.nominal_end - pm.nominal_start) for pm in run.plan.missions]
        for done in (True, False):  # one call per robot and kind: thousands of missions draw fast
            bars = [
                (a, (float(arrivals[k]) if done else _end(run)) - a)
                for k, a in enumerate(starts)
                if a is not None and math.isfinite(arrivals[k]) == done
            ]
            if bars:
                left, width = np.array(bars).T
                ax.barh(np.full(left.size, i), np.maximum(width, 0.0), left=left, height=0.34, color=color,
                        edgecolor="white", lw=0.6, ls="-" if done else "--")
    if nominal:
        rows, left, width = np.array(nominal).T
        ax.barh(rows, width, left=left, height=0.72, color=NOMINAL_BAR, edgecolor="white", lw=0.8, zorder=0.9)
    index = {name: i for i, name in enumerate(names)}
    kinds: set[str] = set()
    for w in result.waits:
        i = index.get(w.robot)
        if i is None or not math.isfinite(w.since):
            continue
        until = w.until if math.isfinite(w.until) else _end(result.runs[i])
        ax.barh(i, max(until - w.since, 0.0), left=w.since, height=0.72, facecolor="none", edgecolor=WAIT, hatch="////",
                lw=0.6)
        if not math.isfinite(w.until):
            continue
        kind = w.kind
        kinds.add(kind)
        for other in w.waits_for:
            j = index.get(other)
            if j is None or j == i:
                continue
            ax.annotate("", xy=(w.until, i), xytext=(w.until, j), annotation_clip=False, in_layout=False,
                        arrowprops={"arrowstyle": "-|>", "color": HANDOFF if kind == "hand-off" else ZONE_DEP,
                                    "lw": 1.0, "shrinkA": 2, "shrinkB": 4, "mutation_scale": 10})
    for sw in result.swaps:  # a visit granted ahead of the robot due first: a star on its row, a line to the other's
        i, j = index.get(sw.first), index.get(sw.then)
        if i is None or j is None:
            continue
        ax.plot([sw.time, sw.time], [j, i], color=SWAP, lw=0.9, ls="--", zorder=3)
        ax.plot([sw.time], [i], marker="*", color=SWAP, ms=9, mec="white", mew=0.5, zorder=4)
    ax.axvline(result.nominal_end, color="k", ls=":", lw=1)
    _row_ticks(ax, names, fig.get_figheight())
    handles: list[object] = [
        Patch(facecolor=NOMINAL_BAR, label="nominal mission"),
        Patch(facecolor="0.35", label="actual (left station → arrived)"),
        Patch(facecolor="none", edgecolor=WAIT, hatch="////", label="held at a dependency"),
        Line2D([], [], color="k", ls=":", lw=1, label=f"global nominal end {result.nominal_end:.1f} s"),
    ]
    if "hand-off" in kinds:
        handles.append(Line2D([], [], color=HANDOFF, marker=">", label="waited for a hand-off"))
    if "zone" in kinds:
        handles.append(Line2D([], [], color=ZONE_DEP, marker=">", label="waited for a zone"))
    if result.swaps:
        handles.append(Line2D([], [], color=SWAP, marker="*", ls="--", label="zone visit re-ordered (★ went first)"))
    _legend_beside(ax, handles)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("robot")
    late = result.lateness
    ax.set_title(f"Missions per robot — {user_text(result.scenario.name)}, policy {result.policy}, "
                 f"lateness {'≥ ' if not result.completed else ''}{late:+.2f} s", fontsize=10)
    return fig


def _span(enter: float, exit_: float, end: float) -> tuple[float, float] | None:
    """(left, width) in s of a bar from ``enter`` to ``exit_`` (to ``end`` when the exit is inf or
    NaN); None when never entered."""
    if not math.isfinite(enter):
        return None
    b = exit_ if math.isfinite(exit_) else end
    return enter, max(b - enter, 0.0)


def zones_figure(result: FleetResult) -> Figure:
    """Zone occupancy against time (s): a row per zone, a bar per visit [enter, exit] coloured by
    its robot (a robot that ends inside a zone: to the end of its run; a visit never entered: not
    drawn), the nominal visit as a dashed outline in the same robot's colour. Robots are named in a legend up to
    :data:`LEGEND_ROBOTS`, else on the bars (thinned)."""
    names, n = result.names, len(result.runs)
    colors = dict(zip(names, robot_colors(n)))
    ends = {name: _end(run) for name, run in zip(names, result.runs)}
    zones = result.zones
    fig, ax = _rows_figure(max(len(zones), 1))
    labels: list[Text] = []
    for z_i, z in enumerate(zones):
        for v in z.visits:
            nominal = _span(v.nominal_enter, v.nominal_exit, max(result.nominal_end, v.nominal_enter))
            if nominal is not None:
                ax.barh(z_i, nominal[1], left=nominal[0], height=0.8, facecolor="none",
                        edgecolor=colors.get(v.robot, "0.55"), lw=0.9, ls="--")
            span = _span(v.enter, v.exit, ends.get(v.robot, result.nominal_end))
            if span is None:
                continue
            ax.barh(z_i, span[1], left=span[0], height=0.5, color=colors.get(v.robot, "0.4"), edgecolor="k", lw=0.3)
            if n > LEGEND_ROBOTS:
                labels.append(ax.annotate(user_text(v.robot, 12), (span[0] + span[1] / 2, z_i), ha="center", va="center",
                                          fontsize=6, in_layout=False, annotation_clip=False))
    ax.set_xlim(left=min(float(r.time[0]) for r in result.runs))
    if zones:
        _row_ticks(ax, [z.name for z in zones], fig.get_figheight())
    else:
        ax.set_yticks([])
        ax.text(0.5, 0.5, "no conflict zones", transform=ax.transAxes, ha="center", va="center")
    handles: list[object] = [Patch(facecolor="none", edgecolor="0.55", ls="--", label="nominal visit (its robot's colour)")]
    if n <= LEGEND_ROBOTS:
        handles += [Patch(color=colors[name], label=user_text(name, 24, legend=True)) for name in names]
    _legend_beside(ax, handles)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("zone")
    ax.set_title(f"Zone occupancy — {len(zones)} zones, {n} robots", fontsize=10)
    thin_labels(fig, labels)
    return fig


def fleet_delay_figure(result: FleetResult) -> Figure:
    """δ(t) (s) of each robot's reference against time (s); each delay message marked on its
    sender's curve when sent (●), when delivered (▲, joined to its sending) and, when lost, crossed
    (✕). Robots are named in a legend up to :data:`LEGEND_ROBOTS`, else at the end of their
    curves (thinned)."""
    names, n = result.names, len(result.runs)
    colors = robot_colors(n)
    fig = Figure(figsize=(11.0, 5.5), dpi=100, layout="constrained")
    ax = fig.subplots()
    ax.grid(True, alpha=0.3)
    labels: list[Text] = []
    lw = 1.6 if n <= LEGEND_ROBOTS else 0.9
    for name, run, color in zip(names, result.runs, colors):
        ax.plot(run.time, run.delay, color=color, lw=lw)
        if n > LEGEND_ROBOTS:
            labels.append(ax.annotate(user_text(name, 12), (float(run.time[-1]), float(run.delay[-1])), xytext=(2, 0),
                                      textcoords="offset points", fontsize=6, color=color, va="center",
                                      in_layout=False, annotation_clip=False))
    index = {name: i for i, name in enumerate(names)}
    marks = {"sent": False, "delivered": False, "lost": False}
    for m in result.messages:
        i = index.get(m.robot)
        if i is None or not math.isfinite(m.time):
            continue
        run = result.runs[i]
        y = float(np.interp(m.time, run.time, run.delay))
        ax.plot([m.time], [y], "o", color=colors[i], mec="k", mew=0.5, ms=5)
        marks["sent"] = True
        if math.isfinite(m.delivered):
            ax.plot([m.time, m.delivered], [y, y], color=colors[i], lw=0.8, alpha=0.8)
            ax.plot([m.delivered], [y], "^", color=colors[i], mec="k", mew=0.5, ms=5)
            marks["delivered"] = True
        else:
            ax.plot([m.time], [y], "x", color="k", ms=8, mew=1.5)
            marks["lost"] = True
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("delay δ(t) (s)")
    marker_handles = [
        Line2D([], [], ls="", marker=mk, color="0.5", mec="k", ms=ms, label=label)
        for key, mk, ms, label in (("sent", "o", 5, "message sent"), ("delivered", "^", 5, "delivered"),
                                   ("lost", "x", 8, "lost"))
        if marks[key]
    ]
    if n <= LEGEND_ROBOTS:
        _legend_beside(ax, _robot_handles(names, colors, lw=lw))
    if marker_handles:
        fig.legend(handles=marker_handles, loc="outside lower center", ncols=len(marker_handles), fontsize=8)
    sent, lost = len(result.messages), sum(1 for m in result.messages if not math.isfinite(m.delivered))
    ax.set_title(f"Delay per robot — policy {result.policy}, {sent} messages ({lost} lost)", fontsize=10)
    thin_labels(fig, labels)
    return fig


def _piece(run: SimulationResult, s0: float, s1: float) -> np.ndarray:
    """Points (k, 2) of ``run``'s planned path between progress s0 and s1 (m), its vertices included."""
    path = run.plan.path
    s0, s1 = max(float(s0), 0.0), min(float(s1), path.length)
    if not s1 > s0:
        return path.pose(np.array([s0]))[:, :2]
    inner = path.breaks[(path.breaks > s0) & (path.breaks < s1)]
    return path.pose(np.concatenate(([s0], inner, [s1])))[:, :2]


def fleet_paths_figure(result: FleetResult) -> Figure:
    """Every robot's planned path (dashed, its colour) from its start (●) through its goals (■),
    its actual trajectory (thin); the zones as thick bands on the paths of their visits ([s_enter,
    s_exit] of each, in m of progress), each zone named once; the user zones' shapes outlined and
    named. Robots are named in a legend up to :data:`LEGEND_ROBOTS`, else beside their starts
    (thinned). Axes in m, equal scale; the figure's height follows the data's aspect."""
    names, n = result.names, len(result.runs)
    colors = robot_colors(n)
    # the canvas follows the data's shape (equal scale): no half-empty figure for a wide, flat fab
    xy = np.concatenate([run.plan.path.points for run in result.runs] + [run.state[:, :2] for run in result.runs])
    span = np.ptp(xy, axis=0) if xy.size else np.ones(2)
    height = float(np.clip(7.5 * (span[1] + 2.0) / (span[0] + 2.0) + 1.8, 4.0, MAX_HEIGHT))
    fig = Figure(figsize=(10.0, height), dpi=100, layout="constrained")
    ax = fig.subplots()
    ax.grid(True, alpha=0.3)
    labels: list[Text] = []
    index = {name: i for i, name in enumerate(names)}
    thin = n > LEGEND_ROBOTS
    zone_colors = colormaps["Dark2"].colors
    for zi, z in enumerate(result.zones):
        first: np.ndarray | None = None
        zc = zone_colors[zi % len(zone_colors)]  # one colour per zone (a band and its name alike)
        for v in z.visits:
            i = index.get(v.robot)
            if i is None or not (math.isfinite(v.s_enter) and math.isfinite(v.s_exit)):
                continue
            pts = _piece(result.runs[i], v.s_enter, v.s_exit)
            ax.plot(pts[:, 0], pts[:, 1], color=zc, lw=7, alpha=0.35, solid_capstyle="butt", zorder=1)
            if first is None:
                first = pts[len(pts) // 2] if len(pts) > 2 else pts.mean(axis=0)
        if first is not None:
            labels.append(ax.annotate(user_text(z.name, 40), tuple(first), xytext=(0, 6), textcoords="offset points",
                                      ha="center", fontsize=7, color=zc, in_layout=False, annotation_clip=False))
    for zone in result.scenario.zones:
        if hasattr(zone, "radius"):
            ax.add_patch(Circle(zone.center, zone.radius, fill=False, ec=USER_ZONE, ls="--", lw=1.2, zorder=2))
            at = (zone.center[0], zone.center[1] + zone.radius)
        else:
            verts = np.asarray(zone.vertices, dtype=float)
            ax.add_patch(Polygon(verts, closed=True, fill=False, ec=USER_ZONE, ls="--", lw=1.2, zorder=2))
            at = (float(verts[:, 0].mean()), float(verts[:, 1].max()))
        labels.append(ax.annotate(user_text(zone.name, 20), at, xytext=(0, 3), textcoords="offset points", ha="center",
                                  va="bottom", fontsize=7, color=USER_ZONE, in_layout=False, annotation_clip=False))
    for name, run, color in zip(names, result.runs, colors):
        pts = run.plan.path.points
        ax.plot(pts[:, 0], pts[:, 1], color=color, ls="--", lw=1.2, zorder=3)
        ax.plot(run.state[:, 0], run.state[:, 1], color=color, lw=0.6, alpha=0.9, zorder=4)
        ax.plot(pts[1:, 0], pts[1:, 1], "s", color=color, mec="k", mew=0.4, ms=4, zorder=5)
        ax.plot([pts[0, 0]], [pts[0, 1]], "o", color=color, mec="k", mew=0.6, ms=7, zorder=6)
        if thin:
            labels.append(ax.annotate(user_text(name, 12), (float(pts[0, 0]), float(pts[0, 1])), xytext=(4, -4),
                                      textcoords="offset points", fontsize=6, va="top", in_layout=False,
                                      annotation_clip=False))
    ax.set_aspect("equal", adjustable="box")
    ax.margins(0.06)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    generic: list[object] = [
        Line2D([], [], color="0.3", ls="--", lw=1.2, label="planned path"),
        Line2D([], [], color="0.3", lw=0.6, label="actual trajectory"),
        Line2D([], [], ls="", marker="o", color="0.5", mec="k", ms=7, label="start"),
        Line2D([], [], ls="", marker="s", color="0.5", mec="k", ms=4, label="goal"),
    ]
    if result.zones:
        generic.append(Line2D([], [], color=ZONE_BAND, lw=7, alpha=0.35,
                              label="conflict zone (held part of a path; a colour per zone)"))
    if result.scenario.zones:
        generic.append(Patch(fill=False, ec=USER_ZONE, ls="--", label="user zone"))
    if not thin:
        _legend_beside(ax, _robot_handles(names, colors, lw=1.2))
    fig.legend(handles=generic, loc="outside lower center", ncols=min(len(generic), 3), fontsize=8)
    ax.set_title(f"Fleet paths — {user_text(result.scenario.name)}, {n} robots, {len(result.zones)} zones", fontsize=10)
    thin_labels(fig, labels)
    return fig


#: File stem → figure function, in the order :func:`fleet_figures` writes them.
FLEET_FIGURES: dict[str, Callable[[FleetResult], Figure]] = {
    "fleet_gantt": gantt_figure,
    "fleet_zones": zones_figure,
    "fleet_delay": fleet_delay_figure,
    "fleet_paths": fleet_paths_figure,
}
assert tuple(FLEET_FIGURES) == FLEET_FIGURE_NAMES


def fleet_compare_figure(results: Sequence[FleetResult]) -> Figure:
    """Policies compared on one seed: per policy the global lateness and the latest robot's (s), the
    time held at zones and at hand-offs summed over the robots (s), and δ(t) (s) of the robot that
    is latest under the first policy, one curve per policy (none hidden: each drawn thinner and on
    top of the one before, the legend beside the axes)."""
    fig = Figure(figsize=(11.0, 8.0), dpi=100, layout="constrained")
    ax_l, ax_h, ax_d = fig.subplots(3, 1, height_ratios=(1.0, 1.0, 1.4))
    labels = [r.policy for r in results]
    pos = np.arange(len(results), dtype=float)
    glob = [r.lateness for r in results]
    worst = [max(run.lateness for run in r.runs) for r in results]
    ax_l.bar(pos - 0.2, glob, 0.4, color="tab:blue", label="global mission")
    ax_l.bar(pos + 0.2, worst, 0.4, color="tab:red", label="latest robot")
    ax_l.set_xticks(pos, labels)
    ax_l.set_ylabel("lateness (s)")
    ax_l.axhline(0.0, color="k", lw=0.8)
    _legend_beside(ax_l, ax_l.get_legend_handles_labels()[0])
    zone = [sum(r.time_held("zone").values()) for r in results]
    hand = [sum(r.time_held("hand-off").values()) for r in results]
    ax_h.bar(pos, zone, 0.5, color=ZONE_BAND, label="at zones")
    ax_h.bar(pos, hand, 0.5, bottom=zone, color="tab:green", label="at hand-offs")
    ax_h.set_xticks(pos, labels)
    ax_h.set_ylabel("time held, all robots (s)")
    _legend_beside(ax_h, ax_h.get_legend_handles_labels()[0])
    if results:
        first = results[0]
        lates = [run.lateness for run in first.runs]
        k = int(np.argmax(lates))
        name = first.names[k]
        for j, r in enumerate(results):
            run = r.robot(name)
            ax_d.plot(run.time, run.delay, lw=max(3.0 - 0.6 * j, 1.0), zorder=2 + j,
                      label=user_text(r.policy, 20, legend=True))
        ax_d.set_title(f"delay of {user_text(name, 24)} (the latest under {first.policy})", fontsize=10)
    ax_d.axhline(0.0, color="k", lw=0.8)
    ax_d.set_xlabel("time (s)")
    ax_d.set_ylabel("delay δ(t) (s)")
    _legend_beside(ax_d, ax_d.get_legend_handles_labels()[0])
    for ax in (ax_l, ax_h, ax_d):
        ax.grid(True, alpha=0.3)
    fig.suptitle("Fleet coordination policies on one seed")
    return fig


def fleet_montecarlo_figure(batches: dict[str, FleetBatchResult], tolerance: float) -> Figure:
    """Per policy the ECDF of the global mission's lateness (s) over the runs — the share of runs
    at most that late (%) — with the on-time limit ``tolerance`` (s) marked and each policy's
    on-time share in its legend entry."""
    fig = Figure(figsize=(10.0, 5.5), dpi=100, layout="constrained")
    ax = fig.subplots()
    for j, (label, b) in enumerate(batches.items()):
        late = np.sort(np.asarray(b.lateness, dtype=float))
        if late.size == 0:
            continue
        share = 100.0 * np.arange(1, late.size + 1) / late.size
        on = 100.0 * float(np.mean(b.on_time(tolerance)))
        ax.step(np.concatenate(([min(late[0], 0.0)], late)), np.concatenate(([0.0], share)), where="post",
                lw=max(2.6 - 0.5 * j, 1.0), zorder=2 + j, label=f"{user_text(label, 20, legend=True)}: {on:.1f} % on time")
    ax.axvline(tolerance, color="k", ls=":", lw=1, label=f"on time: ≤ {tolerance:g} s late")
    ax.set_xlabel("global lateness (s)")
    ax.set_ylabel("runs at most that late (%)")
    ax.set_ylim(-2.0, 102.0)
    ax.grid(True, alpha=0.3)
    _legend_beside(ax, ax.get_legend_handles_labels()[0])
    runs = max((len(b) for b in batches.values()), default=0)
    ax.set_title(f"Fleet Monte Carlo — {runs} runs per policy: ECDF of the global lateness", fontsize=10)
    return fig


def fleet_figures(result: FleetResult, out_dir: str | Path) -> list[Path]:
    """Write the four fleet figures as ``out_dir/<name>.png`` (each atomically); returns their
    paths in the order of :data:`FLEET_FIGURES`."""
    folder = Path(out_dir)
    return [save_figure(make(result), folder / f"{name}.png") for name, make in FLEET_FIGURES.items()]
