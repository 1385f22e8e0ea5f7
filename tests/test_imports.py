"""Data flows one way, statically: no import cycle between the project's modules (function-level imports
included), ``identification`` imports nothing of ``benchmark``/``learners``/``reports``, ``learners`` nothing of
``benchmark``/``reports``. Read with :mod:`ast` from the source, nothing is imported; the last test imports the
linear predictors and the config in a fresh interpreter and finds no torch there."""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("identification", "learners", "benchmark", "reports")
#: package -> packages of the project it must never import
FORBIDDEN = {"identification": ("benchmark", "learners", "reports"), "learners": ("benchmark", "reports")}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def modules() -> dict[str, Path]:
    return {_module_name(f): f for p in PACKAGES for f in sorted((REPO / p).rglob("*.py"))
            if "__pycache__" not in f.parts}


def _resolve(name: str, mods: dict[str, Path]) -> str | None:
    """The project module an imported dotted name lives in (``a.b.c`` -> ``a.b`` when ``c`` is an attribute)."""
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str, path: Path, mods: dict[str, Path]) -> dict[str, int]:
    """Project modules imported anywhere in ``path`` (module level, in functions, under ``if TYPE_CHECKING``)
    -> the first line importing each."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: dict[str, int] = {}
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            # ``from a import b``: b is a submodule when a.b is one, else an attribute of a
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
        for t in targets:
            r = _resolve(t, mods)
            if r is not None and r != module:
                out.setdefault(r, node.lineno)
    return out


@cache
def graph() -> dict[str, dict[str, int]]:
    mods = modules()
    return {m: imports_of(m, p, mods) for m, p in mods.items()}


def cycles(g: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for root in g:
        if root in index:
            continue
        work = [(root, iter(g[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(g[w])))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def _describe(comp: list[str], g: dict[str, dict[str, int]]) -> str:
    members = set(comp)
    edges = [f"{a} -> {b} ({modules()[a].relative_to(REPO)}:{line})" for a in comp
             for b, line in sorted(g[a].items()) if b in members]
    return f"{len(comp)} modules: " + "; ".join(edges)


def test_the_checker_finds_cycles_of_any_length_and_function_level_imports(tmp_path) -> None:
    """The oracle: a hand-made package with a 3-cycle through a function-level import, a relative import and an
    acyclic branch."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg import b\n")
    (pkg / "b.py").write_text("def f():\n    from .c import X\n    return X\n")
    (pkg / "c.py").write_text("import pkg.a\nX = 1\n")
    (pkg / "d.py").write_text("from pkg.a import thing\n")
    mods = {("pkg." + p.stem if p.stem != "__init__" else "pkg"): p for p in sorted(pkg.glob("*.py"))}
    g = {m: imports_of(m, p, mods) for m, p in mods.items()}
    assert g["pkg.b"] == {"pkg.c": 2}  # relative, inside a function
    assert cycles(g) == [["pkg.a", "pkg.b", "pkg.c"]]
    assert "pkg.a" in g["pkg.d"] and "pkg.d" not in {x for c in cycles(g) for x in c}
    g["pkg.c"] = {}
    assert cycles(g) == []


def test_no_import_cycles() -> None:
    g = graph()
    assert len(g) > 50  # every module was read
    found = cycles(g)
    assert not found, "import cycles:\n" + "\n".join(_describe(c, g) for c in found)


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_lower_layers_import_nothing_of_later_ones(package: str) -> None:
    bad = [f"{m} imports {o} ({modules()[m].relative_to(REPO)}:{line})" for m, out in sorted(graph().items())
           if m.split(".")[0] == package for o, line in sorted(out.items()) if o.split(".")[0] in FORBIDDEN[package]]
    assert not bad, "\n".join(bad)


def test_the_linear_predictors_and_the_config_need_no_torch() -> None:
    """ARX, persistence, the ridge solver, the config and the dataset plugins run without importing torch (a
    fresh interpreter, so nothing another test imported counts)."""
    import subprocess
    import sys

    code = ("import sys, learners.arx, learners.persistence, learners.linear, learners.scaling, benchmark.config, "
            "benchmark.datasets; print(sorted(m for m in sys.modules if m == 'torch' or m.startswith('torch.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=REPO)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
