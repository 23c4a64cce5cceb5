"""Regressions found by attacking the fleet features (each failed before its fix)."""

from __future__ import annotations

import math
import tomllib

import pytest
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.fleet.scenario import checked_plan, fleet_warnings
from mecanum.fleet.schema import parse_fleet
from mecanum.fleet.tracking import simulate_fleet
from mecanum.scenario.problems import ScenarioError

HDR = """
[robot]
wheel_radius = 0.1
lx = 0.25
ly = 0.30
a_max = 0.5
d_max = 0.5
v_max = 1.8
{robot_extra}
[noise]
covariance = [[0.001, 0.0, 0.0], [0.0, 0.001, 0.0], [0.0, 0.0, 0.0001]]
"""


def _fleet(body: str, head: str = "", robot_extra: str = ""):
    return parse_fleet(tomllib.loads(head + HDR.format(robot_extra=robot_extra) + body))


def test_a_reference_that_comes_to_rest_at_a_handoff_station_does_not_hang_the_deciding_pass():
    # a blockage at the end of A's first mission: A's stopped reference rests at the station whose
    # next mission waits for B (the closed-form decision search used to step forever)
    fleet = _fleet("""
[[robots]]
name = "A"
[[robots.missions]]
start = [0.0, 0.0]
goal = [0.0, 16.5]
duration = 14.0
[[robots.missions]]
goal = [10.0, 5.0]
duration = 14.0
after = "B.1"
[[robots.obstacles]]
kind = "blockage"
start = 12.5
duration = 0.74
[[robots]]
name = "B"
[[robots.missions]]
start = [5.0, 20.0]
goal = [12.0, 20.0]
duration = 12.0
""")
    for policy in ("none", "independent", "shared"):
        res = simulate_fleet(fleet, policy=policy)
        assert res.completed
        a = res.robot("A")
        b = res.robot("B")
        # the hand-off: A's second mission leaves only once B's first has arrived
        leave = a.time[(a.progress > 16.5 + 1e-6)][0]
        assert leave >= b.outcome.arrival_times[0] - 1e-9


def test_jerk_limited_routes_that_start_inside_a_zone_plan():
    fleet = _fleet("""
[[fleet.zones]]
name = "dock"
center = [0.0, 0.0]
radius = 0.5
[[robots]]
name = "A"
[[robots.missions]]
start = [0.0, 0.0]
goal = [20.0, 0.0]
duration = 20.0
[[robots]]
name = "B"
[[robots.missions]]
start = [10.0, -10.0]
goal = [10.0, 10.0]
duration = 20.0
""", head='profile = "jerk-limited"\n', robot_extra="j_max = 0.5")
    problems, fp = checked_plan(fleet)
    assert not problems and fp is not None and len(fp.zones) == 2
    assert simulate_fleet(fleet, fplan=fp).completed


def test_the_global_nominal_end_is_the_latest_robots_and_a_fleet_of_one_keeps_its_lateness():
    body = """
[[robots]]
name = "solo"
[[robots.missions]]
start = [0.0, 0.0]
goal = [20.0, 0.0]
duration = 10.0
"""
    fleet = _fleet(body)
    res = simulate_fleet(fleet)
    run = res.runs[0]
    assert res.nominal_end == run.outcome.nominal_ends[-1] == 10.0
    assert res.lateness == pytest.approx(run.lateness, abs=1e-12) and res.lateness > 4.0
    assert not res.on_time()


def test_a_handoff_the_nominal_schedule_breaks_across_a_crossing_is_a_wait_not_a_cycle():
    fleet = _fleet("""
[[robots]]
name = "A"
[[robots.missions]]
start = [0.0, 0.0]
goal = [10.0, 0.0]
duration = 12.0
after = "B.1"
[[robots]]
name = "B"
[[robots.missions]]
start = [5.0, -5.0]
goal = [5.0, 5.0]
duration = 12.0
""")
    problems, fp = checked_plan(fleet)
    assert not problems, problems
    (zone,) = fp.zones
    assert [fp.routes[v.robot].name for v in zone.visits] == ["B", "A"]  # A cannot be there before B arrives
    res = simulate_fleet(fleet, fplan=fp)
    assert res.completed and res.min_clearance > 0
    assert any(w.robot == "A" and w.gate == "A.mission 1 start" for w in res.waits)


def test_a_collision_the_margin_did_not_prevent_is_said_and_warned_of(tmp_path):
    text = """
name = "collide-slip"
""" + HDR.format(robot_extra="") + """
[[robots]]
name = "A"
[robots.actuation]
slip = 0.3
[robots.robot]
max_wheel_speed = 14.0
[[robots.missions]]
start = [0.0, 0.0]
goal = [20.0, 0.0]
duration = 18.0
[[robots]]
name = "B"
start_time = 6.0
[[robots.missions]]
start = [12.0, -8.0]
goal = [12.0, 8.0]
duration = 16.0
"""
    fleet = parse_fleet(tomllib.loads(text))
    assert any("actuation.slip" in w for w in fleet_warnings(fleet))
    res = simulate_fleet(fleet)
    assert res.min_clearance < 0 and res.min_clearance == pytest.approx(res.min_separation - 2 * max(res.footprint_radius))
    path = tmp_path / "c.toml"
    path.write_text(text, encoding="utf-8")
    out = CliRunner().invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    # a collision is a failure of the run: exit 1 naming the robots, the time and the cause (the
    # references stayed apart: slip made A lag its reference), with the outputs written
    assert out.exit_code == 1 and "collision: the footprints of A and B" in out.output
    assert res.reference_clearance >= 0 and "tracking error exceeded the zone margin" in out.output
    report = (tmp_path / "o" / "fleet_report.md").read_text(encoding="utf-8")
    assert "The run failed" in report and "collision: the footprints of A and B" in report
    zero = parse_fleet(tomllib.loads(text.replace('name = "collide-slip"', 'name = "m0"\n[fleet]\nmargin = 0.0')))
    assert any(w.startswith("fleet.margin") for w in fleet_warnings(zero))


def test_a_user_zone_may_not_take_the_name_of_a_zone_found_from_the_paths():
    body = """
[[fleet.zones]]
name = "zone 0"
center = [20.0, 0.0]
radius = 0.3
[[robots]]
name = "A"
[[robots.missions]]
start = [0.0, 0.0]
goal = [30.0, 0.0]
duration = 30.0
"""
    with pytest.raises(ScenarioError) as err:
        _fleet(body)
    assert any(p.startswith("fleet.zones[0].name") for p in err.value.problems)
    assert _fleet(body.replace('"zone 0"', '"zone 0 port"')).zones[0].name == "zone 0 port"


def test_simulate_fleet_refuses_a_fractional_seed_and_a_bad_record_before_any_work():
    fleet = _fleet("""
[[robots]]
name = "A"
[[robots.missions]]
start = [0.0, 0.0]
goal = [5.0, 0.0]
duration = 10.0
""")
    with pytest.raises(ValueError, match="seed"):
        simulate_fleet(fleet, seed=1.5)
    with pytest.raises(ValueError, match="record"):
        simulate_fleet(fleet, record="everything")
    assert math.isfinite(simulate_fleet(fleet, seed=2).lateness)


def test_a_handoff_listed_twice_is_refused_naming_it():
    body = """
[[robots]]
name = "A"
[[robots.missions]]
start = [0.0, 0.0]
goal = [10.0, 0.0]
duration = 12.0
[[robots]]
name = "B"
[[robots.missions]]
start = [0.0, 5.0]
goal = [10.0, 5.0]
duration = 12.0
after = ["A.1", "A.1"]
"""
    with pytest.raises(ScenarioError) as err:
        _fleet(body)
    assert err.value.problems == ["robots[1].missions[0].after: 'A.1' is listed twice"]
    assert len(_fleet(body.replace('["A.1", "A.1"]', '"A.1"')).handoffs) == 1
