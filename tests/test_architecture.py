"""The house rules of the import graph, read from the source with ``ast`` (nothing is imported).

Layers, lowest first: ``eventbot`` (the core) <- ``tracker`` <- ``perception`` <- ``sim`` <- ``behaviors``; the ROS
adapters (``perception/ros``, ``behaviors/ros``) sit on top, and nothing outside them imports them; nothing imports
``benchmarks`` or ``tests``; in ``behaviors`` only the composition root (``behaviors/session.py``) imports ``sim``;
and no module imports itself through others (no cycle), counting imports inside functions too.

``python tests/test_architecture.py ROOT`` checks another tree (e.g. an older checkout) and prints what it breaks.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("eventbot", "tracker", "perception", "sim", "behaviors")
#: what each layer may import from the project (besides itself)
ALLOWED = {
    "eventbot": set(),
    "tracker": {"eventbot"},
    "perception": {"eventbot", "tracker"},
    "sim": {"eventbot", "tracker", "perception"},
    "behaviors": {"eventbot", "tracker", "perception", "sim"},
    "perception.ros": {"eventbot", "tracker", "perception", "perception.ros"},
    "behaviors.ros": {
        "eventbot",
        "tracker",
        "perception",
        "perception.ros",
        "sim",
        "behaviors",
        "behaviors.ros",
    },
}
COMPOSITION_ROOT = "behaviors.session"


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(root: Path, path: Path) -> set[str]:
    """Every project module ``path`` imports, at the top or inside functions (absolute and relative)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    me = module_name(root, path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)  # `from pkg import module`
    return {m for m in out if m.split(".")[0] in PACKAGES + ("benchmarks", "tests")}


def graph(root: Path) -> dict[str, set[str]]:
    files = [f for pkg in PACKAGES if (root / pkg).is_dir() for f in (root / pkg).rglob("*.py")]
    mods = {module_name(root, f): f for f in files}
    g = {}
    for name, f in mods.items():
        deps = set()
        for m in imports_of(root, f):
            while m and m not in mods:  # `from pkg.mod import name`: the module is the longest known prefix
                m = m.rpartition(".")[0]
            if m and m != name:
                deps.add(m)
        g[name] = deps
    return g


def layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) > 1 and parts[1] == "ros":
        return f"{parts[0]}.ros"
    return parts[0]


def arrows_against_the_direction(g: dict[str, set[str]]) -> list[str]:
    bad = []
    for mod, deps in g.items():
        mine = layer(mod)
        for d in deps:
            theirs = layer(d)
            if theirs == mine:
                continue
            if theirs not in ALLOWED.get(mine, set()):
                bad.append(f"{mod} -> {d}")
            elif mine == "behaviors" and theirs == "sim" and mod != COMPOSITION_ROOT:
                bad.append(f"{mod} -> {d} (only {COMPOSITION_ROOT} builds the simulator)")
    return sorted(bad)


def package_of(module: str, g: dict[str, set[str]]) -> str:
    return module if any(m.startswith(module + ".") for m in g) else module.rpartition(".")[0]


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan). An import of a package's ``__init__``
    by its own submodules is not counted: the package re-exports its modules, as Python's own do."""
    edges = {
        m: {d for d in deps if not (d == package_of(m, g) or m.startswith(d + "."))} for m, deps in g.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def violations(root: Path) -> list[str]:
    g = graph(root)
    out = arrows_against_the_direction(g)
    out += [f"import cycle: {' <-> '.join(c)}" for c in cycles(g)]
    out += [
        f"{m} imports {d}"
        for m, deps in g.items()
        for d in deps
        if d.split(".")[0] in ("benchmarks", "tests")
    ]
    return out


def long_functions(root: Path, limit: int = 80) -> list[str]:
    """Functions longer than ``limit`` lines, numba kernels (``@njit`` / ``@jit``) aside."""
    out = []
    for pkg in PACKAGES + ("benchmarks",):
        for f in sorted((root / pkg).rglob("*.py")) if (root / pkg).is_dir() else []:
            for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    kernel = any("jit" in ast.unparse(d) for d in node.decorator_list)
                    n = node.end_lineno - node.lineno + 1
                    if n > limit and not kernel:
                        out.append(f"{f.relative_to(root)}:{node.lineno} {node.name} ({n} lines)")
    return out


# ---------------------------------------------------------------------------------------------------- tests
def test_the_import_graph_follows_the_layers():
    assert violations(ROOT) == []


def test_no_function_is_over_80_lines():
    assert long_functions(ROOT) == []


def test_the_checker_sees_a_cycle_and_an_arrow_against_the_direction(tmp_path):
    (tmp_path / "tracker").mkdir()
    (tmp_path / "behaviors").mkdir()
    (tmp_path / "sim").mkdir()
    (tmp_path / "tracker" / "a.py").write_text("def f():\n    from tracker.b import g\n")
    (tmp_path / "tracker" / "b.py").write_text("from tracker import a\n")
    (tmp_path / "tracker" / "c.py").write_text("import behaviors.nodes\n")
    (tmp_path / "behaviors" / "nodes.py").write_text("from sim.world import World\n")
    (tmp_path / "sim" / "world.py").write_text("class World: ...\n")
    found = violations(tmp_path)
    assert "import cycle: tracker.a <-> tracker.b" in found
    assert "tracker.c -> behaviors.nodes" in found
    assert any(v.startswith("behaviors.nodes -> sim.world") for v in found)


def test_the_graph_reads_relative_and_lazy_imports(tmp_path):
    (tmp_path / "perception" / "aruco").mkdir(parents=True)
    (tmp_path / "perception" / "aruco" / "__init__.py").write_text("from .detector import Detector\n")
    (tmp_path / "perception" / "aruco" / "detector.py").write_text(
        "class Detector:\n    def f(self):\n        from ..ros import node\n"
    )
    (tmp_path / "perception" / "ros").mkdir()
    (tmp_path / "perception" / "ros" / "node.py").write_text("")
    g = graph(tmp_path)
    assert g["perception.aruco"] == {"perception.aruco.detector"}
    assert g["perception.aruco.detector"] == {"perception.ros.node"}
    assert violations(tmp_path) == ["perception.aruco.detector -> perception.ros.node"]


if __name__ == "__main__":
    tree = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT
    found = violations(tree) + [f"function over 80 lines: {f}" for f in long_functions(tree)]
    print("\n".join(found) or "no violations")
    sys.exit(1 if found else 0)
