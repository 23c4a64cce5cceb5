"""Animated GIF of a run: the chassis with its four wheels and heading, the reference as a ghost,
the sonar cone, obstacles appearing and vanishing, a clock and the current delay, with a legend.

Frames are streamed: each is drawn, quantised to its own 256-colour palette and written to the file
at once (Pillow's GIF encoder, frame by frame), so memory does not grow with the number of frames;
the frame count is bounded (``max_frames``) before anything is drawn.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from mecanum.model.sensors import CircleObstacle
from mecanum.report.outputs import atomic_file

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mecanum.sim.simulate import SimulationResult

__all__ = ["MAX_FRAMES", "FrameBudgetError", "frame_count", "frame_times", "frame_figure", "animate"]

#: Default cap on the number of frames of a GIF (a frame is ~2 MB while drawn, ~50 kB in the file).
MAX_FRAMES = 3000


class FrameBudgetError(ValueError):
    """The GIF would need more frames than allowed."""


def _check_rate(fps: float, speed: float) -> None:
    if not (fps > 0 and speed > 0 and math.isfinite(fps) and math.isfinite(speed)):
        raise ValueError(f"fps and speed: must be finite and > 0, got fps={fps!r}, speed={speed!r}")


def frame_count(span: float, fps: float, speed: float) -> int:
    """Frames that show ``span`` seconds of a run at ``fps`` frames per second of GIF and ``speed``
    seconds of the run per second of GIF: one every ``speed / fps`` s, from the start."""
    _check_rate(fps, speed)
    if not (math.isfinite(span) and span >= 0):
        raise ValueError(f"span: must be a finite number >= 0 (s), got {span!r}")
    return int(math.floor(span * fps / speed + 1e-9)) + 1


def frame_times(result: SimulationResult, fps: float, speed: float) -> np.ndarray:
    """Times (s) shown by the frames: every ``speed / fps`` seconds of the run, from its start."""
    n = frame_count(float(result.time[-1] - result.time[0]), fps, speed)
    return result.time[0] + np.arange(n) * (speed / fps)


class GifStream:
    """Writes a GIF one frame at a time: the header with the first frame, then each frame with its
    own palette (local colour table), the trailer at :meth:`close`. Holds one frame at a time.
    With ``palette`` (frames, RGBA, standing for the whole animation) one 256-colour palette is made
    from them once and every frame is mapped onto it (no dithering) — ~30× cheaper than a palette per
    frame, for figures of flat colours that those frames show all of."""

    def __init__(self, fh: IO[bytes], fps: float, palette: Sequence[np.ndarray] = ()) -> None:
        from PIL import Image

        self.fh = fh
        self.duration = max(int(round(1000.0 / fps)), 10)  # ms; GIF stores centiseconds
        self.frames = 0
        self.palette = None
        if len(palette):
            mosaic = np.concatenate([np.ascontiguousarray(f[..., :3]) for f in palette], axis=0)
            self.palette = Image.fromarray(mosaic).quantize(256, method=Image.Quantize.MEDIANCUT)

    def add(self, rgba: np.ndarray) -> None:
        from PIL import GifImagePlugin, Image

        image = Image.fromarray(np.ascontiguousarray(rgba[..., :3]))
        frame = (image.quantize(256, method=Image.Quantize.MEDIANCUT) if self.palette is None else
                 image.quantize(palette=self.palette, dither=Image.Dither.NONE))
        if self.frames == 0:
            header, _ = GifImagePlugin.getheader(frame, info={"loop": 0, "duration": self.duration})
            for chunk in header:
                self.fh.write(chunk)
        for chunk in GifImagePlugin.getdata(frame, duration=self.duration, include_color_table=True):
            self.fh.write(chunk)
        self.frames += 1

    def close(self) -> None:
        self.fh.write(b";")


def _body(pose: np.ndarray, half_length: float, half_width: float, cx: float = 0.0, cy: float = 0.0) -> np.ndarray:
    """Corners (4, 2) in m of a rectangle centred at (cx, cy) in the body frame of ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    local = np.array([[half_length, half_width], [-half_length, half_width], [-half_length, -half_width], [half_length, -half_width]])
    local += (cx, cy)
    return pose[:2] + local @ np.array([[c, s], [-s, c]])


def _scene(result: SimulationResult, width: int, height: int, view: float) -> tuple[Figure, Callable[[float], None]]:
    """The figure of the GIF (on an Agg canvas) and the function that draws it at a time t (s)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Polygon, Wedge

    from mecanum.report.figures import NOMINAL, REF, ROBOT, _names, blocked_intervals, user_text

    geom = result.scenario.geometry
    half_len, half_wid = geom.ly + geom.wheel_radius, geom.lx + 0.6 * geom.wheel_radius
    wheel_at = [(geom.ly, geom.lx), (geom.ly, -geom.lx), (-geom.ly, geom.lx), (-geom.ly, -geom.lx)]  # FL FR RL RR

    def at(arr: np.ndarray, t: float) -> np.ndarray:
        return np.array([np.interp(t, result.time, arr[:, i]) for i in range(arr.shape[1])])

    state = result.state.copy()
    state[:, 2] = np.unwrap(state[:, 2])
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax_map = fig.add_axes((0.09, 0.19, 0.38, 0.68))  # room for the tick labels and y label
    ax_zoom = fig.add_axes((0.59, 0.19, 0.38, 0.68))
    pts = result.plan.path.points
    for ax in (ax_map, ax_zoom):
        ax.plot(pts[:, 0], pts[:, 1], color=NOMINAL, ls="--", lw=1)
        ax.plot(pts[:, 0], pts[:, 1], "ks", ms=4)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("x (m)")
    ax_map.set_ylabel("y (m)")
    ax_zoom.set_ylabel("y (m)", labelpad=1)
    circles = [o for o in result.scenario.obstacles if isinstance(o, CircleObstacle)]
    discs = []
    for ob in circles:
        discs.append((ob, [ax.add_patch(Circle(ob.center, ob.radius, color="tab:orange", alpha=0.6)) for ax in (ax_map, ax_zoom)]))
    sonar = result.scenario.sonar
    fov = math.degrees(sonar.field_of_view)
    cones = [
        ax.add_patch(Wedge((0.0, 0.0), sonar.range, 0.0, fov, fc="tab:purple", ec="tab:purple", alpha=0.18, lw=0.8,
                           label=f"sonar ({sonar.range:g} m, {fov:g}°)"))
        for ax in (ax_map, ax_zoom)
    ]
    (trail,) = ax_map.plot([], [], color=ROBOT, lw=1, label="trail (robot's path)")
    (dot,) = ax_map.plot([], [], "o", color=ROBOT, ms=5, label="robot")
    (ghost_dot,) = ax_map.plot([], [], "o", color=REF, ms=5, alpha=0.5, label="reference (ghost)")
    ghost = ax_zoom.add_patch(Polygon(np.zeros((4, 2)), closed=True, fc=REF, ec=REF, alpha=0.25, label="reference (ghost)"))
    chassis = ax_zoom.add_patch(Polygon(np.zeros((4, 2)), closed=True, fc="0.85", ec="k", lw=1.2, label="robot"))
    wheel_w, wheel_h = geom.wheel_radius, 0.35 * geom.wheel_radius
    wheels = [ax_zoom.add_patch(Polygon(np.zeros((4, 2)), closed=True, fc="k")) for _ in wheel_at]
    (heading,) = ax_zoom.plot([], [], color=ROBOT, lw=2, label="heading θ")
    (trail_zoom,) = ax_zoom.plot([], [], color=ROBOT, lw=1, alpha=0.6)
    handles = [chassis, ghost, trail, heading, cones[1]]
    if circles:
        discs[0][1][1].set_label("obstacle (when present)")
        handles.append(discs[0][1][1])
    fig.legend(handles=handles, loc="lower center", ncols=len(handles), fontsize=8, frameon=False, borderaxespad=0.2,
               handlelength=1.5, columnspacing=1.2)
    clock = fig.text(0.05, 0.94, "", fontsize=11, family="monospace")
    status = fig.text(0.55, 0.94, "", fontsize=11, color="tab:orange", weight="bold")
    blocked = blocked_intervals(result)
    margin = 0.05 * max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]), 1.0)
    ax_map.set_xlim(pts[:, 0].min() - margin, pts[:, 0].max() + margin)
    ax_map.set_ylim(pts[:, 1].min() - margin, pts[:, 1].max() + margin)
    ax_map.set_title(user_text(result.scenario.name), fontsize=10)
    ax_zoom.set_title("close-up: robot, reference ghost", fontsize=10)

    def draw(t: float) -> None:
        t = float(t)
        x = at(state, t)
        r = at(result.reference_pose, t)
        k = int(np.searchsorted(result.time, t, side="right"))
        trail.set_data(state[:k, 0], state[:k, 1])
        trail_zoom.set_data(state[:k, 0], state[:k, 1])
        dot.set_data([x[0]], [x[1]])
        ghost_dot.set_data([r[0]], [r[1]])
        ghost.set_xy(_body(r, half_len, half_wid))
        chassis.set_xy(_body(x, half_len, half_wid))
        for patch, (bx, by) in zip(wheels, wheel_at):
            patch.set_xy(_body(x, wheel_w, wheel_h, bx, by))
        tip = x[:2] + 1.5 * half_len * np.array([math.cos(x[2]), math.sin(x[2])])
        s_ref = float(np.interp(t, result.time, result.progress))
        tangent = result.plan.path.tangent(np.array([s_ref]))[0]
        travel = math.degrees(math.atan2(tangent[1], tangent[0]))  # the sonar faces the direction of travel
        for cone in cones:
            cone.set_center((float(x[0]), float(x[1])))
            cone.set_theta1(travel - fov / 2)
            cone.set_theta2(travel + fov / 2)
        heading.set_data([x[0], tip[0]], [x[1], tip[1]])
        for ob, patches in discs:
            for p in patches:
                p.set_visible(ob.appear <= t < ob.disappear)
        ax_zoom.set_xlim(x[0] - view, x[0] + view)
        ax_zoom.set_ylim(x[1] - view, x[1] + view)
        delay = float(np.interp(t, result.time, result.delay))
        clock.set_text(f"t = {t:7.2f} s   delay = {delay:6.2f} s")
        names = [_names(n) for a, b, n in blocked if a <= t < b]
        status.set_text(user_text(f"blocked: {names[0]}", 48) if names else "")

    return fig, draw


def frame_figure(result: SimulationResult, t: float, *, width: int = 960, height: int = 540, view: float = 3.0) -> Figure:
    """The GIF's frame at time ``t`` (s) as a matplotlib ``Figure`` (``width`` × ``height`` px,
    close-up half-width ``view`` in m), e.g. to look at one moment or restyle it."""
    if width < 100 or height < 100:
        raise ValueError(f"width, height: must be at least 100 px, got {width}x{height}")
    fig, draw = _scene(result, width, height, view)
    draw(t)
    return fig



def animate(
    result: SimulationResult,
    path: str | Path,
    *,
    fps: float = 10.0,
    speed: float = 10.0,
    width: int = 960,
    height: int = 540,
    view: float = 3.0,
    progress: Callable[[int, int], None] | None = None,
    max_frames: int = MAX_FRAMES,
) -> Path:
    """Render the run to a GIF.

    Parameters
    ----------
    result : SimulationResult
    path : str or Path
        Output file (``.gif``); written atomically.
    fps : float
        Frames per second of the GIF.
    speed : float
        Speed-up: seconds of the run per second of the GIF.
    width, height : int
        Size of the GIF in pixels.
    view : float
        Half-width (m) of the close-up view that follows the robot.
    progress : callable, optional
        Called as ``progress(frame_index, frame_count)`` while rendering.
    max_frames : int
        Most frames allowed; more raise :class:`FrameBudgetError` before anything is drawn.

    Scenario, mission and obstacle names are drawn literally (never as mathtext) and shortened.
    """
    if width < 100 or height < 100:
        raise ValueError(f"width, height: must be at least 100 px, got {width}x{height}")
    n_frames = frame_count(float(result.time[-1] - result.time[0]), fps, speed)
    if n_frames > max_frames:
        raise FrameBudgetError(f"max_frames: the GIF needs {n_frames} frames, more than {max_frames}")
    times = frame_times(result, fps, speed)
    fig, draw = _scene(result, width, height, view)

    target = Path(path)
    with atomic_file(target) as fh:
        gif = GifStream(fh, fps)
        for i in range(len(times)):
            draw(float(times[i]))
            fig.canvas.draw()
            gif.add(np.asarray(fig.canvas.buffer_rgba()))
            if progress is not None:
                progress(i, len(times))
        gif.close()
    return target
