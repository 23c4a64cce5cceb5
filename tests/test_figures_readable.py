"""Figures stay readable from 1 to 100 missions: no text leaves the canvas, no matplotlib warning,
thinned labels never overlap, legends have a bounded number of entries; and the figures of issue
15 show what they claim (heading, v_x beside v_y, one panel per wheel, the lateness ECDF, legends
beside the curves, the GIF's legend, sonar cone and close-up y label)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.legend import Legend
from matplotlib.patches import Wedge
from matplotlib.quiver import Quiver
from matplotlib.text import Annotation, Text

from mecanum.model.kinematics import MecanumGeometry
from mecanum.model.missions import GlobalMission, Mission
from mecanum.model.sensors import Blockage, CircleObstacle
from mecanum.report import figures as F
from mecanum.report.animation import frame_figure
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate, simulate_batch

DPI = 50  # small: the checks are made in pixels of the figure as drawn, at any dpi
STATIONS = ((0.0, 0.0), (3.0, 0.0), (3.0, 1.5))


def _shuttle(n: int):
    """A shuttle of ``n`` legs between three stations (every place visited many times), a docking
    rotation on every leg, blockages every 30 s and circle obstacles piled up beside the way."""
    order = (0, 1, 2, 1)
    legs = []
    for i in range(n):
        a, b = STATIONS[order[i % 4]], STATIONS[order[(i + 1) % 4]]
        legs.append(Mission(a, b, math.dist(a, b) / 1.2 + 3.0, final_heading=math.radians((0, 90, 180, -90)[i % 4]),
                            name=f"leg {i + 1} of the shuttle"))
    obstacles = [Blockage(2.0 + 30.0 * k, 1.5, f"blockage number {k + 1}") for k in range(min(n, 12))]
    obstacles += [CircleObstacle((1.5 + 0.05 * k, 0.1), 0.2, 5.0 + 40.0 * k, 8.0 + 40.0 * k, f"cart {k + 1}") for k in range(min(n, 6))]
    base = load_scenario("fab-bay")
    return base.with_changes(name=f"shuttle-{n}", global_mission=GlobalMission(tuple(legs)), obstacles=tuple(obstacles))


def _render(make):
    """Build and draw a figure, returning it with every warning raised on the way."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fig = make()
        fig.set_dpi(DPI)
        FigureCanvasAgg(fig)  # a Figure's own canvas does not draw
        fig.canvas.draw()
    return fig, [str(w.message) for w in caught]


def _figures(run, batch, runs):
    out = {name: (lambda make=make: make(run)) for name, make in F.FIGURES.items()}
    out["compare"] = lambda: F.compare_figure(runs, ["catch-up", "deadline", "none — a long label of the user $x$"])
    out["montecarlo"] = lambda: F.montecarlo_figure(batch, 0.1)
    out["gif"] = lambda: frame_figure(run, float(run.time[len(run.time) // 3]))
    return out


@pytest.fixture(scope="module", params=[1, 100], ids=["1 mission", "100 missions"])
def rendered(request):
    """Every figure of a run of the shuttle, drawn once for the module: name → (figure, warnings)."""
    sc = _shuttle(request.param)
    run = simulate(sc)
    runs = [run] + [simulate(sc, policy=p) for p in ("deadline", "none")]
    batch = simulate_batch(sc.with_changes(obstacles=sc.obstacles[:3]), [0, 1, 2])
    figs = {name: _render(make) for name, make in _figures(run, batch, runs).items()}
    return request.param, run, batch, figs


def _texts(fig):
    """The Text artists drawn: visible, not empty, and for ticks only those within the view
    (matplotlib keeps labels for ticks beyond the limits, positioned but not drawn)."""
    hidden = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            tol = 1e-9 * max(abs(lo), abs(hi), 1.0)
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if not lo - tol <= tick.get_loc() <= hi + tol:
                    hidden |= {id(tick.label1), id(tick.label2)}
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip() and id(t) not in hidden]


def test_the_shuttle_has_what_makes_figures_crowded(rendered):
    n, run, _, _ = rendered
    assert len(run.plan.missions) == n
    if n == 100:
        assert len(F.blocked_intervals(run)) >= 10  # many blockage labels on the time axes
        assert len(run.plan.path.points) == 101  # 101 stations on 3 places


def test_no_matplotlib_warning(rendered):
    for name, (_, caught) in rendered[3].items():
        assert caught == [], (name, caught)


def test_no_text_leaves_the_canvas(rendered):
    for name, (fig, _) in rendered[3].items():
        canvas = fig.bbox
        for t in _texts(fig):
            box = t.get_window_extent()
            assert box.x0 >= canvas.x0 - 1 and box.y0 >= canvas.y0 - 1, (name, t.get_text(), box, canvas)
            assert box.x1 <= canvas.x1 + 1 and box.y1 <= canvas.y1 + 1, (name, t.get_text(), box, canvas)


def test_labels_thinned_do_not_overlap_each_other_or_leave_their_axes(rendered):
    for name, (fig, _) in rendered[3].items():
        notes = [t for t in fig.findobj(Annotation) if t.get_visible() and t.get_text()]
        boxes = [t.get_window_extent() for t in notes]
        for i in range(len(boxes)):
            ax = notes[i].axes.bbox
            assert ax.x0 - 1 <= boxes[i].x0 and boxes[i].x1 <= ax.x1 + 1, (name, notes[i].get_text())
            for j in range(i):
                assert not boxes[i].overlaps(boxes[j]), (name, notes[i].get_text(), notes[j].get_text())


def test_legends_stay_short_whatever_the_missions(rendered):
    for name, (fig, _) in rendered[3].items():
        for leg in fig.findobj(Legend):
            assert len(leg.get_texts()) <= 8, (name, [t.get_text() for t in leg.get_texts()])


def test_crowded_time_axes_keep_some_obstacle_names(rendered):
    n, run, _, figs = rendered
    fig = figs["fig09_updated_velocity"][0]
    shown = [t.get_text() for t in fig.axes[0].texts if t.get_visible()]
    assert shown, "every obstacle label was thinned away"
    if n == 100:
        assert len(fig.axes[0].texts) == len(F.blocked_intervals(run)) > len(shown)  # thinned, not all drawn


def test_path_labels_every_place_once_and_short(rendered):
    n, run, _, figs = rendered
    fig = figs["fig05_path"][0]
    stations = [t for t in fig.axes[0].texts if t.get_text().startswith("S")]
    places = {tuple(p) for p in np.round(run.plan.path.points, 6)}
    assert len(stations) == len(places) and all(t.get_visible() for t in stations)
    for t in stations:
        assert len(t.get_text()) <= 30, t.get_text()
    if n == 100:
        assert any("visits" in t.get_text() for t in stations)


def test_montecarlo_shows_the_lateness_as_an_ecdf_and_one_bar_per_mission(rendered):
    n, _, batch, figs = rendered
    fig = figs["montecarlo"][0]
    ax_g, _, ax_s = fig.axes
    (ecdf,) = [ln for ln in ax_g.get_lines() if ln.get_label().startswith("global mission")]
    x, y = ecdf.get_xdata(), ecdf.get_ydata()
    np.testing.assert_allclose(x[1:], np.sort(batch.lateness))
    np.testing.assert_allclose(y[1:], 100 * np.arange(1, len(batch) + 1) / len(batch))
    lo, hi = ax_g.get_xlim()
    assert lo <= batch.lateness.min() and batch.lateness.max() <= hi  # the tail is on the plot
    bars = [p.get_height() for p in ax_s.patches]
    assert bars == pytest.approx(100 * np.mean(batch.missions_on_time(0.1), axis=0)) and len(bars) == n


def test_compare_legends_stand_beside_the_curves(rendered):
    fig = rendered[3]["compare"][0]
    for ax in fig.axes:
        leg = ax.get_legend().get_window_extent()
        assert leg.x0 >= ax.bbox.x1, "the legend covers the plot"


def test_heading_figure_plots_theta_ref_theta_and_e_theta(rendered):
    _, run, _, figs = rendered
    fig = figs["heading"][0]
    ref = [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith("θ_ref")][0].get_ydata()
    rob = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "θ (robot)"][0].get_ydata()
    err = [ln for ln in fig.axes[1].get_lines() if ln.get_label() == "e_θ"][0].get_ydata()
    for shown, theta in ((ref, run.reference_pose[:, 2]), (rob, run.state[:, 2])):
        ok = np.isfinite(shown)
        assert ok.mean() > 0.99 and (np.abs(shown[ok]) <= 180).all()
        d = np.degrees(theta[ok]) - shown[ok]
        np.testing.assert_allclose((d + 180) % 360 - 180, 0.0, atol=1e-9)  # the same angle, wrapped
    np.testing.assert_allclose(err, np.degrees(run.errors()[:, 2]))
    assert fig.axes[0].get_ylabel() == "heading (°)" and fig.axes[1].get_ylabel() == "e_θ (°)"


def test_path_arrows_show_the_heading_through_docking_rotations():
    run = simulate(load_scenario("fab-bay"))
    fig = F.path_figure(run)
    (arrows,) = [c for c in fig.axes[0].collections if isinstance(c, Quiver)]
    k = F.heading_samples(run)
    np.testing.assert_allclose(arrows.get_offsets(), run.state[k, :2])
    np.testing.assert_allclose(np.arctan2(arrows.V, arrows.U), run.state[k, 2], atol=1e-9)
    headings = np.degrees(run.state[k, 2])
    for dock in (0.0, 90.0, 180.0):  # the docking headings of fab-bay, each shown by some arrow
        assert np.min(np.abs((headings - dock + 180) % 360 - 180)) < 5.0, dock
    # arrows fall where the robot rotates, not only where it drives: some between two stations'
    # worth of distance a rotation apart
    assert len(k) >= 40 and len(np.unique(np.round(headings))) >= 20


def test_fig06_v_x_and_v_y_each_visible_on_the_paper_diagonal():
    run = simulate(load_scenario("paper").with_changes(horizon=None))
    fig = F.velocity_reference_figure(run)
    vx = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "v_x reference"][0].get_ydata()
    vy = [ln for ln in fig.axes[1].get_lines() if ln.get_label() == "v_y reference"][0].get_ydata()
    third = run.time > run.plan.missions[1].nominal_end + 2.0
    assert np.max(vx[third]) > 0.4 and np.allclose(vx[third], vy[third], atol=1e-9)  # equal, each on its panel
    assert fig.axes[0].get_ylim() == fig.axes[1].get_ylim()


def test_wheels_panels_show_what_the_controller_asked_beyond_the_limit():
    sc = load_scenario("paper").with_changes(geometry=MecanumGeometry(0.1, 0.25, 0.3, 10.0), horizon=12.0)
    run = simulate(sc)
    cut = run.saturation < 1
    assert cut.any()
    fig, caught = _render(lambda: F.wheels_figure(run))
    assert caught == []
    for i, ax in enumerate(fig.axes):
        asked = [ln for ln in ax.get_lines() if ln.get_label() == "asked (before the limit)"][0].get_ydata()
        np.testing.assert_allclose(asked[cut], run.wheel_speeds[cut, i] / run.saturation[cut])
        assert np.isnan(asked[~cut]).all()
        assert np.nanmax(np.abs(asked)) > 10.0 >= np.max(np.abs(run.wheel_speeds[:, i])) - 1e-9
        assert ax.get_title().startswith(f"{i + 1}: {F.WHEEL_NAMES[i]}")


def test_gif_frame_has_a_legend_the_sonar_cone_and_a_y_label():
    run = simulate(load_scenario("fab-bay").with_changes(horizon=22.0))
    t = 21.0
    fig = frame_figure(run, t, width=640, height=360)
    legend = [x.get_text() for leg in fig.legends for x in leg.get_texts()]
    for entry in ("robot", "reference (ghost)", "trail (robot's path)", "heading θ", "obstacle (when present)"):
        assert entry in legend, legend
    assert any(x.startswith("sonar (3 m, 70°)") for x in legend), legend
    _, ax_zoom = fig.axes
    assert ax_zoom.get_ylabel() == "y (m)"
    cones = [p for p in ax_zoom.patches if isinstance(p, Wedge)]
    assert len(cones) == 1
    cone = cones[0]
    x, y = (np.interp(t, run.time, run.state[:, i]) for i in (0, 1))
    assert cone.center == pytest.approx((x, y)) and cone.r == pytest.approx(run.scenario.sonar.range)
    s = np.interp(t, run.time, run.progress)
    tangent = run.plan.path.tangent(np.array([s]))[0]
    travel = math.degrees(math.atan2(tangent[1], tangent[0]))
    assert (cone.theta1 + cone.theta2) / 2 == pytest.approx(travel)
    assert cone.theta2 - cone.theta1 == pytest.approx(70.0)


def test_every_figure_the_commands_write_has_a_caption_in_the_report():
    from mecanum.report.files import FIGURE_NAMES
    from mecanum.report.markdown import _CAPTIONS

    assert set(_CAPTIONS) == set(FIGURE_NAMES)
