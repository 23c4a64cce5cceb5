"""Animated GIF of a fleet run: every robot on one map — the planned paths, the conflict zones
(highlighted while a robot holds one) and the user zones, each robot as its footprint disc in its
own colour (with a dot that stays visible at any scale), its heading and its trail; a robot held at a dependency is ringed in red, with a
dotted line to each robot it waits for; a clock and who waits for whom.

Frames are streamed to the file one at a time (the single-robot animation's encoder,
:mod:`mecanum.report.animation`), the frame count is bounded before anything is drawn. Times in s,
positions in m.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mecanum.report.animation import MAX_FRAMES, FrameBudgetError, GifStream, frame_count
from mecanum.report.outputs import atomic_file

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mecanum.fleet.results import FleetResult
    from mecanum.sim.results import SimulationResult

__all__ = ["WAIT_COLOR", "fleet_span", "fleet_frame_times", "waiting_at", "fleet_frame_figure", "animate_fleet"]

#: Colour of the ring around a waiting robot and of the line to the robot it waits for.
WAIT_COLOR = "tab:red"
#: Robots named in the legend at most (beyond, by labels beside their discs).
_LEGEND_ROBOTS = 12


def fleet_span(result: FleetResult) -> tuple[float, float]:
    """First and last sample time (s) of any robot's run."""
    return (float(min(r.time[0] for r in result.runs)), float(max(r.time[-1] for r in result.runs)))


def fleet_frame_times(result: FleetResult, fps: float, speed: float) -> np.ndarray:
    """Times (s) shown by the frames: every ``speed / fps`` s of the run, from its first sample."""
    t0, t1 = fleet_span(result)
    n = frame_count(t1 - t0, fps, speed)
    return t0 + np.arange(n) * (speed / fps)


def waiting_at(result: FleetResult, t: float) -> list[tuple[str, str, str]]:
    """The waits going on at ``t`` (s): ``(robot, robot it waits for, gate)``, one per pair; a wait
    lasts from its ``since`` to its ``until`` (to the end of the run when never released)."""
    out = []
    for w in result.waits:
        until = w.until if math.isfinite(w.until) else math.inf
        if w.since <= t < until:
            out.extend((w.robot, other, w.gate) for other in w.waits_for)
    return out


def _piece(run: SimulationResult, s0: float, s1: float) -> np.ndarray:
    """Points (k, 2) in m of the run's planned path between progress s0 and s1 (m)."""
    path = run.plan.path
    s0, s1 = max(float(s0), 0.0), min(float(s1), path.length)
    if not s1 > s0:
        return path.pose(np.array([s0]))[:, :2]
    inner = path.breaks[(path.breaks > s0) & (path.breaks < s1)]
    return path.pose(np.concatenate(([s0], inner, [s1])))[:, :2]


def _scene(result: FleetResult, width: int, height: int,
           blit: bool = False) -> tuple[Figure, Callable[[float], None], Callable[[float], np.ndarray]]:
    """The GIF's figure (on an Agg canvas), the function that sets its moving parts to a time t (s),
    and the function that renders the frame at t as RGBA pixels. With ``blit`` the moving parts
    (robots, trails, zone bands, wait lines, the clock) are drawn alone over a background rendered
    once — paths, goals, zones, grid, legend — instead of the whole figure every frame."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Polygon

    from mecanum.report.figures import user_text
    from mecanum.report.fleet.figures import robot_colors

    names, runs = result.names, result.runs
    n = len(runs)
    colors = robot_colors(n)
    legend = n <= _LEGEND_ROBOTS
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.08, 0.1, 0.7 if legend else 0.88, 0.8))
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    index = {name: i for i, name in enumerate(names)}

    bands: list[tuple[object, float, float]] = []  # (artist, enter, exit) of every zone visit
    for z in result.zones:
        for v in z.visits:
            i = index.get(v.robot)
            if i is None or not (math.isfinite(v.s_enter) and math.isfinite(v.s_exit)):
                continue
            pts = _piece(runs[i], v.s_enter, v.s_exit)
            ax.plot(pts[:, 0], pts[:, 1], color="tab:orange", lw=7, alpha=0.3, solid_capstyle="butt", zorder=1)
            # held: a red band over it (above the paths, so a frame drawn over its still background
            # is the frame drawn whole)
            (band,) = ax.plot(pts[:, 0], pts[:, 1], color="tab:red", lw=7, alpha=0.45, solid_capstyle="butt", zorder=3.5,
                              visible=False)
            enter = v.enter if math.isfinite(v.enter) else math.inf
            exit_ = v.exit if not math.isnan(v.exit) else math.inf
            bands.append((band, enter, exit_))
    for zone in result.scenario.zones:
        if hasattr(zone, "radius"):
            ax.add_patch(Circle(zone.center, zone.radius, fill=False, ec="tab:purple", ls="--", lw=1.2, zorder=2))
        else:
            ax.add_patch(Polygon(np.asarray(zone.vertices, float), closed=True, fill=False, ec="tab:purple", ls="--",
                                 lw=1.2, zorder=2))
    states = []
    for run, color in zip(runs, colors):
        pts = run.plan.path.points
        ax.plot(pts[:, 0], pts[:, 1], color=color, ls="--", lw=1.0, alpha=0.8, zorder=3)
        ax.plot(pts[1:, 0], pts[1:, 1], "s", color=color, mec="k", mew=0.4, ms=4, zorder=3)
        state = np.array(run.state, dtype=float)
        state[:, 2] = np.unwrap(state[:, 2])
        states.append(state)
    lo = np.min([s[:, :2].min(axis=0) for s in states] + [r.plan.path.points.min(axis=0) for r in runs], axis=0)
    hi = np.max([s[:, :2].max(axis=0) for s in states] + [r.plan.path.points.max(axis=0) for r in runs], axis=0)
    pad = max(result.footprint_radius) + 0.03 * max(float(np.max(hi - lo)), 1.0)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)

    discs, headings, trails, labels, dots = [], [], [], [], []
    for name, color, radius in zip(names, colors, result.footprint_radius):
        (trail,) = ax.plot([], [], color=color, lw=0.8, alpha=0.8, zorder=4)
        disc = ax.add_patch(Circle((0.0, 0.0), radius, fc=color, ec=color, alpha=0.6, lw=1.0, zorder=6))
        (heading,) = ax.plot([], [], color="k", lw=1.2, zorder=7)
        (dot,) = ax.plot([], [], "o", color=color, mec="k", mew=0.5, ms=5, zorder=7)  # visible at any scale
        dots.append(dot)
        trails.append(trail)
        discs.append(disc)
        headings.append(heading)
        if not legend:
            labels.append(ax.text(0.0, 0.0, user_text(name, 12), fontsize=6, zorder=8))
    lines: dict[tuple[str, str], object] = {}
    for w in result.waits:
        for other in w.waits_for:
            if (w.robot, other) not in lines and other in index:
                (line,) = ax.plot([], [], color=WAIT_COLOR, ls=":", lw=1.6, zorder=5)
                lines[(w.robot, other)] = line

    generic: list[object] = [
        Line2D([], [], color="0.3", ls="--", lw=1.0, label="planned path"),
        Line2D([], [], ls="", marker="o", mfc="none", mec=WAIT_COLOR, mew=2, ms=9, label="waiting"),
        Line2D([], [], color=WAIT_COLOR, ls=":", lw=1.6, label="waits for"),
    ]
    if bands:
        generic.insert(1, Line2D([], [], color="tab:orange", lw=7, alpha=0.3, label="conflict zone"))
        generic.insert(2, Line2D([], [], color="tab:red", lw=7, alpha=0.45, label="zone held"))
    if result.scenario.zones:
        generic.append(Patch(fill=False, ec="tab:purple", ls="--", label="user zone"))
    if legend:
        handles = [Patch(fc=c, ec=c, alpha=0.6, label=user_text(nm, 16, legend=True)) for nm, c in zip(names, colors)]
        fig.legend(handles=handles + generic, loc="center left", bbox_to_anchor=(0.8, 0.5), fontsize=8, frameon=False)
    else:
        fig.legend(handles=generic, loc="lower center", ncols=len(generic), fontsize=7, frameon=False)
    ax.set_title(user_text(f"{result.scenario.name} — {n} robots, policy {result.policy}"), fontsize=10)
    clock = fig.text(0.02, 0.95, "", fontsize=10, family="monospace")
    status = fig.text(0.3, 0.95, "", fontsize=9, color=WAIT_COLOR, weight="bold")

    # the moving parts in the order a whole draw paints them (z-order; the figure's texts last)
    moving: list = sorted([*(b for b, _, _ in bands), *trails, *discs, *headings, *dots, *labels, *lines.values()],
                          key=lambda a: a.get_zorder()) + [clock, status]
    if blit:
        for artist in moving:
            artist.set_animated(True)  # type: ignore[attr-defined]
    background: list = []

    def frame(t: float) -> np.ndarray:
        canvas = fig.canvas
        if not blit:
            draw(t)
            canvas.draw()
            return np.asarray(canvas.buffer_rgba())
        if not background:
            canvas.draw()  # everything that does not move, once
            background.append(canvas.copy_from_bbox(fig.bbox))  # type: ignore[attr-defined]
        else:
            canvas.restore_region(background[0])  # type: ignore[attr-defined]
        draw(t)
        for artist in moving:
            if artist.get_visible():  # type: ignore[attr-defined]
                fig.draw_artist(artist)  # type: ignore[arg-type]
        return np.asarray(canvas.buffer_rgba())

    def draw(t: float) -> None:
        t = float(t)
        waits = waiting_at(result, t)
        waiting = {a for a, _, _ in waits}
        at = []
        for i, (run, state) in enumerate(zip(runs, states)):
            x = np.array([np.interp(t, run.time, state[:, c]) for c in range(3)])
            at.append(x)
            k = int(np.searchsorted(run.time, t, side="right"))
            trails[i].set_data(state[:k, 0], state[:k, 1])
            discs[i].set_center((float(x[0]), float(x[1])))
            held = names[i] in waiting
            discs[i].set_edgecolor(WAIT_COLOR if held else colors[i])
            discs[i].set_linewidth(2.5 if held else 1.0)
            r = result.footprint_radius[i]
            dots[i].set_data([x[0]], [x[1]])
            dots[i].set_markeredgecolor(WAIT_COLOR if held else "k")
            dots[i].set_markeredgewidth(2.0 if held else 0.5)
            dots[i].set_markersize(9 if held else 5)
            headings[i].set_data([x[0], x[0] + r * math.cos(x[2])], [x[1], x[1] + r * math.sin(x[2])])
            if labels:
                labels[i].set_position((float(x[0]) + r, float(x[1]) + r))
        for line in lines.values():
            line.set_visible(False)  # type: ignore[attr-defined]
        for a, b, _ in waits:
            line = lines.get((a, b))
            if line is not None:
                pa, pb = at[index[a]], at[index[b]]
                line.set_data([pa[0], pb[0]], [pa[1], pb[1]])  # type: ignore[attr-defined]
                line.set_visible(True)  # type: ignore[attr-defined]
        for band, enter, exit_ in bands:
            band.set_visible(enter <= t < exit_)  # type: ignore[attr-defined]
        clock.set_text(f"t = {t:7.2f} s")
        who = [f"{a} → {b}" for a, b, _ in waits]
        status.set_text(user_text("waiting: " + ", ".join(who[:4]) + (" …" if len(who) > 4 else ""), 60) if who else "")

    return fig, draw, frame


def fleet_frame_figure(result: FleetResult, t: float, *, width: int = 960, height: int = 540) -> Figure:
    """The fleet GIF's frame at time ``t`` (s) as a matplotlib ``Figure`` (``width`` × ``height`` px)."""
    if width < 100 or height < 100:
        raise ValueError(f"width, height: must be at least 100 px, got {width}x{height}")
    fig, draw, _ = _scene(result, width, height)
    draw(t)
    return fig


def animate_fleet(
    result: FleetResult,
    path: str | Path,
    *,
    fps: float = 10.0,
    speed: float = 10.0,
    width: int = 960,
    height: int = 540,
    progress: Callable[[int, int], None] | None = None,
    max_frames: int = MAX_FRAMES,
) -> Path:
    """Render a fleet run to a GIF (written atomically to ``path``).

    ``fps``: frames per second of the GIF; ``speed``: seconds of the run per second of GIF;
    ``width``, ``height`` in pixels; ``progress(frame_index, frame_count)`` while rendering; more
    than ``max_frames`` frames raise :class:`~mecanum.report.animation.FrameBudgetError` before
    anything is drawn. Names are drawn literally and shortened.
    """
    if width < 100 or height < 100:
        raise ValueError(f"width, height: must be at least 100 px, got {width}x{height}")
    t0, t1 = fleet_span(result)
    n_frames = frame_count(t1 - t0, fps, speed)
    if n_frames > max_frames:
        raise FrameBudgetError(f"max_frames: the GIF needs {n_frames} frames, more than {max_frames}")
    times = fleet_frame_times(result, fps, speed)
    _, _, frame = _scene(result, width, height, blit=True)
    # one palette for the whole GIF, from frames spread over the run (every robot, zone held or not)
    sample = [frame(float(t)).copy() for t in times[np.linspace(0, len(times) - 1, min(8, len(times))).astype(int)]]
    target = Path(path)
    with atomic_file(target) as fh:
        gif = GifStream(fh, fps, palette=sample)
        for i in range(len(times)):
            gif.add(frame(float(times[i])))
            if progress is not None:
                progress(i, len(times))
        gif.close()
    return target
