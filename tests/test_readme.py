"""README's command summary lists exactly the options each command has (no more, no fewer)."""

from __future__ import annotations

import re
from pathlib import Path

import typer.main

from mecanum.cli.app import app

README = Path(__file__).resolve().parents[1] / "README.md"


def _readme_options() -> dict[str, set[str]]:
    text = README.read_text(encoding="utf-8")
    block = re.search(r"## Command line\s+```\n(.*?)```", text, flags=re.S)
    assert block, "README: no command summary under '## Command line'"
    out: dict[str, set[str]] = {}
    current = None
    groups = _groups()
    for line in block.group(1).splitlines():
        m = re.match(r"mecanum\s+(?:-v\s+)?([a-z0-9-]+)(?:\s+([a-z0-9-]+))?", line.strip())
        if m and line.startswith("mecanum"):
            current = m.group(1)
            if current in groups and m.group(2) in groups[current]:
                current = f"{current} {m.group(2)}"
            out.setdefault(current, set())
        if current is not None:
            out[current] |= set(re.findall(r"(--[a-z][a-z0-9-]*)", line))
    return out


def _groups() -> dict[str, set[str]]:
    """Commands that are groups (``ros2``) and their sub-commands."""
    group = typer.main.get_command(app)
    return {name: set(cmd.commands) for name, cmd in group.commands.items() if hasattr(cmd, "commands")}  # type: ignore[attr-defined]


def _options(cmd) -> set[str]:
    opts = set()
    for p in cmd.params:
        opts |= {o for o in p.opts + p.secondary_opts if o.startswith("--")}
    return opts - {"--help"}


def _cli_options() -> dict[str, set[str]]:
    """Every command's options; a group's sub-commands as ``"group sub"``."""
    group = typer.main.get_command(app)
    out = {}
    for name, cmd in group.commands.items():  # type: ignore[attr-defined]
        if hasattr(cmd, "commands"):
            for sub, sc in cmd.commands.items():
                out[f"{name} {sub}"] = _options(sc)
        else:
            out[name] = _options(cmd)
    return out


def test_readme_lists_every_command_and_exactly_its_options():
    readme, cli = _readme_options(), _cli_options()
    assert set(readme) == set(cli), f"commands: README {sorted(readme)} vs CLI {sorted(cli)}"
    for name in cli:
        assert readme[name] == cli[name], f"{name}: README lacks {sorted(cli[name] - readme[name])}, " \
                                          f"lists unknown {sorted(readme[name] - cli[name])}"


def test_the_readme_mentions_the_global_verbose_option():
    group = typer.main.get_command(app)
    assert any("--verbose" in p.opts for p in group.params)
    assert "-v" in README.read_text(encoding="utf-8")
