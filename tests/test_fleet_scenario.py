"""Fleet scenario files ([[robots]]): parsing, refusals naming their fields, round trip, built-ins."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mecanum.fleet import DiscZone, Handoff, PolygonZone
from mecanum.fleet.scenario import (
    FleetRobot,
    FleetScenario,
    as_fleet,
    fleet_problems,
    fleet_warnings,
    plan_fleet,
    robot_seed,
)
from mecanum.fleet.schema import builtin_fleets, dump_fleet, load_any, load_fleet, parse_fleet
from mecanum.model.profiles import plan_t_min
from mecanum.model.sensors import Blockage
from mecanum.scenario.files import builtin_scenarios, load_scenario
from mecanum.scenario.problems import ScenarioError
from mecanum.scenario.schema import is_fleet_document, parse_scenario
from mecanum.scenario.spec import Scenario

ROOT = Path(__file__).resolve().parent.parent


def _doc(name: str) -> dict:
    return tomllib.loads(resources.files("mecanum").joinpath("scenarios").joinpath(f"{name}.toml").read_text("utf-8"))


def _two(**fleet) -> dict:
    """Two robots of the paper's tables, 10 m apart, one mission each, B after A."""
    paper = _doc("paper")
    doc = {k: paper[k] for k in ("robot", "controller", "noise")}
    doc.update(name="two", fleet=dict(fleet))
    doc["robots"] = [
        {"name": "A", "missions": [{"start": [0.0, 0.0], "goal": [10.0, 0.0], "duration": 20.0}]},
        {"name": "B", "start_time": 20.0,
         "missions": [{"start": [0.0, 10.0], "goal": [10.0, 10.0], "duration": 20.0, "after": "A.1"}]},
    ]
    return doc


def _problems(doc: dict) -> list[str]:
    with pytest.raises(ScenarioError) as err:
        parse_fleet(doc)
    return err.value.problems


# --- the built-ins ---------------------------------------------------------------------------


def test_fleet_builtins_are_listed_apart_from_the_single_robot_ones():
    fleets, singles, both = builtin_fleets(), builtin_scenarios(), builtin_scenarios("all")
    assert {"fleet-handoff", "fab-fleet", "fleet-50"} <= set(fleets)
    assert not set(fleets) & set(singles)
    assert set(both) == set(fleets) | set(singles)
    for name in singles:  # load_scenario unchanged for them; load_any gives the same Scenario
        assert load_any(name) == load_scenario(name)
    for name in fleets:
        assert is_fleet_document(_doc(name))
        with pytest.raises(ScenarioError) as err:
            load_scenario(name)
        assert "fleet" in err.value.problems[0] and "load_fleet" in err.value.problems[0]
        assert isinstance(load_any(name), FleetScenario)
    with pytest.raises(ScenarioError) as err:
        load_fleet("paper")
    assert "single-robot" in err.value.problems[0]


def test_fleet_handoff_is_the_paper_shared_by_two_robots():
    fleet = load_fleet("fleet-handoff")
    paper = load_scenario("paper")
    a, b = (r.scenario for r in fleet.robots)
    assert fleet.names == ("A", "B")
    assert fleet.handoffs == (Handoff(("A", 1), ("B", 1), 0.0),)
    pm = paper.global_mission.missions
    assert a.global_mission.missions[0] == pm[0]  # the paper's mission 1, on A
    assert b.global_mission.missions[1:] == pm[1:]  # the paper's missions 2 and 3, on B
    for sc in (a, b):
        assert (sc.geometry, sc.limits, sc.controller, sc.sensor, sc.sonar) == (
            paper.geometry, paper.limits, paper.controller, paper.sensor, paper.sonar)
    # the paper's obstacles, each on the robot moving then
    assert a.obstacles + b.obstacles == paper.obstacles
    for sc, o in ((a, paper.obstacles[0]), (b, paper.obstacles[1])):
        gm = sc.global_mission
        assert gm.start_time <= o.start < gm.nominal_ends[-1]
    # B starts (nominally) when A arrives: the hand-off is kept by the nominal schedules
    assert b.global_mission.start_time == a.global_mission.nominal_ends[0]
    fp = plan_fleet(fleet)
    assert len(fp.zones) == 1 and fp.zones[0].robots == (0, 1)  # the station: A leaves, then B comes
    assert fp.graph.violations().size == 0
    assert fleet_problems(fleet) == [] and fleet_warnings(fleet, fp) == []
    starts = [r.points[0] for r in fp.routes]
    assert math.dist(*starts) > fp.radii.sum() + fleet.margin


def test_fab_fleet_has_crossings_handoffs_ports_and_blockages():
    fleet = load_fleet("fab-fleet")
    fp = plan_fleet(fleet)
    assert len(fleet.robots) >= 10
    shared = [z for z in fp.zones if len(z.robots) >= 2]
    assert len(shared) >= 4
    assert {s for z in fp.zones for s in z.sources} == {z.name for z in fleet.zones}  # every port is met
    assert len(fleet.handoffs) >= 2
    assert fp.graph.violations().size == 0 and fleet_problems(fleet) == [] and fleet_warnings(fleet, fp) == []
    assert sum(bool(r.scenario.obstacles) for r in fleet.robots) >= 2
    assert sum(r.scenario.random_obstacles is not None for r in fleet.robots) >= 2
    for r, nm in zip(fleet.robots, fp.nominals):
        for pm in nm.missions:  # feasible with margin, independently of the planner's own t_min
            assert pm.mission.duration >= 1.2 * plan_t_min(pm.mission.distance, r.scenario.limits)
    span = max(nm.end_time for nm in fp.nominals) - min(r.scenario.global_mission.start_time for r in fleet.robots)
    assert 60.0 <= span <= 600.0


def test_fleet_50_is_a_stress_case():
    fleet = load_fleet("fleet-50")
    assert len(fleet.robots) == 50 and fleet.sample_time == 0.01
    for r in fleet.robots:
        gm = r.scenario.global_mission
        assert 500.0 <= gm.nominal_ends[-1] - gm.start_time <= 750.0
    fp = plan_fleet(fleet)  # acyclic, or it raises
    assert len(fp.zones) >= 100 and fp.graph.order.size == fp.graph.size
    assert fleet_problems(fleet) == []


def test_the_generated_builtins_are_what_the_script_writes():
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "make_fleets.py"), "--check"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


# --- a fleet of one is the single-robot file --------------------------------------------------


def _paper_as_fleet_doc() -> dict:
    doc = _doc("paper")
    robot = {"name": "A", "missions": doc.pop("missions"), "obstacles": doc.pop("obstacles"),
             "initial_heading_deg": doc.pop("initial_heading_deg")}
    doc.pop("policy")
    doc["robots"] = [robot]
    return doc


def test_a_fleet_of_one_gives_the_single_robot_scenario():
    paper = load_scenario("paper")
    fleet = parse_fleet(_paper_as_fleet_doc())
    assert fleet.names == ("A",) and fleet.policy == "shared" and fleet.handoffs == () and fleet.zones == ()
    sc = fleet.robots[0].scenario
    assert sc.name == "A"
    assert sc.with_changes(name=paper.name) == paper  # same missions, tables, obstacles, seed, policy
    assert parse_fleet({**_paper_as_fleet_doc(), "fleet": {"policy": "none"}}).robots[0].scenario.policy == "none"
    fp = plan_fleet(fleet)
    assert fp.zones == () and fleet_problems(fleet) == []
    assert as_fleet(paper).robots[0].scenario is paper


def test_robot_seeds_are_the_fleet_seed_first_then_independent_draws():
    doc = _two()
    doc["seed"] = 11
    fleet = parse_fleet(doc)
    assert [r.scenario.seed for r in fleet.robots] == [11, robot_seed(11, 1)]
    assert robot_seed(11, 1) != 11 and robot_seed(11, 1) != robot_seed(12, 1)
    again = fleet.with_changes(seed=3, policy="none", horizon=100.0)
    assert [r.scenario.seed for r in again.robots] == [3, robot_seed(3, 1)]
    assert {r.scenario.policy for r in again.robots} == {"none"}
    # the fleet's horizon is on the fleet's clock: each robot gets what is left of it at its start
    first = min(r.scenario.global_mission.start_time for r in again.robots)
    for r in again.robots:
        assert r.scenario.horizon == pytest.approx(100.0 - (r.scenario.global_mission.start_time - first))
    assert len({r.scenario.global_mission.start_time for r in again.robots}) > 1  # premise: starts differ
    assert again == parse_fleet({**doc, "seed": 3, "horizon": 100.0, "fleet": {"policy": "none"}})


# --- what is accepted -------------------------------------------------------------------------


def test_every_new_key_is_read():
    doc = _two(policy="independent", margin=0.5, message_latency=0.25, message_loss=0.1,
               zones=[{"name": "port", "center": [10.0, 5.0], "radius": 1.0},
                      {"name": "aisle", "vertices": [[4, 4], [6, 4], [6, 6]]}])
    doc["horizon"] = 90.0
    b = doc["robots"][1]
    b["initial_heading_deg"] = 90.0
    b["robot"] = {"v_max": 1.0}
    b["missions"][0].update(after=["A.Mission 1"], after_lag=1.5)
    b["obstacles"] = [{"kind": "blockage", "start": 25.0, "duration": 2.0}]
    b["random_obstacles"] = {"rate": 0.01}
    fleet = parse_fleet(doc)
    assert (fleet.policy, fleet.margin, fleet.message_latency, fleet.message_loss, fleet.horizon) == (
        "independent", 0.5, 0.25, 0.1, 90.0)
    assert fleet.zones == (DiscZone("port", (10.0, 5.0), 1.0), PolygonZone("aisle", ((4.0, 4.0), (6.0, 4.0), (6.0, 6.0))))
    sb = fleet.robots[1].scenario
    assert fleet.handoffs == (Handoff(("A", 1), ("B", 1), 1.5),)
    assert sb.global_mission.start_time == 20.0 and sb.global_mission.initial_heading == pytest.approx(math.pi / 2)
    assert sb.limits.v_max == 1.0 and fleet.robots[0].scenario.limits.v_max == 1.8  # override on B only
    assert sb.obstacles == (Blockage(25.0, 2.0, "Obstacle 1"),)  # on the fleet's clock, as written
    assert sb.random_obstacles is not None and sb.horizon == 90.0 - 20.0  # the fleet's 90 s, B starting at 20 s
    assert sb.policy == "catch-up"


def test_a_blockage_late_on_the_clock_of_a_robot_that_starts_late_is_in_its_run():
    doc = _two()
    doc["robots"][1]["start_time"] = 300.0
    doc["robots"][1]["obstacles"] = [{"kind": "blockage", "start": 310.0, "duration": 2.0}]
    assert parse_fleet(doc).robots[1].scenario.obstacles[0].start == 310.0
    doc["robots"][1]["obstacles"][0]["start"] = 400.0  # after B's run (20 s of mission + 2 s)
    assert any(p.startswith("robots[1].obstacles[0].start:") for p in _problems(doc))


# --- what is refused, each naming its field ---------------------------------------------------


def test_refusals_name_their_fields_all_in_one_round():
    doc = _two(margin=11.0, message_loss=1.5, policy="greedy", message_latency="1")
    doc["seed"] = -1
    doc["robots"][0]["robot"] = {"v_max": "fast"}
    doc["robots"][1]["missions"][0]["after"] = "C.1"
    doc["robots"][1]["missions"][0]["duration"] = True
    problems = _problems(doc)
    heads = [p.split(":")[0] for p in problems]
    for field in ("fleet.margin", "fleet.message_loss", "fleet.policy", "fleet.message_latency", "seed",
                  "robots[0].robot.v_max", "robots[1].missions[0].after", "robots[1].missions[0].duration"):
        assert field in heads, (field, problems)
    assert "above the maximum of [0, 10] m" in problems[heads.index("fleet.margin")]


def test_the_fleet_table_speaks_as_the_single_robot_schema():
    """[fleet] and [[fleet.zones]] go through the single-robot schema's types and messages: a
    misspelt key gets its suggestion, a top-level key under [fleet] the TOML hint, and a zone's
    value problems come with its shape problems in one round."""
    doc = _two()
    doc["fleet"] = {**doc.get("fleet", {}), "margn": 0.3, "seed": 4,
                    "zones": [{"name": "z", "center": [1.0, 2.0, 3.0]}, {"name": "w", "radius": 1.0, "vertices": [[0, 0]]}]}
    problems = _problems(doc)
    assert "fleet.margn: unknown key, did you mean 'margin'?" in problems
    assert any(p.startswith("fleet.seed: unknown key, but 'seed' is a top-level key") for p in problems)
    assert "fleet.zones[0].center: needs 2 values (x, y), got 3" in problems
    assert "fleet.zones[0].radius: required key is missing (with center)" in problems
    assert any(p.startswith("fleet.zones[1].vertices: needs 3 to 1000 points") for p in problems)
    assert any(p.startswith("fleet.zones[1].vertices: give center and radius") for p in problems)


def test_a_shared_table_problem_is_reported_once_on_the_shared_table():
    doc = _two()
    doc["robot"] = {**doc["robot"], "lx": -1.0}
    problems = _problems(doc)
    assert [p for p in problems if "lx" in p] == [p for p in problems if p.startswith("robot.lx:")]
    assert len([p for p in problems if p.startswith("robot.lx:")]) == 1
    doc = _two()
    doc["robots"][1]["robot"] = {"lx": -1.0}
    assert [p.split(":")[0] for p in _problems(doc)] == ["robots[1].robot.lx"]


@pytest.mark.parametrize(
    ("change", "field", "text"),
    [
        (lambda d: d["robots"][1].update(name="A"), "robots[1].name", "already the name of robots[0]"),
        (lambda d: d["robots"][1].update(name=""), "robots[1].name", "must not be empty"),
        (lambda d: d["robots"][1].pop("name"), "robots[1].name", "required"),
        (lambda d: d["robots"][1].update(name=7), "robots[1].name", "must be a string"),
        (lambda d: d["robots"][1].update(controller={"sample_time": 0.02}), "robots[1].controller.sample_time",
         "the same for all robots"),
        (lambda d: d["robots"][1].update(obstacles=[{"kind": "circle", "center": [1, 1], "radius": 1, "disappear": 5}]),
         "robots[1].obstacles[0].kind", "disc obstacles are not supported in fleets yet; use blockages"),
        (lambda d: d["robots"][1]["missions"][0].update(after="A.2"), "robots[1].missions[0].after", "has no mission 2"),
        (lambda d: d["robots"][1]["missions"][0].update(after="A.nowhere"), "robots[1].missions[0].after",
         "no mission named"),
        (lambda d: d["robots"][1]["missions"][0].update(after="B.1"), "robots[1].missions[0].after", "this robot"),
        (lambda d: d["robots"][1]["missions"][0].update(after=3), "robots[1].missions[0].after", "must be a string"),
        (lambda d: d["robots"][1]["missions"][0].update(after_lag=-1.0), "robots[1].missions[0].after_lag", ">= 0"),
        (lambda d: d["robots"][1]["missions"][0].update(after=["A.1"], after_lag=[1.0, 2.0]),
         "robots[1].missions[0].after_lag", "one lag per hand-off"),
        (lambda d: d["robots"][1].update(start_time=20.005), "robots[1].start_time", "multiple of the sample time"),
        (lambda d: d["robots"][1].update(start_time=-1.0), "robots[1].start_time", ">= 0"),
        (lambda d: d["robots"][1].update(colour="red"), "robots[1].colour", "unknown key"),
        (lambda d: d["robots"][1].update(missons=[]), "robots[1].missons", "did you mean 'missions'"),
        (lambda d: d["robots"][1].update(seed=3), "robots[1].seed", "fleet-level"),
        (lambda d: d.update(missions=[]), "missions", "[[robots.missions]]"),
        (lambda d: d.update(policy="none"), "policy", "fleet.policy"),
        (lambda d: d["fleet"].update(zone=[]), "fleet.zone", "did you mean 'zones'"),
        (lambda d: d.update(robots=[]), "robots", "at least one robot"),
        (lambda d: d.pop("robots"), "robots", "required"),
        (lambda d: d["fleet"].update(margin=-0.1), "fleet.margin", ">= 0"),
        (lambda d: d["fleet"].update(margin=float("nan")), "fleet.margin", "finite"),
        (lambda d: d["fleet"].update(message_latency=2e4), "fleet.message_latency", "<= 10000"),
        (lambda d: d["fleet"].update(zones=[{"name": "z", "center": [0, 0]}]), "fleet.zones[0].radius", "required"),
        (lambda d: d["fleet"].update(zones=[{"name": "z", "vertices": [[0, 0], [1, 1], [2, 2]]}]),
         "fleet.zones[0].vertices", "convex"),
        (lambda d: d["fleet"].update(zones=[{"center": [0, 0], "radius": 1}]), "fleet.zones[0].name", "required"),
        (lambda d: d["fleet"].update(zones=[{"name": "z", "center": [0, 0], "radius": 1}] * 2), "fleet.zones[1].name",
         "already the name"),
    ],
)
def test_each_refusal_names_its_field(change, field, text):
    doc = _two()
    change(doc)
    problems = _problems(doc)
    hits = [p for p in problems if p.split(": ")[0] == field]
    assert hits and any(text in p for p in hits), problems


def test_unequal_sample_times_name_the_robot_that_differs():
    doc = _two()
    doc["robots"].append(copy.deepcopy(doc["robots"][1]) | {"name": "C", "controller": {"sample_time": 0.02}})
    doc["robots"][2]["missions"][0]["start"] = [0.0, 20.0]
    problems = _problems(doc)
    assert [p.split(":")[0] for p in problems] == ["robots[2].controller.sample_time"]
    assert "got 0.02 s, the others 0.01 s" in problems[0]


def test_a_cycle_of_handoffs_is_reported_with_the_events_names():
    doc = _two()
    doc["robots"][1].pop("start_time")
    for r in doc["robots"]:
        m = r["missions"][0]
        r["missions"].append({"goal": [m["start"][0], m["start"][1]], "duration": 20.0})
        m.pop("after", None)
    doc["robots"][0]["missions"][0]["after"] = "B.2"  # A.1 after B.2 and B.1 after A.2: each waits for the other
    doc["robots"][1]["missions"][0]["after"] = "A.2"
    fleet = parse_fleet(doc)  # legal as a file; planning finds the cycle
    problems = fleet_problems(fleet)
    assert len(problems) == 1 and problems[0].startswith("dependencies:")
    cycle = problems[0].split("cycle: ")[1].split(" (")[0].split(" → ")
    assert cycle[0] == cycle[-1]
    assert {"A.mission 2 arrive", "B.mission 1 start", "B.mission 2 arrive", "A.mission 1 start"} <= set(cycle)
    assert fleet_warnings(fleet) == []


def test_starts_too_close_are_named_with_the_distance_and_the_threshold():
    doc = _two()
    doc["robots"][1]["missions"][0]["start"] = [0.5, 0.0]
    doc["robots"][1]["missions"][0]["goal"] = [0.5, 10.0]
    fleet = parse_fleet(doc)
    need = 2 * math.hypot(0.25, 0.30) + 0.2  # r_A + r_B + margin of the paper's geometry
    problems = fleet_problems(fleet)
    assert problems[0] == f"robots: A and B start 0.5 m apart, closer than r_A + r_B + margin = {need:.3g} m"
    apart = _two()
    apart["robots"][1]["missions"][0]["start"] = [0.0, need + 0.01]
    assert not any(p.startswith("robots:") for p in fleet_problems(parse_fleet(apart)))


def test_warnings_say_which_dependency_the_nominal_schedules_break():
    doc = _two()
    doc["robots"][1]["start_time"] = 0.0  # B nominally leaves before A has arrived
    warnings = fleet_warnings(parse_fleet(doc))
    assert len(warnings) == 1 and warnings[0].startswith("robots[1].missions[0].after:") and "B will wait" in warnings[0]
    doc = _two()  # two robots that cross at (5, 5) at the same nominal time
    doc["robots"][1] = {"name": "B", "missions": [{"start": [5.0, -2.5], "goal": [5.0, 12.5], "duration": 20.0}]}
    doc["robots"][0]["missions"][0].update(start=[0.0, 5.0], goal=[10.0, 5.0])
    fleet = parse_fleet(doc)
    fp = plan_fleet(fleet)
    warnings = fleet_warnings(fleet, fp)
    assert len(fp.zones) == 1 and len(warnings) == fp.graph.violations().size == 1
    assert warnings[0].startswith("zone 0: the nominal schedules put A and B in it at once")
    short = _two()
    short["robots"][0]["missions"][0]["duration"] = 2.0  # 10 m in 2 s: below t_min
    assert any(w.startswith("robots[0].missions[0].duration:") for w in fleet_warnings(parse_fleet(short)))


def test_the_object_checks_itself():
    fleet = parse_fleet(_two())
    a, b = fleet.robots
    with pytest.raises(ScenarioError) as err:
        FleetScenario("x", (a, FleetRobot("A", b.scenario)))
    assert err.value.problems == ["robots[1].name: 'A' is already the name of robots[0]"]
    bad = [
        ({"robots": (), "handoffs": ()}, "robots"),
        ({"policy": "all"}, "fleet.policy"),
        ({"margin": 10.5}, "fleet.margin"),
        ({"message_latency": -1.0}, "fleet.message_latency"),
        ({"message_loss": 2.0}, "fleet.message_loss"),
        ({"seed": -3}, "seed"),
        ({"handoffs": (Handoff(("C", 1), ("B", 1)),)}, "handoffs[0].before"),
        ({"handoffs": (Handoff(("A", 2), ("B", 1)),)}, "handoffs[0].before"),
        ({"handoffs": (Handoff(("A", 1), ("B", 1), math.inf),)}, "handoffs[0].lag"),
        ({"zones": (DiscZone("z", (0.0, 0.0), 1.0),) * 2}, "fleet.zones[1].name"),
        ({"robots": (a, FleetRobot("B", b.scenario.with_changes(
            controller=b.scenario.controller.__class__(b.scenario.controller.poles, 0.02))))},
         "robots[1].controller.sample_time"),
    ]
    for change, field in bad:
        with pytest.raises(ScenarioError) as err:
            fleet.with_changes(**change)
        assert [p.split(":")[0] for p in err.value.problems] == [field], (change, err.value.problems)
    from mecanum.model.sensors import CircleObstacle

    disc = b.scenario.with_changes(obstacles=(CircleObstacle((1.0, 1.0), 0.5, 0.0, 5.0, "cart"),))
    with pytest.raises(ScenarioError) as err:
        fleet.with_changes(robots=(a, FleetRobot("B", disc)))
    assert err.value.problems == ["robots[1].obstacles[0].kind: disc obstacles are not supported in fleets yet; use blockages"]
    with pytest.raises(TypeError):
        fleet.with_changes(colour="red")


# --- files ------------------------------------------------------------------------------------


def test_load_fleet_keeps_the_file_rules(tmp_path):
    text = resources.files("mecanum").joinpath("scenarios").joinpath("fleet-handoff.toml").read_text("utf-8")
    bom = tmp_path / "bom.toml"
    bom.write_text("\ufeff" + text, encoding="utf-8")
    assert load_fleet(bom) == load_fleet("fleet-handoff") == load_any(str(bom))
    with pytest.raises(ScenarioError, match="not a regular file"):
        load_fleet(tmp_path)
    with pytest.raises(ScenarioError, match="fleet-handoff"):  # the message lists the fleet built-ins
        load_fleet("no-such-fleet")
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (4 * 2**20 + 1))
    with pytest.raises(ScenarioError, match="larger than a scenario file may be"):
        load_fleet(big)
    broken = tmp_path / "broken.toml"
    broken.write_text("[[robots]\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="malformed TOML"):
        load_any(broken)


def test_parse_scenario_refuses_a_fleet_document():
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_two())
    assert err.value.problems[0].startswith("(document): a fleet scenario")


# --- round trip -------------------------------------------------------------------------------

coord = st.integers(-50, 50).map(float) | st.floats(-50, 50, allow_nan=False, allow_infinity=False)


@st.composite
def fleets(draw):
    paper = _doc("paper")
    doc: dict = {k: copy.deepcopy(paper[k]) for k in ("robot", "controller", "noise")}
    doc["name"] = "f"
    doc["seed"] = draw(st.integers(0, 2**63 - 1))
    if draw(st.booleans()):
        doc["horizon"] = draw(st.floats(100.0, 1e4))
    doc["fleet"] = {"policy": draw(st.sampled_from(["none", "independent", "shared"])),
                    "margin": draw(st.floats(0.0, 10.0)), "message_latency": draw(st.floats(0.0, 1e4)),
                    "message_loss": draw(st.floats(0.0, 1.0))}
    if draw(st.booleans()):
        doc["fleet"]["zones"] = [{"name": "d", "center": [draw(coord), draw(coord)], "radius": draw(st.floats(0.01, 5.0))},
                                 {"name": "p", "vertices": [[0.0, 0.0], [draw(st.floats(1.0, 5.0)), 0.0], [0.0, 2.0]]}]
    robots = []
    n = draw(st.integers(1, 3))
    for i in range(n):
        missions = []
        for j in range(draw(st.integers(1, 3))):
            m = {"goal": [draw(coord), draw(coord)], "duration": draw(st.floats(5.0, 100.0))}
            if j == 0:
                m["start"] = [100.0 * i + 0.5, 0.0]
            if draw(st.booleans()):
                m["final_heading_deg"] = draw(st.floats(-180.0, 180.0))
            if i > 0 and draw(st.booleans()):
                m["after"] = [f"R0.{draw(st.integers(1, len(robots[0]['missions'])))}"]
                m["after_lag"] = draw(st.floats(0.0, 10.0))
            missions.append(m)
        r = {"name": f"R{i}", "missions": missions, "start_time": draw(st.integers(0, 5000)) * 0.01}
        if draw(st.booleans()):
            r["robot"] = {"v_max": draw(st.floats(0.5, 3.0)), "max_wheel_speed": draw(st.floats(10.0, 40.0))}
        if draw(st.booleans()):
            r["initial_heading_deg"] = draw(st.floats(-90.0, 90.0))
        if draw(st.booleans()):
            r["obstacles"] = [{"kind": "blockage", "start": r["start_time"] + draw(st.floats(0.0, 5.0)),
                               "duration": draw(st.floats(0.1, 5.0))}]
        if draw(st.booleans()):
            r["random_obstacles"] = {"rate": draw(st.floats(0.0, 0.05))}
        robots.append(r)
    doc["robots"] = robots
    return doc


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fleets())
def test_round_trip_through_toml_is_exact(doc):
    try:
        fleet = parse_fleet(doc)
    except ScenarioError as err:  # a drawn goal may sit on its start: refused, and named
        assert all(p.startswith("robots[") for p in err.problems), err.problems
        return
    text = dump_fleet(fleet)
    again = parse_fleet(tomllib.loads(text))
    assert again == fleet
    assert dump_fleet(again) == text


@pytest.mark.parametrize("name", ["fleet-handoff", "fab-fleet", "fleet-50"])
def test_builtins_round_trip(name):
    fleet = load_fleet(name)
    assert parse_fleet(tomllib.loads(dump_fleet(fleet))) == fleet


def test_robot_scenarios_are_single_robot_scenarios():
    fleet = load_fleet("fab-fleet")
    for r in fleet.robots:
        assert isinstance(r.scenario, Scenario) and r.scenario.name == r.name
        assert np.isfinite(r.scenario.global_mission.start_time)
