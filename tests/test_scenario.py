"""Scenario files: built-ins, field-naming errors, every problem at once, round trip, fuzzing."""

from __future__ import annotations

import math
import re
import tomllib
from importlib import resources

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from tests_support_mutations import mutated

from mecanum.scenario.files import builtin_scenarios, dump_scenario, load_scenario
from mecanum.scenario.problems import ScenarioError
from mecanum.scenario.schema import parse_scenario


def _doc(name: str = "paper") -> dict:
    text = resources.files("mecanum").joinpath("scenarios").joinpath(f"{name}.toml").read_text("utf-8")
    return tomllib.loads(text)


def test_paper_scenario_holds_the_paper_values():
    sc = load_scenario("paper")
    assert (sc.limits.a_max, sc.limits.d_max, sc.limits.v_max) == (0.5, 0.5, 1.8)
    np.testing.assert_array_equal(sc.sensor.matrix, np.diag([0.01, 0.01, 0.001]))
    gm = sc.global_mission
    assert [m.duration for m in gm.missions] == [35.0, 37.0, 52.0]
    assert [m.distance for m in gm.missions] == pytest.approx([40.0, 20.0, 40.0])
    assert gm.missions[1].start == gm.missions[0].goal == (40.0, 0.0)
    assert [m.direction for m in gm.missions] == pytest.approx([0.0, math.pi / 2, math.pi / 4])
    assert [(o.start, o.duration) for o in sc.obstacles] == [(28.0, 5.0), (66.0, 10.0)]
    assert load_scenario("paper-clear") == sc.with_changes(
        name="paper-clear", description=load_scenario("paper-clear").description, obstacles=()
    )


def test_builtins_are_listed_and_load():
    names = builtin_scenarios()
    assert {"paper", "paper-clear", "fab-bay"} <= set(names)
    for name in names:
        assert load_scenario(name).name == name


def test_fab_bay_has_rotations_and_both_obstacle_kinds():
    sc = load_scenario("fab-bay")
    assert len(sc.global_mission.missions) >= 4
    assert sum(m.final_heading is not None for m in sc.global_mission.missions) >= 2
    assert {type(o).__name__ for o in sc.obstacles} == {"Blockage", "CircleObstacle"}


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_round_trip_through_toml_is_exact(name):
    sc = load_scenario(name)
    again = parse_scenario(tomllib.loads(dump_scenario(sc)))
    assert again == sc


def test_round_trip_keeps_optional_fields(tmp_path):
    doc = _doc()
    doc["horizon"] = 130.0
    doc["robot"]["max_wheel_speed"] = 30.0
    doc["missions"][1]["final_heading_deg"] = 33.0
    doc["obstacles"].append({"kind": "circle", "center": [50.0, 30.0], "radius": 0.7, "appear": 1.0, "disappear": 9.0})
    sc = parse_scenario(doc)
    path = tmp_path / "x.toml"
    path.write_text(dump_scenario(sc), encoding="utf-8")
    assert load_scenario(path) == sc


def test_degrees_and_radians_are_the_same_angle():
    doc = _doc()
    doc["missions"][2].pop("direction_deg")
    doc["missions"][2]["direction_rad"] = math.pi / 4
    assert parse_scenario(doc).global_mission.missions[2].goal == pytest.approx(
        load_scenario("paper").global_mission.missions[2].goal, abs=1e-12
    )
    doc["missions"][2]["direction_deg"] = 45.0
    with pytest.raises(ScenarioError, match=r"missions\[2\]\.direction_deg: give direction_deg or direction_rad"):
        parse_scenario(doc)


def _zero_length(mission: dict) -> None:
    for key in ("direction_deg", "distance"):
        mission.pop(key)
    mission["goal"] = list(mission["start"])


BAD = [
    (lambda d: d["missions"][2].update(duration=-3), r"^missions\[2\]\.duration: must be >= 0\.001, got -3: below the minimum of \[0\.001, 1e\+07\] s$"),
    (lambda d: d["missions"][0].update(duration=0), r"^missions\[0\]\.duration: must be >= 0\.001, got 0:"),
    (lambda d: d["missions"][1].update(duration=float("inf")), r"^missions\[1\]\.duration: must be a finite number"),
    (lambda d: d["missions"][1].update(distance=0.0), r"^missions\[1\]\.distance: must be >= 1e-06, got 0: below the minimum of \[1e-06, 1e\+06\] m$"),
    (lambda d: _zero_length(d["missions"][0]), r"^missions\[0\]\.goal: must differ from start"),
    (lambda d: d["robot"].update(v_max=float("nan")), r"^robot\.v_max: must be a finite number"),
    (lambda d: d["robot"].update(d_max=-0.5), r"^robot\.d_max: must be >= 0\.0001, got -0\.5:"),
    (lambda d: d["robot"].update(a_max="fast"), r"^robot\.a_max: must be a number"),
    (lambda d: d["robot"].update(wheel_radus=0.1), r"^robot\.wheel_radus: unknown key, did you mean 'wheel_radius'\?"),
    (lambda d: d["robot"].pop("a_max"), r"^robot\.a_max: required key is missing"),
    (lambda d: d["controller"].update(poles=[-2.5, -2.5, 1.0]), r"^controller\.poles\[2\]: must be <= -0\.0001, got 1: above the maximum of \[-10000, -0\.0001\] rad/s$"),
    (lambda d: d["controller"].update(poles=[-300.0, -2.5, -2.5]), r"^controller\.poles\[0\]: -300 rad/s is unstable with sample_time 0\.01 s"),
    (lambda d: d["controller"].update(sample_time=0.0), r"^controller\.sample_time: must be >= 0\.0001, got 0: below the minimum"),
    (lambda d: d["controller"].update(sample_time=-0.01), r"^controller\.sample_time: must be >= 0\.0001, got -0\.01:"),
    (lambda d: d.update(horizon=0.001), r"^controller\.sample_time: must not exceed horizon"),
    (lambda d: d["noise"].update(covariance=[[1, 2, 0], [0, 1, 0], [0, 0, 1]]), r"^noise\.covariance: must be symmetric"),
    (lambda d: d["noise"].update(covariance=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), r"^noise\.covariance: must be positive semi-definite"),
    (lambda d: d["noise"].update(covariance=[[1, 0], [0, 1]]), r"^noise\.covariance"),
    (lambda d: d["missions"][0].pop("start"), r"^missions\[0\]\.start: required"),
    (lambda d: d["missions"][1].update(goal=[1.0, 2.0]), r"^missions\[1\]\.goal: give either goal or direction_deg"),
    (lambda d: d["obstacles"][0].update(kind="wall"), r"^obstacles\[0\]\.kind: must be one of 'blockage', 'circle', got 'wall'$"),
    (lambda d: d["obstacles"].append({"kind": "circle", "center": [5, 0], "radius": 0.0, "disappear": 3.0}), r"^obstacles\[2\]\.radius: must be >= 0\.001, got 0:"),
    (lambda d: d["obstacles"].append({"kind": "circle", "center": [5, 0], "radius": 1.0, "appear": 5.0, "disappear": 3.0}), r"^obstacles\[2\]\.disappear: must be > appear"),
    (lambda d: d["obstacles"][1].update(start=500.0), r"^obstacles\[1\]\.start: 500 s is outside the run"),
    (lambda d: d.update(horizon=50.0), r"^obstacles\[1\]\.start: 66 s is outside horizon 50 s"),
    (lambda d: d.update(policy="hurry"), r"^policy: must be one of"),
    (lambda d: d.update(seed=-1), r"^seed: must be >= 0"),
    (lambda d: d.update(missions=[]), r"^missions: must have at least 1 item"),
    (lambda d: d.update(robot=3), r"^robot: must be a table"),
]


@pytest.mark.parametrize("mutate,expected", BAD)
def test_invalid_documents_name_the_field(mutate, expected):
    doc = _doc()
    mutate(doc)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert any(re.search(expected, p) for p in info.value.problems), info.value.problems


def test_every_problem_is_reported_at_once():
    doc = _doc()
    doc["robot"]["a_max"] = -1
    doc["missions"][0]["duration"] = 0
    doc["noise"]["covariance"] = [[1, 0, 0], [0, -1, 0], [0, 0, 1]]
    doc["controller"]["poles"] = [1.0, -1.0, -1.0]
    doc["bogus"] = 1
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert len(info.value.problems) == 5, info.value.problems
    for field in ("robot.a_max", "missions[0].duration", "noise.covariance", "controller.poles[0]", "bogus"):
        assert any(p.startswith(field) for p in info.value.problems), field


def test_missing_file_malformed_toml_and_non_utf8(tmp_path):
    with pytest.raises(ScenarioError, match="not a built-in scenario"):
        load_scenario(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot\nx = 1")
    with pytest.raises(ScenarioError, match=r"malformed TOML: .*line 1"):
        load_scenario(bad)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"name = '\xe9'\n")
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(latin)
    folder = tmp_path / "dir.toml"
    folder.mkdir()
    with pytest.raises(ScenarioError):
        load_scenario(folder)


# --- fuzzing: the only outcomes are a scenario or the project's own error ------------------------

@settings(max_examples=400, deadline=None)
@given(doc=mutated())
def test_mutated_documents_give_a_scenario_or_a_scenario_error(doc):
    try:
        sc = parse_scenario(doc)
    except ScenarioError as err:
        assert err.problems and all(isinstance(p, str) and p for p in err.problems)
    else:
        assert sc.global_mission.missions


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=300))
def test_arbitrary_bytes_give_a_scenario_error(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "f.toml"
    path.write_bytes(data)
    with pytest.raises(ScenarioError):
        load_scenario(path)
