"""Figures, report and animation: rendered with Agg and checked for content, not just existence."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.report import figures as F
from mecanum.report.animation import animate
from mecanum.report.markdown import report_markdown
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate

runner = CliRunner()


@pytest.fixture(scope="module")
def run():
    return simulate(load_scenario("paper").with_changes(horizon=45.0))


def _line(fig: Figure, label: str, axis: int = 0):
    ax = fig.axes[axis]
    lines = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert lines, f"no line {label!r} on axis {axis}: {[ln.get_label() for ln in ax.get_lines()]}"
    return lines[0]


def _legend(fig: Figure, axis: int = 0) -> list[str]:
    leg = fig.axes[axis].get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


def test_every_figure_function_returns_a_labelled_figure(run):
    for name, make in F.FIGURES.items():
        fig = make(run)
        assert isinstance(fig, Figure), name
        for ax in fig.axes:
            assert ax.get_ylabel(), (name, "y label")
        assert any(ax.get_xlabel() for ax in fig.axes), (name, "x label")
        assert all("(" in ax.get_ylabel() for ax in fig.axes), (name, "units in the y label")


def test_tracking_figure_plots_the_reference_and_the_robot(run):
    fig = F.tracking_figure(run)
    for axis in (0, 1):
        ref, rob = _line(fig, "reference", axis), _line(fig, "robot", axis)
        np.testing.assert_array_equal(ref.get_xdata(), run.time)
        np.testing.assert_array_equal(ref.get_ydata(), run.reference_pose[:, axis])
        np.testing.assert_array_equal(rob.get_ydata(), run.state[:, axis])
        assert ref.get_color() == "tab:blue" and rob.get_color() == "tab:red"
        assert {"reference", "robot", "nominal mission end", "way blocked"} <= set(_legend(fig, axis))
    assert fig.axes[0].get_ylabel() == "x (m)" and fig.axes[1].get_ylabel() == "y (m)"


def test_delay_figure_plots_delta_with_shaded_obstacles(run):
    fig = F.delay_figure(run)
    np.testing.assert_array_equal(_line(fig, "delay δ(t) of the reference").get_ydata(), run.delay)
    np.testing.assert_array_equal(_line(fig, "delay of the robot (noisy)").get_ydata(), run.robot_delay)
    spans = [p for p in fig.axes[0].patches]
    assert len(spans) == len(F.blocked_intervals(run)) == 1
    (a, b, names), = F.blocked_intervals(run)
    assert (a, b, names) == (28.0, 33.0, ("Obstacle 1",))
    x0, x1 = spans[0].get_x(), spans[0].get_x() + spans[0].get_width()
    assert (x0, x1) == pytest.approx((a, b))
    ends = [ln.get_xdata()[0] for ln in fig.axes[0].get_lines() if ln.get_linestyle() == ":"]
    assert ends == pytest.approx([pm.nominal_end for pm in run.plan.missions])


def test_updated_figures_show_planned_and_updated_references(run):
    fig = F.updated_positions_figure(run)
    np.testing.assert_array_equal(_line(fig, "planned").get_ydata(), run.nominal_pose[:, 0])
    np.testing.assert_array_equal(_line(fig, "updated", 1).get_ydata(), run.reference_pose[:, 1])
    fig = F.updated_velocity_figure(run)
    np.testing.assert_array_equal(_line(fig, "v_x updated").get_ydata(), run.reference_velocity[:, 0])
    fig = F.updated_tracking_figure(run)
    np.testing.assert_array_equal(_line(fig, "robot", 1).get_ydata(), run.state[:, 1])
    assert not np.array_equal(run.nominal_pose, run.reference_pose)  # the obstacle changed it


def test_profile_figure_is_the_paper_fig4(run):
    fig = F.profile_figure(run, 0)
    v = _line(fig, "planned velocity")
    assert max(v.get_ydata()) == pytest.approx(run.plan.missions[0].cruise_speed)
    assert v.get_xdata()[-1] == pytest.approx(35.0)
    assert _line(fig, "planned position", 1).get_ydata()[-1] == pytest.approx(40.0)
    assert "40 m in 35 s" in fig.get_suptitle()


def test_path_wheels_errors_and_velocity_figures(run):
    fig = F.path_figure(run)
    np.testing.assert_array_equal(_line(fig, "robot (true)").get_xydata(), run.state[:, :2])
    np.testing.assert_array_equal(_line(fig, "stations").get_xydata(), run.plan.path.points)
    stop = _line(fig, "stopped (way blocked)").get_xydata()
    assert stop.shape == (1, 2) and stop[0, 1] == pytest.approx(0.0, abs=0.1) and 30 < stop[0, 0] < 40
    fig = F.wheels_figure(run)
    assert len(fig.axes) == 4  # one panel per wheel
    for i, name in enumerate(F.WHEEL_NAMES):
        np.testing.assert_array_equal(_line(fig, name, i).get_ydata(), run.wheel_speeds[:, i])
        assert [ln.get_label() for ln in fig.axes[i].get_lines()].count(name) == 1
    fig = F.errors_figure(run)
    err = run.errors()
    st = run.tracking_statistics()
    for i, name in enumerate(("e_x", "e_y", "e_θ")):
        np.testing.assert_array_equal(_line(fig, name, i).get_ydata(), err[:, i])
        assert f"m = {st.mean_abs[i]:.2e}" in fig.axes[i].get_title()
    fig = F.velocity_reference_figure(run)
    s, v, _ = run.plan.progress.sample(run.time)
    nominal = run.plan.path.tangent(s) * v[:, None]
    np.testing.assert_allclose(_line(fig, "v_x reference").get_ydata(), nominal[:, 0])
    np.testing.assert_allclose(_line(fig, "v_y reference", 1).get_ydata(), nominal[:, 1])  # its own panel
    assert fig.axes[0].get_ylim() == fig.axes[1].get_ylim()  # one scale


def test_wheel_limit_line_is_drawn_when_set(run):
    from mecanum.model.kinematics import MecanumGeometry

    limited = simulate(run.scenario.with_changes(geometry=MecanumGeometry(0.1, 0.25, 0.3, 15.0), horizon=5.0))
    fig = F.wheels_figure(limited)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "limit ±15 rad/s" in legend
    for ax in fig.axes:  # the limit on every wheel's panel, both signs
        limits = sorted(ln.get_ydata()[0] for ln in ax.get_lines() if ln.get_linestyle() == "--")
        assert limits == [-15.0, 15.0]
    assert f"{100 * np.mean(limited.saturation < 1):.1f} %" in fig.get_suptitle()


def test_compare_figure_has_one_delay_and_one_speed_line_per_policy(run):
    results = [simulate(run.scenario, policy=p) for p in ("catch-up", "none")]
    fig = F.compare_figure(results)
    for r in results:
        np.testing.assert_array_equal(_line(fig, r.policy, 0).get_ydata(), r.delay)
        np.testing.assert_allclose(_line(fig, r.policy, 1).get_ydata(), r.reference.speed(r.time))


def test_saved_png_has_the_figure_size(run, tmp_path):
    path = F.save_figure(F.delay_figure(run), tmp_path / "d.png")
    assert Image.open(path).size == (1000, 500)
    assert [p.name for p in tmp_path.iterdir()] == ["d.png"]


def test_report_markdown_has_the_tables_and_embeds_the_figures(run):
    text = report_markdown(run, {"fig07_tracking": "fig07_tracking.png", "fig11_delay": "fig11_delay.png"})
    assert "## Missions" in text and "## Table 2" in text and "## Delay" in text
    assert "![Fig. 7" in text and "(fig11_delay.png)" in text
    st = run.tracking_statistics()
    assert f"{st.mean_abs[0]:.2e}" in text
    assert "| Obstacle 1 | 28.00 |" in text


@pytest.mark.parametrize("fps,speed,size", [(4.0, 15.0, (320, 200)), (2.0, 45.0, (400, 300))])
def test_gif_has_the_requested_frames_and_size(run, tmp_path, fps, speed, size):
    calls = []
    path = animate(run, tmp_path / "a.gif", fps=fps, speed=speed, width=size[0], height=size[1],
                   progress=lambda i, n: calls.append((i, n)))
    im = Image.open(path)
    span = run.time[-1] - run.time[0]
    expected = int(np.floor(span * fps / speed + 1e-9)) + 1
    assert im.n_frames == expected and im.size == size
    assert len(calls) == expected and calls[-1] == (expected - 1, expected)
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]


def test_cli_writes_figures_report_and_compare_png(tmp_path):
    out = tmp_path / "o"
    result = runner.invoke(app, ["simulate", "paper-clear", "--out", str(out)])
    assert result.exit_code == 0, result.output
    for name in F.FIGURES:
        assert (out / f"{name}.png").stat().st_size > 10_000, name
    assert "![Fig. 11" in (out / "report.md").read_text()
    bare = tmp_path / "bare"
    assert runner.invoke(app, ["simulate", "paper-clear", "--no-plots", "--out", str(bare)]).exit_code == 0
    assert not list(bare.glob("*.png")) and (bare / "report.md").exists()
    cmp = tmp_path / "cmp"
    assert runner.invoke(app, ["compare", "--out", str(cmp)]).exit_code == 0
    assert Image.open(cmp / "compare.png").size == (1000, 600)


def test_cli_animate(tmp_path):
    gif = tmp_path / "r.gif"
    result = runner.invoke(app, ["animate", "paper-clear", "--out", str(gif), "--fps", "1", "--speed", "62", "--width", "200", "--height", "150"])
    assert result.exit_code == 0, result.output
    assert Image.open(gif).n_frames == 3 and Image.open(gif).size == (200, 150)
    bad = runner.invoke(app, ["animate", "--out", str(tmp_path / "r.mp4")])
    assert bad.exit_code == 2 and "--out" in bad.output


def test_montecarlo_legend_uses_the_batch_on_time_rule():
    """A horizon that cuts every run: lateness is only a lower bound (0 s here), so no run is on
    time — the summary, the batch's rule and the figure's legend must all say 0 %."""
    from mecanum.sim.simulate import simulate_batch

    batch = simulate_batch(load_scenario("paper").with_changes(horizon=30.0), [0, 1, 2, 3])
    tolerance = 0.1
    assert not batch.completed.any() and (batch.lateness <= tolerance).all()  # the trap: "late ≤ tol"
    stats = batch.summary(tolerance)
    assert stats["on_time"] == float(np.mean(batch.on_time(tolerance))) == 0.0
    fig = F.montecarlo_figure(batch, tolerance)
    legend = " | ".join(_legend(fig, 0))
    assert f"on time ≤ {tolerance:g} s: {100 * stats['on_time']:.1f} %" in legend, legend
    assert "100.0 % unfinished within the horizon" in legend
    bars = [p.get_height() for p in fig.axes[2].patches]  # one bar per mission: its on-time share (%)
    assert bars == pytest.approx([100 * share for share in stats["missions_on_time"]])
    assert len(bars) == len(batch.scenario.global_mission.missions)


def test_montecarlo_legend_matches_the_summary_when_runs_finish():
    from mecanum.sim.simulate import simulate_batch

    batch = simulate_batch(load_scenario("paper-random"), [0, 1, 2, 3, 4])
    tolerance = 0.1
    stats = batch.summary(tolerance)
    legend = _legend(F.montecarlo_figure(batch, tolerance), 0)
    assert any(f"on time ≤ {tolerance:g} s: {100 * stats['on_time']:.1f} %" == t for t in legend), legend
    assert not any("unfinished" in t for t in legend) or not batch.completed.all()


def test_cli_montecarlo_with_a_cutting_horizon_says_zero_on_time(tmp_path):
    import json

    text = runner.invoke(app, ["scenarios", "--show", "paper-random"]).output  # paper's obstacles: after 30 s
    path = tmp_path / "paper-30.toml"
    path.write_text("horizon = 30.0\n" + text, encoding="utf-8")
    out = tmp_path / "mc"
    result = runner.invoke(app, ["montecarlo", str(path), "--runs", "3", "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "montecarlo.json").read_text())
    assert doc["on_time"] == 0.0 and doc["completed"] == 0.0
    assert "global mission on time" in result.output and "0.0 %" in result.output
    assert Image.open(out / "montecarlo.png").size[0] > 0
    assert sorted(p.name for p in out.iterdir()) == ["montecarlo.json", "montecarlo.manifest.json", "montecarlo.png", "montecarlo_runs.csv"]
