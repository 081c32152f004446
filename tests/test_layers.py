"""The package's layers: every import of every module under ``orchestrator/`` (module level and
inside functions alike, read with ``ast``) goes downwards, and no modules import each other in
a circle.

The layers, bottom to top (each ``__init__.py`` states its rule):

``cosim``      FMI 2.0 co-simulation of any FMUs; imports no other layer.
``microgrid``  the test microgrid as FMUs; imports ``cosim``.
``analysis``   the analytical model, FFC design, small-signal analysis; imports ``cosim``,
               ``microgrid``.
``studies``    scenarios' runs, sweeps, reproduce, plots; imports the three below.
top            ``orchestrator``, ``orchestrator.cli``, ``orchestrator.__main__``: anything.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "orchestrator"
LAYERS = ("cosim", "microgrid", "analysis", "studies")
TOP = {"orchestrator", "orchestrator.cli", "orchestrator.__main__"}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py")) if "_built" not in p.parts}


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules that ``name`` imports anywhere in its file."""
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join(pkg + ([base] if base else []))
            # "from pkg import mod" imports the module pkg.mod; "from mod import f" imports mod
            targets = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names
            ]
        else:
            continue
        for t in targets:
            # the deepest project module the dotted name names
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


def layer(name: str) -> str | None:
    if name in TOP:
        return "top"
    parts = name.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def allowed(src: str, dst: str) -> bool:
    ls, ld = layer(src), layer(dst)
    if ls == "top":
        return True
    if ls is None or ld is None or ld == "top":
        return False
    return LAYERS.index(ld) <= LAYERS.index(ls)


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {m: imports(m, p, known) for m, p in mods.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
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
        for w in sorted(g.get(v, ())):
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

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_every_module_is_in_a_layer():
    stray = sorted(m for m in modules() if layer(m) is None)
    assert not stray, f"modules outside the layers {LAYERS} and the top: {stray}"


def test_imports_go_downwards():
    bad = sorted(
        f"{src} ({layer(src)}) imports {dst} ({layer(dst)})"
        for src, dsts in graph().items()
        for dst in dsts
        if not allowed(src, dst)
    )
    assert not bad, "imports against the layer rules:\n" + "\n".join(bad)


def test_no_import_circles():
    found = cycles(graph())
    assert not found, "modules that import each other in a circle:\n" + "\n".join(
        " <-> ".join(c) for c in found
    )


@pytest.mark.parametrize("pkg", LAYERS)
def test_each_layer_states_its_rule(pkg):
    init = ROOT / pkg / "__init__.py"
    assert init.is_file(), f"orchestrator/{pkg}/__init__.py is missing"
    doc = ast.get_docstring(ast.parse(init.read_text())) or ""
    assert "import" in doc, f"orchestrator/{pkg}/__init__.py does not say what it may import"


def test_the_checker_sees_a_circle_and_an_upward_import():
    """The checker itself: a made-up graph with a circle and a cosim -> microgrid import."""
    g = {
        "orchestrator.cosim.a": {"orchestrator.microgrid.b"},
        "orchestrator.microgrid.b": {"orchestrator.cosim.a"},
        "orchestrator.studies.c": set(),
    }
    assert cycles(g) == [["orchestrator.cosim.a", "orchestrator.microgrid.b"]]
    assert not allowed("orchestrator.cosim.a", "orchestrator.microgrid.b")
    assert allowed("orchestrator.studies.c", "orchestrator.cosim.a")
    assert allowed("orchestrator.cli", "orchestrator.studies.c")
