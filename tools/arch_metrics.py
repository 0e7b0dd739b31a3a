"""Structural figures of the source tree, computed from the AST (issue 13's before/after numbers).

    python tools/arch_metrics.py [ROOT]          # ROOT: a checkout (default: this one)

Prints: the longest classes and functions (lines), modules per folder, import edges between
folders, import circles (strongly connected components of the module graph, lazy and
TYPE_CHECKING imports included), and every ``hasattr``/``getattr``/``setattr`` call with its line
so a reader can judge which of them probe a capability. Not part of the test suite.
"""

from __future__ import annotations

import ast
import sys
from collections import Counter, defaultdict
from pathlib import Path

PACKAGES = ("agc_rt", "drivers", "sim_backend")
REFLECTION = ("hasattr", "getattr", "setattr")


def module_files(root: Path) -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            rel = path.relative_to(root).with_suffix("")
            out[".".join(p for p in rel.parts if p != "__init__")] = path
    return out


def folder_of(name: str, modules: dict[str, Path]) -> str:
    """The package a module lives in (``agc_rt.cycle`` for ``agc_rt.cycle.loop``)."""
    if modules[name].name == "__init__.py":
        return name
    return name.rpartition(".")[0] or name


def resolve_import(target: str, modules: dict[str, Path]) -> str | None:
    """The project module an import names (``from a.b import c``: ``a.b.c`` if a module)."""
    while target and target not in modules:
        target = target.rpartition(".")[0]
    return target or None


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names] + [base]
        else:
            continue
        for n in names:
            hit = resolve_import(n, modules)
            if hit and hit != name:
                found.add(hit)
    return found


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def spans(path: Path) -> list[tuple[str, str, int]]:
    """(kind, qualified name, lines) of every class and function."""
    tree = ast.parse(path.read_text())
    out = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                kind = "class" if isinstance(child, ast.ClassDef) else "function"
                qual = f"{prefix}{child.name}"
                out.append((kind, qual, child.end_lineno - child.lineno + 1))
                walk(child, qual + ".")
            else:
                walk(child, prefix)

    walk(tree, "")
    return out


def reflection_calls(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text())
    lines = path.read_text().splitlines()
    return [(n.lineno, lines[n.lineno - 1].strip()) for n in ast.walk(tree)
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in REFLECTION]


def main(root: Path) -> None:
    modules = module_files(root)
    graph = {name: imports_of(name, path, modules) for name, path in modules.items()}

    all_spans = [(k, f"{name}:{q}", n) for name, path in modules.items() for k, q, n in spans(path)]
    for kind in ("class", "function"):
        top = sorted((s for s in all_spans if s[0] == kind), key=lambda s: -s[2])[:5]
        print(f"longest {kind}es:" if kind == "class" else f"longest {kind}s:")
        for _, q, n in top:
            print(f"  {n:5d}  {q}")

    per_folder = Counter(folder_of(m, modules) for m in modules
                         if modules[m].name != "__init__.py" or len(m.split(".")) == 1)
    print(f"modules per folder ({len(modules)} modules, __init__ files included in the total):")
    for folder, count in sorted(per_folder.items()):
        print(f"  {count:3d}  {folder}")

    edges: Counter[tuple[str, str]] = Counter()
    for src, targets in graph.items():
        for dst in targets:
            a, b = folder_of(src, modules), folder_of(dst, modules)
            if a != b:
                edges[(a, b)] += 1
    print(f"import edges between folders: {sum(edges.values())} module edges "
          f"over {len(edges)} folder pairs")
    for (a, b), n in sorted(edges.items()):
        print(f"  {n:3d}  {a} -> {b}")

    found = circles(graph)
    print(f"import circles: {len(found)}")
    for comp in found:
        print("  " + " <-> ".join(comp))

    by_file = defaultdict(list)
    for name, path in modules.items():
        for line, text in reflection_calls(path):
            by_file[path.relative_to(root)].append((line, text))
    total = sum(len(v) for v in by_file.values())
    print(f"hasattr/getattr/setattr calls: {total} (judge each: capability probe or not)")
    for path, calls in sorted(by_file.items()):
        for line, text in calls:
            print(f"  {path}:{line}: {text[:110]}")


if __name__ == "__main__":
    main(Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else Path(__file__).resolve().parents[1])
