"""The import layering of docs/architecture.md, read from the source with ``ast``.

Every ``.py`` under the four packages is parsed; every import counts (module level and
inside functions, ``importlib.import_module("literal")`` too), except those under
``if TYPE_CHECKING:`` (they never run). Two checks:

- no arrow runs back up the table below (``scenarios`` at the bottom, ``trainer`` on top;
  nothing imports ``trainer``);
- no import cycle between two of our modules (a cycle makes the import order matter and
  is how a "lower" module ends up needing a "higher" one's state).

Why a test: the layering is what lets ``parking-eval --driver expert`` run without torch,
the collector run without the trainer, and a package be read alone; an import that breaks
it is one line in a diff and easy to miss in review.
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from functools import lru_cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"

# Which of our packages each package may import (besides itself). This table and the one
# in docs/architecture.md ("Packages and the import direction") must agree:
# test_the_table_is_the_documented_one checks it.
ALLOWED: dict[str, frozenset[str]] = {
    "scenarios": frozenset(),
    "controls": frozenset({"scenarios"}),
    "collector": frozenset({"scenarios", "controls"}),
    "trainer": frozenset({"scenarios", "controls", "collector"}),
}
OURS = tuple(ALLOWED)
# The trainer's rooms (docs/architecture.md, "The trainer's rooms"): which other rooms each
# may import. training is the model and its data; evaluation drives a policy; loop runs both.
ROOMS: dict[str, frozenset[str]] = {
    "trainer.training": frozenset(),
    "trainer.evaluation": frozenset({"trainer.training"}),
    "trainer.loop": frozenset({"trainer.training", "trainer.evaluation"}),
}

# The world's rooms (docs/architecture.md, "The world's rooms"): which other rooms each may
# import. The package's face (scenarios/__init__.py), scenarios.env and scenarios.cli stand on
# top, in no room; no room imports them.
WORLD_ROOMS: dict[str, frozenset[str]] = {
    "scenarios.tools": frozenset(),
    "scenarios.core": frozenset(),
    "scenarios.tasks": frozenset({"scenarios.core"}),
    "scenarios.sim": frozenset({"scenarios.tools", "scenarios.core"}),
    "scenarios.render": frozenset({"scenarios.core", "scenarios.sim"}),
}
WORLD_TOP = frozenset({"scenarios", "scenarios.env", "scenarios.cli"})
# Of a room it may import, the modules a room may use, where not all: the renderer draws a
# description (scenarios/core/drawing.py), never the pybullet world; of the simulation's room
# it needs only the EGL context, the EGL probe and the console (quiet stdout, warnings once).
WORLD_ROOM_MODULES: dict[tuple[str, str], frozenset[str]] = {
    ("scenarios.render", "scenarios.sim"): frozenset({"scenarios.sim.eglcontext",
                                                      "scenarios.sim.glprobe",
                                                      "scenarios.sim.console"}),
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources() -> dict[str, Path]:
    """module name -> file, for every module of our four packages."""
    out = {}
    for pkg in OURS:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            if "__pycache__" not in p.parts:
                out[_module_name(p)] = p
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return ((isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _imports(path: Path, module: str, modules: set[str]) -> list[tuple[str, int]]:
    """(imported module, line) for every import in ``path`` that can run."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    package = module if is_pkg else module.rpartition(".")[0]
    found: list[tuple[str, int]] = []

    def target(base: str, name: str) -> str:
        # ``from a.b import c``: the module a.b.c when there is one, else a.b itself
        sub = f"{base}.{name}" if base else name
        return sub if sub in modules else base

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.extend((a.name, node.lineno) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                up = package.split(".")
                up = up[:len(up) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.extend((target(base, a.name), node.lineno) for a in node.names)
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name)
                       and node.func.id in ("import_module", "__import__")))):
            found.append((node.args[0].value, node.lineno))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return [(m, line) for m, line in found if m.split(".")[0] in OURS]


@lru_cache(maxsize=1)
def _graph() -> tuple[dict[str, Path], dict[str, dict[str, int]]]:
    """Our modules and their import edges (importer -> {imported: first line})."""
    sources = _sources()
    names = set(sources)
    edges: dict[str, dict[str, int]] = defaultdict(dict)
    for mod, path in sources.items():
        for imported, line in _imports(path, mod, names):
            edges[mod].setdefault(imported, line)
    return sources, edges


def _where(sources: dict[str, Path], mod: str, line: int) -> str:
    return f"{sources[mod].relative_to(ROOT)}:{line}"


def test_no_import_runs_back_up_the_layers():
    sources, edges = _graph()
    bad = []
    for mod, targets in sorted(edges.items()):
        pkg = mod.split(".")[0]
        for imported, line in sorted(targets.items(), key=lambda kv: kv[1]):
            top = imported.split(".")[0]
            if top != pkg and top not in ALLOWED[pkg]:
                may = ", ".join(sorted(ALLOWED[pkg])) or "nothing of ours"
                bad.append(f"{_where(sources, mod, line)}: {pkg} imports {imported} "
                           f"({pkg} may import {may})")
    if bad:
        pytest.fail("imports against docs/architecture.md's layering:\n" + "\n".join(bad),
                    pytrace=False)


def _room(mod: str) -> str | None:
    return next((r for r in ROOMS if mod == r or mod.startswith(r + ".")), None)


def test_the_trainers_rooms_import_only_downwards():
    sources, edges = _graph()
    bad = []
    for mod, targets in sorted(edges.items()):
        room = _room(mod)
        if room is None:
            continue
        for imported, line in sorted(targets.items(), key=lambda kv: kv[1]):
            other = _room(imported)
            if other not in (None, room) and other not in ROOMS[room]:
                bad.append(f"{_where(sources, mod, line)}: {room} imports {imported}")
    if bad:
        pytest.fail("the trainer's rooms (docs/architecture.md):\n" + "\n".join(bad),
                    pytrace=False)


def _world_room(mod: str) -> str | None:
    return next((r for r in WORLD_ROOMS if mod == r or mod.startswith(r + ".")), None)


def _world_room_errors(edges: dict[str, dict[str, int]], sources: dict[str, Path]) -> list[str]:
    bad = []
    for mod, targets in sorted(edges.items()):
        room = _world_room(mod)
        if room is None:
            continue
        for imported, line in sorted(targets.items(), key=lambda kv: kv[1]):
            if imported in WORLD_TOP:
                bad.append(f"{_where(sources, mod, line)}: {room} imports {imported} (the top)")
                continue
            other = _world_room(imported)
            if imported.startswith("scenarios") and other is None:
                bad.append(f"{_where(sources, mod, line)}: {room} imports {imported} (no room)")
            elif other not in (None, room) and other not in WORLD_ROOMS[room]:
                bad.append(f"{_where(sources, mod, line)}: {room} imports {imported}")
            elif imported not in WORLD_ROOM_MODULES.get((room, other), {imported}):
                bad.append(f"{_where(sources, mod, line)}: {room} imports {imported} (of "
                           f"{other} only {', '.join(sorted(WORLD_ROOM_MODULES[room, other]))})")
    return bad


def test_the_worlds_rooms_import_only_downwards():
    sources, edges = _graph()
    unroomed = sorted(m for m in sources if m.startswith("scenarios")
                      and _world_room(m) is None and m not in WORLD_TOP)
    assert not unroomed, f"modules of scenarios/ in no room of WORLD_ROOMS: {unroomed}"
    bad = _world_room_errors(edges, sources)
    if bad:
        pytest.fail("the world's rooms (docs/architecture.md):\n" + "\n".join(bad),
                    pytrace=False)


def test_the_world_rooms_check_fails_on_an_import_up():
    """The check is not empty: an edge from core up to sim, and one from a room to the face,
    are both reported."""
    sources = {"scenarios.core.lot": Path(ROOT / "scenarios/core/lot.py"),
               "scenarios.tasks.taskspec": Path(ROOT / "scenarios/tasks/taskspec.py"),
               "scenarios.render.sensors": Path(ROOT / "scenarios/render/sensors.py")}
    edges = {"scenarios.core.lot": {"scenarios.sim.world": 3},
             "scenarios.tasks.taskspec": {"scenarios": 5, "scenarios.core.lot": 6},
             "scenarios.render.sensors": {"scenarios.sim.console": 7, "scenarios.sim.world": 8}}
    bad = _world_room_errors(edges, sources)
    assert len(bad) == 3 and "core imports scenarios.sim.world" in bad[0], bad
    assert "render imports scenarios.sim.world (of scenarios.sim only" in bad[1], bad
    assert "(the top)" in bad[2]


def _documented_world_rooms() -> dict[str, frozenset[str]]:
    text = DOC.read_text()
    section = text.split("### The world's rooms", 1)[1].split("\n#", 1)[0]
    table = {}
    for row in re.finditer(r"^\| `scenarios/(\w+)/` \|.*\| ([^|]+) \|$", section, re.M):
        cell = row.group(2).strip()
        table[f"scenarios.{row.group(1)}"] = frozenset(
            () if cell == "none" else (f"scenarios.{r}" for r in re.findall(r"`(\w+)`", cell)))
    return table


def test_the_world_rooms_table_is_the_documented_one():
    assert _documented_world_rooms() == WORLD_ROOMS


def _cycles(edges: dict[str, dict[str, int]], nodes: set[str]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, {}):
            if w not in nodes:
                continue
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
                out.append(sorted(comp))

    for v in sorted(nodes):
        if v not in index:
            strong(v)
    return sorted(out)


def _loop(edges: dict[str, dict[str, int]], comp: list[str]) -> list[str]:
    """One shortest import loop through the component's first module."""
    start, members = comp[0], set(comp)
    prev: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(edges.get(v, {})):
                if w not in members or w in prev:
                    continue
                prev[w] = v
                if w == start:
                    path = [start]
                    while path[-1] != start or len(path) == 1:
                        path.append(prev[path[-1]])
                    return path[::-1]
                nxt.append(w)
        frontier = nxt
    return comp  # unreachable for a component


def test_no_import_cycles():
    sources, edges = _graph()
    lines = []
    for comp in _cycles(edges, set(sources)):
        loop = _loop(edges, comp)
        steps = [f"{a} -> {b} ({_where(sources, a, edges[a][b])})"
                 for a, b in zip(loop, loop[1:])]
        lines.append(f"cycle of {len(comp)} module(s) {', '.join(comp)}:\n    "
                     + "\n    ".join(steps))
    if lines:
        pytest.fail("import cycles between our modules:\n" + "\n".join(lines), pytrace=False)


def _documented() -> dict[str, frozenset[str]]:
    """The "imports of ours" column of docs/architecture.md's package table."""
    text = DOC.read_text()
    section = text.split("## Packages and the import direction", 1)[1].split("\n## ", 1)[0]
    table = {}
    for row in re.finditer(r"^\| `(\w+)` \|.*\| ([^|]+) \|$", section, re.M):
        pkg, cell = row.group(1), row.group(2).strip()
        if cell == "none":
            table[pkg] = frozenset()
        elif cell == "all three":
            table[pkg] = frozenset(OURS) - {pkg}
        else:
            table[pkg] = frozenset(re.findall(r"`(\w+)`", cell))
    return table


def test_the_table_is_the_documented_one():
    assert _documented() == ALLOWED
    assert "tests/test_layering.py" in DOC.read_text()


def test_the_checks_see_the_imports():
    """The parser finds what it must: a function-level import, a from-import of a
    submodule, the package table; else the tests above would pass on nothing."""
    sources, edges = _graph()
    assert len(sources) > 50
    assert "scenarios.sim.episode" in edges["collector.session"]
    assert "collector.dataset.routefile" in edges["collector.session"]
    assert "controls.expert" in edges["collector.labels"]  # inside labelling_expert
    assert _cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}},
                   {"a", "b", "c", "d"}) == [["a", "b", "c"]]


def test_the_worlds_and_the_drivers_speak_the_core_types_not_the_runner():
    """Both worlds and the drivers import scenarios.core.types (Collision, StepResult,
    Decision, Observation, ...), never the episode runner that uses them."""
    sources, edges = _graph()
    speakers = ("scenarios.sim.world", "scenarios.sim.kinematic", "controls.drivers",
                "controls.noise", "controls.expert.driver")
    bad = [f"{_where(sources, m, edges[m]['scenarios.sim.episode'])}: {m} imports the runner"
           for m in speakers if "scenarios.sim.episode" in edges[m]]
    assert not bad, "\n".join(bad)
    assert all("scenarios.core.types" in edges[m] for m in speakers)
