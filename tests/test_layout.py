"""The house has one-way flow: no import circle among softstart's modules, and a lazy import (inside a function)
says why beside it."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "softstart"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(path: Path, node: ast.ImportFrom | ast.Import) -> list[str]:
    """The softstart modules an import statement names (``from .x import y``: x, and x.y if that is a module)."""
    here = module_name(path).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.startswith("softstart")]
    if node.level == 0:
        base = node.module or ""
        if not base.startswith("softstart"):
            return []
    else:
        base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else []))
    subs = [f"{base}.{a.name}" for a in node.names
            if (SRC.parent / Path(*f"{base}.{a.name}".split("."))).with_suffix(".py").exists()
            or (SRC.parent / Path(*f"{base}.{a.name}".split("."))).is_dir()]
    # ``from . import ocp`` depends on the module softstart.ocp, not on the package face that runs first
    return subs + ([base] if len(subs) < len(node.names) else [])


def graph():
    """{module: {modules it imports at its top level}}, and [(module, line, text)] of the imports inside functions."""
    edges, lazy = {}, []
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        name = module_name(path)
        edges[name] = set()
        lines = path.read_text(encoding="utf-8").splitlines()
        for node in tree.body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                edges[name] |= {m for m in imported(path, node) if m != name}
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)) and imported(path, node):
                        lazy.append((name, node.lineno, lines[node.lineno - 1]))
    return edges, lazy


def test_no_import_circle():
    edges, _ = graph()
    state, path = {}, []

    def visit(m):
        state[m] = "open"
        path.append(m)
        for n in sorted(edges.get(m, ())):
            if state.get(n) == "open":
                raise AssertionError("import circle: " + " -> ".join(path[path.index(n):] + [n]))
            if n in edges and n not in state:
                visit(n)
        path.pop()
        state[m] = "done"

    for m in sorted(edges):
        if m not in state:
            visit(m)


def test_lazy_imports_say_why():
    """The command line imports each command's study when it runs (a quick start-up); anywhere else an import
    inside a function carries its reason beside it."""
    _, lazy = graph()
    for name, line, text in lazy:
        if name != "softstart.cli":
            assert "#" in text, f"{name}:{line}: a lazy import without its reason beside it: {text.strip()}"


def test_the_problem_and_the_solvers_import_no_study():
    edges, _ = graph()
    for low in ("softstart.problem", "softstart.starts", "softstart.comparison", "softstart.ocp.single",
                "softstart.simulation"):
        assert not any(m.startswith("softstart.studies") for m in edges[low]), low
    studies = [m for m in edges if m.startswith("softstart.studies.")]
    for m in studies:
        others = {n for n in edges[m] if n.startswith("softstart.studies.") and n != m}
        assert not others, f"{m} imports the studies {sorted(others)}"
