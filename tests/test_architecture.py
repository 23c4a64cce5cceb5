"""The architecture of docs/architecture.md: one package per block, imports flowing one way between
packages, no import circle between modules, no private name crossing a package, matplotlib only in
the report layer, and ``import mecanum`` cheap."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import networkx as nx

import mecanum

PACKAGE = Path(mecanum.__file__).parent
#: The packages in import order: a module may import only its own package and earlier ones.
LAYERS = ["kernel", "model", "reconfig", "scenario", "sim", "fleet", "executor", "sweep", "report", "ros2", "cli", "__main__"]


def _module(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(["mecanum", *parts])


def _is_module(name: str) -> bool:
    rel = Path(*name.split(".")[1:])
    return (PACKAGE / rel).with_suffix(".py").exists() or (PACKAGE / rel / "__init__.py").exists()


def _imports(path: Path) -> list[tuple[str, str | None]]:
    """(module, name) pairs a file imports, absolute; name None for ``import x``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    own = _module(path)
    package = own.split(".") if path.name == "__init__.py" else own.split(".")[:-1]
    out: list[tuple[str, str | None]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.extend((target, a.name) for a in node.names)
        elif isinstance(node, ast.Import):
            out.extend((a.name, None) for a in node.names)
    return out


def _targets(path: Path) -> set[str]:
    """The mecanum modules a file imports (a name that is a module counts as that module)."""
    out = set()
    for target, name in _imports(path):
        if not target.startswith("mecanum"):
            continue
        sub = f"{target}.{name}"
        out.add(sub if name and _is_module(sub) else target)
    return out


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "mecanum"


def _files() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_every_module_belongs_to_a_package_of_the_layers():
    top = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    assert top == {"executor", "__main__"}, "a block is a package; only these stand alone"
    for path in _files():
        if path != PACKAGE / "__init__.py":
            assert _layer(_module(path)) in LAYERS, path


def test_imports_flow_one_way_between_packages():
    for path in _files():
        own = _layer(_module(path))
        if own == "mecanum":
            continue
        for target in _targets(path):
            layer = _layer(target)
            assert layer != "mecanum", f"{_module(path)} imports the top-level package"
            assert LAYERS.index(layer) <= LAYERS.index(own), f"{_module(path)} imports {target}"


def test_no_import_circle_between_modules():
    graph = nx.DiGraph()
    for path in _files():
        graph.add_node(_module(path))
        for target in _targets(path):
            if target != _module(path):
                graph.add_edge(_module(path), target)
    circles = [sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1]
    assert not circles


def _package(module: str) -> str:
    """The package a module belongs to (``mecanum.report.fleet.files`` → ``mecanum.report.fleet``)."""
    path = PACKAGE.joinpath(*module.split(".")[1:])
    return module if (path / "__init__.py").exists() else module.rpartition(".")[0]


def test_no_private_name_crosses_a_package():
    """A seam used by another package is public (documented, no leading underscore)."""
    for path in _files():
        own = _module(path)
        for target, name in _imports(path):
            if target.startswith("mecanum") and name and name.startswith("_") and not name.startswith("__"):
                assert _package(target) == _package(own), f"{own} imports {target}.{name}"


def test_no_private_attribute_of_another_package():
    """``module._name`` of an imported mecanum module is a private door too."""
    for path in _files():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                aliases.update({(a.asname or a.name): a.name for a in node.names if a.name.startswith("mecanum.") and a.asname})
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mecanum"):
                aliases.update({(a.asname or a.name): f"{node.module}.{a.name}" for a in node.names
                                if _is_module(f"{node.module}.{a.name}")})
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
                name, target = node.attr, aliases[node.value.id]
                if name.startswith("_") and not name.startswith("__"):
                    assert _package(target) == _package(_module(path)), f"{_module(path)} reads {target}.{name}"


def test_matplotlib_only_in_the_report_layer():
    for path in _files():
        if any(t.split(".")[0] == "matplotlib" for t, _ in _imports(path)):
            assert _layer(_module(path)) == "report", path


def test_the_library_does_not_print():
    for path in _files():
        if _layer(_module(path)) == "cli":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "print"]
        assert not calls, path


def test_import_mecanum_loads_no_heavy_library():
    code = ("import sys, mecanum; heavy = ('numba', 'matplotlib', 'dask', 'cyclonedds', 'pydantic', 'xarray');"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_import_scanner_sees_relative_and_absolute_imports(tmp_path, monkeypatch):
    pkg = tmp_path / "mecanum"
    (pkg / "sim").mkdir(parents=True)
    src = pkg / "sim" / "m.py"
    src.write_text("from .results import A\nfrom ..model import kinematics\nimport matplotlib.pyplot\n"
                   "from mecanum.scenario.spec import y\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    assert _imports(src) == [("mecanum.sim.results", "A"), ("mecanum.model", "kinematics"), ("matplotlib.pyplot", None),
                             ("mecanum.scenario.spec", "y")]
