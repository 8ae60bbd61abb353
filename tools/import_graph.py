"""The package's internal import graph, its cycles, and the layer rules it must keep.

Run ``python tools/import_graph.py [SRC_DIR]`` to print the graph between subpackages (one
line per edge, with the modules that make it) and any cycle between modules.  Imports inside
functions count too: a deferred import is still a dependency, and hiding a cycle behind one is
what this check exists to catch.  Only imports under ``if TYPE_CHECKING:`` are left out: they
never run, they only name types for annotations.  ``tests/test_architecture.py`` runs the same functions.
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

PACKAGE = "davinci_fluids"


def module_name(path: Path, root: Path) -> str:
    """Dotted module name of a source file below ``root`` (the folder holding the package)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def module_imports(src_root: Path) -> dict[str, set[str]]:
    """Module → the package modules it imports (resolved to existing modules)."""
    files = sorted((src_root / PACKAGE).rglob("*.py"))
    names = {module_name(f, src_root): f for f in files}
    graph: dict[str, set[str]] = {}
    for name, path in names.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_pkg = path.name == "__init__.py"
        deps: set[str] = set()
        type_only = {
            id(n)
            for block in ast.walk(tree)
            if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test)
            for stmt in block.body
            for n in ast.walk(stmt)
        }
        for node in ast.walk(tree):
            if id(node) in type_only:
                continue
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = name.split(".") if is_pkg else name.split(".")[:-1]
                    anchor = anchor[: len(anchor) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                # the longest prefix that is a module of the package
                while t and t not in names:
                    t = t.rpartition(".")[0]
                if t and t != name and t.startswith(PACKAGE):
                    deps.add(t)
        graph[name] = deps
    return graph


def _strip_packages(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """Drop edges to a package's ``__init__`` that only re-exports (a facade, not a layer)."""
    return {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    graph = _strip_packages(graph)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def layer(module: str) -> str:
    """The subpackage (or top-level module) a module belongs to."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "<root>"


def layer_edges(graph: dict[str, set[str]]) -> dict[tuple[str, str], set[str]]:
    """(from layer, to layer) → the module pairs that make the edge."""
    edges: dict[tuple[str, str], set[str]] = defaultdict(set)
    for m, deps in graph.items():
        for d in deps:
            a, b = layer(m), layer(d)
            if a != b:
                edges[(a, b)].add(
                    f"{m.removeprefix(PACKAGE + '.')} -> {d.removeprefix(PACKAGE + '.')}"
                )
    return dict(edges)


def main(argv: list[str]) -> int:
    src = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[1] / "src"
    graph = module_imports(src)
    for (a, b), pairs in sorted(layer_edges(graph).items()):
        print(f"{a} -> {b}: {len(pairs)} import(s)")
    found = cycles(graph)
    print(f"module cycles: {len(found)}")
    for comp in found:
        print("  " + " <-> ".join(c.removeprefix(PACKAGE + ".") for c in comp))
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
