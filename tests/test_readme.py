"""README's command summary lists exactly the options each command has (no more, no fewer)."""

from __future__ import annotations

import re
from pathlib import Path

import typer.main

from mecanum.cli import app

README = Path(__file__).resolve().parents[1] / "README.md"


def _readme_options() -> dict[str, set[str]]:
    text = README.read_text(encoding="utf-8")
    block = re.search(r"## Command line\s+```\n(.*?)```", text, flags=re.S)
    assert block, "README: no command summary under '## Command line'"
    out: dict[str, set[str]] = {}
    current = None
    for line in block.group(1).splitlines():
        m = re.match(r"mecanum\s+(?:-v\s+)?([a-z0-9-]+)", line.strip())
        if m and line.startswith("mecanum"):
            current = m.group(1)
            out.setdefault(current, set())
        if current is not None:
            out[current] |= set(re.findall(r"(--[a-z][a-z0-9-]*)", line))
    return out


def _cli_options() -> dict[str, set[str]]:
    group = typer.main.get_command(app)
    out = {}
    for name, cmd in group.commands.items():  # type: ignore[attr-defined]
        opts = set()
        for p in cmd.params:
            opts |= {o for o in p.opts + p.secondary_opts if o.startswith("--")}
        out[name] = opts - {"--help"}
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
