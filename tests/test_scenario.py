"""Scenario files: the built-in paper scenario and clear, field-naming errors."""

from __future__ import annotations

import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from mecanum.scenario import ScenarioError, builtin_scenarios, load_scenario, parse_scenario


def _paper_doc() -> dict:
    text = resources.files("mecanum").joinpath("scenarios").joinpath("paper.toml").read_text("utf-8")
    return tomllib.loads(text)


def test_paper_scenario_holds_the_paper_values():
    sc = load_scenario("paper")
    assert (sc.limits.a_max, sc.limits.d_max, sc.limits.v_max) == (0.5, 0.5, 1.8)
    np.testing.assert_array_equal(sc.sensor.covariance, np.diag([0.01, 0.01, 0.001]))
    gm = sc.global_mission
    assert [m.duration for m in gm.missions] == [35.0, 37.0, 52.0]
    assert [m.distance for m in gm.missions] == pytest.approx([40.0, 20.0, 40.0])
    assert gm.missions[1].start == gm.missions[0].goal == (40.0, 0.0)
    assert [m.direction for m in gm.missions] == pytest.approx([0.0, math.pi / 2, math.pi / 4])
    assert [(o.start, o.duration) for o in sc.obstacles] == [(28.0, 5.0), (66.0, 10.0)]


def test_builtins_are_listed_and_load():
    names = builtin_scenarios()
    assert "paper" in names
    for name in names:
        load_scenario(name)


def test_load_from_a_path(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(resources.files("mecanum").joinpath("scenarios").joinpath("paper.toml").read_text("utf-8"))
    assert load_scenario(path) == load_scenario(str(path))


@pytest.mark.parametrize(
    "mutate,expected",
    [
        (lambda d: d["missions"][2].update(duration=-3), r"missions\[2\]\.duration: Input should be greater than 0"),
        (lambda d: d["robot"].update(v_max=float("nan")), r"robot\.v_max: Input should be a finite number"),
        (lambda d: d["robot"].update(wheel_radus=0.1), r"robot\.wheel_radus: unknown key"),
        (lambda d: d["robot"].pop("a_max"), r"robot\.a_max: required key is missing"),
        (lambda d: d["controller"].update(poles=[-2.5, -2.5, 1.0]), r"controller\.poles\.theta: must be a finite number < 0"),
        (lambda d: d["controller"].update(poles=[-300.0, -2.5, -2.5]), r"controller\.poles\.x: .* is unstable"),
        (lambda d: d["noise"].update(covariance=[[1, 2, 0], [0, 1, 0], [0, 0, 1]]), r"noise\.covariance: must be symmetric"),
        (lambda d: d["noise"].update(covariance=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), r"noise\.covariance: must be positive semi-definite"),
        (lambda d: d["missions"][0].pop("start"), r"missions\[0\]\.start: required"),
        (lambda d: d["missions"][1].update(goal=[1.0, 2.0]), r"missions\[1\]\.goal: give either goal or direction_deg"),
        (lambda d: d["obstacles"][0].update(kind="wall"), r"obstacles\[0\]"),
        (lambda d: d.update(horizon=0.001), r"controller\.sample_time: must not exceed horizon"),
    ],
)
def test_invalid_documents_name_the_field(mutate, expected):
    doc = _paper_doc()
    mutate(doc)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert any(__import__("re").search(expected, p) for p in info.value.problems), info.value.problems


def test_every_problem_is_reported_at_once():
    doc = _paper_doc()
    doc["robot"]["a_max"] = -1
    doc["missions"][0]["duration"] = 0
    doc["bogus"] = 1
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert len(info.value.problems) == 3


def test_missing_file_malformed_toml_and_non_utf8(tmp_path):
    with pytest.raises(ScenarioError, match="not a built-in scenario"):
        load_scenario(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot\nx = 1")
    with pytest.raises(ScenarioError, match="malformed TOML"):
        load_scenario(bad)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"name = '\xe9'\n")
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(latin)
