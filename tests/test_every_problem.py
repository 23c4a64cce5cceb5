"""`validate` reports every problem of a file in one round, the dependent ones too (issue 26).

A check that needs a valid value skips only that value: a bad duration must not hide the next
mission's start that does not meet the previous goal, nor a zero-length mission; a zero radius must
not hide a circle that disappears before it appears. Documents are built-in scenarios with several
independent faults planted at once (each fault known to be reported on its own); ``mecanum validate``
must name every one of them, single-robot files and fleet files alike.
"""

from __future__ import annotations

import copy
import re
import tomllib
from importlib import resources

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_hardening_e2e import _dump
from typer.testing import CliRunner

from mecanum.cli.app import app

runner = CliRunner()


def _builtin(name: str) -> dict:
    return tomllib.loads(resources.files("mecanum").joinpath(f"scenarios/{name}.toml").read_text(encoding="utf-8"))


# A fault: (the parts of the document it needs intact, the part it breaks, how it breaks it, the field
# paths validate must name). Parts: "m{i}" mission i's geometry, "v{i}" its other values, "o" the
# obstacles list, or a section's name.
def _faults(missions: int, fleet: bool) -> list[tuple[frozenset[str], str, object, tuple[str, ...]]]:
    out: list[tuple[frozenset[str], str, object, tuple[str, ...]]] = []
    for i in range(missions):
        out.append((frozenset(), f"v{i}", ("missions", i, "duration", -1.0), (f"missions[{i}].duration",)))
        out.append((frozenset(), f"v{i}", ("missions", i, "name", "x" * 500), (f"missions[{i}].name",)))
        out.append((frozenset(), f"m{i}", ("missions", i, "distance", 0.0), (f"missions[{i}].distance",)))
        if i:  # a start that is not the previous goal: needs every mission's geometry up to it
            out.append((frozenset(f"m{j}" for j in range(i)), f"m{i}", ("missions", i, "start", [-3.0, 7.0]),
                        (f"missions[{i}].start",)))
    out += [
        (frozenset(), "robot", ("robot", "v_max", -1.0), ("robot.v_max",)),
        (frozenset(), "controller", ("controller", "sample_time", 0.0), ("controller.sample_time",)),
        (frozenset(), "noise", ("noise", "covariance", [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
         ("noise.covariance",)),
        (frozenset(), "sonar", ("sonar", "safety_distance", -1.0), ("sonar.safety_distance",)),
        (frozenset(), "seed", ("seed", -5), ("seed",)),
        # a circle with a zero radius that disappears before it appears: both named
        (frozenset(), "o", ("obstacles", None, "circle", {"kind": "circle", "center": [5.0, 5.0], "radius": 0.0,
                                                         "appear": 20.0, "disappear": 10.0}),
         ("obstacles[{n}].kind",) if fleet else ("obstacles[{n}].radius", "obstacles[{n}].disappear")),
    ]  # (fleets have blockages only: a circle is refused by its kind)
    return out


def _plant(doc: dict, where: tuple, prefix: str) -> tuple[str, ...]:
    """Apply a fault at ``doc`` (robots' faults under ``prefix``); the field paths it adds."""
    if where[0] == "obstacles":
        obstacles = doc.setdefault("obstacles", [])
        obstacles.append(copy.deepcopy(where[3]))
        return (len(obstacles) - 1,)  # type: ignore[return-value]
    node = doc
    for part in where[:-2]:
        node = node[part]
    node[where[-2]] = copy.deepcopy(where[-1])
    return ()


def _validate(doc: dict, tmp_path) -> tuple[int, list[str]]:
    path = tmp_path / "doc.toml"
    path.write_text(_dump(doc), encoding="utf-8")
    res = runner.invoke(app, ["validate", str(path)])
    assert "Traceback" not in res.output
    return res.exit_code, res.output.splitlines()


@st.composite
def planted(draw: st.DrawFn) -> tuple[dict, list[str]]:
    kind = draw(st.sampled_from(["paper", "paper-clear", "fleet-handoff"]))
    doc = _builtin(kind)
    target, prefix = (doc["robots"][1], "robots[1].") if kind == "fleet-handoff" else (doc, "")
    shared = doc  # robot, controller, noise, sonar, seed: the document's tables (shared by a fleet's robots)
    faults = _faults(len(target["missions"]), kind == "fleet-handoff")
    chosen = draw(st.lists(st.sampled_from(range(len(faults))), min_size=2, max_size=4, unique=True))
    broken: set[str] = set()
    picked = []
    for k in chosen:
        needs, part, _, _ = faults[k]
        if part in broken or needs & broken or any(part in faults[j][0] for j in picked):
            continue  # keep the faults independent: none needs what another breaks
        broken.add(part)
        picked.append(k)
    expected: list[str] = []
    for k in picked:
        _, part, where, names = faults[k]
        home = target if part.startswith(("m", "v", "o")) else shared
        added = _plant(home, where, prefix)  # type: ignore[arg-type]
        local = prefix if home is target else ""
        expected += [local + n.format(n=added[0] if added else "") for n in names]
    return doc, expected


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=planted())
def test_validate_names_every_planted_fault_in_one_round(case, tmp_path):
    doc, expected = case
    code, lines = _validate(doc, tmp_path)
    assert code == 2
    for field in expected:
        assert any(re.match(re.escape(field) + r"[:.\[ ]", ln.strip()) for ln in lines), (field, lines)


@pytest.mark.parametrize("kind,case", [
    ("paper-clear", "duration-hides-start"), ("paper-clear", "duration-hides-zero-length"),
    ("paper-clear", "radius-hides-window"),
    ("fleet-handoff", "duration-hides-start"), ("fleet-handoff", "duration-hides-zero-length"),
])
def test_the_dependent_checks_of_issue_26_are_reported_with_the_field_they_depend_on(kind, case, tmp_path):
    doc = _builtin(kind)
    target, prefix = (doc["robots"][1], "robots[1].") if kind == "fleet-handoff" else (doc, "")
    missions = target["missions"]
    missions[0]["duration"] = -1.0
    if case == "duration-hides-start":
        missions[1]["start"] = [1.0, 2.0]
        want = [f"{prefix}missions[0].duration", f"{prefix}missions[1].start: must equal missions[0].goal"]
    elif case == "duration-hides-zero-length":
        missions[1].pop("direction_deg", None)
        missions[1].pop("distance", None)
        goal = missions[0].get("goal") or [40.0, 0.0]
        missions[1]["goal"] = list(goal)
        want = [f"{prefix}missions[0].duration", f"{prefix}missions[1]"]
    else:
        target.setdefault("obstacles", []).append(
            {"kind": "circle", "center": [5.0, 5.0], "radius": 0.0, "appear": 20.0, "disappear": 10.0})
        n = len(target["obstacles"]) - 1
        want = [f"{prefix}obstacles[{n}].radius", f"{prefix}obstacles[{n}].disappear: must be > appear"]
    code, lines = _validate(doc, tmp_path)
    assert code == 2
    for w in want:
        assert any(ln.strip().startswith(w) for ln in lines), (w, lines)
    # and the same through simulate: refused naming them, nothing written
    path = tmp_path / "doc.toml"
    res = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and all(any(ln.strip().startswith(w) for ln in res.output.splitlines()) for w in want)
    assert not (tmp_path / "o").exists()
