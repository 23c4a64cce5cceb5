"""Every figure of every command has units on its numeric axes (issue 25): an axis whose ticks are
numbers carries a label with its unit in parentheses, "(s)", "(m/s)", "(%)", "(no unit)" …;
categorical axes (policies, robots) need none."""

from __future__ import annotations

import re

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from mecanum.fleet.schema import load_fleet
from mecanum.fleet.tracking import simulate_fleet, simulate_fleet_batch
from mecanum.report import figures as F
from mecanum.report.fleet import figures as FF
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate, simulate_batch

UNIT = re.compile(r"\(([^()]+)\)\s*$")
NUMBER = re.compile(r"^[−\-+]?\d+(\.\d+)?(e[−\-+]?\d+)?$")


def _numeric(labels) -> bool:
    texts = [t.get_text().strip() for t in labels if t.get_text().strip()]
    return bool(texts) and all(NUMBER.match(t) for t in texts)


def _problems(name: str, fig) -> list[str]:
    FigureCanvasAgg(fig).draw()
    out = []
    for i, ax in enumerate(fig.axes):
        if not ax.get_visible() or not ax.has_data() or not ax.axison:
            continue
        for which, label, ticks in (("x", ax.get_xlabel(), ax.get_xticklabels()), ("y", ax.get_ylabel(), ax.get_yticklabels())):
            if _numeric(ticks) and not UNIT.search(label or ""):
                out.append(f"{name}: axes {i} {which} axis {label!r} has numbers but no unit")
    return out


@pytest.fixture(scope="module")
def runs():
    paper = load_scenario("paper")
    fleet = load_fleet("fleet-handoff")
    return {
        "single": simulate(paper),
        "policies": [simulate(paper, policy=p) for p in ("catch-up", "deadline", "none")],
        "batch": simulate_batch(load_scenario("paper-random"), range(8)),
        "fleet": simulate_fleet(fleet),
        "fleet_policies": [simulate_fleet(fleet, policy=p) for p in ("none", "shared")],
        "fleet_batches": {p: simulate_fleet_batch(fleet, range(4), policy=p) for p in ("none", "shared")},
    }


def test_every_single_robot_figure_has_units(runs):
    problems = []
    for name, make in F.FIGURES.items():
        problems += _problems(name, make(runs["single"]))
    problems += _problems("compare", F.compare_figure(runs["policies"]))
    problems += _problems("montecarlo", F.montecarlo_figure(runs["batch"], 0.1))
    assert problems == []


def test_every_fleet_figure_has_units(runs):
    problems = []
    for name, make in FF.FLEET_FIGURES.items():
        problems += _problems(name, make(runs["fleet"]))
    problems += _problems("fleet compare", FF.fleet_compare_figure(runs["fleet_policies"]))
    problems += _problems("fleet montecarlo", FF.fleet_montecarlo_figure(runs["fleet_batches"], 0.1))
    assert problems == []


def test_the_sweep_figure_has_units(tmp_path):
    from typer.testing import CliRunner

    import xarray as xr

    from mecanum.cli.app import app
    from mecanum.report.sweep import sweep_figure

    out = tmp_path / "s"
    res = CliRunner().invoke(app, ["sweep", "paper-clear", "--grid", "robot.v_max=1.2,1.8", "--runs", "2",
                                   "--workers", "1", "--out", str(out), "--no-plots"])
    assert res.exit_code == 0, res.output
    with xr.open_dataset(out / "sweep.nc") as ds:
        assert ds["robot.v_max"].attrs["units"] == "m/s"  # the coordinate says its unit, read from the schema
        fig = sweep_figure(ds.load())
    assert _problems("sweep", fig) == []
    assert "(m/s)" in fig.axes[0].get_xlabel()


def test_the_check_catches_a_missing_unit():
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.subplots()
    ax.plot(np.arange(5), np.arange(5))
    ax.set_xlabel("time")
    ax.set_ylabel("speed (m/s)")
    assert [p.split(": ", 1)[1] for p in _problems("probe", fig)] == ["axes 0 x axis 'time' has numbers but no unit"]


def test_a_fleet_gif_frame_drawn_over_its_background_is_the_frame_drawn_whole(runs):
    # issue 25: frames rendered incrementally (the moving parts over a background drawn once),
    # pixel for pixel what drawing the whole figure gives — held zones, waits and robots included
    from mecanum.report.fleet.animation import _scene, fleet_frame_times

    res = runs["fleet"]
    assert res.waits  # premise: something is held
    _, _, whole = _scene(res, 480, 300, blit=False)
    _, _, fast = _scene(res, 480, 300, blit=True)
    times = fleet_frame_times(res, 10.0, 10.0)
    for t in list(times[:: max(1, len(times) // 10)]) + [res.waits[0].since + 0.05]:
        assert np.array_equal(whole(float(t)), fast(float(t))), t


def test_a_fleet_gif_with_one_palette_decodes_with_every_frame(tmp_path, runs):
    from PIL import Image

    from mecanum.report.fleet.animation import animate_fleet, fleet_frame_times

    path = animate_fleet(runs["fleet"], tmp_path / "f.gif", fps=2.0, speed=20.0, width=320, height=200)
    with Image.open(path) as im:
        assert im.n_frames == len(fleet_frame_times(runs["fleet"], 2.0, 20.0))
