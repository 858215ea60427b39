"""The package layout is the architecture (docs/architecture.md): the import graph of vprbench/ has no
cycle, no package imports one on a higher floor, the top level stays small, no module is named like a
standard-library module, and a plain checkout (not installed) imports its built-in plugins."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "vprbench"

#: the floors, lowest first: a package imports only from its own floor and the floors below
#: (packages sharing a floor, in one tuple, do not import each other); the same list as docs/architecture.md
FLOORS: list[tuple[str, ...]] = [
    ("core",),
    ("algorithms",),
    ("groundtruth",),
    ("data",),
    ("api",),
    ("results",),
    ("methods", "datasets"),
    ("plots",),
    ("run",),
    ("sweep",),
    ("reports",),
    ("cli",),
]
#: entries of vprbench/ that are not source: caches, built extensions, the build stamp
NOT_SOURCE = {"__pycache__", "_build_commit.txt"}


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_names(path: Path, name: str) -> set[str]:
    """Every vprbench name the module imports, at module level or inside functions, relative
    imports resolved (``from a import b`` gives both ``a`` and ``a.b``)."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "vprbench")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "vprbench":
                out.add(target)
                out.update(f"{target}.{a.name}" for a in node.names)
    return out


def import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    """module -> the vprbench modules it imports (a name resolves to the longest module it names)."""
    files = {module_name(p, package.parent): p for p in package.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        deps = set()
        for target in imported_names(path, name):
            while target and target not in files:
                target = target.rpartition(".")[0]
            if target and target != name:
                deps.add(target)
        graph[name] = deps
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as a list of modules (first == last), or None."""
    state: dict[str, int] = {}  # 1 on the path, 2 done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start)
            if found:
                return found
    return None


def floor_of(module: str) -> int | None:
    """The floor of a module's package (None for the root package ``vprbench`` itself)."""
    parts = module.split(".")
    if len(parts) < 2:
        return None
    for i, packages in enumerate(FLOORS):
        if parts[1] in packages:
            return i
    raise AssertionError(f"{module}: package {parts[1]!r} is on no floor; add it to FLOORS")


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    bad = []
    for module, deps in sorted(graph.items()):
        mine = floor_of(module)
        for dep in sorted(deps):
            theirs = floor_of(dep)
            if mine is None:
                if theirs is not None:
                    bad.append(f"{module} (the root package) imports {dep}")
                continue
            if theirs is None:
                continue  # vprbench.__version__
            same_floor_other_package = theirs == mine and module.split(".")[1] != dep.split(".")[1]
            if theirs > mine or same_floor_other_package:
                bad.append(f"{module} (floor {mine}) imports {dep} (floor {theirs})")
    return bad


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert len(graph) > 100, "the walk found too few modules"
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_no_package_imports_a_higher_floor():
    assert upward_imports(import_graph()) == []


def test_the_checks_catch_a_cycle_and_an_upward_import(tmp_path):
    pkg = tmp_path / "vprbench"
    for sub in ("core", "data"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "core" / "a.py").write_text("def f():\n    from vprbench.data.b import g\n")
    (pkg / "data" / "b.py").write_text("from ..core import a\n")
    graph = import_graph(pkg)
    assert graph["vprbench.core.a"] == {"vprbench.data.b"}
    assert graph["vprbench.data.b"] == {"vprbench.core", "vprbench.core.a"}
    assert find_cycle(graph) == ["vprbench.core.a", "vprbench.data.b", "vprbench.core.a"]
    assert upward_imports(graph) == ["vprbench.core.a (floor 0) imports vprbench.data.b (floor 3)"]


def test_every_package_is_on_a_floor_and_documented():
    packages = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
    on_floors = sorted(name for floor in FLOORS for name in floor)
    assert packages == on_floors
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    for name in on_floors:
        assert f"`{name}/`" in doc, f"docs/architecture.md does not describe {name}/"


def test_the_top_level_is_small():
    entries = [
        p.name
        for p in PACKAGE.iterdir()
        if p.name not in NOT_SOURCE and not p.name.endswith((".so", ".pyd")) and not p.name.startswith(".")
    ]
    assert len(entries) < 15, sorted(entries)


def test_no_module_is_named_like_a_standard_library_module():
    clash = sorted(
        str(p.relative_to(ROOT))
        for p in PACKAGE.rglob("*")
        if (p.suffix == ".py" or (p / "__init__.py").is_file())
        and p.stem in sys.stdlib_module_names
        and p.name != "__init__.py"
    )
    assert clash == []


#: run first in the checkout's interpreter: hides the entry points of any installed vprbench
HIDE_INSTALLED = (
    "import importlib.metadata as md\n"
    "_all = md.entry_points\n"
    "md.entry_points = lambda **kw: md.EntryPoints(\n"
    "    [e for e in _all(**kw) if not (e.dist and e.dist.name == 'vprbench')])\n"
)


@pytest.mark.subprocess
@pytest.mark.parametrize("installed", [True, False], ids=["beside-an-install", "no-entry-points"])
def test_a_plain_checkout_imports_the_builtin_plugins(tmp_path, installed):
    """Without installing: the package source copied elsewhere and put first on PYTHONPATH (the
    entry points of the vprbench installed in this interpreter hidden, or not)."""
    copy = tmp_path / "checkout"
    ignore = shutil.ignore_patterns("__pycache__", "*.so", "data")
    shutil.copytree(PACKAGE, copy / "vprbench", ignore=ignore)
    code = ("" if installed else HIDE_INSTALLED) + (
        "import vprbench, vprbench.methods\n"
        "from vprbench.core.registry import list_methods\n"
        "print(vprbench.__file__)\n"
        "print(' '.join(list_methods()))\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["PYTHONPATH"] = str(copy)
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    where, names = out.stdout.splitlines()[-2:]
    assert Path(where).resolve() == (copy / "vprbench" / "__init__.py").resolve()
    methods = names.split()
    assert "sad" in methods and "flynet" in methods, methods


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
