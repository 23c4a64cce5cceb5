"""The architecture of docs/architecture.md: one-way imports, matplotlib only in the report layer."""

from __future__ import annotations

import ast
from pathlib import Path

import mecanum

PACKAGE = Path(mecanum.__file__).parent
#: Layers in import order: a module may import only modules of earlier layers (or its own package).
LAYERS = [
    "kernel_random", "kernel", "kinematics", "profiles", "kernel_replan", "missions", "reference", "control", "estimation", "sensors",
    "reconfig", "metrics", "fleet",
    "scenario", "fleet_scenario", "executor", "results", "simulation", "fleet_engine", "sweep", "report", "ros2", "cli", "__main__",
]
#: Modules that belong to another's layer (the CLI's commands in modules of their own).
ALIASES = {"sweep_cli": "cli", "ros2_cli": "cli", "fleet_cli": "cli"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level and node.module:
                out.add(node.module.split(".")[0])
            elif node.level:
                out.update(a.name for a in node.names)
            elif node.module:
                out.add(node.module.split(".")[0] if not node.module.startswith("mecanum") else node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
    return out


def _layer(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    name = rel.parts[0] if len(rel.parts) > 1 else rel.stem
    return ALIASES.get(name, name)


def test_every_module_has_a_layer():
    for path in PACKAGE.rglob("*.py"):
        if path.name != "__init__.py" or path.parent != PACKAGE:
            assert _layer(path) in LAYERS, path


def test_imports_flow_one_way():
    for path in PACKAGE.rglob("*.py"):
        if path.parent == PACKAGE and path.name == "__init__.py":
            continue
        layer = _layer(path)
        own = LAYERS.index(layer)
        for name in {ALIASES.get(n, n) for n in _imports(path)} & set(LAYERS):
            if name == layer:
                continue
            assert LAYERS.index(name) < own, f"{path.relative_to(PACKAGE)} imports {name}"


def test_matplotlib_only_in_the_report_layer():
    for path in PACKAGE.rglob("*.py"):
        if "matplotlib" in _imports(path):
            assert _layer(path) == "report", path


def test_the_library_does_not_print():
    for path in PACKAGE.rglob("*.py"):
        if _layer(path) == "cli":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "print"]
        assert not calls, path


def test_the_import_scanner_sees_relative_and_absolute_imports(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("from .cli import app\nfrom ..metrics import x\nimport matplotlib.pyplot\nfrom mecanum.scenario import y\n")
    assert _imports(src) == {"cli", "metrics", "matplotlib", "scenario"}
