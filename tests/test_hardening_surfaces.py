"""Hardening the new surfaces (issue 26), each failure found as a regression test through the CLI:
exit code, the message naming the field or option, the files left."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mecanum.cli.app import app

runner = CliRunner()


def _fleet_file(tmp_path: Path, *edits: tuple[str, str]) -> str:
    text = runner.invoke(app, ["scenarios", "--show", "fleet-handoff"]).output
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "fleet.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("ref", ["A.²", "A.①", "A.٣", "A.+1", "A. 1"])
def test_a_hand_off_reference_takes_ascii_digits_only(tmp_path, ref):
    path = _fleet_file(tmp_path, ('after = "A.1"', f'after = "{ref}"'))
    res = runner.invoke(app, ["validate", path])
    assert res.exit_code == 2, res.output
    assert "robots[1].missions[0].after" in res.output and "Traceback" not in res.output
    assert "no mission named" in res.output  # read as a mission name, which A has not


def test_robot_names_with_markup_print_literally(tmp_path):
    path = _fleet_file(tmp_path, ('name = "A"', 'name = "[bold]x[/]"'), ('"A.1"', '"[bold]x[/].1"'))
    res = runner.invoke(app, ["plan", path])
    assert res.exit_code == 0, res.output
    assert "Plan — robot [bold]x[/]" in res.output
    slash = _fleet_file(tmp_path, ('name = "A"', 'name = "[/]"'), ('"A.1"', '"[/].1"'))
    res = runner.invoke(app, ["plan", slash])
    assert res.exit_code == 0 and "Plan — robot [/]" in res.output, res.output


@pytest.mark.parametrize("names", [("A", "a"), ("Ä", "A\u0308"), ("ﬁ", "FI")])
def test_names_that_differ_only_in_case_or_unicode_form_are_one_name(tmp_path, names):
    first, second = names
    path = _fleet_file(tmp_path, ('name = "A"', f'name = "{first}"'), ('"A.1"', f'"{first}.1"'),
                       ('name = "B"', f'name = "{second}"'))
    res = runner.invoke(app, ["validate", path])
    assert res.exit_code == 2, res.output
    assert "robots[1].name" in res.output and "only in case or Unicode form" in res.output


@pytest.mark.parametrize("command", [["simulate", "paper-clear", "--no-plots"], ["montecarlo", "paper", "--runs", "2"],
                                     ["animate", "paper-clear"], ["sweep", "paper", "--grid", "robot.v_max=1"]])
def test_an_empty_out_is_refused(command, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, [*command, "--out", ""])
    assert res.exit_code == 2 and "--out" in res.output and "empty" in res.output, res.output
    assert list(tmp_path.iterdir()) == []  # nothing written into the current folder


@pytest.mark.parametrize("args,option", [(["--namespace", "a b"], "--namespace"), (["--cmd-vel", "[x]"], "--cmd-vel"),
                                         (["--odom", "a#b"], "--odom"), (["--odom", "1odom"], "--odom"),
                                         (["--cmd-vel", "a//b"], "--cmd-vel"), (["--namespace", "/9x"], "--namespace")])
def test_dds_names_follow_ros2_rules_before_any_dds_call(args, option):
    pytest.importorskip("cyclonedds")
    for command in (["ros2", "sim", "paper-clear"], ["ros2", "drive", "paper-clear"]):
        res = runner.invoke(app, [*command, *args, "--wait", "0.1"])
        assert res.exit_code == 2, (command, args, res.output)
        assert res.output.startswith(f"error: {option}:") and "Traceback" not in res.output, res.output
    good = runner.invoke(app, ["ros2", "params", "paper", "--namespace", "/fab/robot_1"])
    assert good.exit_code == 0


def test_sweep_bounds_its_options_and_checks_every_points_seeds(tmp_path):
    base = ["sweep", "paper", "--out", str(tmp_path / "o")]
    for extra, said in ((["--grid", "robot.v_max=1", "--runs", "1e23"], "--runs"),
                        (["--grid", "robot.v_max=1", "--runs", "1000000000"], "--runs"),
                        (["--grid", "robot.v_max=1", "--workers", "1000000000"], "--workers"),
                        (["--grid", "robot.v_max=1", "--scheduler", "ucx://10.0.0.1:8786"], "--scheduler"),
                        (["--grid", "robot.v_max=1", "--scheduler", "tls://10.0.0.1:8786"], "--scheduler"),
                        (["--grid", "seed=9223372036854775807", "--runs", "2"], "seed"),
                        (["--grid", "robot.v_max=1,1.0"], "given more than once")):
        res = runner.invoke(app, [*base, *extra])
        assert res.exit_code == 2 and said in res.output and "Traceback" not in res.output, (extra, res.output)
        assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("damage", [b"", b"PK\x03\x04 not a zip at all", None])
def test_a_damaged_sweep_point_file_is_recomputed(tmp_path, damage):
    out = tmp_path / "o"
    args = ["sweep", "paper-clear", "--grid", "robot.v_max=1.2,1.8", "--runs", "2", "--workers", "1", "--no-plots",
            "--out", str(out)]
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    files = sorted((out / "sweep-points").glob("*.npz"))
    assert len(files) == 2
    before = json.loads((out / "sweep.json").read_text()) if (out / "sweep.json").exists() else None
    data = files[0].read_bytes()
    files[0].write_bytes(data[: len(data) // 2] if damage is None else damage)  # truncated, empty, or garbage
    again = runner.invoke(app, args)
    assert again.exit_code == 0, again.output
    assert "Traceback" not in again.output and "Aborted" not in again.output
    assert files[0].read_bytes() == data  # recomputed, bit for bit the same point
    if before is not None:
        assert json.loads((out / "sweep.json").read_text()) == before


def test_a_robot_starting_at_1e7_s_runs_in_bounded_memory(tmp_path):
    # issue 26: accepted by validate, then simulate asked 29.8 GiB for positions on the fleet clock
    import resource
    import subprocess
    import sys

    path = _fleet_file(tmp_path, ("start_time = 35.0", "start_time = 10000000.0"), ("nominally", "nominally"))
    assert runner.invoke(app, ["validate", path]).exit_code == 0

    def limit() -> None:  # 4 GiB of address space for the child
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    res = subprocess.run([sys.executable, "-m", "mecanum", "simulate", path, "--no-plots", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=600, preexec_fn=limit)
    assert res.returncode == 0, res.stderr[-2000:]
    summary = json.loads((tmp_path / "o" / "fleet_summary.json").read_text())
    assert summary["unfinished"] == [] and summary["failures"] == []
    assert summary["global_mission"]["arrival_time"] >= 1e7


@pytest.mark.parametrize("command,writer", [
    (["simulate", "paper-clear", "--no-plots"], "mecanum.report.files.write_json"),
    (["simulate", "fleet-handoff", "--no-plots"], "mecanum.report.files.write_json"),
    (["montecarlo", "paper", "--runs", "2", "--no-plots"], "mecanum.report.files.write_json"),
])
def test_a_full_disk_is_one_line_exit_1_and_the_old_outputs_stay(tmp_path, monkeypatch, command, writer):
    import errno
    import importlib

    out = tmp_path / "o"
    first = runner.invoke(app, [*command, "--out", str(out)])
    assert first.exit_code == 0, first.output
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    module, name = writer.rsplit(".", 1)

    def full(path, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(importlib.import_module(module), name, full)
    res = runner.invoke(app, [*command, "--seed", "7", "--out", str(out)])
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    (line,) = [x for x in res.output.splitlines() if x.startswith("error:")]
    assert "--out: cannot write" in line and "No space left on device" in line and str(out) in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # old outputs intact, no staging left


def test_a_fleet_wide_budget_refuses_what_every_robot_alone_may_take(tmp_path):
    # issue 26: 60 robots each inside the per-robot budget ran out of memory together
    from mecanum.fleet.schema import load_fleet
    from mecanum.scenario.spec import estimate_run

    base = runner.invoke(app, ["scenarios", "--show", "fleet-handoff"]).output.split("[[robots]]")[0]
    robots = "".join(f'[[robots]]\nname = "R{i}"\n[[robots.missions]]\nstart = [{5.0 * i}, 0.0]\ngoal = [{5.0 * i}, 40.0]\n'
                     f"duration = 19000.0\n" for i in range(60))
    path = tmp_path / "big.toml"
    path.write_text(base + robots, encoding="utf-8")
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 2, res.output
    (line,) = [x for x in res.output.splitlines() if x.startswith("budget.max_fleet_samples:")]
    need = int(re.search(r"max_fleet_samples = (\d+)", line).group(1))
    assert "over the budget of 20,000,000" in line
    for cmd in (["simulate", str(path), "--no-plots"], ["plan", str(path)]):
        refused = runner.invoke(app, [*cmd, "--out", str(tmp_path / "o")] if cmd[0] == "simulate" else cmd)
        assert refused.exit_code == 2 and "max_fleet_samples" in refused.output
    assert not (tmp_path / "o").exists()
    # the figure is the robots' own estimates, summed; raising the budget to it accepts the file
    path.write_text(path.read_text().replace("[[robots]]", f"[budget]\nmax_fleet_samples = {need}\n\n[[robots]]", 1))
    ok = runner.invoke(app, ["validate", str(path)])
    assert ok.exit_code == 0, ok.output
    fleet = load_fleet(str(path))
    assert need == int(sum(estimate_run(r.scenario).samples for r in fleet.robots) + 0.999999)
    for name in ("fleet-50", "fab-fleet", "fab-fleet-delays", "fleet-handoff"):  # the built-ins fit the default
        assert runner.invoke(app, ["validate", name]).exit_code == 0
