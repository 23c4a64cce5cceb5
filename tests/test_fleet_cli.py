"""Every command on fleet scenarios, through the command line: outputs, printed figures, refusals."""

from __future__ import annotations

import csv
import json
import math
from importlib import resources

import numpy as np
import pytest
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.fleet.scenario import FLEET_POLICIES, plan_fleet
from mecanum.fleet.schema import builtin_fleets, load_fleet
from mecanum.report.fleet.files import FLEET_OUTPUTS

runner = CliRunner()

TINY = """
name = "tiny"
description = "two robots, one hand-off"
seed = 3

[fleet]
policy = "shared"

[robot]
wheel_radius = 0.1
lx = 0.25
ly = 0.30
a_max = 0.5
d_max = 0.5
v_max = 1.8

[controller]
sample_time = 0.01
poles = [-2.5, -2.5, -20.0]

[noise]
covariance = [[0.0001, 0.0, 0.0], [0.0, 0.0001, 0.0], [0.0, 0.0, 0.00001]]

[[robots]]
name = "A"

[[robots.missions]]
name = "in"
start = [0.0, 0.0]
goal = [4.0, 0.0]
duration = 6.0

[[robots.missions]]
name = "out"
goal = [4.0, -3.0]
duration = 5.0

[[robots.obstacles]]
kind = "blockage"
name = "stop"
start = 2.0
duration = 1.5

[[robots]]
name = "B"
start_time = 6.0

[[robots.missions]]
name = "take over"
start = [7.0, 0.0]
goal = [4.0, 0.0]
duration = 5.0
after = "A.1"

[[robots.missions]]
name = "away"
goal = [4.0, 4.0]
duration = 6.0
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("fleet") / "tiny.toml"
    path.write_text(TINY)
    return str(path)


def _write(tmp_path, text, name="f.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _manifest(out, command):
    doc = json.loads((out / f"{command}.manifest.json").read_text())
    return {f["name"] for f in doc["files"]}


def _ok(result):
    assert result.exit_code == 0, result.output
    return result.output


# --- validate, plan -----------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(builtin_fleets()))
def test_validate_every_builtin_fleet_with_its_counts(name):
    out = _ok(runner.invoke(app, ["validate", name]))
    fleet = load_fleet(name)
    fp = plan_fleet(fleet)
    missions = sum(len(r.scenario.global_mission.missions) for r in fleet.robots)
    assert f"ok: {fleet.name} ({len(fleet.robots)} robot(s), {missions} mission(s), {len(fp.zones)} zone(s), " \
           f"{len(fleet.handoffs)} hand-off(s))" in out


def test_the_builtin_fleets_include_the_issues_three():
    assert {"fleet-handoff", "fab-fleet", "fleet-50"} <= set(builtin_fleets())


def _slack_oracle(graph):
    """Slack of every event by plain longest paths over the edges (no numba, no CSR)."""
    n = graph.size
    succ = [[] for _ in range(n)]
    pred = [[] for _ in range(n)]
    for u, v, lag in zip(graph.src.tolist(), graph.dst.tolist(), graph.lag.tolist()):
        succ[u].append((v, lag))
        pred[v].append((u, lag))
    indeg = [len(p) for p in pred]
    order, stack = [], [v for v in range(n) if indeg[v] == 0]
    while stack:
        u = stack.pop()
        order.append(u)
        for v, _ in succ[u]:
            indeg[v] -= 1
            if indeg[v] == 0:
                stack.append(v)
    early = list(graph.nominal)
    for v in order:
        for u, lag in pred[v]:
            early[v] = max(early[v], early[u] + lag)
    end = max(early)
    late = [end] * n
    for u in reversed(order):
        for v, lag in succ[u]:
            late[u] = min(late[u], late[v] - lag)
    return [b - a for a, b in zip(early, late)]


@pytest.mark.parametrize("name", ["fleet-handoff", "tiny"])
def test_plan_lists_robots_zones_and_the_slack_of_each_dependency(name, tiny):
    source = tiny if name == "tiny" else name
    out = _ok(runner.invoke(app, ["plan", source]))
    fleet = load_fleet(source)
    fp = plan_fleet(fleet)
    for r, nm in zip(fleet.robots, fp.nominals):
        assert f"Plan — robot {r.name}" in out
        for pm in nm.missions:
            assert pm.mission.name in out and f"{pm.t_min:.3f}" in out
    for z in fp.zones:
        assert z.name in out
        for v in z.visits:
            assert f"{v.nominal_enter:.2f}" in out and f"{v.nominal_exit:.2f}" in out
    g = fp.graph
    slack = _slack_oracle(g)
    lines = out.splitlines()
    cross = [e for e in range(g.src.size) if int(g.edge_kind[e]) != 0]
    assert cross, "the fleet has dependencies between robots"
    for e in cross:
        u, v = int(g.src[e]), int(g.dst[e])
        row = [ln for ln in lines if g.labels[u] in ln and g.labels[v] in ln]
        assert len(row) == 1, (g.labels[u], g.labels[v])
        s = f"{slack[v]:.3f}".replace("-0.000", "0.000")
        assert s in row[0].split(), (row[0], s)
    assert "handoff" in out


def test_plan_strict_exits_1_on_a_mission_shorter_than_t_min(tmp_path, tiny):
    _ok(runner.invoke(app, ["plan", tiny, "--strict"]))
    short = _write(tmp_path, TINY.replace("duration = 5.0\nafter", "duration = 2.0\nafter"))
    result = runner.invoke(app, ["plan", short, "--strict"])
    assert result.exit_code == 1, result.output
    assert "1 mission(s) shorter than t_min" in result.output
    assert runner.invoke(app, ["plan", short]).exit_code == 0


def test_plan_jerk_changes_every_robots_t_min(tiny):
    plain = _ok(runner.invoke(app, ["plan", tiny]))
    jerky = _ok(runner.invoke(app, ["plan", tiny, "--jerk", "0.5"]))
    fleet = load_fleet(tiny)
    from dataclasses import replace

    from mecanum.model.missions import plan

    for r in fleet.robots:
        sc = r.scenario
        nm = plan(sc.global_mission, replace(sc.limits, j_max=0.5), sc.geometry)
        for pm in nm.missions:
            assert f"{pm.t_min:.3f}" in jerky
    assert plain != jerky


@pytest.mark.parametrize("name", ["fab-fleet", "fleet-50"])
def test_plan_of_the_large_fleets_runs_and_says_what_it_left_out(name):
    out = _ok(runner.invoke(app, ["plan", name]))
    fp = plan_fleet(load_fleet(name))
    assert "global mission: nominal end" in out
    if len(fp.zones) > 40:
        assert f"… and {len(fp.zones) - 40} more zone(s)" in out


# --- simulate -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def handoff_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    result = runner.invoke(app, ["simulate", "fleet-handoff", "--out", str(out)])
    return result, out


def test_simulate_writes_exactly_the_fleet_outputs(handoff_run):
    result, out = handoff_run
    _ok(result)
    csv_run = set(FLEET_OUTPUTS) - {"fleet_trajectory.parquet"}  # a small fleet's trajectory: CSV (--format auto)
    assert _manifest(out, "simulate") == csv_run
    assert {p.name for p in out.iterdir()} == csv_run | {"simulate.manifest.json"}


def test_simulate_prints_what_the_summary_holds(handoff_run):
    result, out = handoff_run
    text = result.output
    s = json.loads((out / "fleet_summary.json").read_text())
    gm = s["global_mission"]
    assert f"global mission: nominal end {gm['nominal_end']:.2f} s, arrival {gm['arrival_time']:.2f} s, " \
           f"lateness {gm['lateness']:+.3f} s" in text
    for r in s["robots"]:
        row = [ln for ln in text.splitlines() if ln.strip().startswith(r["name"] + " ")]
        assert row and f"{r['lateness']:+.3f}" in row[0] and f"{r['arrival_time']:.2f}" in row[0]
    assert f"min separation {s['min_separation']:.3f} m" in text
    assert f"messages: {len(s['messages'])} delay message(s) sent" in text
    assert s["waits"], "B waits for A's hand-off in fleet-handoff"
    for w in s["waits"]:
        assert f"{w['robot']} waits for {', '.join(w['waits_for'])} at {w['gate']}: from {w['since']:.2f} s" in text


def test_simulate_min_separation_is_that_of_the_trajectory_file(handoff_run):
    _, out = handoff_run
    s = json.loads((out / "fleet_summary.json").read_text())
    with open(out / "fleet_trajectory.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    by = {}
    for r in rows:
        by.setdefault(r["robot"], {})[round(float(r["time"]) * 100)] = (float(r["x"]), float(r["y"]))
    a, b = by["A"], by["B"]
    common = sorted(set(a) & set(b))
    d = min(math.hypot(a[k][0] - b[k][0], a[k][1] - b[k][1]) for k in common)
    assert d == pytest.approx(s["min_separation"], abs=1e-9)


def test_what_validate_accepts_simulate_runs_fab_fleet(tmp_path):
    _ok(runner.invoke(app, ["validate", "fab-fleet"]))
    text = _ok(runner.invoke(app, ["simulate", "fab-fleet", "--no-plots", "--out", str(tmp_path)]))
    s = json.loads((tmp_path / "fleet_summary.json").read_text())
    fleet = load_fleet("fab-fleet")
    assert [r["name"] for r in s["robots"]] == list(fleet.names)
    assert f"lateness {s['global_mission']['lateness']:+.3f} s" in text
    pairs = [(r.name, o.name) for r in fleet.robots for o in fleet.robots if r.name < o.name]
    radii = {r["name"]: r["footprint_radius"] for r in s["robots"]}
    assert s["min_separation"] >= min(radii[a] + radii[b] for a, b in pairs)


def test_simulate_no_plots_writes_the_three_files_only(tmp_path, tiny):
    _ok(runner.invoke(app, ["simulate", tiny, "--no-plots", "--out", str(tmp_path)]))
    expected = {"fleet_summary.json", "fleet_trajectory.csv", "fleet_report.md"}
    assert _manifest(tmp_path, "simulate") == expected
    assert {p.name for p in tmp_path.iterdir()} == expected | {"simulate.manifest.json"}


def test_simulate_policy_and_seed_reach_the_run(tmp_path, tiny):
    lateness = {}
    for p in FLEET_POLICIES:
        out = tmp_path / p
        _ok(runner.invoke(app, ["simulate", tiny, "--no-plots", "--policy", p, "--seed", "11", "--out", str(out)]))
        s = json.loads((out / "fleet_summary.json").read_text())
        assert s["policy"] == p and s["seed"] == 11
        lateness[p] = s["global_mission"]["lateness"]
    assert lateness["none"] > lateness["independent"] + 0.1  # A's blockage is caught up only when re-planning


def test_simulate_no_obstacles_removes_every_robots_blockage(tmp_path, tiny):
    with_, without = tmp_path / "a", tmp_path / "b"
    _ok(runner.invoke(app, ["simulate", tiny, "--no-plots", "--out", str(with_)]))
    _ok(runner.invoke(app, ["simulate", tiny, "--no-plots", "--no-obstacles", "--out", str(without)]))
    a = json.loads((with_ / "fleet_summary.json").read_text())["robots"][0]
    b = json.loads((without / "fleet_summary.json").read_text())["robots"][0]
    assert a["lateness"] > 0.5 and b["lateness"] == pytest.approx(0.0, abs=1e-9)


def test_simulate_horizon_estimator_and_wheel_limit_options(tmp_path, tiny):
    out = _ok(runner.invoke(app, ["simulate", tiny, "--no-plots", "--horizon", "5", "--out", str(tmp_path / "h")]))
    assert "not completed" in out and "≥" in out
    _ok(runner.invoke(app, ["simulate", tiny, "--no-plots", "--estimator", "kalman", "--out", str(tmp_path / "k")]))
    bad = runner.invoke(app, ["simulate", tiny, "--max-wheel-speed", "-1", "--out", str(tmp_path / "w")])
    assert bad.exit_code == 2 and "--max-wheel-speed" in bad.output and not (tmp_path / "w").exists()


def _paper_as_fleet_of_one(tmp_path):
    single = resources.files("mecanum").joinpath("scenarios/paper.toml").read_text("utf-8")
    fleet = single.replace('policy = "catch-up"', "")
    fleet = fleet.replace("[robot]", '[fleet]\npolicy = "none"\n\n[robot]', 1)
    fleet = fleet.replace("[[missions]]", '[[robots]]\nname = "R"\n\n[[missions]]', 1)
    fleet = fleet.replace("[[missions]]", "[[robots.missions]]").replace("[[obstacles]]", "[[robots.obstacles]]")
    return _write(tmp_path, single, "single.toml"), _write(tmp_path, fleet, "one.toml")


def test_a_fleet_of_one_gives_the_single_robot_figures(tmp_path):
    single, one = _paper_as_fleet_of_one(tmp_path)
    a = _ok(runner.invoke(app, ["simulate", single, "--policy", "none", "--no-plots", "--out", str(tmp_path / "s")]))
    b = _ok(runner.invoke(app, ["simulate", one, "--no-plots", "--out", str(tmp_path / "f")]))
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    f = json.loads((tmp_path / "f" / "fleet_summary.json").read_text())
    assert s["global_mission"]["lateness"] > 1.0  # policy none: the blockages are not caught up
    for key in ("lateness", "arrival_time", "nominal_end"):
        assert f["global_mission"][key] == s["global_mission"][key]
        assert f["robots"][0][key] == s["global_mission"][key]
    assert f["robots"][0]["missions"] == s["missions"]
    assert f"lateness {s['global_mission']['lateness']:+.3f} s" in a and f"lateness {s['global_mission']['lateness']:+.3f} s" in b
    with open(tmp_path / "s" / "trajectory.csv", newline="") as fh:
        xs = [(row["time"], row["x"], row["y"]) for row in csv.DictReader(fh)]
    with open(tmp_path / "f" / "fleet_trajectory.csv", newline="") as fh:
        fx = [(row["time"], row["x"], row["y"]) for row in csv.DictReader(fh)]
    assert xs == fx


# --- refusals -----------------------------------------------------------------------------------


def _refused(args, out, *needles):
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    for needle in needles:
        assert needle in result.output, result.output
    assert not out.exists()
    return result.output


def test_a_fleet_policy_on_a_single_file_and_back_are_refused(tmp_path, tiny):
    out = tmp_path / "out"
    for cmd in ("simulate", "montecarlo", "animate"):
        o = out / "x.gif" if cmd == "animate" else out
        _refused([cmd, "paper", "--policy", "shared", "--out", str(o)], out, "--policy", "fleet policy")
        _refused([cmd, tiny, "--policy", "catch-up", "--out", str(o)], out, "--policy", "single-robot policy")


def test_bag_is_refused_for_a_fleet(tmp_path, tiny):
    _refused(["simulate", tiny, "--bag", "--out", str(tmp_path / "o")], tmp_path / "o", "--bag")


BAD = {
    "unknown hand-off robot": (TINY.replace('after = "A.1"', 'after = "C.1"'), ["robots[1].missions[0].after", "'C.1'"]),
    "cycle": (TINY.replace('name = "in"\nstart', 'name = "in"\nafter = "B.1"\nstart'),
              ["cycle", "A.mission 1 start", "B.mission 1 start"]),
    "starts too close": (TINY.replace("start = [7.0, 0.0]", "start = [0.3, 0.2]"), ["robots: A and B start", "apart"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_an_invalid_fleet_exits_2_naming_the_field_everywhere(tmp_path, case):
    text, needles = BAD[case]
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    result = runner.invoke(app, ["validate", path])
    assert result.exit_code == 2
    for needle in needles:
        assert needle in result.output
    assert "problem(s) in" in result.output
    for cmd in ("simulate", "compare", "montecarlo"):
        _refused([cmd, path, "--out", str(out)], out, *needles)
    _refused(["animate", path, "--out", str(out / "a.gif")], out, *needles)
    _refused(["plan", path], out, *needles)


def test_an_option_that_breaks_the_fleet_is_named_as_such(tmp_path, tiny):
    # a horizon shorter than one sample: each robot's scenario refuses it
    out = _refused(["simulate", tiny, "--horizon", "0.001", "--out", str(tmp_path / "o")], tmp_path / "o")
    assert "with these options is invalid" in out and "horizon" in out


def test_a_wheel_limit_that_makes_the_handoff_late_is_a_wait_not_a_cycle(tmp_path, tiny):
    # (it was refused as a cycle: the zone's order did not know that B waits for A's hand-off)
    out = tmp_path / "o"
    text = _ok(runner.invoke(app, ["simulate", tiny, "--max-wheel-speed", "1", "--no-plots", "--out", str(out)]))
    assert "B waits for A" in text


# --- compare ------------------------------------------------------------------------------------


def test_compare_runs_the_three_policies_on_one_seed(tmp_path, tiny):
    out = tmp_path / "cmp"
    text = _ok(runner.invoke(app, ["compare", tiny, "--out", str(out)]))
    assert _manifest(out, "compare") == {"compare.json", "compare.md", "compare.png"}
    doc = json.loads((out / "compare.json").read_text())
    assert [r["policy"] for r in doc["policies"]] == list(FLEET_POLICIES)
    md = (out / "compare.md").read_text()
    for r in doc["policies"]:
        sim = tmp_path / r["policy"]
        _ok(runner.invoke(app, ["simulate", tiny, "--no-plots", "--policy", r["policy"], "--out", str(sim)]))
        s = json.loads((sim / "fleet_summary.json").read_text())
        assert r["lateness"] == s["global_mission"]["lateness"]
        assert r["robot_lateness"] == {x["name"]: x["lateness"] for x in s["robots"]}
        assert r["max_robot_lateness"] == max(x["lateness"] for x in s["robots"])
        assert r["messages"] == len(s["messages"])
        assert r["total_wait"] == pytest.approx(sum(w["until"] - w["since"] for w in s["waits"]))
        assert r["min_separation"] == s["min_separation"]
        line = next(ln for ln in text.splitlines() if ln.strip().startswith(r["policy"] + " "))
        assert f"{r['lateness']:+.3f}" in line and f"{r['total_wait']:.2f}" in line
        assert f"| {r['policy']} | {r['lateness']:+.3f} |" in md
    assert doc["policies"][0]["messages"] == 0  # policy none sends no messages


# --- montecarlo ---------------------------------------------------------------------------------


def test_montecarlo_per_policy_matches_single_runs(tmp_path, tiny):
    out = tmp_path / "mc"
    text = _ok(runner.invoke(app, ["montecarlo", tiny, "--runs", "2", "--seed", "5", "--workers", "2", "--out", str(out)]))
    assert _manifest(out, "montecarlo") == {"montecarlo.json", "montecarlo.md", "montecarlo_runs.csv", "montecarlo.png"}
    with open(out / "montecarlo_runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["policy"], r["seed"]) for r in rows] == [(p, s) for p in FLEET_POLICIES for s in ("5", "6")]
    doc = json.loads((out / "montecarlo.json").read_text())
    assert [r["policy"] for r in doc["policies"]] == list(FLEET_POLICIES)
    for r in rows:
        if r["seed"] != "6":
            continue
        sim = tmp_path / f"s-{r['policy']}"
        _ok(runner.invoke(app, ["simulate", tiny, "--no-plots", "--policy", r["policy"], "--seed", "6", "--out", str(sim)]))
        s = json.loads((sim / "fleet_summary.json").read_text())
        assert float(r["lateness"]) == s["global_mission"]["lateness"]
        assert float(r["min_separation"]) == s["min_separation"]
        assert int(r["messages"]) == len(s["messages"])
    for p in doc["policies"]:
        mine = [r for r in rows if r["policy"] == p["policy"]]
        assert p["runs"] == 2 and p["collisions"] == sum(int(r["collision"]) for r in mine) == 0
        assert p["on_time"] == pytest.approx(np.mean([int(r["on_time"]) for r in mine]))
        assert f"{100 * p['on_time']:.1f} %" in text
    per = {(r["policy"], r["robot"]): r for r in doc["per_robot"]}
    assert set(per) == {(p, n) for p in FLEET_POLICIES for n in ("A", "B")}
    assert "| policy | runs | on time (%)" in (out / "montecarlo.md").read_text()


def test_montecarlo_one_policy_and_its_refusals(tmp_path, tiny):
    out = tmp_path / "mc"
    _ok(runner.invoke(app, ["montecarlo", tiny, "--runs", "1", "--policy", "none", "--out", str(out)]))
    doc = json.loads((out / "montecarlo.json").read_text())
    assert [r["policy"] for r in doc["policies"]] == ["none"] and doc["runs"] == 1
    _refused(["montecarlo", tiny, "--runs", "0", "--out", str(tmp_path / "x")], tmp_path / "x", "--runs")
    _refused(["montecarlo", tiny, "--tolerance", "nan", "--out", str(tmp_path / "x")], tmp_path / "x", "--tolerance")
    _refused(["montecarlo", tiny, "--runs", "2", "--seed", str(2**63 - 1), "--out", str(tmp_path / "x")],
             tmp_path / "x", "--seed")


# --- animate ------------------------------------------------------------------------------------


def test_animate_streams_one_frame_per_step_of_the_run(tmp_path, tiny):
    from PIL import Image

    gif = tmp_path / "a" / "f.gif"
    text = _ok(runner.invoke(app, ["animate", tiny, "--out", str(gif), "--fps", "2", "--speed", "4",
                                   "--width", "200", "--height", "150"]))
    sim = tmp_path / "s"
    _ok(runner.invoke(app, ["simulate", tiny, "--no-plots", "--out", str(sim)]))
    with open(sim / "fleet_trajectory.csv", newline="") as fh:
        times = [float(r["time"]) for r in csv.DictReader(fh)]
    frames = math.floor((max(times) - min(times)) * 2 / 4 + 1e-9) + 1
    with Image.open(gif) as im:
        assert im.n_frames == frames and im.size == (200, 150)
    assert f"wrote {gif}: {frames} frames, 200x150 px" in text
    assert sorted(p.name for p in gif.parent.iterdir()) == ["f.gif"]


def test_animate_refusals_leave_nothing(tmp_path, tiny):
    _refused(["animate", tiny, "--out", str(tmp_path / "o" / "f.gif"), "--max-frames", "3"], tmp_path / "o",
             "--max-frames")
    _refused(["animate", tiny, "--out", str(tmp_path / "o" / "f.png")], tmp_path / "o", "--out")
    _refused(["animate", tiny, "--out", str(tmp_path / "o" / "f.gif"), "--fps", "0"], tmp_path / "o", "--fps")


def test_the_frame_marks_who_waits_for_whom():
    from mecanum.fleet.tracking import simulate_fleet
    from mecanum.report.fleet.animation import WAIT_COLOR, fleet_frame_figure, waiting_at

    result = simulate_fleet(load_fleet("fleet-handoff"))
    w = result.waits[0]
    t = 0.5 * (w.since + w.until)
    assert waiting_at(result, t) == [(w.robot, w.waits_for[0], w.gate)]
    assert waiting_at(result, w.until + 1e-6) == [] and waiting_at(result, w.since - 1e-6) == []
    fig = fleet_frame_figure(result, t, width=300, height=200)
    ax = fig.axes[0]
    shown = [ln for ln in ax.lines if ln.get_visible() and ln.get_linestyle() == ":" and ln.get_color() == WAIT_COLOR]
    assert len(shown) == 1
    xs, ys = shown[0].get_data()

    def at(name):
        run = result.robot(name)
        return (np.interp(t, run.time, run.state[:, 0]), np.interp(t, run.time, run.state[:, 1]))

    assert (xs[0], ys[0]) == pytest.approx(at(w.robot)) and (xs[1], ys[1]) == pytest.approx(at(w.waits_for[0]))
    later = fleet_frame_figure(result, w.until + 1.0, width=300, height=200)
    assert not [ln for ln in later.axes[0].lines if ln.get_visible() and ln.get_linestyle() == ":"
                and ln.get_color() == WAIT_COLOR]


def test_scenarios_lists_the_fleets_marked_and_shows_them():
    text = _ok(runner.invoke(app, ["scenarios"]))
    for name in builtin_fleets():
        assert any(ln.startswith(f"{name}  (fleet)") for ln in text.splitlines()), name
    assert any(ln.startswith("paper  ") and "(fleet)" not in ln for ln in text.splitlines())
    shown = _ok(runner.invoke(app, ["scenarios", "--show", "fleet-handoff"]))
    assert shown == resources.files("mecanum").joinpath("scenarios/fleet-handoff.toml").read_text("utf-8")


def test_sweep_of_a_fleet_refuses_a_single_robot_key_naming_the_fleet_one_without_writing(tmp_path):
    _refused(["sweep", "fleet-handoff", "--grid", "policy=none", "--out", str(tmp_path / "o")], tmp_path / "o",
             "policy: not in a fleet file", "fleet.policy")


def test_plan_and_validate_say_a_dependency_broken_at_the_decision_point(tmp_path):
    """A schedule that holds at the zone but not where the follower must start braking: plan shows
    the negative effective slack and the start shift that repairs it, validate warns (exit 0), and
    the shifted fleet has no such warning and no wait."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_fleet_engine import _crossing_pair

    from mecanum.cli.fleet import dependency_rows
    from mecanum.fleet.schema import dump_fleet

    fleet = _crossing_pair(1.75)
    (row,) = dependency_rows(fleet, plan_fleet(fleet))
    path = tmp_path / "pair.toml"
    path.write_text(dump_fleet(fleet), encoding="utf-8")
    out = _ok(runner.invoke(app, ["plan", str(path)]))
    assert f"{row['effective_slack']:.3f}" in out and f"waits: start {row['shift']:.2f} s later" in out
    assert "1 dependency(ies) broken" in out
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 0 and "B reaches its decision point" in res.output and f"start it {row['shift']:.2f} s later" in res.output
    fixed = tmp_path / "fixed.toml"
    fixed.write_text(dump_fleet(_crossing_pair(1.75 + row["shift"])), encoding="utf-8")
    res = runner.invoke(app, ["validate", str(fixed)])
    assert res.exit_code == 0 and "decision point" not in res.output
    out = _ok(runner.invoke(app, ["simulate", str(fixed), "--no-plots", "--no-obstacles", "--out", str(tmp_path / "o")]))
    summary = json.loads((tmp_path / "o" / "fleet_summary.json").read_text())
    assert summary["waits"] == []

