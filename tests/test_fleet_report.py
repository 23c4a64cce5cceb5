"""The fleet report layer (report/fleet_files.py, report/fleet_figures.py): fleet_summary.json holds
exactly its keys with the result's values (NaN → null, inf → "inf"); fleet_trajectory.csv has one row
per robot per sample whose columns are the runs' arrays, in time order, and its block-by-block
writing gives the bytes of a whole-array writer; the four figures are PNGs that stay readable for
1, 2 and 20 robots and draw the result's data; the outputs appear through the staging/manifest
protocol; the batch table's figures are the batches' own.

Until the fleet engine exists, fleets are made of real single-robot runs (``simulate``) with
hand-made zones, waits and messages whose times are read from those runs.
"""

from __future__ import annotations

import csv
import json
import math
import warnings

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.legend import Legend
from matplotlib.text import Annotation, Text

import mecanum.report.fleet.figures as FF
import mecanum.report.fleet.files as FL
import mecanum.report.fleet.outputs as FO
from mecanum.fleet import DiscZone
from mecanum.fleet.results import FleetBatchResult, FleetResult, Message, Wait, ZoneRecord, ZoneVisit
from mecanum.fleet.scenario import FleetRobot, FleetScenario
from mecanum.model.metrics import on_time
from mecanum.model.missions import GlobalMission, Mission
from mecanum.model.sensors import Blockage
from mecanum.report import files as F
from mecanum.report.csvtext import csv_text, sample_times_text
from mecanum.report.markdown import md_text
from mecanum.report.outputs import read_manifest
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate

SUMMARY_KEYS = {
    "robots", "global_mission", "policy", "seed", "footprint_radius", "min_separation", "min_separation_at",
    "zones", "waits", "messages", "swaps", "unfinished", "failures",
}
ROBOT_KEYS = {"name", "lateness", "arrival_time", "nominal_end", "footprint_radius", "missions"}
GLOBAL_KEYS = {"nominal_end", "arrival_time", "lateness", "on_time"}
VISIT_KEYS = {"robot", "enter", "exit", "nominal_enter", "nominal_exit"}
WAIT_KEYS = {"robot", "gate", "waits_for", "since", "until"}
MESSAGE_KEYS = {"time", "from", "delay", "event", "delivered"}
NAMES_2 = ("A", "B, the $x$ one")  # a comma (CSV quoting) and a dollar (no mathtext) in a name


def _base():
    return load_scenario("fab-bay").with_changes(obstacles=())


def _robot_run(i: int, name: str):
    """Robot i: two missions from (0, 1.2 i), its mission starting at 0.5 i s; every third robot
    meets a blockage (a real delay)."""
    y = 1.2 * i
    gm = GlobalMission(
        (Mission((0.0, y), (4.0, y), 6.0, name=f"{name} out"), Mission((4.0, y), (4.0, y + 0.6), 3.0, name=f"{name} up")),
        start_time=0.5 * i,
    )
    obstacles = (Blockage(0.5 * i + 2.0, 1.5, f"cart {i}"),) if i % 3 == 1 else ()
    sc = _base().with_changes(name=name, global_mission=gm, obstacles=obstacles)
    return FleetRobot(name, sc), simulate(sc)


def _time_at(run, s: float, last: bool = False) -> float:
    """When ``run``'s reference first reached progress ``s`` (or last was at or before it)."""
    p = np.asarray(run.progress)
    k = int(np.searchsorted(p, s, side="right" if last else "left"))
    return float(run.time[min(k - 1 if last else k, p.size - 1)])


def _nominal_at(run, s: float) -> float:
    return float(np.interp(s, np.asarray(run.plan.progress.sample(run.time)[0]), run.time))


def _separation(runs) -> tuple[float, tuple[float, str, str]]:
    """Smallest centre distance of any pair at any common sample, robots parked before their first
    and after their last sample (an oracle written here)."""
    if len(runs) < 2:
        return math.inf, (math.nan, "", "")
    ts = runs[0].scenario.controller.sample_time
    t0 = min(float(r.time[0]) for r in runs)
    t1 = max(float(r.time[-1]) for r in runs)
    grid = t0 + ts * np.arange(round((t1 - t0) / ts) + 1)
    pos = [np.column_stack([np.interp(grid, r.time, r.state[:, c]) for c in (0, 1)]) for r in runs]
    best, at = math.inf, (math.nan, "", "")
    for a in range(len(runs)):
        for b in range(a + 1, len(runs)):
            d = np.hypot(*(pos[a] - pos[b]).T)
            k = int(np.argmin(d))
            if d[k] < best:
                best, at = float(d[k]), (float(grid[k]), runs[a].scenario.name, runs[b].scenario.name)
    return best, at


def make_fleet(n: int, names: tuple[str, ...] | None = None) -> FleetResult:
    names = names or tuple(f"R{i:02d}" for i in range(n))
    robots, runs = zip(*(_robot_run(i, name) for i, name in enumerate(names)))
    zones: list[ZoneRecord] = []
    waits: list[Wait] = []
    messages: list[Message] = []
    if n >= 2:
        r0, r1 = runs[0], runs[1]
        visits = tuple(
            ZoneVisit(names[i], 1.0, 2.0, _time_at(r, 1.0), _time_at(r, 2.0, last=True), _nominal_at(r, 1.0),
                      _nominal_at(r, 2.0))
            for i, r in ((0, r0), (1, r1))
        )
        zones.append(ZoneRecord("zone 0", visits))
        end = r1.plan.path.length
        zones.append(ZoneRecord("port", (ZoneVisit(names[1], end - 0.3, end, _time_at(r1, end - 0.3), math.inf,
                                                   _nominal_at(r1, end - 0.3), math.inf),), ("port",)))
        zones.append(ZoneRecord("zone 2", (ZoneVisit(names[0], 3.0, 3.5, math.nan, math.nan, 4.0, 5.0),)))
        gate_open = visits[0].exit
        waits.append(Wait(names[1], f"zone 0 enter ({names[1]})", (names[0],), gate_open - 1.0, gate_open))
        waits.append(Wait(names[1], f"{names[1]}.mission 2 start", (names[0],), float(r1.time[-1]) - 2.0, math.nan, "hand-off"))
        messages.append(Message(2.5, names[1], 1.2, f"zone 0 enter ({names[1]})", 2.6))
        messages.append(Message(3.0, names[1], 1.4, f"{names[1]}.mission 2 start", math.nan))
    for i in range(2, n, 4):  # more waits and messages in big fleets
        waits.append(Wait(names[i], f"zone 0 enter ({names[i]})", (names[i - 1],), 3.0, 4.0))
        messages.append(Message(2.0 + 0.1 * i, names[i], 0.3, f"{names[i]}.mission 2 start", 2.1 + 0.1 * i))
    sc = FleetScenario(
        name=f"test fleet of {n}", robots=tuple(robots), zones=(DiscZone("port", (4.0, 1.8), 0.3),) if n >= 2 else (),
        seed=7, policy="shared", message_latency=0.1, message_loss=0.2,
    )
    sep, at = _separation(runs)
    return FleetResult(
        scenario=sc, policy="shared", runs=tuple(runs), zones=tuple(zones), waits=tuple(waits),
        messages=tuple(messages), footprint_radius=tuple(r.scenario.geometry.footprint_radius for r in runs),
        min_separation=sep, min_separation_at=at,
        nominal_end=max(r.plan.missions[-1].nominal_end for r in runs),
    )


@pytest.fixture(scope="module")
def fleets() -> dict[int, FleetResult]:
    return {1: make_fleet(1), 2: make_fleet(2, NAMES_2), 20: make_fleet(20)}


@pytest.fixture(scope="module")
def fleet2(fleets) -> FleetResult:
    return fleets[2]


# --- fleet_summary.json -----------------------------------------------------------------------


def _strict(text: str):
    def refuse(name):
        raise ValueError(f"{name} in strict JSON")

    return json.loads(text, parse_constant=refuse)


def _expect(x: float):
    """What the JSON should hold for a float: itself, null for NaN, "inf" for +inf."""
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def test_the_fleet_has_what_the_summary_must_show(fleet2):
    assert any(math.isinf(v.exit) for z in fleet2.zones for v in z.visits)
    assert any(math.isnan(v.enter) for z in fleet2.zones for v in z.visits)
    assert any(math.isnan(m.delivered) for m in fleet2.messages)
    assert any(r.lateness > 0.5 for r in fleet2.runs)  # robot B met the cart


def test_summary_has_exactly_its_keys_and_the_results_values(fleet2, tmp_path):
    path = FL.write_fleet_summary(fleet2, tmp_path / "fleet_summary.json")
    doc = _strict(path.read_text(encoding="utf-8"))
    assert set(doc) == SUMMARY_KEYS
    assert doc["policy"] == fleet2.policy and doc["seed"] == fleet2.scenario.seed
    assert doc["footprint_radius"] == max(fleet2.footprint_radius)
    assert doc["min_separation"] == fleet2.min_separation
    t, a, b = fleet2.min_separation_at
    assert doc["min_separation_at"] == {"time": t, "robots": [a, b]}
    g = doc["global_mission"]
    assert set(g) == GLOBAL_KEYS
    assert g == {"nominal_end": fleet2.nominal_end, "arrival_time": fleet2.arrival_time, "lateness": fleet2.lateness,
                 "on_time": fleet2.on_time()}
    assert g["arrival_time"] == max(r.arrival_times()[-1] for r in fleet2.runs)
    assert [r["name"] for r in doc["robots"]] == list(fleet2.names)
    for row, run, radius in zip(doc["robots"], fleet2.runs, fleet2.footprint_radius):
        assert set(row) == ROBOT_KEYS
        assert row["lateness"] == run.lateness and row["arrival_time"] == run.arrival_times()[-1]
        assert row["nominal_end"] == run.plan.missions[-1].nominal_end and row["footprint_radius"] == radius
        single = _strict(F.dumps_json(F.summary(run)))["missions"]
        assert row["missions"] == single  # the single-robot mission keys, the same values
        assert [m["name"] for m in row["missions"]] == [pm.mission.name for pm in run.plan.missions]
        assert [m["arrival_time"] for m in row["missions"]] == run.arrival_times()


def test_summary_zones_waits_and_messages_are_the_results_with_nan_as_null_and_inf_as_text(fleet2):
    doc = _strict(F.dumps_json(FL.fleet_summary(fleet2)))
    assert [z["name"] for z in doc["zones"]] == [z.name for z in fleet2.zones]
    for zd, z in zip(doc["zones"], fleet2.zones):
        assert zd["sources"] == list(z.sources)
        for vd, v in zip(zd["visits"], z.visits, strict=True):
            assert set(vd) == VISIT_KEYS
            assert vd == {"robot": v.robot, **{k: _expect(getattr(v, k)) for k in VISIT_KEYS - {"robot"}}}
    inf_exits = [vd["exit"] for zd in doc["zones"] for vd in zd["visits"] if vd["exit"] == "inf"]
    never = [vd for zd in doc["zones"] for vd in zd["visits"] if vd["enter"] is None]
    assert inf_exits and never
    for wd, w in zip(doc["waits"], fleet2.waits, strict=True):
        assert set(wd) == WAIT_KEYS
        assert wd == {"robot": w.robot, "gate": w.gate, "waits_for": list(w.waits_for), "since": _expect(w.since),
                      "until": _expect(w.until)}
    for md, m in zip(doc["messages"], fleet2.messages, strict=True):
        assert set(md) == MESSAGE_KEYS
        assert md == {"time": m.time, "from": m.robot, "delay": m.delay, "event": m.event,
                      "delivered": _expect(m.delivered)}


def test_a_fleet_of_one_writes_strict_json(fleets):
    one = fleets[1]
    doc = _strict(F.dumps_json(FL.fleet_summary(one)))
    assert doc["min_separation"] == "inf" and doc["min_separation_at"] == {"time": None, "robots": []}
    assert doc["zones"] == doc["waits"] == doc["messages"] == []


@pytest.mark.parametrize("x, want", [(1.5, 1.5), (math.nan, None), (math.inf, "inf"), (-math.inf, "-inf"), (None, None)])
def test_json_time(x, want):
    assert FL.json_time(x) == want


# --- fleet_trajectory.csv ---------------------------------------------------------------------


def _read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def test_trajectory_has_one_row_per_robot_per_sample_equal_to_the_runs(fleet2, tmp_path):
    path = FL.write_fleet_trajectory(fleet2, tmp_path / "fleet_trajectory.csv")
    header, rows = _read_csv(path)
    assert tuple(header) == FL.FLEET_TRAJECTORY_COLUMNS
    assert len(rows) == sum(r.time.size for r in fleet2.runs)
    robot = np.array([r[1] for r in rows])
    values = np.array([[float(v) for i, v in enumerate(r) if i != 1] for r in rows])
    for name, run in zip(fleet2.names, fleet2.runs):
        mine = values[robot == name]
        assert mine.shape[0] == run.time.size
        np.testing.assert_allclose(mine[:, 0], run.time, rtol=0, atol=1e-9)  # exact decimals t0 + k·Ts
        np.testing.assert_array_equal(mine[:, 1:4], run.state)  # shortest decimals: the very float64
        np.testing.assert_array_equal(mine[:, 4:7], run.reference_pose)
        np.testing.assert_array_equal(mine[:, 7], run.delay)
    # in time order; at one sample time, robots in the fleet's order
    ts = fleet2.runs[0].scenario.controller.sample_time
    k = np.rint(values[:, 0] / ts).astype(np.int64)
    order = np.array([fleet2.names.index(n) for n in robot])
    assert np.all(np.diff(k) >= 0)
    same = np.diff(k) == 0
    assert same.any() and np.all(np.diff(order)[same] > 0)


def test_trajectory_reads_back_with_numpy(fleets, tmp_path):
    fleet = fleets[20]
    path = FL.write_fleet_trajectory(fleet, tmp_path / "t.csv")
    data = np.loadtxt(path, delimiter=",", skiprows=1, converters={1: lambda s: float(s.strip("R"))}, encoding="utf-8")
    for i, run in enumerate(fleet.runs):
        mine = data[data[:, 1] == i]
        np.testing.assert_array_equal(mine[:, 2:5], run.state)
        np.testing.assert_array_equal(mine[:, 8], run.delay)


def _reference_csv(fleet: FleetResult) -> bytes:
    """The whole fleet at once: every robot's rows, sorted by (sample, robot), one csv_text call."""
    times, names, cols, key, rob = [], [], [], [], []
    for i, (name, run) in enumerate(zip(fleet.names, fleet.runs)):
        ts = run.scenario.controller.sample_time
        times += sample_times_text(float(run.time[0]), ts, run.time.size)
        quoted = '"' + name.replace('"', '""') + '"' if "," in name or '"' in name else name
        names += [quoted] * run.time.size
        cols.append(np.column_stack([run.state, run.reference_pose, run.delay]))
        key.append(np.rint(run.time / ts).astype(np.int64))
        rob.append(np.full(run.time.size, i))
    order = np.lexsort((np.concatenate(rob), np.concatenate(key)))
    data = np.concatenate(cols)[order]
    columns = [[times[k] for k in order], [names[k] for k in order]] + list(data.T)
    return csv_text(FL.FLEET_TRAJECTORY_COLUMNS, columns).encode("utf-8")


@pytest.mark.parametrize("block", [1, 7, 64, 100_000])
def test_trajectory_in_blocks_is_the_whole_array_writers_bytes(fleets, tmp_path, monkeypatch, block):
    monkeypatch.setattr(F, "CSV_BLOCK_ROWS", block)
    for n, fleet in fleets.items():
        path = FL.write_fleet_trajectory(fleet, tmp_path / f"t{n}.csv")
        assert path.read_bytes() == _reference_csv(fleet), (n, block)


def test_trajectory_with_a_gap_in_time(tmp_path, monkeypatch):
    """Robots whose samples do not overlap in time (one ends before the other starts) still give
    every row once, in time order."""
    (ra, a), (rb, b) = _robot_run(0, "early"), _robot_run(40, "late")  # b starts at 20 s
    assert b.time[0] > a.time[-1] + 5.0
    sc = FleetScenario(name="gap", robots=(ra, rb))
    fleet = FleetResult(sc, "shared", (a, b), (), (), (), (0.3, 0.3), 1.0, (0.0, "early", "late"), 30.0)
    monkeypatch.setattr(F, "CSV_BLOCK_ROWS", 10)
    path = FL.write_fleet_trajectory(fleet, tmp_path / "gap.csv")
    assert path.read_bytes() == _reference_csv(fleet)


# --- figures ----------------------------------------------------------------------------------

DPI = 50


def _render(make):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fig = make()
        fig.set_dpi(DPI)
        FigureCanvasAgg(fig)
        fig.canvas.draw()
    return fig, [str(w.message) for w in caught]


def _texts(fig):
    """Visible, non-empty texts, tick labels only within the view (as in test_figures_readable)."""
    hidden = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            tol = 1e-9 * max(abs(lo), abs(hi), 1.0)
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if not lo - tol <= tick.get_loc() <= hi + tol:
                    hidden |= {id(tick.label1), id(tick.label2)}
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip() and id(t) not in hidden]


@pytest.fixture(scope="module", params=[1, 2, 20], ids=["1 robot", "2 robots", "20 robots"])
def drawn(request, fleets):
    fleet = fleets[request.param]
    return fleet, {name: _render(lambda make=make: make(fleet)) for name, make in FF.FLEET_FIGURES.items()}


def test_fleet_figures_writes_four_pngs(fleets, tmp_path):
    for n, fleet in fleets.items():
        out = tmp_path / str(n)
        out.mkdir()
        paths = FF.fleet_figures(fleet, out)
        assert [p.name for p in paths] == [f"{s}.png" for s in FL.FLEET_FIGURE_NAMES]
        for p in paths:
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
        assert sorted(q.name for q in out.iterdir()) == sorted(p.name for p in paths)  # no temporaries left


def test_figures_raise_no_warning_and_keep_text_on_the_canvas(drawn):
    _, figs = drawn
    for name, (fig, caught) in figs.items():
        assert caught == [], (name, caught)
        canvas = fig.bbox
        for t in _texts(fig):
            box = t.get_window_extent()
            assert box.x0 >= canvas.x0 - 1 and box.y0 >= canvas.y0 - 1, (name, t.get_text())
            assert box.x1 <= canvas.x1 + 1 and box.y1 <= canvas.y1 + 1, (name, t.get_text())


def test_labels_do_not_overlap_and_legends_stay_short(drawn):
    fleet, figs = drawn
    for name, (fig, _) in figs.items():
        notes = [t for t in fig.findobj(Annotation) if t.get_visible() and t.get_text()]
        boxes = [t.get_window_extent() for t in notes]
        for i in range(len(boxes)):
            for j in range(i):
                assert not boxes[i].overlaps(boxes[j]), (name, notes[i].get_text(), notes[j].get_text())
        for leg in fig.findobj(Legend):
            assert len(leg.get_texts()) <= FF.LEGEND_ROBOTS + 1, (name, len(leg.get_texts()))
        robots_in_legends = {t.get_text() for leg in fig.findobj(Legend) for t in leg.get_texts()} & set(fleet.names)
        if len(fleet.runs) > FF.LEGEND_ROBOTS:
            assert not robots_in_legends, name
        elif name != "fleet_gantt":  # the Gantt names its rows on the y axis
            assert robots_in_legends == {n for n in fleet.names if "$" not in n}, name


def test_gantt_has_a_row_per_robot_and_draws_the_actual_missions(drawn):
    fleet, figs = drawn
    fig = figs["fleet_gantt"][0]
    ax = fig.axes[0]
    ticks = [t.get_text() for t in ax.get_yticklabels()]
    assert len(ticks) == len(fleet.runs) and ticks[0] == FF.user_text(fleet.names[0], 18)
    solid = [p for p in ax.patches if p.get_height() == pytest.approx(0.34)]
    assert len(solid) == sum(len(r.plan.missions) for r in fleet.runs)
    for run, i in zip(fleet.runs, range(len(fleet.runs))):
        mine = sorted((p for p in solid if abs(p.get_y() + p.get_height() / 2 - i) < 1e-9), key=lambda p: p.get_x())
        ends = [p.get_x() + p.get_width() for p in mine]
        np.testing.assert_allclose(ends, run.outcome.arrival_times, atol=1e-9)
        assert mine[0].get_x() == float(run.time[0])  # the first mission leaves at the run's start
    hatched = [p for p in ax.patches if p.get_hatch()]
    assert len(hatched) == len(fleet.waits)
    arrows = [a for a in ax.texts if isinstance(a, Annotation) and a.arrow_patch is not None]
    assert len(arrows) == sum(1 for w in fleet.waits if math.isfinite(w.until))


def test_zones_draw_a_bar_per_entered_visit_in_its_robots_colour(drawn):
    fleet, figs = drawn
    ax = figs["fleet_zones"][0].axes[0]
    bars = [p for p in ax.patches if p.get_height() == pytest.approx(0.5)]
    entered = [(z_i, v) for z_i, z in enumerate(fleet.zones) for v in z.visits if math.isfinite(v.enter)]
    assert len(bars) == len(entered)
    colors = dict(zip(fleet.names, FF.robot_colors(len(fleet.runs))))
    ends = {n: float(r.time[-1]) for n, r in zip(fleet.names, fleet.runs)}
    for bar, (z_i, v) in zip(bars, entered):
        assert bar.get_x() == v.enter and bar.get_y() + 0.25 == pytest.approx(z_i)
        assert bar.get_x() + bar.get_width() == pytest.approx(v.exit if math.isfinite(v.exit) else ends[v.robot])
        np.testing.assert_allclose(bar.get_facecolor(), colors[v.robot])


def test_delay_draws_each_robots_delay_and_crosses_lost_messages(drawn):
    fleet, figs = drawn
    ax = figs["fleet_delay"][0].axes[0]
    curves = [ln for ln in ax.lines if len(ln.get_xdata()) > 2]
    assert len(curves) == len(fleet.runs)
    for ln, run in zip(curves, fleet.runs):
        np.testing.assert_array_equal(ln.get_ydata(), run.delay)
    crosses = [ln for ln in ax.lines if ln.get_marker() == "x"]
    lost = [m for m in fleet.messages if math.isnan(m.delivered)]
    assert sorted(float(c.get_xdata()[0]) for c in crosses) == sorted(m.time for m in lost)
    delivered = [ln for ln in ax.lines if ln.get_marker() == "^"]
    assert sorted(float(d.get_xdata()[0]) for d in delivered) == sorted(m.delivered for m in fleet.messages
                                                                         if math.isfinite(m.delivered))


def test_paths_draw_every_robots_plan_and_the_zone_pieces(drawn):
    fleet, figs = drawn
    ax = figs["fleet_paths"][0].axes[0]
    for run in fleet.runs:
        pts = run.plan.path.points
        assert any(ln.get_linestyle() == "--" and np.array_equal(ln.get_xydata(), pts) for ln in ax.lines)
        assert any(np.array_equal(ln.get_xydata(), run.state[:, :2]) for ln in ax.lines)
    bands = [ln for ln in ax.lines if ln.get_linewidth() == 7]
    pieces = [(z, v) for z in fleet.zones for v in z.visits]
    assert len(bands) == len(pieces)
    for band, (_, v) in zip(bands, pieces):
        run = fleet.robot(v.robot)
        xy = band.get_xydata()
        np.testing.assert_allclose(xy[0], run.plan.path.pose(v.s_enter)[:2], atol=1e-12)
        np.testing.assert_allclose(xy[-1], run.plan.path.pose(min(v.s_exit, run.plan.path.length))[:2], atol=1e-12)
        assert len(xy) == 2 + np.count_nonzero((run.plan.path.breaks > v.s_enter) & (run.plan.path.breaks < v.s_exit))
    shown = {t.get_text() for t in ax.texts if t.get_visible()}
    for zone in fleet.scenario.zones:
        assert zone.name in shown  # user zones named


# --- fleet_report.md, the outputs together, the batch table -----------------------------------


def test_report_has_a_row_per_robot_with_its_waits_and_messages(fleet2):
    md = FL.fleet_report_markdown(fleet2)
    lines = md.splitlines()
    start = lines.index("## Robots") + 4
    rows = lines[start:start + len(fleet2.runs)]
    for row, name, run in zip(rows, fleet2.names, fleet2.runs):
        cells = [c.strip() for c in row.strip("|").split(" | ")]
        assert cells[0] == md_text(name)
        assert float(cells[4]) == pytest.approx(run.lateness, abs=5e-4)
        assert int(cells[5]) == sum(1 for w in fleet2.waits if w.robot == name)
        assert int(cells[7]) == sum(1 for m in fleet2.messages if m.robot == name)
    for z in fleet2.zones:
        assert any(line.startswith(f"| {md_text(z.name)} |") for line in lines)


def test_outputs_appear_together_with_a_manifest_and_replace_the_previous_run(fleet2, tmp_path):
    out = tmp_path / "out"
    written = FO.write_fleet_outputs(fleet2, out)
    assert sorted(written) == sorted(set(FL.FLEET_OUTPUTS) - {FL.FLEET_TRAJECTORY_PARQUET})
    manifest = read_manifest(out, "simulate")
    assert sorted(f["name"] for f in manifest["files"]) == sorted(set(FL.FLEET_OUTPUTS) - {FL.FLEET_TRAJECTORY_PARQUET})
    for f in manifest["files"]:
        assert (out / f["name"]).stat().st_size == f["bytes"]
    report = (out / FL.FLEET_REPORT).read_text(encoding="utf-8")
    for stem in FL.FLEET_FIGURE_NAMES:
        assert f"]({stem}.png)" in report
    assert _strict((out / FL.FLEET_SUMMARY).read_text(encoding="utf-8")) == _strict(F.dumps_json(FL.fleet_summary(fleet2)))
    again = FO.write_fleet_outputs(fleet2, out, plots=False)  # no figures: last run's are removed
    assert sorted(again) == sorted([FL.FLEET_SUMMARY, FL.FLEET_TRAJECTORY, FL.FLEET_REPORT])
    assert sorted(p.name for p in out.iterdir()) == sorted(again + ["simulate.manifest.json"])
    assert "## Figures" not in (out / FL.FLEET_REPORT).read_text(encoding="utf-8")


def test_outputs_leave_the_folder_as_it_was_when_writing_fails(fleet2, tmp_path, monkeypatch):
    out = tmp_path / "out"
    FO.write_fleet_outputs(fleet2, out, plots=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(FO, "write_fleet_report", broken)  # as the outputs module calls it
    with pytest.raises(RuntimeError):
        FO.write_fleet_outputs(make_fleet(1), out, plots=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def _batch(fleet: FleetResult, policy: str, rng: np.random.Generator, runs: int) -> FleetBatchResult:
    n = len(fleet.runs)
    late = rng.normal(0.0, 2.0, runs)
    done = rng.random(runs) > 0.1
    return FleetBatchResult(
        scenario=fleet.scenario, policy=policy, seeds=np.arange(runs, dtype=np.int64), robots=fleet.names,
        lateness=late, completed=done, robot_lateness=rng.normal(0.0, 1.0, (runs, n)),
        robot_completed=np.ones((runs, n), dtype=bool), zone_wait=rng.exponential(1.0, (runs, n)),
        min_separation=rng.uniform(0.5, 2.0, runs), collision=rng.random(runs) < 0.2,
        messages=rng.integers(0, 5, runs).astype(np.int64), deadlock=rng.random(runs) < 0.1,
        handoff_wait=rng.exponential(0.5, (runs, n)), unreleased=rng.integers(0, 3, runs).astype(np.int64),
    )


def test_batch_table_gives_each_policys_statistics(fleet2):
    rng = np.random.default_rng(3)
    batches = {p: _batch(fleet2, p, rng, 40) for p in ("none", "independent", "shared")}
    rows = FL.fleet_batch_rows(batches)
    table = FL.fleet_batch_table(batches).splitlines()
    assert len(table) == 2 + len(batches)
    for row, line, (policy, b) in zip(rows, table[2:], batches.items()):
        assert row["on_time"] == np.mean(on_time(b.completed, b.lateness))
        assert row["mean_lateness"] == np.mean(b.lateness)
        x = np.sort(b.lateness)  # the 95th percentile, linear between order statistics: rank 0.95 × 39 = 37.05
        assert row["p95_lateness"] == pytest.approx(x[37] + 0.05 * (x[38] - x[37]), rel=1e-12, abs=1e-12)
        assert row["mean_zone_wait"] == pytest.approx(b.zone_wait.sum() / b.zone_wait.size, rel=1e-12)
        assert row["collisions"] == int(b.collision.sum()) and row["unfinished"] == int((~b.completed).sum())
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        assert cells[0] == policy and int(cells[1]) == len(b)
        assert float(cells[2]) == pytest.approx(100 * row["on_time"], abs=0.05)
        assert float(cells[3]) == pytest.approx(row["mean_lateness"], abs=5e-4)
        assert int(cells[8]) == row["collisions"] and int(cells[7]) == row["unreleased"]
        assert row["mean_handoff_wait"] == pytest.approx(float(np.mean(b.handoff_wait)), rel=1e-12)
        assert row["unreleased"] == int(b.unreleased.sum())


def test_batch_table_of_an_empty_batch_says_so(fleet2):
    empty = _batch(fleet2, "none", np.random.default_rng(0), 0)
    line = FL.fleet_batch_table({"none": empty}).splitlines()[2]
    assert line == "| none | 0 | — | — | — | — | — | 0 | 0 | 0 | 0 |"


def test_the_facade_exports_files_and_figures():
    from mecanum.report import fleet

    assert fleet.write_fleet_outputs is FO.write_fleet_outputs
    assert fleet.gantt_figure is FF.gantt_figure
    assert set(fleet.__all__) <= set(dir(fleet))
    assert set(fleet._FIGURES) <= set(fleet.__all__)


def test_a_run_of_the_fleet_engine_goes_through_every_writer(tmp_path):
    """A real fleet run (A blocked before a crossing, B waits for it, C behind B, the shared policy
    telling the delays): every writer takes it; the files hold its values."""
    from mecanum.fleet.tracking import simulate_fleet

    paper = load_scenario("paper")

    def robot(name, start, direction, dist, dur, obstacles=()):
        gm = GlobalMission((Mission.along(start, direction, dist, dur, name=f"{name} M1"),), direction)
        return FleetRobot(name, paper.with_changes(name=name, global_mission=gm, obstacles=obstacles))

    fleet = FleetScenario("crossing", (
        robot("A", (0.0, 0.0), 0.0, 40.0, 35.0, (Blockage(5.0, 8.0, "A stop"),)),
        robot("B", (20.0, -20.0), math.pi / 2, 40.0, 36.0),
    ), policy="independent", message_latency=0.5)
    res = simulate_fleet(fleet)
    assert res.zones and res.waits
    written = FO.write_fleet_outputs(res, tmp_path)
    assert sorted(written) == sorted(set(FL.FLEET_OUTPUTS) - {FL.FLEET_TRAJECTORY_PARQUET})
    doc = _strict((tmp_path / FL.FLEET_SUMMARY).read_text(encoding="utf-8"))
    assert [w["waits_for"] for w in doc["waits"]] == [list(w.waits_for) for w in res.waits]
    assert doc["global_mission"]["lateness"] == res.lateness
    _, rows = _read_csv(tmp_path / FL.FLEET_TRAJECTORY)
    assert len(rows) == sum(r.time.size for r in res.runs)
    b = np.array([[float(v) for v in r[2:]] for r in rows if r[1] == "B"])
    np.testing.assert_array_equal(b[:, 6], res.robot("B").delay)
