"""Checks that agree (issue 25): ``validate`` and ``plan`` on infeasible missions, warnings for
values whose magnitude suggests another unit, warnings capped with a count, did-you-mean for
scenario names across every built-in, single-robot commands saying so when given a fleet, no
"latest" robot among ties, the plan's legend."""

from __future__ import annotations

import json
import re

import pytest
from typer.testing import CliRunner

from mecanum.cli.app import app
from mecanum.cli.common import MAX_WARNINGS
from mecanum.model.missions import plan
from mecanum.scenario.files import builtin_scenarios, load_scenario

runner = CliRunner()


def _paper_clear_with(tmp_path, *edits: tuple[str, str]) -> str:
    res = runner.invoke(app, ["scenarios", "--show", "paper-clear"])
    text = res.output
    for old, new in edits:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "mine.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_validate_and_plan_agree_on_missions_shorter_than_t_min(tmp_path):
    path = _paper_clear_with(tmp_path, ("v_max = 1.8", "v_max = 1.8\nmax_wheel_speed = 9.8"))
    sc = load_scenario(path)
    late = [j for j, pm in enumerate(plan(sc.global_mission, sc.limits, sc.geometry).missions) if not pm.feasible]
    assert late  # premise
    shown = runner.invoke(app, ["plan", path])
    assert shown.exit_code == 0 and shown.output.count("INFEASIBLE") == len(late)
    checked = runner.invoke(app, ["validate", path])
    assert checked.exit_code == 0 and "ok:" in checked.output
    for j in late:
        assert f"warning: missions[{j}].duration:" in checked.output and "below its t_min" in checked.output
    assert runner.invoke(app, ["plan", path, "--strict"]).exit_code == 1
    strict = runner.invoke(app, ["validate", path, "--strict"])
    assert strict.exit_code == 2 and "ok:" not in strict.output
    assert strict.output.count("(--strict)") == len(late)
    assert "* v_max lowered from 1.8 m/s by the wheel-speed limit" in shown.output  # the star has its legend
    assert "v_max lowered" not in runner.invoke(app, ["plan", "paper"]).output  # and only where a star is
    # the feasible built-ins stay quiet under --strict
    for name in ("paper", "fab-bay"):
        assert runner.invoke(app, ["validate", name, "--strict"]).exit_code == 0


@pytest.mark.parametrize("edit,field,said", [
    (("duration = 35.0", "duration = 18000.0"), "missions[0].duration", "milliseconds meant?"),
    (("duration = 35.0", "duration = 35.0\nfinal_heading_rad = 90"), "missions[0].final_heading", "degrees meant?"),
])
def test_values_that_look_like_another_unit_are_warned(tmp_path, edit, field, said):
    path = _paper_clear_with(tmp_path, edit)
    res = runner.invoke(app, ["validate", path])
    assert res.exit_code == 0, res.output
    assert re.search(rf"warning: {re.escape(field)}: .*{re.escape(said)}", res.output), res.output
    sim = runner.invoke(app, ["simulate", path, "--no-plots", "--horizon", "5", "--out", str(tmp_path / "o")])
    assert said in sim.output  # simulate warns the same


def test_sane_values_are_not_warned_as_other_units():
    for name in builtin_scenarios("single"):
        res = runner.invoke(app, ["validate", name])
        assert "meant?" not in res.output, (name, res.output)


def test_warnings_are_capped_with_a_count_and_all_lists_them():
    full = runner.invoke(app, ["validate", "fleet-50", "--all"])
    short = runner.invoke(app, ["validate", "fleet-50"])
    assert full.exit_code == short.exit_code == 0
    n = full.output.count("warning: ")
    assert n > MAX_WARNINGS  # premise
    assert short.output.count("warning: ") == MAX_WARNINGS + 1
    assert f"… and {n - MAX_WARNINGS} more (--all lists them)" in short.output


def test_did_you_mean_across_every_built_in():
    for typo, meant in (("fab-flet", "fab-fleet"), ("paper-clr", "paper-clear"), ("fleet-handof", "fleet-handoff")):
        for command in (["simulate", typo, "--no-plots"], ["validate", typo], ["plan", typo]):
            res = runner.invoke(app, command)
            assert res.exit_code == 2 and f"did you mean '{meant}'" in res.output, (command, res.output)
    res = runner.invoke(app, ["validate", "zzzz"])
    assert "did you mean" not in res.output
    for name in builtin_scenarios("all"):
        assert name in res.output  # every built-in listed, fleets included


@pytest.mark.parametrize("command", [["ros2", "params", "fab-fleet"]])  # (sweep takes fleets since issue 27)
def test_single_robot_commands_say_so_when_given_a_fleet(command, tmp_path):
    res = runner.invoke(app, [*command])
    assert res.exit_code == 2
    assert "takes a single robot's scenario; 'fab-fleet' is a fleet" in res.output, res.output
    assert "load_fleet" not in res.output  # no library advice on the command line


def test_no_latest_robot_among_ties(tmp_path):
    from mecanum.cli.fleet import compare_row
    from mecanum.fleet.schema import load_fleet
    from mecanum.fleet.tracking import simulate_fleet

    res = simulate_fleet(load_fleet("fleet-handoff"), policy="none")
    row = compare_row(res)
    late = [float(r.lateness) for r in res.runs]
    if max(late) - min(late) < 1e-9:
        assert row["latest_robot"] is None
    else:
        top = max(late)
        assert row["latest_robot"].split(", ") == [n for n, v in zip(res.names, late) if v >= top - 1e-9]
    # fab-fleet: under the coordinating policies every robot is on time — all tie at 0 late, no name
    out = tmp_path / "c"
    cmp = runner.invoke(app, ["compare", "fab-fleet", "--no-plots", "--out", str(out)])
    assert cmp.exit_code == 0, cmp.output
    doc = json.loads((out / "compare.json").read_text())
    ties = 0
    for r in doc["policies"]:
        lates = list(r["robot_lateness"].values())
        if max(lates) - min(lates) < 1e-9:
            ties += 1
            assert r["latest_robot"] is None
        else:
            assert r["latest_robot"]
    assert ties  # premise
    assert "all tie" in cmp.output and "all tie" in (out / "compare.md").read_text()


@pytest.mark.parametrize("command,png", [(["compare", "fleet-handoff"], "compare.png"),
                                        (["montecarlo", "fleet-handoff", "--runs", "2"], "montecarlo.png")])
def test_fleet_compare_and_montecarlo_write_their_figure_unless_no_plots(tmp_path, command, png):
    with_plots = runner.invoke(app, [*command, "--out", str(tmp_path / "a")])
    without = runner.invoke(app, [*command, "--no-plots", "--out", str(tmp_path / "b")])
    assert with_plots.exit_code == 0 and without.exit_code == 0
    assert (tmp_path / "a" / png).stat().st_size > 10_000 and not (tmp_path / "b" / png).exists()
