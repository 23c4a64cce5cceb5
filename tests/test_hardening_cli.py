"""Hardening of the command line and its output files (issue 11): hostile user text, options checked
before any work, files with the umask's permissions that appear together, contacts said aloud, a
bounded GIF."""

from __future__ import annotations

import json
import os
import re
import stat
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mecanum.cli.app import app

runner = CliRunner()

MATH = r"$\undefinedcmd{$"
HOSTILE = {
    "name": "[/]",
    "description": "[bold]desc[/] " + MATH,
    "mission": "[/] " + MATH,
    "blockage": "[/x] " + MATH,
    "circle": r"[/c] $x$ $\frac{$",
}


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _scenario(tmp_path: Path, *, name: str = HOSTILE["name"], mission: str = HOSTILE["mission"],
              circle: str = HOSTILE["circle"], extra: str = "", wheel_radius: float = 0.1,
              filename: str = "s[/].toml") -> Path:
    """A short scenario (10 m in 12 s) whose disc appears 0.7 m ahead of the robot: it stops
    inside it (a contact). Names are hostile to console markup and to mathtext."""
    text = f"""
name = {_toml_str(name)}
description = {_toml_str(HOSTILE["description"])}
seed = 1
policy = "catch-up"
{extra}
[robot]
wheel_radius = {wheel_radius!r}
lx = 0.25
ly = 0.30
a_max = 0.5
d_max = 0.5
v_max = 1.8

[controller]
sample_time = 0.01
poles = [-2.5, -2.5, -20.0]

[noise]
covariance = [[0.0001, 0.0, 0.0], [0.0, 0.0001, 0.0], [0.0, 0.0, 0.00001]]

[sonar]
range = 8.0
field_of_view_deg = 60.0
safety_distance = 0.5

[[missions]]
name = {_toml_str(mission)}
start = [0.0, 0.0]
direction_deg = 0.0
distance = 10.0
duration = 12.0

[[obstacles]]
kind = "blockage"
name = {_toml_str(HOSTILE["blockage"])}
start = 3.0
duration = 2.0

[[obstacles]]
kind = "circle"
name = {_toml_str(circle)}
center = [8.0, 0.0]
radius = 0.3
appear = 9.0
disappear = 30.0
"""
    path = tmp_path / filename  # "s[/].toml": the file "].toml" in the folder "s["
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def _clean(result) -> None:
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output and "MarkupError" not in result.output


# --- 1. console markup ------------------------------------------------------------------------


def test_every_command_prints_hostile_names_and_paths_literally(tmp_path):
    path = _scenario(tmp_path)
    out = tmp_path / "o[/]"
    runs = {
        "validate": [str(path)],
        "plan": [str(path)],
        "simulate": [str(path), "--out", str(out)],
        "compare": [str(path), "--out", str(out / "cmp[/]"), "--no-plots"],
        "montecarlo": [str(path), "--runs", "3", "--out", str(out / "mc[/]")],
        "animate": [str(path), "--fps", "1", "--speed", "10", "--width", "200", "--height", "150",
                    "--out", str(out / "a[/].gif")],
    }
    for command, args in runs.items():
        result = runner.invoke(app, [command, *args])
        _clean(result)
        assert result.exit_code == 0, (command, result.output)
        assert "[/]" in result.output, command  # the scenario's name (or the path), literally
        if command in ("plan", "simulate"):
            assert HOSTILE["mission"] in result.output and HOSTILE["description"] in result.output
        if command == "simulate":
            assert HOSTILE["blockage"] in result.output and f"wrote into {out}/" in result.output
    assert (out / "summary.json").exists() and (out / "report.md").exists() and (out / "fig05_path.png").exists()
    assert (out / "cmp[/]" / "compare.json").exists()
    assert (out / "mc[/]" / "montecarlo.png").exists()
    assert (out / "a[/].gif").stat().st_size > 0


@pytest.mark.parametrize("command", ["validate", "plan", "simulate", "compare", "montecarlo", "animate"])
def test_hostile_text_in_errors_is_printed_literally(tmp_path, command):
    base = _scenario(tmp_path)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('"[/x]" = 3\n' + base.read_text(encoding="utf-8"), encoding="utf-8")
    policy = tmp_path / "policy.toml"
    policy.write_text(base.read_text(encoding="utf-8").replace('policy = "catch-up"', 'policy = "[/]"'), encoding="utf-8")
    out = tmp_path / "out"
    extra = {"animate": ["--out", str(out / "a.gif")], "validate": [], "plan": []}.get(command, ["--out", str(out)])
    for path, expected in [(unknown, "[/x]"), (policy, "[/]"), (tmp_path / "a[/]b.toml", "a[/]b.toml")]:
        result = runner.invoke(app, [command, str(path), *extra])
        _clean(result)
        assert result.exit_code == 2, (command, path, result.output)
        assert expected in result.output
        assert not out.exists()


def test_hostile_option_values_are_echoed_literally(tmp_path):
    for args, option in [
        (["simulate", "paper-clear", "--policy", "[/]"], "--policy"),
        (["simulate", "paper-clear", "--estimator", "[bold]x[/]"], "--estimator"),
        (["scenarios", "--show", "[/]"], "--show"),
    ]:
        result = runner.invoke(app, [*args, "--out", str(tmp_path / "o")] if args[0] == "simulate" else args)
        _clean(result)
        assert result.exit_code == 2 and option in result.output
        assert re.search(r"\[/\]", result.output), result.output
    assert not (tmp_path / "o").exists()


# --- 2. mathtext ------------------------------------------------------------------------------


def _texts(fig):
    from matplotlib.text import Text

    return [t for t in fig.findobj(Text) if t.get_text()]


def test_no_user_text_is_parsed_as_math_in_any_figure(tmp_path):
    from mecanum.report.figures import FIGURES, compare_figure, montecarlo_figure, save_figure
    from mecanum.scenario.files import load_scenario
    from mecanum.sim.simulate import simulate, simulate_batch

    long = "L" * 150
    sc = load_scenario(str(_scenario(tmp_path, name=MATH + long, mission=MATH + long)))
    run = simulate(sc)
    batch = simulate_batch(sc, [1, 2])
    figures = {name: make(run) for name, make in FIGURES.items()}
    figures["compare"] = compare_figure([run], [MATH])
    figures["montecarlo"] = montecarlo_figure(batch, 0.1)
    seen = []
    for name, fig in figures.items():
        save_figure(fig, tmp_path / f"{name}.png")  # raised ValueError/IndexError before
        for t in _texts(fig):
            shown, is_math = t._preprocess_math(t.get_text())
            assert not is_math, (name, t.get_text())
            seen.append(shown)
            assert long not in shown, (name, shown)  # long names are shortened
    assert any(r"[/c] $x$ $\frac{$" in s for s in seen)  # an obstacle's name, as typed
    assert any(s.startswith(MATH + "LL") and "L…" in s for s in seen)  # the mission's, shortened


def test_simulate_and_animate_with_math_names_write_every_file(tmp_path):
    path = _scenario(tmp_path, name=MATH, mission=MATH, circle=MATH)
    out = tmp_path / "o"
    result = runner.invoke(app, ["simulate", str(path), "--out", str(out)])
    assert result.exit_code == 0, result.output
    names = {p.name for p in out.iterdir()}
    assert {"summary.json", "report.md", "fig04_profile.png", "fig05_path.png", "simulate.manifest.json"} <= names
    gif = out / "run.gif"
    result = runner.invoke(app, ["animate", str(path), "--fps", "2", "--width", "200", "--height", "150", "--out", str(gif)])
    assert result.exit_code == 0, result.output
    from PIL import Image

    assert Image.open(gif).n_frames >= 3


def test_report_markdown_escapes_user_text(tmp_path):
    path = _scenario(tmp_path, mission="a | b [x](http://e) <b>", circle="c|d")
    out = tmp_path / "o"
    assert runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(out)]).exit_code == 0
    md = (out / "report.md").read_text(encoding="utf-8")
    row = next(line for line in md.splitlines() if line.startswith("| a"))
    cells = re.split(r"(?<!\\)\|", row)[1:-1]
    assert len(cells) == 9 and cells[0].strip().startswith("a \\| b")  # the name's "|" splits no cell
    assert not re.search(r"(?<!\\)\]\(http", md) and "\\[x\\](http" in md and "<b>" not in md  # no link, as written
    assert "(" in md and "\\(" not in md  # parentheses are not escaped: nothing to neutralise


# --- 3. options checked before any work -------------------------------------------------------


@pytest.fixture
def no_simulation(monkeypatch):
    """Any simulation, figure or planning beyond the option checks fails the test."""
    import mecanum.sim.simulate as simulation

    def boom(*a, **k):
        raise AssertionError("work started before the options were checked")

    monkeypatch.setattr(simulation, "simulate", boom)
    monkeypatch.setattr(simulation, "simulate_batch", boom)


BAD_OPTIONS = [
    (["animate", "--speed", "inf"], "--speed"),
    (["animate", "--speed", "nan"], "--speed"),
    (["animate", "--fps", "nan"], "--fps"),
    (["animate", "--fps", "0"], "--fps"),
    (["animate", "--max-frames", "0"], "--max-frames"),
    (["animate", "paper", "--speed", "0.01"], "--max-frames"),  # 124,001 frames asked for
    (["animate", "--width", "50"], "--width"),
    (["montecarlo", "--tolerance", "inf"], "--tolerance"),
    (["montecarlo", "--tolerance", "nan"], "--tolerance"),
    (["montecarlo", "--tolerance", "-1"], "--tolerance"),
    (["montecarlo", "--seed", str(2**63 - 1), "--runs", "2"], "--seed"),
    (["montecarlo", "--seed", str(2**63), "--runs", "1"], "--seed"),
    (["simulate", "--seed", str(2**63)], "--seed"),
    (["simulate", "--seed", "-1"], "--seed"),
    (["montecarlo", "--runs", "0"], "--runs"),
    (["montecarlo", "--runs", str(10**9)], "--runs"),
    (["montecarlo", "--workers", "-1"], "--workers"),
    (["montecarlo", "--workers", "100000"], "--workers"),
    (["simulate", "--jerk", "inf"], "--jerk"),
    (["simulate", "--jerk", "nan"], "--jerk"),
    (["simulate", "--jerk", "0"], "--jerk"),
    (["montecarlo", "--jerk", "1e9"], "--jerk"),
    (["plan", "--jerk", "-1"], "--jerk"),
    (["simulate", "--policy", "fast"], "--policy"),
    (["compare", "--seed", str(2**64)], "--seed"),
]


@pytest.mark.parametrize("args,option", BAD_OPTIONS, ids=[" ".join(a) for a, _ in BAD_OPTIONS])
def test_bad_options_exit_2_naming_the_option_before_any_work(tmp_path, no_simulation, args, option):
    out = tmp_path / ("o.gif" if args[0] == "animate" else "o")
    full = args + (["--out", str(out)] if args[0] != "plan" else [])
    result = runner.invoke(app, full)
    _clean(result)
    assert result.exit_code == 2, result.output
    assert option in result.output
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_the_scenario_seed_counts_for_the_batch_range(tmp_path, no_simulation):
    path = _scenario(tmp_path, extra="")
    text = path.read_text(encoding="utf-8").replace("seed = 1", f"seed = {2**63 - 2}")
    path.write_text(text, encoding="utf-8")
    result = runner.invoke(app, ["montecarlo", str(path), "--runs", "3", "--out", str(tmp_path / "o")])
    if result.exit_code == 2 and "seed" in result.output:
        assert not (tmp_path / "o").exists()
    else:  # pragma: no cover - a scenario check refusing such a seed is fine too
        pytest.fail(result.output)


def test_too_many_frames_after_the_run_exit_2_naming_the_option(tmp_path):
    # the run lasts longer than planned (a stop), so only the run tells: 2 frames are not enough
    gif = tmp_path / "g" / "r.gif"
    result = runner.invoke(app, ["animate", "paper", "--fps", "1", "--speed", "62", "--max-frames", "2", "--out", str(gif)])
    assert result.exit_code == 2 and "--max-frames" in result.output, result.output
    assert "frames" in result.output and not (tmp_path / "g").exists()


# --- 4. compare's wheel limit -----------------------------------------------------------------


def test_compare_with_slow_wheels_never_uses_a_zero_wheel_limit(tmp_path):
    path = _scenario(tmp_path, wheel_radius=100.0)
    out = tmp_path / "o"
    result = runner.invoke(app, ["compare", str(path), "--no-plots", "--out", str(out)])
    _clean(result)
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "compare.json").read_text())
    limits = [v["max_wheel_speed"] for v in doc["variants"] if v["max_wheel_speed"] is not None]
    assert limits and all(w > 0 and np.isfinite(w) for w in limits)


def test_wheel_limit_is_80_percent_to_two_digits():
    from mecanum.cli.app import _wheel_limit

    assert _wheel_limit(0.05) == pytest.approx(0.04)
    assert _wheel_limit(0.0123) == pytest.approx(0.0098)
    assert _wheel_limit(36.9) == pytest.approx(30.0)
    assert _wheel_limit(1e-9) == 1e-3 and _wheel_limit(1e9) == 1e5
    assert _wheel_limit(0.0) is None and _wheel_limit(float("nan")) is None


# --- 5. files: permissions, appearing together, stale temporaries -----------------------------


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o077])
def test_outputs_respect_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        out = tmp_path / "o"
        assert runner.invoke(app, ["simulate", str(_scenario(tmp_path)), "--out", str(out)]).exit_code == 0
        mc = tmp_path / "mc"
        assert runner.invoke(app, ["montecarlo", "paper-clear", "--runs", "2", "--out", str(mc)]).exit_code == 0
        gif = tmp_path / "g.gif"
        args = ["animate", "paper-clear", "--fps", "1", "--speed", "62", "--width", "100", "--height", "100", "--out", str(gif)]
        assert runner.invoke(app, args).exit_code == 0
    finally:
        os.umask(old)
    files = [p for p in (*out.iterdir(), *mc.iterdir(), gif)]
    assert {p.suffix for p in files} >= {".json", ".csv", ".md", ".png", ".gif"}
    for p in files:
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask, p.name


def _manifest(out: Path, command: str) -> dict:
    return json.loads((out / f"{command}.manifest.json").read_text())


def test_manifest_lists_the_run_and_a_rerun_leaves_no_stale_outputs(tmp_path):
    out = tmp_path / "o"
    (tmp_path / "o").mkdir()
    (out / "mine.txt").write_text("user file")
    assert runner.invoke(app, ["simulate", "paper-clear", "--out", str(out)]).exit_code == 0
    doc = _manifest(out, "simulate")
    listed = {f["name"]: f["bytes"] for f in doc["files"]}
    assert "fig05_path.png" in listed and "summary.json" in listed
    for name, size in listed.items():
        assert (out / name).stat().st_size == size
    assert runner.invoke(app, ["simulate", "paper-clear", "--no-plots", "--out", str(out)]).exit_code == 0
    listed = {f["name"] for f in _manifest(out, "simulate")["files"]}
    assert listed == {"summary.json", "trajectory.csv", "report.md"}
    assert {p.name for p in out.iterdir()} == listed | {"simulate.manifest.json", "mine.txt"}  # no old figure left
    assert runner.invoke(app, ["compare", "paper-clear", "--no-plots", "--out", str(out)]).exit_code == 0
    assert (out / "summary.json").exists() and (out / "compare.json").exists()  # commands keep their own files


def test_an_output_name_that_is_a_folder_exits_2_naming_it(tmp_path):
    out = tmp_path / "o"
    (out / "report.md").mkdir(parents=True)
    result = runner.invoke(app, ["simulate", "paper-clear", "--no-plots", "--out", str(out)])
    _clean(result)
    assert result.exit_code == 2 and "report.md" in result.output and "--out" in result.output
    assert {p.name for p in out.iterdir()} == {"report.md"}
    gif = tmp_path / "g.gif"
    gif.mkdir()
    result = runner.invoke(app, ["animate", "paper-clear", "--out", str(gif)])
    _clean(result)
    assert result.exit_code == 2 and "g.gif" in result.output and "--out" in result.output


def test_stale_staging_folders_and_temporaries_are_cleaned_on_start(tmp_path):
    out = tmp_path / "o"
    stale = out / ".mecanum-stage-dead"
    stale.mkdir(parents=True)
    (stale / "summary.json").write_text("half")
    (stale / ".lock").touch()
    (out / ".summary.json.k2j3h4.tmp").write_text("half")
    (out / ".slow.gif.abcdef.gif").write_text("")  # the old animate's temporary: not this command's
    result = runner.invoke(app, ["simulate", "paper-clear", "--no-plots", "--out", str(out)])
    assert result.exit_code == 0
    assert "note: removed the staging folder" in result.output
    hidden = sorted(p.name for p in out.iterdir() if p.name.startswith("."))
    assert hidden == [".slow.gif.abcdef.gif"]
    gif = out / "slow.gif"
    assert runner.invoke(app, ["animate", "paper-clear", "--fps", "1", "--speed", "62", "--width", "100",
                               "--height", "100", "--out", str(gif)]).exit_code == 0
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]


def test_a_live_runs_staging_folder_is_left_alone(tmp_path):
    from mecanum.report.outputs import OutputFolder, recover

    out = tmp_path / "o"
    out.mkdir()
    with OutputFolder(out, "x", ("a.txt",)) as live:
        (live.stage / "a.txt").write_text("new")
        assert recover(out, ("a.txt",)) == []
        assert live.stage.exists()
        live.commit()
    assert (out / "a.txt").read_text() == "new" and not [p for p in out.iterdir() if p.name.startswith(".")]


def test_a_commit_cut_short_is_finished_by_the_next_start(tmp_path, monkeypatch):
    import mecanum.report.outputs as outputs

    out = tmp_path / "o"
    out.mkdir()
    with outputs.OutputFolder(out, "x", ("a.txt", "b.txt")) as first:
        (first.stage / "a.txt").write_text("old a")
        (first.stage / "b.txt").write_text("old b")
        first.commit()
    real = outputs._roll_forward
    calls = []

    def die_after_the_first_move(out_, commit):
        calls.append(commit)
        os.replace(commit / "a.txt", out_ / "a.txt")  # a kill -9 right after one file moved
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs, "_roll_forward", die_after_the_first_move)
    with pytest.raises(KeyboardInterrupt):
        with outputs.OutputFolder(out, "x", ("a.txt", "b.txt")) as second:
            (second.stage / "a.txt").write_text("new a")
            (second.stage / "b.txt").write_text("new b")
            second.commit()
    monkeypatch.setattr(outputs, "_roll_forward", real)
    # the commit folder survived the "kill" (it is no staging folder any more)
    assert calls and calls[0].exists() and calls[0].name.startswith(outputs.COMMIT_PREFIX)
    done = outputs.recover(out)
    assert done and "finished" in done[0]
    assert (out / "a.txt").read_text() == "new a" and (out / "b.txt").read_text() == "new b"
    assert {f["name"] for f in outputs.read_manifest(out, "x")["files"]} == {"a.txt", "b.txt"}
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b.txt", "x.manifest.json"]


def test_atomic_file_is_fsynced_before_the_rename(tmp_path, monkeypatch):
    import mecanum.report.outputs as outputs

    order = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(outputs.os, "fsync", lambda fd: (order.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(outputs.os, "replace", lambda a, b: (order.append("replace"), real_replace(a, b))[1])
    with outputs.atomic_file(tmp_path / "f.txt") as fh:
        fh.write(b"x")
    assert order[:2] == ["fsync", "replace"] and order[2:] == ["fsync"]  # the file, then the folder


def test_figure_names_known_without_matplotlib_are_the_figures():
    from mecanum.report.figures import FIGURES
    from mecanum.report.files import FIGURE_NAMES

    assert tuple(FIGURES) == FIGURE_NAMES


# --- 6. the GIF: streamed, bounded ------------------------------------------------------------


def test_gif_frames_are_written_while_rendering(tmp_path):
    from mecanum.report.animation import FrameBudgetError, animate
    from mecanum.scenario.files import load_scenario
    from mecanum.sim.simulate import simulate

    run = simulate(load_scenario("paper-clear"))
    sizes = []

    def progress(i, n):
        (tmp,) = [p for p in tmp_path.iterdir() if p.name.startswith(".")]
        sizes.append(tmp.stat().st_size)

    path = animate(run, tmp_path / "a.gif", fps=1, speed=10, width=200, height=150, progress=progress)
    assert len(sizes) == 13 and all(b > a for a, b in zip(sizes[1:], sizes[2:]))  # grows frame by frame
    from PIL import Image

    im = Image.open(path)
    assert im.n_frames == 13 and im.size == (200, 150) and im.info["duration"] == 1000
    with pytest.raises(FrameBudgetError, match="max_frames"):
        animate(run, tmp_path / "b.gif", fps=1, speed=10, max_frames=12)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]


def test_gif_frames_show_the_run(tmp_path):
    """Frames differ (the robot moves) and have the figure's colours (the palette is per frame)."""
    from PIL import Image

    gif = tmp_path / "r.gif"
    assert runner.invoke(app, ["animate", "paper-clear", "--fps", "1", "--speed", "31", "--width", "300",
                               "--height", "200", "--out", str(gif)]).exit_code == 0
    im = Image.open(gif)
    frames = []
    for k in range(im.n_frames):
        im.seek(k)
        frames.append(np.asarray(im.convert("RGB"), dtype=int))
    assert len(frames) == 5
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(frames, frames[1:]))
    red = (frames[-1][..., 0] > 180) & (frames[-1][..., 1] < 80) & (frames[-1][..., 2] < 80)
    assert red.sum() > 20  # the robot's trail (tab:red)


# --- 7. contacts ------------------------------------------------------------------------------


def test_a_contact_is_said_in_the_console_report_and_summary(tmp_path):
    from mecanum.scenario.files import load_scenario
    from mecanum.sim.simulate import simulate

    path = _scenario(tmp_path, circle="disc")
    run = simulate(load_scenario(str(path)))
    assert float(np.min(run.clearance)) < 0  # the robot is inside the disc
    out = tmp_path / "o"
    result = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(out)])
    assert result.exit_code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["contacts"] and summary["contacts"][0]["obstacle"] == "disc"
    c = summary["contacts"][0]
    assert 9.0 <= c["time"] <= 12.5 and c["depth"] > 0
    foot = load_scenario(str(path)).geometry.footprint_radius
    line = f"contact with disc at t = {c['time']:.2f} s: the robot's footprint (radius {foot:.3f} m) overlapped it by {c['depth']:.3f} m"
    assert line in result.output
    assert line in (out / "report.md").read_text(encoding="utf-8")
    clear = runner.invoke(app, ["simulate", "paper-clear", "--no-plots", "--out", str(tmp_path / "c")])
    assert "contact with" not in clear.output
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["contacts"] == []


def test_montecarlo_counts_the_runs_with_contact(tmp_path):
    from mecanum.sim.results import BatchResult

    if "min_clearance" not in BatchResult.__dataclass_fields__:
        pytest.skip("the engine does not record BatchResult.min_clearance yet")
    from mecanum.scenario.files import load_scenario
    from mecanum.sim.simulate import simulate

    path = _scenario(tmp_path, circle="disc")
    out = tmp_path / "o"
    result = runner.invoke(app, ["montecarlo", str(path), "--runs", "3", "--no-plots", "--out", str(out)])
    assert result.exit_code == 0, result.output
    sc = load_scenario(str(path))
    expected = sum(bool(simulate(sc, seed=s).outcome.contacts) for s in (1, 2, 3))
    assert expected == 3
    assert json.loads((out / "montecarlo.json").read_text())["runs_with_contact"] == expected
    assert f"{expected} of 3 runs had contact with an obstacle" in result.output
    clear = runner.invoke(app, ["montecarlo", "paper-clear", "--runs", "2", "--no-plots", "--out", str(tmp_path / "c")])
    assert json.loads((tmp_path / "c" / "montecarlo.json").read_text())["runs_with_contact"] == 0
    assert "had contact" not in clear.output


# --- 8. the built-ins still look right --------------------------------------------------------


@pytest.mark.parametrize("name", ["paper", "fab-bay"])
def test_builtins_print_no_markup_residue(tmp_path, name):
    result = runner.invoke(app, ["simulate", name, "--no-plots", "--out", str(tmp_path / "o")])
    assert result.exit_code == 0
    doc = tomllib.loads(resources.files("mecanum").joinpath("scenarios", f"{name}.toml").read_text("utf-8"))
    assert doc["description"] in result.output
    assert "[bold]" not in result.output and "[/" not in result.output
