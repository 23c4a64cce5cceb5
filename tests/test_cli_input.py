"""Bad input never produces a traceback: one clear message naming the field, exit 2, nothing written."""

from __future__ import annotations

import tomllib
from importlib import resources

import pytest
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.scenario.files import builtin_scenarios, dump_scenario
from mecanum.scenario.schema import parse_scenario

runner = CliRunner()
COMMANDS = ["validate", "plan", "simulate", "compare"]


def _doc() -> dict:
    return tomllib.loads(resources.files("mecanum").joinpath("scenarios").joinpath("paper.toml").read_text("utf-8"))


def _toml(value) -> str:
    """A TOML writer for arbitrary documents (inline tables), independent of the project's dump."""
    if isinstance(value, dict):
        return "{" + ", ".join(f'"{k}" = {_toml(v)}' for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {float("inf"): "inf", float("-inf"): "-inf"}.get(value, "nan" if value != value else repr(value))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(value)


def _write(tmp_path, doc) -> str:
    path = tmp_path / "s.toml"
    path.write_text("\n".join(f'"{k}" = {_toml(v)}' for k, v in doc.items()) + "\n", encoding="utf-8")
    return str(path)


def _mut(path: tuple, value):
    def apply(doc):
        node = doc
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value
        return doc

    return apply


CASES = {
    "wrong type": (_mut(("robot", "a_max"), "fast"), "robot.a_max: must be a number"),
    "nan": (_mut(("robot", "v_max"), float("nan")), "robot.v_max: must be a finite number"),
    "inf": (_mut(("missions", 0, "duration"), float("inf")), "missions[0].duration: must be a finite number"),
    "zero duration": (_mut(("missions", 1, "duration"), 0.0), "missions[1].duration: must be >= 0.001, got 0"),
    "negative duration": (_mut(("missions", 2, "duration"), -3.0), "missions[2].duration: must be >= 0.001, got -3: below the minimum of [0.001, 1e+07] s"),
    "zero distance": (_mut(("missions", 1, "distance"), 0.0), "missions[1].distance: must be >= 1e-06, got 0"),
    "negative limit": (_mut(("robot", "d_max"), -0.5), "robot.d_max: must be >= 0.0001, got -0.5"),
    "zero radius": (
        lambda d: d["obstacles"].append({"kind": "circle", "center": [5.0, 0.0], "radius": 0.0, "disappear": 9.0}) or d,
        "obstacles[2].radius: must be >= 0.001, got 0",
    ),
    "zero-length mission": (
        lambda d: d["missions"].__setitem__(0, {"start": [0.0, 0.0], "goal": [0.0, 0.0], "duration": 35.0}) or d,
        "missions[0].goal: must differ from start",
    ),
    "W not symmetric": (_mut(("noise", "covariance"), [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "noise.covariance: must be symmetric"),
    "W not PSD": (_mut(("noise", "covariance"), [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]), "noise.covariance: must be positive semi-definite"),
    "pole >= 0": (_mut(("controller", "poles"), [0.0, -2.5, -2.5]), "controller.poles[0]: must be <= -0.0001, got 0: above the maximum of [-10000, -0.0001] rad/s"),
    "pole unstable for Ts": (_mut(("controller", "poles"), [-2.5, -250.0, -2.5]), "controller.poles[1]: -250 rad/s is unstable"),
    "Ts <= 0": (_mut(("controller", "sample_time"), 0.0), "controller.sample_time: must be >= 0.0001, got 0: below the minimum"),
    "Ts > horizon": (_mut(("horizon",), 0.005), "controller.sample_time: must not exceed horizon"),
    "obstacle outside horizon": (_mut(("horizon",), 60.0), "obstacles[1].start: 66 s is outside horizon 60 s"),
    "unknown key": (_mut(("robot", "wheel_radus"), 0.1), "robot.wheel_radus: unknown key, did you mean 'wheel_radius'?"),
}


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scenarios_exit_2_naming_the_field(tmp_path, command, case):
    mutate, message = CASES[case]
    path = _write(tmp_path, mutate(_doc()))
    out = tmp_path / "out"
    args = [command, path] + (["--out", str(out)] if command in ("simulate", "compare") else [])
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert isinstance(result.exception, SystemExit)  # a clean exit, not an uncaught error
    assert not out.exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_file_level_problems_exit_2(tmp_path, command):
    extra = ["--out", str(tmp_path / "out")] if command in ("simulate", "compare") else []
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"name = '\xe9'\n")
    broken = tmp_path / "broken.toml"
    broken.write_text("[robot\n")
    for path, message in [
        (latin, "not UTF-8"),
        (broken, "malformed TOML"),
        (tmp_path / "missing.toml", "no such file, and not a built-in scenario"),
    ]:
        result = runner.invoke(app, [command, str(path)] + extra)
        assert result.exit_code == 2 and message in result.output, result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["simulate", "compare"])
def test_unusable_out_folder_exits_2(tmp_path, command):
    blocker = tmp_path / "file"
    blocker.write_text("")
    for out in (blocker, blocker / "sub"):
        result = runner.invoke(app, [command, "paper-clear", "--out", str(out)])
        assert result.exit_code == 2 and "--out" in result.output, result.output


def test_validate_lists_every_problem_one_per_line(tmp_path):
    doc = _doc()
    doc["robot"]["a_max"] = -1.0
    doc["missions"][2]["duration"] = -3.0
    doc["sonar"]["rang"] = 3.0
    result = runner.invoke(app, ["validate", _write(tmp_path, doc)])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert "robot.a_max: must be >= 0.0001, got -1: below the minimum of [0.0001, 1000] m/s²" in lines
    assert "missions[2].duration: must be >= 0.001, got -3: below the minimum of [0.001, 1e+07] s" in lines
    assert "sonar.rang: unknown key, did you mean 'range'?" in lines
    assert lines[-1].startswith("3 problem(s)")


def test_validate_ok():
    result = runner.invoke(app, ["validate", "paper"])
    assert result.exit_code == 0 and result.output.startswith("ok")


def test_plan_marks_infeasible_missions_and_strict_exits_1(tmp_path):
    doc = _doc()
    doc["missions"][0]["duration"] = 20.0  # t_min is 25.82 s
    path = _write(tmp_path, doc)
    result = runner.invoke(app, ["plan", path])
    assert result.exit_code == 0
    sc = parse_scenario(doc)
    from mecanum.model.missions import plan

    late = plan(sc.global_mission, sc.limits).missions[0]
    assert f"INFEASIBLE: +{late.planned_end - late.nominal_end:.2f} s late" in result.output
    assert f"{late.slack:+.3f}" in result.output
    assert runner.invoke(app, ["plan", path, "--strict"]).exit_code == 1
    assert runner.invoke(app, ["plan", "paper", "--strict"]).exit_code == 0


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_every_builtin_validates_plans_and_simulates(tmp_path, name):
    assert runner.invoke(app, ["validate", name]).exit_code == 0
    assert runner.invoke(app, ["plan", name]).exit_code == 0
    short = tomllib.loads(dump_scenario(parse_scenario(tomllib.loads(
        resources.files("mecanum").joinpath("scenarios").joinpath(f"{name}.toml").read_text("utf-8")
    ))))
    short["horizon"] = 5.0
    short["obstacles"] = [o for o in short.get("obstacles", []) if o.get("start", o.get("appear", 0.0)) < 5.0]
    path = tmp_path / "short.toml"
    path.write_text(dump_scenario(parse_scenario(short)), encoding="utf-8")
    result = runner.invoke(app, ["simulate", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "o" / "summary.json").exists() and (tmp_path / "o" / "trajectory.csv").exists()


def test_interrupted_write_leaves_no_partial_file(tmp_path, monkeypatch):
    from mecanum.report import files as report

    target = tmp_path / "summary.json"
    target.write_text("old")

    def boom(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr(report.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        report.write_text_atomic(target, "new content")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


from hypothesis import HealthCheck, given, settings  # noqa: E402
from tests_support_mutations import mutated  # noqa: E402


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=mutated())
def test_validate_on_mutated_documents_exits_0_or_2(tmp_path, doc):
    result = runner.invoke(app, ["validate", _write(tmp_path, doc)])
    assert result.exit_code in (0, 2), result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    said = [ln for ln in result.output.splitlines() if not ln.startswith("warning:")]  # warnings come first
    assert (result.exit_code == 0) == (bool(said) and said[0].startswith("ok"))
