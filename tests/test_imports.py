"""The layering: no import cycle among pdt's modules.

Every module under src/pdt is parsed (not imported) and each of its imports of a pdt module is an
edge, function-local imports included: a cycle closed inside a function still means two modules
that each need the other. `from pdt.a import b` is an edge to pdt.a.b when that is a module, else to
pdt.a. Importing a module also runs its packages' __init__; those implicit edges are not counted
(a package's __init__ re-exporting its own submodules is not a cycle).
"""
from __future__ import annotations

import ast
import pkgutil
from pathlib import Path

import pdt

ROOT = Path(pdt.__file__).parent


def _modules() -> dict[str, Path]:
    found = {"pdt": ROOT / "__init__.py"}
    for info in pkgutil.walk_packages([str(ROOT)], prefix="pdt."):
        rel = Path(*info.name.split(".")[1:])
        path = ROOT / rel / "__init__.py" if info.ispkg else (ROOT / rel).with_suffix(".py")
        if path.is_file():
            found[info.name] = path
    return found


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The pdt modules that module `name` imports, anywhere in its body."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()

    def add(target: str) -> None:
        while target and target not in modules:  # pdt.a.b.Name -> pdt.a.b
            target = target.rpartition(".")[0]
        if target and target != name:
            out.add(target)

    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "pdt" or alias.name.startswith("pdt."):
                    add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            if source != "pdt" and not source.startswith("pdt."):
                continue
            for alias in node.names:
                full = f"{source}.{alias.name}"
                add(full if full in modules else source)
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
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
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _path_in(comp: list[str], graph: dict[str, set[str]]) -> str:
    """One concrete cycle through the component's first module, for the failure message."""
    start, members = comp[0], set(comp)
    prev: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(prev[path[-1]])
                    return " -> ".join([start] + path[::-1][1:] + [start])
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return " <-> ".join(comp)


def import_graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def test_the_walk_sees_the_package():
    graph = import_graph()
    assert len(graph) > 50 and "pdt.api" in graph and "pdt.geometry.io" in graph
    assert "pdt.geometry.io" in graph["pdt.api"], "a top-level import is an edge"


def test_the_walk_sees_function_local_and_relative_imports(tmp_path):
    modules = {"pdt": Path(), "pdt.a": Path(), "pdt.a.b": Path(), "pdt.c": Path()}
    probe = tmp_path / "x.py"
    probe.write_text("def f():\n    from pdt.c import thing\n    from . import b\n    import pdt.a.b.y\n",
                     encoding="utf-8")
    assert _imports("pdt.a.x", probe, modules) == {"pdt.c", "pdt.a.b"}
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_among_pdt_modules():
    graph = import_graph()
    cycles = _cycles(graph)
    assert not cycles, "import cycles among pdt's modules:\n" + "\n".join(_path_in(c, graph) for c in cycles)


def test_no_source_file_over_400_lines_and_a_short_dit():
    """The size bars of the layout: every module under src/pdt at most 400 lines, the DiT at most 150."""
    long = {str(p.relative_to(ROOT)): n for p in ROOT.rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 400}
    assert not long, long
    assert len((ROOT / "models" / "dit.py").read_text(encoding="utf-8").splitlines()) <= 150


def test_each_verb_is_its_own_module_over_the_api():
    """`pdt.cli` holds one module per verb, each with `add_parser` and a main it registers; the
    single-shape verbs' mains call `pdt.api` and no application module directly."""
    import argparse

    from pdt import cli

    sub = argparse.ArgumentParser().add_subparsers()
    for verb in cli.VERBS:
        verb.add_parser(sub)
    assert sorted(sub.choices) == sorted(m.__name__.rsplit(".", 1)[1] for m in cli.VERBS)
    graph = import_graph()
    for name in ("train", "sample", "remesh", "rig", "lines", "view", "export", "render"):
        deps = graph[f"pdt.cli.{name}"]
        assert "pdt.api" in deps, name
        assert not deps & {m for m in graph if m.endswith(".app") or m.startswith("pdt.viz")}, (name, deps)
