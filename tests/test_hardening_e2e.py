"""What `validate` accepts, `simulate` runs — in bounded memory, to exit 0; what it refuses, it names.

Documents are the paper scenario with hypothesis-chosen fields replaced by hostile values (extremes,
non-finite numbers, wrong types, hostile text, deletions, unknown keys). Each is written as TOML and
given to the CLI: a refusal is exit 2 with one line per problem naming a field, and leaves no --out;
an accepted document runs through ``mecanum simulate --no-plots`` in a subprocess under a 4 GiB
address-space limit and exits 0 with exactly the run's files in --out.
"""

from __future__ import annotations

import math
import os
import re
import resource
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from mecanum.cli.app import app

ADDRESS_SPACE = 4 << 30  # bytes
RUN_FILES = {"summary.json", "trajectory.csv", "report.md", "simulate.manifest.json"}

#: a problem line: a field path (``robot.v_max``, ``missions[1].duration``, an unknown key as the user
#: wrote it…) then ":" — never a Python exception's name
PROBLEM = re.compile(r"^\s*(?:error: )?[^\s:][^:]*:\s")
EXCEPTION = re.compile(r"\b[A-Z]\w*(Error|Exception)\b")


def _paper() -> dict:
    text = resources.files("mecanum").joinpath("scenarios/paper.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def _leaves(doc: object, path: tuple = ()) -> list[tuple]:
    """Paths of every value in a TOML document (tables and arrays of tables entered)."""
    out = [path] if path else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _leaves(v, path + (k,))
    elif isinstance(doc, list) and doc and all(isinstance(v, dict) for v in doc):
        for i, v in enumerate(doc):
            out += _leaves(v, path + (i,))
    return out


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else '"' + k.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}" for c in v) + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _dump(doc: dict) -> str:
    """A TOML document for ``doc`` (plain keys first, then tables, then arrays of tables)."""
    lines: list[str] = []

    def emit(table: dict, prefix: str) -> None:
        subtables = []
        for k, v in table.items():
            if isinstance(v, dict) and v:
                subtables.append(("table", k, v))
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                subtables.append(("array", k, v))
            else:
                lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for kind, k, v in subtables:
            name = f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k)
            if kind == "table":
                lines.append(f"[{name}]")
                emit(v, name)
            else:
                for item in v:
                    lines.append(f"[[{name}]]")
                    emit(item, name)

    emit(doc, "")
    return "\n".join(lines) + "\n"


HOSTILE = st.sampled_from(
    [
        0, -1, 0.0, -0.0, 5e-324, 1e-300, -1e-300, 1e-9, 1e9, 1e300, -1e300, math.inf, -math.inf, math.nan,
        2**63 - 1, 2**63, -(2**63), 2**64, True, False, "", "0.1", "[/]", "$\\undefinedcmd{$", "x" * 300,
        [], [0.0], [1e300, 1e300], [math.nan, 0.0, 0.0], [[0.0]], {}, {"a": 1},
    ]
)


def _set(doc: dict, path: tuple, value: object) -> None:
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def _delete(doc: dict, path: tuple) -> None:
    node = doc
    for p in path[:-1]:
        node = node[p]
    del node[path[-1]]


def _mutate(draw: st.DrawFn, doc: dict, path: tuple, action: str, hostile: st.SearchStrategy,
            unknown: list[str]) -> None:
    """Apply one mutation at ``path``: set a hostile value, scale a number (or a list of them) by
    10^u with u in [-1.5, 1.5] (a plausible value), delete it, or add an unknown key beside it."""
    try:
        if action == "set":
            _set(doc, path, draw(hostile))
        elif action == "scale":
            node = doc
            for p in path[:-1]:
                node = node[p]
            value = node[path[-1]]
            factor = 10.0 ** draw(st.floats(-1.5, 1.5))
            if isinstance(value, float):
                node[path[-1]] = value * factor
            elif isinstance(value, list) and value and all(isinstance(v, float) for v in value):
                node[path[-1]] = [v * factor for v in value]
        elif action == "delete" and len(path) > 1:
            _delete(doc, path)
        elif action == "unknown":
            node = doc
            for p in path[:-1]:
                node = node[p]
            if isinstance(node, dict):
                node[draw(st.sampled_from(unknown))] = 1
    except (KeyError, IndexError, TypeError):
        pass


@st.composite
def documents(draw: st.DrawFn) -> dict:
    doc = _paper()
    for _ in range(draw(st.integers(1, 3))):
        paths = _leaves(doc)
        path = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["set", "set", "scale", "scale", "scale", "delete", "unknown"]))
        _mutate(draw, doc, path, action, HOSTILE, ["v_maxx", "[/x]", "seed"])
    return doc


def _limit_memory() -> None:  # pragma: no cover - runs in the child
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def _problem_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip() and not re.match(r"^\s*(\d+ problem\(s\) in|error: scenario)", ln)]


def _refused_and_named(path: Path, out: Path) -> bool:
    """``mecanum validate PATH``: exit 0 (False) or 2 (True), and when 2, one line per problem naming a
    field (no exception's name, under 400 characters), and ``simulate`` refuses it too, writing nothing."""
    runner = CliRunner()
    checked = runner.invoke(app, ["validate", str(path)])
    assert checked.exit_code in (0, 2), checked.output
    assert "Traceback" not in checked.output
    if checked.exit_code == 0:
        return False
    lines = _problem_lines(checked.output)
    assert lines, checked.output
    for line in lines:
        assert PROBLEM.match(line) and not EXCEPTION.search(line), f"not naming a field: {line!r}"
        assert len(line) < 400
    refused = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(out)])
    assert refused.exit_code == 2 and "Traceback" not in refused.output
    assert not out.exists()
    return True


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(doc=documents())
def test_what_validate_accepts_simulate_runs_and_what_it_refuses_it_names(doc, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("doc")
    path, out = tmp / "scenario.toml", tmp / "out"
    path.write_text(_dump(doc), encoding="utf-8")
    if _refused_and_named(path, out):
        return
    env = dict(os.environ, COLUMNS="140")
    proc = subprocess.run(
        [sys.executable, "-m", "mecanum", "simulate", str(path), "--no-plots", "--out", str(out)],
        preexec_fn=_limit_memory, capture_output=True, text=True, timeout=600, env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert {p.name for p in out.iterdir()} == RUN_FILES


@pytest.mark.parametrize("value", [1e300, 1e9, 1e6])
def test_a_huge_mission_is_refused_up_front_naming_the_field_and_the_budget(value, tmp_path):
    doc = _paper()
    doc["missions"][0]["duration"] = value
    path = tmp_path / "huge.toml"
    path.write_text(_dump(doc), encoding="utf-8")
    res = CliRunner().invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert "missions[0].duration" in res.output or "max_samples" in res.output
    assert not (tmp_path / "o").exists()


def test_the_dumper_round_trips_the_paper_scenario():
    assert tomllib.loads(_dump(_paper())) == _paper()


def _disc_on_start() -> dict:
    doc = _paper()
    doc["obstacles"] = [{"kind": "circle", "name": "pillar", "center": [0.2, 0.0], "radius": 0.5,
                         "appear": 0.0, "disappear": 3.0}]
    doc["sonar"]["range"] = 6.0
    return doc


def test_a_disc_on_the_start_is_said_by_validate_and_simulate(tmp_path):
    path = tmp_path / "disc.toml"
    path.write_text(_dump(_disc_on_start()), encoding="utf-8")
    runner = CliRunner()
    checked = runner.invoke(app, ["validate", str(path)])
    assert checked.exit_code == 0 and "warning: obstacles[0]" in checked.output and "start of Mission 1" in checked.output
    ran = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    assert ran.exit_code == 0, ran.output
    assert "warning: obstacles[0]" in ran.output and "contact with pillar" in ran.output


def test_options_that_break_the_scenarios_own_rules_are_refused_naming_the_field(tmp_path):
    path = tmp_path / "disc.toml"
    path.write_text(_dump(_disc_on_start()), encoding="utf-8")
    res = CliRunner().invoke(app, ["simulate", str(path), "--jerk", "0.001", "--no-plots", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "with these options is invalid" in res.output and "sonar.range" in res.output
    assert "Traceback" not in res.output and not (tmp_path / "o").exists()


# --- found by attacking the hardened commands ----------------------------------------------------


def test_a_run_whose_random_draw_breaks_the_budget_is_an_error_naming_it_in_every_command(tmp_path):
    """The budget is checked on the expected run; a lognormal tail can draw a blockage beyond it for
    one seed: simulate/compare/animate say so (exit 2), montecarlo leaves the run out."""
    doc = tomllib.loads(resources.files("mecanum").joinpath("scenarios/paper-random.toml").read_text(encoding="utf-8"))
    doc["random_obstacles"].update(rate=0.1, distribution="lognormal", mean=100.0, sigma=4.0)
    path = tmp_path / "logn.toml"
    path.write_text(_dump(doc), encoding="utf-8")
    from mecanum.scenario.files import load_scenario
    from mecanum.scenario.problems import ScenarioError
    from mecanum.sim.simulate import resolve

    sc = load_scenario(path)
    bad = None
    for seed in range(2000):
        try:
            resolve(sc, seed)
        except ScenarioError:
            bad = seed
            break
    assert bad is not None, "premise: some seed draws beyond the budget"
    runner = CliRunner()
    for args in (["simulate", "--no-plots", "--out", str(tmp_path / "s")], ["compare", "--no-plots", "--out", str(tmp_path / "c")],
                 ["animate", "--out", str(tmp_path / "a.gif")]):
        res = runner.invoke(app, [args[0], str(path), "--seed", str(bad), *args[1:]])
        assert res.exit_code == 2, (args[0], res.output)
        assert "max_samples" in res.output and "Traceback" not in res.output


def test_an_out_name_too_long_is_refused_naming_the_option(tmp_path):
    res = CliRunner().invoke(app, ["simulate", "paper", "--no-plots", "--out", str(tmp_path / ("a" * 300))])
    assert res.exit_code == 2 and "--out" in res.output and "too long" in res.output


def test_control_characters_in_names_are_refused(tmp_path):
    doc = _paper()
    doc["name"] = "p\x1b]0;pwned\x07"
    doc["missions"][0]["name"] = "Miss\x1b[31mion\r\nfake: ok"
    path = tmp_path / "ctrl.toml"
    path.write_text(_dump(doc), encoding="utf-8")
    res = CliRunner().invoke(app, ["validate", str(path)])
    assert res.exit_code == 2 and "\x1b" not in res.output
    assert "name: must not hold control characters" in res.output
    assert "missions[0].name: must not hold control characters" in res.output
    doc = _paper()
    doc["description"] = "two\nlines\tand a tab"  # fine in a description
    path.write_text(_dump(doc), encoding="utf-8")
    assert CliRunner().invoke(app, ["validate", str(path)]).exit_code == 0


@pytest.mark.parametrize("target", ["folder", "/dev/null"])
def test_a_path_that_is_not_a_file_is_named_as_such(tmp_path, target):
    path = str(tmp_path) if target == "folder" else target
    res = CliRunner().invoke(app, ["validate", path])
    assert res.exit_code == 2 and "not a regular file" in res.output


def test_options_out_of_range_are_refused_before_any_work(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["sweep", "paper", "--tolerance", "inf", "--runs", "2", "--grid", "robot.v_max=1.5",
                              "--out", str(tmp_path / "w")])
    assert res.exit_code == 2 and "--tolerance" in res.output and not (tmp_path / "w").exists()
    res = runner.invoke(app, ["animate", "paper", "--max-frames", "99999999", "--out", str(tmp_path / "a.gif")])
    assert res.exit_code == 2 and "--max-frames" in res.output


def test_a_run_cut_by_its_horizon_says_it_is_not_completed(tmp_path):
    doc = tomllib.loads(resources.files("mecanum").joinpath("scenarios/paper-clear.toml").read_text(encoding="utf-8"))
    doc["horizon"] = 5.0
    path = tmp_path / "h.toml"
    path.write_text(_dump(doc), encoding="utf-8")
    res = CliRunner().invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0 and "not completed" in res.output and "lateness ≥" in res.output


def test_a_mission_built_in_python_refuses_a_bool_duration():
    from mecanum.model.missions import Mission, MissionError

    with pytest.raises(MissionError, match="duration"):
        Mission((0.0, 0.0), (40.0, 0.0), True)


@pytest.mark.parametrize("args,option", [
    (["animate", "paper", "--speed", "nan"], "--speed"), (["animate", "paper", "--fps", "nan"], "--fps"),
    (["animate", "paper", "--fps", "100"], "--fps"), (["montecarlo", "paper", "--tolerance", "nan"], "--tolerance"),
    (["sweep", "paper", "--tolerance", "-1", "--grid", "policy=none"], "--tolerance"),
])
def test_a_non_finite_or_out_of_range_option_says_finite_and_the_range(tmp_path, args, option):
    res = CliRunner().invoke(app, [*args, "--out", str(tmp_path / ("o.gif" if args[0] == "animate" else "o"))])
    assert res.exit_code == 2
    assert f"{option}: must be a finite number in [" in res.output, res.output


def test_a_quoted_number_gets_the_hint_a_quoted_inf_does_not(tmp_path):
    for value, hint in (("0.1", True), ("inf", False), ("nan", False)):
        doc = _paper()
        doc["robot"]["v_max"] = value
        path = tmp_path / "q.toml"
        path.write_text(_dump(doc), encoding="utf-8")
        res = CliRunner().invoke(app, ["validate", str(path)])
        assert res.exit_code == 2 and "robot.v_max" in res.output
        assert ("without quotes" in res.output) == hint, res.output


# --- fleet files: what validate accepts runs, in bounded memory, safely ---------------------------

FLEET_RUN_FILES = {"fleet_summary.json", "fleet_trajectory.csv", "fleet_report.md", "simulate.manifest.json"}
#: values that stress a fleet rather than one robot: the fleet clock, hand-off references, policies
FLEET_HOSTILE = st.sampled_from(
    [1e4, 1e7, 1e9, 3e6, "A.1", "B.2", "A.²", "A.①", "Z.1", "A.0", "A.99", "none", "reorder", "shared", "independent",
     0.0, 0.5, 0.999, 1.0, 2.0, 60.0]
)


def _fleet(name: str) -> dict:
    text = resources.files("mecanum").joinpath(f"scenarios/{name}.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def _shift(robot: dict, dx: float, dy: float) -> None:
    missions = robot.get("missions")
    for m in missions if isinstance(missions, list) else []:
        if not isinstance(m, dict):
            continue
        for key in ("start", "goal"):
            if isinstance(m.get(key), list) and len(m[key]) == 2 and all(isinstance(v, float) for v in m[key]):
                m[key] = [m[key][0] + dx, m[key][1] + dy]


@st.composite
def fleet_documents(draw: st.DrawFn) -> dict:
    """A built-in fleet mutated the way a user (or their tooling) breaks one: hostile leaves, scaled
    numbers, deletions, unknown keys, robots cloned (renamed, their routes shifted — onto the others'
    routes too), fleet-clock and hand-off values."""
    import copy

    doc = _fleet(draw(st.sampled_from(["fleet-handoff", "fab-fleet-delays"])))
    for _ in range(draw(st.integers(1, 3))):
        action = draw(st.sampled_from(["set", "fleet", "fleet", "scale", "scale", "scale", "delete", "unknown", "clone",
                                       "clone"]))
        robots = doc.get("robots")
        tables = [k for k, r in enumerate(robots) if isinstance(r, dict)] if isinstance(robots, list) else []
        if action == "clone" and tables and len(robots) < 40:
            k = draw(st.sampled_from(tables))
            clones = draw(st.integers(1, 20))
            for c in range(clones):
                twin = copy.deepcopy(robots[k])
                twin["name"] = f"{twin.get('name', 'R')}-c{c}-{len(robots)}"
                step = draw(st.sampled_from([0.0, 0.3, 1.0, 5.0, 50.0]))
                _shift(twin, step * (c + 1), draw(st.sampled_from([0.0, step])) * (c + 1))
                robots.append(twin)
            continue
        path = draw(st.sampled_from(_leaves(doc)))
        if action == "fleet":
            action, values = "set", FLEET_HOSTILE
        else:
            values = HOSTILE
        _mutate(draw, doc, path, action, values, ["v_maxx", "[/x]", "afterr", "start_time"])
    return doc


FLEET_EXAMPLES = int(os.environ.get("MECANUM_FLEET_EXAMPLES", "40"))


@settings(max_examples=FLEET_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(doc=fleet_documents())
def test_what_validate_accepts_of_a_fleet_simulate_runs_safely_in_bounded_memory(doc, tmp_path_factory):
    # issue 26: every fleet validate accepts runs under a 4 GiB address space, exits 0 with no
    # collision and no deadlock; what it refuses, it names (exit 2, nothing written)
    import json

    tmp = tmp_path_factory.mktemp("fleet")
    path, out = tmp / "fleet.toml", tmp / "out"
    path.write_text(_dump(doc), encoding="utf-8")
    if _refused_and_named(path, out):
        return
    proc = subprocess.run(
        [sys.executable, "-m", "mecanum", "simulate", str(path), "--no-plots", "--out", str(out)],
        preexec_fn=_limit_memory, capture_output=True, text=True, timeout=600, env=dict(os.environ, COLUMNS="140"),
    )
    assert proc.returncode == 0, (proc.stdout[-1500:], proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr
    names = {p.name for p in out.iterdir()}  # the trajectory as CSV, or Parquet past a million rows
    assert names in (FLEET_RUN_FILES, FLEET_RUN_FILES - {"fleet_trajectory.csv"} | {"fleet_trajectory.parquet"}), names
    summary = json.loads((out / "fleet_summary.json").read_text())
    assert summary["failures"] == [], summary["failures"]
