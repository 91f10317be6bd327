"""The shape of the package (docs/architecture.md), read from its source with ``ast``: the
one-way arrows between its parts and no import circle, one door to the C code (only
``uavmpc.native`` imports ctypes), the pure geometry and model, and the size limits with
their documented exceptions. Nothing is imported: the checks read the text."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "uavmpc"
ARCHITECTURE = ROOT / "docs" / "architecture.md"

#: The parts, lowest first: a module may import its own layer's modules (without a circle)
#: and lower layers', never a higher layer's (docs/architecture.md draws them).
LAYERS = (
    ("uavmpc._build", "uavmpc.model", "uavmpc.airframe", "uavmpc.design_inputs", "uavmpc.design"),
    ("uavmpc.forms", "uavmpc.autopilot"),
    ("uavmpc.geometry", "uavmpc.voronoi", "uavmpc.native", "uavmpc.solvers", "uavmpc.realism"),
    ("uavmpc.trees",),
    ("uavmpc.agent", "uavmpc.tuning"),
    ("uavmpc.scenarios", "uavmpc.trajectory"),
    ("uavmpc.sim",),
    ("uavmpc.plots", "uavmpc.cli", "uavmpc.sweep"),
    ("uavmpc",),  # the package's front: uavmpc/__init__.py
)
#: Modules that may import no module of ours but these.
PURE = {
    "uavmpc.model": set(),
    "uavmpc.airframe": {"uavmpc.model"},
    "uavmpc.design_inputs": {"uavmpc.model", "uavmpc.airframe"},
    "uavmpc.design": {"uavmpc.model", "uavmpc.airframe", "uavmpc.design_inputs"},
    "uavmpc.autopilot": {"uavmpc.airframe", "uavmpc.model"},
    "uavmpc.geometry": {"uavmpc.design"},
    "uavmpc.voronoi": {"uavmpc.geometry", "uavmpc.design"},
}
#: The one module that reaches the generated C.
NATIVE = "uavmpc.native"
MAX_MODULE_LINES = 500
MAX_CLASS_LINES = 300
#: Modules allowed over MAX_MODULE_LINES, each explained in docs/architecture.md.
LARGE_MODULES = {"uavmpc.solvers", "uavmpc.geometry"}
#: Classes allowed over MAX_CLASS_LINES (none), each explained in docs/architecture.md.
LARGE_CLASSES: set[str] = set()


def module_name(path: Path, root: Path = PACKAGE) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(root: Path = PACKAGE) -> dict[str, Path]:
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def imports(tree: ast.AST, name: str, known: set[str], is_package: bool) -> set[str]:
    """The modules of ``known`` that a module's source imports anywhere (top level, in a
    function, under ``TYPE_CHECKING``): ``from a import b`` counts as ``a.b`` when that is a
    module, else as ``a``; relative imports are resolved against ``name``."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                package = name.split(".") if is_package else name.split(".")[:-1]
                package = package[: len(package) - (node.level - 1)]
                base = ".".join([*package, *([base] if base else [])])
            targets = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names
            ]
        else:
            continue
        for t in targets:
            while t and t not in known:  # import a.b.c of a module a.b counts as a.b
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    mods = modules(root)
    known = set(mods)
    return {
        name: imports(ast.parse(path.read_text()), name, known, path.name == "__init__.py")
        for name, path in mods.items()
    }


def cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """A circle of imports (its modules, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state and (found := visit(node)):
            return found
    return None


def layer(name: str) -> int:
    best = max(
        (p for part in LAYERS for p in part if name == p or name.startswith(p + ".")), key=len
    )
    return next(k for k, part in enumerate(LAYERS) if best in part)


def imports_ctypes(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
        if isinstance(node, ast.ImportFrom):
            names = [node.module or ""]
        if any(n == "ctypes" or n.startswith("ctypes.") for n in names):
            return True
    return False


# --- the package ----------------------------------------------------------------------------
GRAPH = graph()


def test_there_is_no_import_circle():
    assert cycle(GRAPH) is None, " -> ".join(cycle(GRAPH))


def test_every_import_goes_down_the_layers():
    up = [
        f"{a} (layer {layer(a)}) imports {b} (layer {layer(b)})"
        for a, targets in GRAPH.items()
        for b in targets
        if layer(b) > layer(a)
    ]
    assert not up, up


def test_the_agent_knows_nothing_of_the_harness():
    harness = ("uavmpc.sim", "uavmpc.scenarios", "uavmpc.trajectory", "uavmpc.plots")
    leaks = [
        (a, b)
        for a, targets in GRAPH.items()
        if a.startswith("uavmpc.agent")
        for b in targets
        if b.startswith(harness)
    ]
    assert not leaks


def test_only_the_native_module_imports_ctypes():
    assert sorted(n for n, p in modules().items() if imports_ctypes(p)) == [NATIVE]


@pytest.mark.parametrize("name", sorted(PURE))
def test_pure_modules_import_only_what_they_may(name):
    assert GRAPH[name] <= PURE[name], GRAPH[name] - PURE[name]


def test_modules_and_classes_keep_to_the_size_limits():
    over, big = [], []
    for name, path in modules().items():
        text = path.read_text()
        if len(text.splitlines()) > MAX_MODULE_LINES and name not in LARGE_MODULES:
            over.append(f"{name}: {len(text.splitlines())} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_CLASS_LINES and f"{name}.{node.name}" not in LARGE_CLASSES:
                    big.append(f"{name}.{node.name}: {lines} lines")
    assert not over and not big, over + big


def test_every_size_exception_is_needed_and_explained():
    text = ARCHITECTURE.read_text()
    for name in LARGE_MODULES | LARGE_CLASSES:
        assert f"`{name}`" in text, f"{name} is not explained in {ARCHITECTURE.name}"
    sizes = {n: len(p.read_text().splitlines()) for n, p in modules().items()}
    assert all(sizes[n] > MAX_MODULE_LINES for n in LARGE_MODULES), "a stale exception"


# --- the checks themselves can fail ---------------------------------------------------------
def test_cycle_finds_a_circle_and_none_in_a_tree():
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_checks_see_every_kind_of_import(tmp_path):
    pkg = tmp_path / "uavmpc"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from .low import f\n")
    (pkg / "sub" / "low.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from uavmpc.high import g\n"
    )
    (pkg / "high.py").write_text(
        "def h():\n    import ctypes\n    from uavmpc.sub import low\n    return ctypes, low\n"
    )
    edges = graph(pkg)
    assert edges["uavmpc.sub"] == {"uavmpc.sub.low"}
    assert edges["uavmpc.sub.low"] == {"uavmpc.high"}
    assert edges["uavmpc.high"] == {"uavmpc.sub.low"}
    assert cycle(edges) == ["uavmpc.high", "uavmpc.sub.low", "uavmpc.high"]
    assert imports_ctypes(pkg / "high.py") and not imports_ctypes(pkg / "sub" / "low.py")
    assert layer("uavmpc.sim.simulator") > layer("uavmpc.agent.controller") > layer("uavmpc.model")
