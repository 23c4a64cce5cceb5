"""The scenario file boundary (issue 11): what ``validate`` accepts is runnable, what it refuses it names.

Each case goes through the library (``parse_scenario`` / ``load_scenario`` / ``Scenario``) and through
the CLI (``mecanum validate`` and ``mecanum plan``: exit 2, one line per problem naming the field).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import tomllib
from importlib import resources

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.scenario.files import dump_scenario, load_scenario
from mecanum.scenario.problems import RANGES, SEED_MAX, ScenarioError, seed_problems
from mecanum.scenario.schema import parse_scenario
from mecanum.scenario.spec import Budget, estimate_run, scenario_warnings

runner = CliRunner()
#: A problem line starts with a field path: ``robot.v_max``, ``missions[0].goal[1]``, ``(document)``.
FIELD = re.compile(r'^(\(document\)|\(file\)|[A-Za-z_][\w]*(\[\d+\])*(\.([\w-]+|"[^"]*")(\[\d+\])*)*): ')


def _doc(name: str = "paper") -> dict:
    text = resources.files("mecanum").joinpath("scenarios").joinpath(f"{name}.toml").read_text("utf-8")
    return tomllib.loads(text)


def _toml(value) -> str:
    """A TOML writer for any document (inline tables), independent of the project's dump."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return {math.inf: "inf", -math.inf: "-inf"}.get(value, repr(value))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    return repr(value)


def _write(tmp_path, doc, name: str = "s.toml") -> str:
    path = tmp_path / name
    path.write_text("\n".join(f"{_toml(str(k))} = {_toml(v)}" for k, v in doc.items()) + "\n", encoding="utf-8")
    return str(path)


def _set(doc: dict, path: tuple, value) -> dict:
    node = doc
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return doc


def _problems(doc) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert info.value.problems
    for line in info.value.problems:
        assert FIELD.match(line), line
        assert "\n" not in line
    return info.value.problems


def _cli(path: str, expected: list[str]) -> None:
    """``validate`` and ``plan`` both exit 2 and print each expected message (a whole line for validate)."""
    result = runner.invoke(app, ["validate", path])
    assert result.exit_code == 2, result.output
    assert isinstance(result.exception, SystemExit)
    lines = result.output.strip().splitlines()
    assert lines[-1].startswith(f"{len(lines) - 1} problem(s)"), lines
    for line in lines[:-1]:
        assert FIELD.match(line), line
    for message in expected:
        assert any(line.startswith(message) for line in lines), (message, lines)
    result = runner.invoke(app, ["plan", path])
    assert result.exit_code == 2 and isinstance(result.exception, SystemExit), result.output
    assert "Traceback" not in result.output
    for message in expected:
        assert message[:40] in result.output.replace("\n  ", " ").replace("\n", " "), (message, result.output)


def _numeric_paths(doc, prefix=()):
    """Paths of every number in a document (bools excluded)."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _numeric_paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _numeric_paths(v, prefix + (i,))
    elif isinstance(doc, (int, float)) and not isinstance(doc, bool):
        yield prefix


def _name(path: tuple) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + part
    return out


# --- 1. strict types ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["paper", "fab-bay", "paper-random"])
@pytest.mark.parametrize("bad", [True, False, "0.1", "1"])
def test_no_bool_or_string_is_a_number_anywhere(name, bad):
    doc = _doc(name)
    paths = list(_numeric_paths(doc))
    assert len(paths) > 20
    for path in paths:
        problems = _problems(_set(copy.deepcopy(doc), path, bad))
        field = _name(path)
        assert any(p.startswith(f"{field}: must be a") for p in problems), (field, problems)


def test_an_int_is_fine_where_a_float_is_expected():
    doc = _doc()
    doc["robot"]["v_max"] = 2
    doc["missions"][0]["duration"] = 35
    sc = parse_scenario(doc)
    assert sc.limits.v_max == 2.0 and sc.global_mission.missions[0].duration == 35.0


def test_strict_types_through_the_cli(tmp_path):
    doc = _doc()
    doc["missions"][0]["duration"] = True
    doc["seed"] = True
    doc["robot"]["v_max"] = True
    doc["robot"]["wheel_radius"] = "0.1"
    _cli(
        _write(tmp_path, doc),
        [
            "missions[0].duration: must be a number, got true",
            "seed: must be an integer, got true",
            "robot.v_max: must be a number, got true",
            "robot.wheel_radius: must be a number, got '0.1' (a string: write the number without quotes)",
        ],
    )


# --- 2. the agreed ranges ----------------------------------------------------------------------

#: (path in the paper document, kind of range, a value below it, a value above it)
OUT_OF_RANGE = [
    (("robot", "wheel_radius"), "length", 1e-4, 101.0),
    (("robot", "lx"), "length", 0.0, 1e3),
    (("robot", "a_max"), "acceleration", 1e-5, 1e4),
    (("robot", "d_max"), "acceleration", -0.5, 2e3),
    (("robot", "v_max"), "speed", 1e-5, 1e200),
    (("controller", "sample_time"), "sample_time", 1e-300, 2.0),
    (("controller", "poles", 1), "pole", -1e5, -1e-5),
    (("noise", "covariance", 0, 0), "covariance", None, 1e5),
    (("missions", 0, "duration"), "duration", 1e-4, 1e300),
    (("missions", 0, "distance"), "distance", 1e-7, 2e6),
    (("missions", 0, "direction_deg"), "angle_deg", -2e6, 2e6),
    (("missions", 0, "start", 0), "coordinate", -2e6, 1e9),
    (("obstacles", 0, "start"), "blockage_start", -1.0, 1e300),
    (("obstacles", 0, "duration"), "blockage_duration", 1e-7, 1e300),
    (("sonar", "range"), "sonar_range", 1e-4, 1e5),
    (("sonar", "safety_distance"), "safety_distance", -1.0, 1e5),
]


@pytest.mark.parametrize("path,kind,low,high", OUT_OF_RANGE, ids=[_name(c[0]) for c in OUT_OF_RANGE])
def test_out_of_range_values_name_the_field_and_the_range(path, kind, low, high):
    r = RANGES[kind]
    for value, side in ((low, "below the minimum"), (high, "above the maximum")):
        if value is None:
            continue
        problems = _problems(_set(_doc(), path, value))
        line = next(p for p in problems if p.startswith(_name(path) + ":"))
        assert line.endswith(f"{side} of {r.text}"), line


def test_range_boundaries_are_inside():
    for kind, r in RANGES.items():
        assert r.problem(r.hi) is None, kind
        assert (r.problem(r.lo) is None) != r.lo_open, kind
        assert r.problem(True) is not None and r.problem("1") is not None and r.problem(None) is not None
        if not r.integer:
            assert r.problem(math.nan) is not None and r.problem(math.inf) is not None
            assert r.problem(10**400) is not None  # a huge TOML integer is no finite float


def test_sample_time_1e_300_is_below_the_minimum_and_v_max_1e200_does_not_overflow(tmp_path):
    doc = _doc()
    doc["controller"]["sample_time"] = 1e-300
    doc["robot"]["v_max"] = 1e200
    problems = _problems(copy.deepcopy(doc))
    assert any(p.startswith("controller.sample_time: must be >= 0.0001, got 1e-300: below the minimum") for p in problems)
    assert not any("unstable" in p for p in problems)
    assert any(p.startswith("robot.v_max: must be <= 1000, got 1e+200") for p in problems)
    _cli(_write(tmp_path, doc), ["controller.sample_time: must be >= 0.0001", "robot.v_max: must be <= 1000"])


def test_the_largest_speed_with_circles_gives_the_sonar_message_not_an_overflow():
    doc = _doc()
    doc["robot"]["v_max"] = 1e3
    doc["obstacles"].append({"kind": "circle", "center": [20.0, 3.0], "radius": 0.5, "disappear": 9.0})
    problems = _problems(doc)
    assert any(p.startswith("sonar.range: must be at least 1000010.500 m") for p in problems), problems


# --- 3. seeds ----------------------------------------------------------------------------------

def test_seed_range_in_files_and_for_batches(tmp_path):
    doc = _doc()
    doc["seed"] = SEED_MAX
    assert parse_scenario(doc).seed == 2**63 - 1
    doc["seed"] = SEED_MAX + 1
    assert _problems(copy.deepcopy(doc)) == [
        f"seed: must be <= {SEED_MAX}, got {SEED_MAX + 1}: above the maximum of [0, {SEED_MAX}]"
    ]
    _cli(_write(tmp_path, doc), [f"seed: must be <= {SEED_MAX}"])
    assert seed_problems(0, 1) == [] and seed_problems(SEED_MAX, 1) == []
    assert seed_problems(SEED_MAX - 9, 10, ("--seed", "--runs")) == []
    (line,) = seed_problems(SEED_MAX - 8, 10, ("--seed", "--runs"))
    assert line.startswith("--seed: with --runs = 10 the last seed would be") and f"--seed <= {SEED_MAX - 9}" in line
    assert [p.split(":")[0] for p in seed_problems(-1, 0)] == ["seed", "runs"]
    assert seed_problems(True)[0].startswith("seed: must be an integer")


# --- 4. resource budget ------------------------------------------------------------------------

def _mission0_goal(value):
    def apply(d):
        m = d["missions"][0]
        m.pop("direction_deg"), m.pop("distance")
        m["goal"] = value
    return apply


BUDGET_CASES = {
    "duration 1e300": (lambda d: d["missions"][0].update(duration=1e300), "missions[0].duration: must be <= 1e+07"),
    "goal 1e300": (_mission0_goal([1e300, 0.0]), "missions[0].goal[0]: must be <= 1e+06"),
    "goal 1e9": (_mission0_goal([1e9, 0.0]), "missions[0].goal[0]: must be <= 1e+06"),
    "horizon 1e300": (lambda d: d.update(horizon=1e300), "horizon: must be <= 1e+07"),
    "blockage 1e300": (lambda d: d["obstacles"][0].update(duration=1e300), "obstacles[0].duration: must be <= 1e+07"),
    "sample_time 1e-9": (lambda d: d["controller"].update(sample_time=1e-9), "controller.sample_time: must be >= 0.0001"),
    "rate 1e6": (lambda d: d.update(random_obstacles={"rate": 1e6}), "random_obstacles.rate: must be <= 100"),
    "disappear 1e9": (
        lambda d: d["obstacles"].append({"kind": "circle", "center": [5.0, 9.0], "radius": 1.0, "disappear": 1e9}),
        "obstacles[2].disappear: must be <= 1e+07",
    ),
    # inside the ranges, over the budget
    "duration 1e6 for 50 m": (
        lambda d: d.update(missions=[{"start": [0.0, 0.0], "goal": [50.0, 0.0], "duration": 1e6}], obstacles=[]),
        "missions[0].duration: a run may take 1e+08 samples",
    ),
    "horizon 1e7": (lambda d: d.update(horizon=1e7), "horizon: a run may take 1e+09 samples"),
    "blockage 1e7": (lambda d: d["obstacles"][0].update(duration=1e7), "obstacles[0].duration: a run may take"),
    "goal 1e6 in 35 s": (
        lambda d: d.update(missions=[{"start": [0.0, 0.0], "goal": [1e6, 0.0], "duration": 35.0}], obstacles=[]),
        "missions[0].goal: a run may take",
    ),
    "sample_time 1e-4, long": (
        lambda d: (d["controller"].update(sample_time=1e-4), d["missions"][0].update(duration=300.0)),
        "controller.sample_time: a run may take",
    ),
    "rate 100": (lambda d: d.update(random_obstacles={"rate": 100.0}), "random_obstacles.rate: a run may meet up to"),
    "disappear 1e7": (
        lambda d: d["obstacles"].append({"kind": "circle", "center": [5.0, 9.0], "radius": 1.0, "disappear": 1e7}),
        "obstacles[2].disappear: a run may take",
    ),
}


@pytest.mark.parametrize("case", sorted(BUDGET_CASES))
def test_budget_cases_from_the_issue(tmp_path, case):
    mutate, message = BUDGET_CASES[case]
    doc = _doc()
    mutate(doc)
    problems = _problems(copy.deepcopy(doc))
    line = next((p for p in problems if p.startswith(message)), None)
    assert line is not None, problems
    if "a run may" in message:
        assert re.search(r"over the budget of \d+ \w+ per run; to allow it: \[budget\] max_\w+ = \d+$", line), line
    _cli(_write(tmp_path, doc), [message])


def test_raising_the_budget_accepts_the_run_and_is_dumped():
    doc = _doc()
    doc["missions"] = [{"start": [0.0, 0.0], "goal": [50.0, 0.0], "duration": 1e6}]
    doc["obstacles"] = []
    line = _problems(copy.deepcopy(doc))[0]
    needed = int(line.rsplit("= ", 1)[1])
    doc["budget"] = {"max_samples": needed}
    sc = parse_scenario(copy.deepcopy(doc))
    assert sc.budget == Budget(max_samples=needed)
    assert estimate_run(sc).samples <= needed < estimate_run(sc).samples + 1
    text = dump_scenario(sc)
    assert "[budget]" in text and f"max_samples = {needed}" in text
    assert parse_scenario(tomllib.loads(text)) == sc
    assert "[budget]" not in dump_scenario(load_scenario("paper"))
    doc["budget"] = {"max_samples": needed - 1}
    assert _problems(doc)[0].startswith("missions[0].duration: a run may take")


def test_the_estimate_counts_horizon_plan_blockages_and_random_obstacles():
    sc = load_scenario("paper")
    gm = sc.global_mission
    est = estimate_run(sc)
    assert est.span == pytest.approx(float(gm.nominal_ends[-1]) + sum(o.duration for o in sc.obstacles))
    assert est.samples == pytest.approx(est.span / sc.controller.sample_time)
    assert est.obstacles == len(sc.obstacles)
    assert estimate_run(sc.with_changes(horizon=50.0)).span == 50.0
    rnd = load_scenario("paper-random")
    lam = sum(r * m.duration for r, m in zip(rnd.random_obstacles.rates, rnd.global_mission.missions))
    assert estimate_run(rnd).obstacles == len(rnd.obstacles) + math.ceil(lam + 6 * math.sqrt(lam))


def test_too_many_obstacles_are_refused_before_validating_each(tmp_path):
    doc = _doc()
    doc["obstacles"] = [{"kind": "blockage", "start": 1.0, "duration": 1.0}] * 10_001
    problems = _problems(copy.deepcopy(doc))
    assert problems[0].startswith("obstacles: 10001 obstacles, over the budget of 10000 obstacles per run")


def test_the_frames_budget_of_the_file_is_the_animations_cap(tmp_path):
    doc = _doc()
    doc["budget"] = {"max_frames": 5}
    res = CliRunner().invoke(app, ["animate", _write(tmp_path, doc), "--out", str(tmp_path / "a.gif")])
    assert res.exit_code == 2 and "--max-frames 5" in res.output, res.output
    assert not (tmp_path / "a.gif").exists()


# --- 5. a Scenario built in Python gets the same checks ----------------------------------------

@pytest.mark.parametrize(
    "changes,field",
    [
        ({"horizon": -5.0}, "horizon: must be >= 0.001"),
        ({"seed": -5}, "seed: must be >= 0"),
        ({"seed": 2**64}, "seed: must be <="),
        ({"seed": 1.5}, "seed: must be an integer"),
        ({"horizon": 1e7}, "horizon: a run may take"),
        ({"name": "x" * 201}, "name: must be at most 200 characters"),
        ({"policy": "hurry"}, "policy: must be one of"),
        ({"budget": Budget(max_samples=0)}, "budget.max_samples: must be >= 1"),
        ({"geometry": "robot"}, "geometry: must be a MecanumGeometry"),
    ],
)
def test_python_scenarios_are_checked_like_files(changes, field):
    sc = load_scenario("paper")
    for make in (lambda: sc.with_changes(**changes), lambda: dataclasses.replace(sc, **changes)):
        with pytest.raises(ScenarioError) as info:
            make()
        assert any(p.startswith(field) for p in info.value.problems), info.value.problems


def test_with_changes_equals_replace_and_checks_cross_rules():
    from mecanum.model.profiles import MotionLimits

    sc = load_scenario("fab-bay")
    assert sc.with_changes(seed=7, policy="none") == dataclasses.replace(sc, seed=7, policy="none")
    fast = MotionLimits(sc.limits.a_max, sc.limits.d_max, 30.0)  # in range, but the sonar cannot stop it
    with pytest.raises(ScenarioError, match=r"sonar\.range: must be at least"):
        sc.with_changes(limits=fast)
    with pytest.raises(TypeError):
        sc.with_changes(colour="red")


def test_resolve_keeps_a_drawn_obstacle_after_the_horizon():
    from mecanum.sim.simulate import resolve

    sc = load_scenario("paper-random").with_changes(horizon=5.0)
    runs = [resolve(sc, seed) for seed in range(20)]
    assert any(o.start > 5.0 for r in runs for o in r.obstacles)


# --- 6. every problem at once, with good names -------------------------------------------------

def test_each_pole_is_reported(tmp_path):
    doc = _doc()
    doc["controller"]["poles"] = [2.5, math.nan, -300.0]
    problems = _problems(copy.deepcopy(doc))
    assert [p.split(":")[0] for p in problems] == ["controller.poles[0]", "controller.poles[1]", "controller.poles[2]"]
    assert "unstable" in problems[2]
    _cli(_write(tmp_path, doc), ["controller.poles[0]: must be <=", "controller.poles[1]: must be a finite", "controller.poles[2]: -300 rad/s is unstable"])


def test_three_independent_errors_in_one_round(tmp_path):
    doc = _doc()
    doc["robot"]["a_max"] = True  # a type
    doc["missions"][2]["duration"] = -3.0  # a range (missions still fail: nothing spanning them)
    doc["sonar"]["range"] = 0.0  # another section's range
    doc["noise"]["covariance"][0][1] = 0.5  # a section rule (W symmetric)
    problems = _problems(copy.deepcopy(doc))
    assert [p.split(":")[0] for p in problems] == ["robot.a_max", "noise.covariance", "sonar.range", "missions[2].duration"]
    doc = _doc()
    doc["robot"]["a_max"] = -1.0  # a range in one section ...
    doc["horizon"] = 50.0  # ... and a rule spanning the others (obstacle 2 at 66 s)
    doc["controller"]["poles"] = [-2.5, -2.5, -1e6]
    problems = _problems(copy.deepcopy(doc))
    assert {p.split(":")[0] for p in problems} == {"robot.a_max", "controller.poles[2]", "obstacles[1].start"}
    _cli(_write(tmp_path, doc), ["robot.a_max: must be >= 0.0001", "obstacles[1].start: 66 s is outside horizon 50 s"])


def test_names_of_kinds_lengths_and_misplaced_top_level_keys(tmp_path):
    doc = _doc()
    doc["obstacles"][0]["kind"] = "wall"
    doc["controller"]["poles"] = [-2.5, -2.5]
    doc["missions"][0]["start"] = [0.0, 0.0, 0.0]
    doc["noise"]["seed"] = 1
    problems = _problems(copy.deepcopy(doc))
    assert "obstacles[0].kind: must be one of 'blockage', 'circle', got 'wall'" in problems
    assert "controller.poles: needs 3 values (x, y, θ), got 2" in problems
    assert "missions[0].start: needs 2 values (x, y), got 3" in problems
    hint = next(p for p in problems if p.startswith("noise.seed: unknown key"))
    assert "top-level" in hint and "before the first [table]" in hint
    path = tmp_path / "s.toml"
    text = dump_scenario(load_scenario("paper"))
    path.write_text(text.replace("[noise]\n", "[noise]\nseed = 1\n"), encoding="utf-8")
    _cli(str(path), ["noise.seed: unknown key, but 'seed' is a top-level key"])


# --- 7. text ------------------------------------------------------------------------------------

def test_text_lengths_and_echoes_are_bounded(tmp_path):
    doc = _doc()
    doc["name"] = "n" * 201
    doc["missions"][0]["name"] = "m" * 201
    doc["robot"]["k" * 500] = 1.0
    doc["policy"] = "p" * 5000
    problems = _problems(copy.deepcopy(doc))
    assert "name: must be at most 200 characters long, got 201 characters" in problems
    assert "missions[0].name: must be at most 200 characters long, got 201 characters" in problems
    assert all(len(p) < 400 for p in problems), [len(p) for p in problems]
    assert all("k" * 61 not in p and "p" * 61 not in p for p in problems)
    assert 'robot."kkkkkkkkkk' in next(p for p in problems if "unknown key" in p)
    doc["name"] = "n" * 200
    doc["description"] = "d" * 2001
    assert any(p.startswith("description: must be at most 2000 characters") for p in _problems(doc))


def test_a_10_mb_description_is_refused_before_parsing(tmp_path, monkeypatch):
    path = tmp_path / "big.toml"
    path.write_text(f'description = "{"d" * 10_000_000}"\n' + dump_scenario(load_scenario("paper")).replace(
        'description = ', 'x = ', 1), encoding="utf-8")
    import tomllib

    def no_parse(*args, **kwargs):
        raise AssertionError("the file was parsed")

    monkeypatch.setattr(tomllib, "loads", no_parse)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    monkeypatch.undo()
    assert info.value.problems[0].startswith("(file): 9.5 MiB, larger than a scenario file may be")
    _cli(str(path), ["(file): 9.5 MiB"])


def _top(text: str) -> str:
    return text + "\n" + dump_scenario(load_scenario("paper"))


@pytest.mark.parametrize(
    "text,message",
    [
        ("x = " + "[" * 1000 + "]" * 1000, "(document): nested too deeply"),
        ("x = " + "{a = " * 1000 + "1" + "}" * 1000, "(document): nested too deeply"),
        ("x = " + "[" * 40 + "]" * 40, "x[0][0][0][0][0][0][0][0][0][0][0][0][0][0][0][0]: nested more than 16 levels"),
        (".".join(["a"] * 5000) + " = 1", "(document): a dotted key at line 1 has more than 16 parts"),
        ("[" + ".".join(["a"] * 5000) + "]\nb = 1", "(document): a dotted key at line 1 has more than 16 parts"),
    ],
    ids=["arrays", "inline tables", "arrays 40", "dotted key", "table header"],
)
def test_deep_nesting_is_a_clear_error(tmp_path, text, message):
    path = tmp_path / "deep.toml"
    path.write_text(_top(text), encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.problems[0].startswith(message), info.value.problems
    _cli(str(path), [message])
    deep: object = 1
    for _ in range(5000):
        deep = {"a": deep}
    doc = _doc()
    doc["x"] = deep
    assert _problems(doc)[0].startswith("x.a.a.a")


def test_a_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + dump_scenario(load_scenario("paper")).encode("utf-8"))
    assert load_scenario(path) == load_scenario("paper")
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exit_code == 0 and result.output.startswith("ok"), result.output


def test_user_text_is_repeated_verbatim():
    doc = _doc()
    doc["robot"]["[bold]x[/bold]"] = 1.0
    doc["policy"] = "[red]hurry"
    with pytest.raises(ScenarioError) as info:  # keys are user text too: no field-path pattern here
        parse_scenario(doc)
    problems = info.value.problems
    assert 'robot."[bold]x[/bold]": unknown key' in problems
    assert any("'[red]hurry'" in p for p in problems)


# --- 8. warnings -------------------------------------------------------------------------------

def test_warnings_for_a_disc_on_a_start_or_a_goal():
    sc = load_scenario("paper")
    assert scenario_warnings(sc) == []
    from mecanum.model.sensors import CircleObstacle

    on_start = CircleObstacle((0.5, 0.0), 1.0, 0.0, 10.0, "cart")
    on_goal = CircleObstacle((40.0, 20.0), 1.0, 50.0, 200.0, "person")
    later = CircleObstacle((0.5, 0.0), 1.0, 5.0, 10.0, "late")  # appears after the start: no warning
    sc = sc.with_changes(obstacles=sc.obstacles + (on_start, on_goal, later), sonar=sc.sonar)
    assert scenario_warnings(sc) == [
        "obstacles[2]: disc covers the start of Mission 1 at t = 0 s",
        "obstacles[3]: disc covers the goal of Mission 2 (present 50–200 s, mission nominally 35–72 s)",
        "obstacles[3]: disc covers the start of Mission 3 at t = 72 s",
    ]


# --- 9. property: any mutation validates, or fails naming fields -------------------------------

def _nested(depth: int) -> object:
    value: object = 1.0
    for _ in range(depth):
        value = [value]
    return value


EXTREMES = st.sampled_from(
    [0, 0.0, 1e-300, -1e-300, 1e300, -1e300, math.nan, math.inf, -math.inf, True, False, "", "1.0", "x" * 100, 10**30, -1]
)
VALUES = st.one_of(
    EXTREMES,
    st.floats(allow_nan=True, allow_infinity=True),
    st.lists(EXTREMES, min_size=0, max_size=5),
    st.builds(lambda n: [0.5] * n, st.sampled_from([0, 2, 3, 4, 100_000])),  # huge lists
    st.builds(_nested, st.sampled_from([3, 17, 40])),  # deep nesting
    st.dictionaries(st.sampled_from(["kind", "rate", "x", "seed"]), EXTREMES, max_size=2),
)


def _places(doc, prefix=()):
    if prefix:
        yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _places(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _places(v, prefix + (i,))


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_documents_validate_or_name_every_field(data):
    name = data.draw(st.sampled_from(["paper", "fab-bay", "paper-random"]))
    doc = _doc(name)
    for _ in range(data.draw(st.integers(1, 3))):
        places = list(_places(doc))
        place = data.draw(st.sampled_from(places))
        _set(doc, place, data.draw(VALUES))
    try:
        sc = parse_scenario(doc)
    except ScenarioError as err:
        assert err.problems
        for line in err.problems:
            assert FIELD.match(line), line
            assert len(line) < 600, line
    else:
        assert estimate_run(sc).samples <= sc.budget.max_samples
        assert parse_scenario(tomllib.loads(dump_scenario(sc))) == sc
