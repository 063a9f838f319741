"""The import graph of the source tree (parsed with ``ast``, lazy imports inside functions
included) keeps the layering of docs/ARCHITECTURE.md:

* ``network/`` and ``graphs/`` import nothing of ``hybrid``;
* ``hybrid.engine`` imports nothing of ``hybrid.pipeline``, ``hybrid.train`` or ``hybrid.cli``;
* the plug-ins (``hybrid.front_ends``, ``hybrid.sources``) import nothing of them either, and
  the engine imports no front end by name (the commands choose one);
* no import cycle between the parts of ``hybrid`` (its subpackages and top-level modules);
* no module imports a ``_private`` name of another module.

``RACI_LAYERING_ROOT`` points the test at another checkout (to see it fail on an older tree).
"""
from __future__ import annotations

import ast
import os
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(os.environ.get("RACI_LAYERING_ROOT", Path(__file__).resolve().parents[1]))
TOP_PACKAGES = ("hybrid", "network", "graphs")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for top in TOP_PACKAGES:
        for path in sorted((ROOT / top).rglob("*.py")):
            out[_module_name(path)] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _imports(name: str) -> list[tuple[str, str | None, int]]:
    """``(module, imported name or None, line)`` of every import statement of module ``name``;
    ``from a import b`` gives ``(a.b, None)`` when ``a.b`` is a module, else ``(a, b)``."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"), str(MODULES[name]))
    package = name if _is_package(name) else name.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub, None, node.lineno) if sub in MODULES else (base, a.name, node.lineno))
    return out


def _project(target: str) -> str | None:
    """The project module ``target`` names (its longest known prefix), or None (third party)."""
    parts = target.split(".")
    for n in range(len(parts), 0, -1):
        cand = ".".join(parts[:n])
        if cand in MODULES:
            return cand
    return None


def _is_section(module: str) -> bool:
    parts = module.split(".")
    return len(parts) == 3 and parts[0] == "hybrid" and parts[2] == "config"


def _section_closure() -> dict[str, str]:
    """``{module: section}``: each subpackage's settings section (``hybrid.<sub>.config``, which
    ``hybrid/config.py`` composes) with the modules of its own subpackage it imports,
    transitively. Such a group is a node of its own in the package graph."""
    out: dict[str, str] = {}
    for section in (m for m in MODULES if _is_section(m)):
        package, todo = section.rpartition(".")[0], [section]
        while todo:
            mod = todo.pop()
            if mod in out:
                continue
            out[mod] = section
            todo += [t for imp, _, _ in _imports(mod) if (t := _project(imp)) is not None
                     and t.startswith(package + ".")]
    return out


def _part(module: str, sections: dict[str, str]) -> str:
    """The node of the package graph: ``hybrid.<subpackage>``, a top-level ``hybrid.<module>``,
    a settings section (:func:`_section_closure`), ``hybrid`` itself, ``network`` or
    ``graphs``."""
    parts = module.split(".")
    if parts[0] != "hybrid":
        return parts[0]
    return sections.get(module, ".".join(parts[:2]))


def _edges() -> list[tuple[str, str, int]]:
    return [(name, target, line) for name in MODULES for imp, _, line in _imports(name)
            if (target := _project(imp)) is not None]


def _violations(sources: tuple[str, ...], forbidden: tuple[str, ...]) -> list[str]:
    def under(mod: str, roots: tuple[str, ...]) -> bool:
        return any(mod == r or mod.startswith(r + ".") for r in roots)

    return [f"{MODULES[src].relative_to(ROOT)}:{line} imports {dst}"
            for src, dst, line in _edges() if under(src, sources) and under(dst, forbidden)]


def test_network_and_graphs_import_nothing_of_hybrid():
    assert not _violations(("network", "graphs"), ("hybrid",))


def test_the_engine_imports_no_command_training_or_cli():
    assert any(m.startswith("hybrid.engine.") for m in MODULES), "no hybrid/engine/ package"
    assert not _violations(("hybrid.engine",), ("hybrid.pipeline", "hybrid.train", "hybrid.cli"))


def test_front_ends_and_sources_import_no_command_training_or_cli():
    assert any(m.startswith("hybrid.front_ends.") for m in MODULES), "no hybrid/front_ends/ package"
    assert not _violations(("hybrid.front_ends", "hybrid.sources"),
                           ("hybrid.pipeline", "hybrid.train", "hybrid.cli"))
    assert not _violations(("hybrid.engine",), ("hybrid.front_ends",))


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_between_the_parts_of_hybrid():
    graph: dict[str, set[str]] = defaultdict(set)
    why: dict[tuple[str, str], str] = {}
    sections = _section_closure()
    assert "hybrid.train.config" in set(sections.values())
    for src, dst, line in _edges():
        a, b = _part(src, sections), _part(dst, sections)
        if a != b and "hybrid" not in (a, b):  # the root package only re-exports, lazily
            graph[a].add(b)
            graph[b]
            why.setdefault((a, b), f"{MODULES[src].relative_to(ROOT)}:{line} imports {dst}")
    cycles = _cycles(graph)
    detail = [[why[(a, b)] for a in c for b in c if (a, b) in why] for c in cycles]
    assert not cycles, detail


def test_no_module_imports_a_private_name_of_another():
    bad = [f"{MODULES[name].relative_to(ROOT)}:{line} imports {imp}.{attr}"
           for name in MODULES for imp, attr, line in _imports(name)
           if attr is not None and attr.startswith("_") and not attr.startswith("__")
           and _project(imp) is not None and _project(imp) != name]
    assert not bad


def test_the_parser_sees_the_imports():
    """The parser itself: the top-level imports of hybrid/cli/__init__.py and the lazy ones
    (inside functions) of hybrid/cli/commands.py are all found."""
    targets = {_project(imp) for imp, _, _ in _imports("hybrid.cli")}
    assert {"hybrid.errors", "hybrid.cli.parser"} <= targets
    targets = {_project(imp) for imp, _, _ in _imports("hybrid.cli.commands")}
    assert {"hybrid.cli.args", "hybrid.pipeline.run_sequence", "hybrid.pipeline.evaluate"} <= targets
