"""The package's imports flow one way (docs/architecture.md): every ``navgym`` import, at module level or
inside a function, is read with ``ast`` and checked against the layer table; no two subpackages may
import each other, and no modules may form an import cycle at module level."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "navgym"

BASE = {"geometry", "constants", "assets", "checks"}
# unit -> the units it may import (besides itself). A unit is a top-level module or subpackage of navgym.
ALLOWED: dict[str, set[str]] = {
    "geometry": set(),
    "constants": set(),
    "checks": set(),  # config field checks (navgym/checks.py)
    "assets": set(),
    "worlds": BASE | {"robot", "slam"},  # a world from a map_server map reads it through slam.map_io
    "robot": BASE,
    "slam": BASE | {"robot"},
    "planners": BASE | {"robot", "slam"},
    "control": BASE | {"robot", "slam", "planners"},
    "sim": BASE | {"worlds", "robot", "slam"},
    "real": BASE | {"robot", "slam"},
    "replay": BASE | {"robot", "slam"},
    "scenarios": BASE | {"worlds", "robot", "slam", "planners"},  # world generators; path checks plan on rasters
    "envs": BASE | {"worlds", "robot", "slam", "planners", "control", "sim", "real", "replay"},
    "agents": BASE | {"worlds", "robot", "slam", "planners", "control", "sim", "real", "replay", "scenarios", "envs"},
    "eval": BASE
    | {"worlds", "robot", "slam", "planners", "control", "sim", "real", "replay", "scenarios", "envs", "agents"},
    "cli": BASE
    | {
        "worlds",
        "robot",
        "slam",
        "planners",
        "control",
        "sim",
        "real",
        "replay",
        "scenarios",
        "envs",
        "agents",
        "eval",
    },
}
ROOT_INIT = "__init__"  # navgym/__init__.py registers env ids by entry-point *string*: it imports nothing of ours


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ROOT_INIT


def _imports(path: Path, module: str | None = None) -> list[tuple[str, int, bool]]:
    """(imported navgym module, line, at module level) for every import in ``path`` (named ``module``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    top = {id(n) for n in tree.body}
    for node in tree.body:  # `if TYPE_CHECKING:` and try blocks at module level count as module level
        if isinstance(node, (ast.If, ast.Try)):
            top |= {id(n) for n in ast.walk(node)}
    me = module or _module_name(path)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno, id(node) in top) for a in node.names if a.name.split(".")[0] == "navgym"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            if mod.split(".")[0] == "navgym":
                out.append((mod, node.lineno, id(node) in top))
    return out


FILES = sorted(p for p in ROOT.rglob("*.py") if "__pycache__" not in p.parts)
GRAPH = {_module_name(p): _imports(p) for p in FILES}


def test_every_unit_is_in_the_layer_table() -> None:
    units = {_unit(m) for m in GRAPH} - {ROOT_INIT}
    assert units <= set(ALLOWED), f"add these to the layer table and docs/architecture.md: {units - set(ALLOWED)}"


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT.parent)))
def test_imports_run_down_the_layers(path: Path) -> None:
    me = _module_name(path)
    unit = _unit(me)
    bad = []
    for mod, line, _top in GRAPH[me]:
        target = _unit(mod)
        if unit == ROOT_INIT:
            bad.append(f"line {line}: navgym/__init__.py imports {mod} (register by entry-point string)")
        elif target not in (unit, ROOT_INIT) and target not in ALLOWED[unit]:
            bad.append(f"line {line}: {unit} may not import {target} ({mod})")
    assert not bad, "\n".join(bad)


def test_no_two_units_import_each_other() -> None:
    edges = {(_unit(m), _unit(t)) for m, imps in GRAPH.items() for t, _l, _top in imps}
    mutual = sorted((a, b) for a, b in edges if a < b and (b, a) in edges and a != b)
    assert not mutual, f"package cycles: {mutual}"


def test_no_module_level_import_cycle() -> None:
    names = set(GRAPH)

    def resolve(mod: str) -> str | None:  # `from navgym.x import y` where y is a module imports navgym.x.y too
        while mod and mod not in names:
            mod = mod.rpartition(".")[0]
        return mod or None

    adj = {
        m: {r for t, _l, top in imps if top and (r := resolve(t)) is not None and r != m and not m.startswith(r + ".")}
        for m, imps in GRAPH.items()
    }
    # Tarjan's strongly connected components; any component with more than one module is a cycle
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in adj[v]:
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
                cycles.append(sorted(comp))

    for v in sorted(adj):
        if v not in index:
            visit(v)
    assert not cycles, f"module import cycles: {cycles}"


def test_the_checker_sees_an_upward_import(tmp_path: Path) -> None:
    # the test must be able to fail: a slam module importing the simulator is caught
    f = tmp_path / "bad.py"
    f.write_text("from navgym.sim.kinematic import KinematicBackend\n")
    (mod, _line, top) = _imports(f, "navgym.slam.bad")[0]
    assert mod == "navgym.sim.kinematic" and top
    assert _unit(mod) not in ALLOWED["slam"]
