"""The package's import graph (issue 13): no module imports itself back through others, whether
at module level or inside a function (a deferred import that dodges a circle is still one), and
rclpy only in ``nodes/``. Read from the source with ``ast``, nothing is imported."""

from __future__ import annotations

import ast
from pathlib import Path

import fivesix_tracking

ROOT = Path(fivesix_tracking.__file__).resolve().parent
PACKAGE = "fivesix_tracking"

#: outside nodes/ these may import rclpy inside a function, and why. demo.py runs the live graph
#: in-process (``fivesix demo``): it belongs with the nodes (reported for issue 13's nodes half).
RCLPY_ALLOWED = {"fivesix_tracking.demo": "runs the live graph in-process (fivesix demo)"}


def module_name(path: Path) -> str:
    """``fivesix_tracking.a.b`` of ``ROOT/a/b.py`` (a package's ``__init__.py`` is the package)."""
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    """Every module of the package, by dotted name."""
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _resolve(mod: str, is_pkg: bool, level: int, target: str | None) -> str:
    """The absolute name of ``from <level dots><target> import ...`` in module ``mod``."""
    if level == 0:
        return target or ""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def imports(mod: str, path: Path, known: set[str]) -> list[tuple[str, int, bool]]:
    """(imported module, line, inside a function) for every import in ``path``: the package's own
    modules only (``from pkg import name`` counts as the submodule ``pkg.name`` when one exists,
    else as ``pkg``), plus external top-level names (e.g. ``rclpy``) as they are."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    out: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, in_func: bool) -> None:
        for child in ast.iter_child_nodes(node):
            deeper = in_func or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for a in child.names:
                    out.append((a.name, child.lineno, in_func))
            elif isinstance(child, ast.ImportFrom):
                base = _resolve(mod, is_pkg, child.level, child.module)
                for a in child.names:
                    sub = f"{base}.{a.name}"
                    out.append((sub if sub in known else base, child.lineno, in_func))
            visit(child, deeper)

    visit(tree, False)
    return out


def _graph() -> tuple[dict[str, set[str]], dict[str, list[tuple[str, int, bool]]]]:
    mods = modules()
    known = set(mods)
    raw = {m: imports(m, p, known) for m, p in mods.items()}
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, imps in raw.items():
        for target, _, _ in imps:
            if target in known and target != m:
                graph[m].add(target)
    # importing a.b.c runs a/__init__ and a/b/__init__ first: the parents are imported too
    for m in list(graph):
        for t in list(graph[m]):
            parts = t.split(".")
            for k in range(2, len(parts)):
                parent = ".".join(parts[:k])
                if parent in known and parent != m and not m.startswith(parent + "."):
                    graph[m].add(parent)
    return graph, raw


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each as the
    shortest cycle through its first member (a path that returns to its start), then the rest
    of the component's members after a ``|``; sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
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
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    cycles = []
    for comp in comps:
        members = set(comp)
        start = comp[0]
        # shortest path back to the start inside the component (breadth first)
        prev: dict[str, str] = {}
        frontier, seen, end = [start], {start}, None
        while frontier and end is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & members):
                    if w == start:
                        end = v
                        break
                    if w not in seen:
                        seen.add(w)
                        prev[w] = v
                        nxt.append(w)
                if end is not None:
                    break
            frontier = nxt
        path = [start]
        v = end
        while v is not None and v != start:
            path.insert(1, v)
            v = prev.get(v)
        rest = sorted(members - set(path))
        cycles.append(path + [start] + (["|"] + rest if rest else []))
    return sorted(cycles)


def test_find_cycles_names_a_cycle():
    """The checker itself: a circle of three is found and named; a tree is not a circle."""
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []


def test_resolve_relative_imports():
    assert _resolve("fivesix_tracking.tracker.torso.state", False, 3, "joints") == "fivesix_tracking.joints"
    assert _resolve("fivesix_tracking.tracker", True, 1, "config") == "fivesix_tracking.tracker.config"
    assert _resolve("fivesix_tracking.tracker.config", False, 1, None) == "fivesix_tracking.tracker"


def test_no_import_cycle():
    """Module-level and function-level imports together form no circle."""
    graph, _ = _graph()
    assert len(graph) > 50  # the walk found the package
    cycles = find_cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(_describe(c) for c in cycles)


def _describe(cycle: list[str]) -> str:
    """``a -> b -> a`` (with the component's other members in brackets)."""
    k = cycle.index("|") if "|" in cycle else len(cycle)
    rest = cycle[k + 1:]
    return " -> ".join(cycle[:k]) + (f" (same circle: {', '.join(rest)})" if rest else "")


def test_rclpy_only_in_nodes():
    """The core never imports rclpy (DESIGN): only ``nodes/``, and the allowed function-level uses."""
    _, raw = _graph()
    bad = []
    for m, imps in raw.items():
        if m.startswith(f"{PACKAGE}.nodes"):
            continue
        for target, line, in_func in imps:
            if target.split(".")[0] != "rclpy":
                continue
            if in_func and m in RCLPY_ALLOWED:
                continue
            bad.append(f"{m}:{line}")
    assert not bad, "rclpy imported outside nodes/: " + ", ".join(bad)
