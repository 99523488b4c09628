"""The project's import graph: no cycle, dependencies one way, the heavy libraries where they belong.

Every ``import`` of every module of plant/, vision/, calibration/ and servo/ counts, at module
level or inside a function (an import at call time is still a dependency); only imports under
``if TYPE_CHECKING:`` do not. ``from pkg import name`` is an edge to ``pkg.name`` when that is a
module, else to ``pkg``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The rooms, bottom to top (docs/architecture.md): each folder installs as ``lvs.<room>``; the
#: ``lvs/`` folder itself (the package's ``__init__`` and the command line) is the room "cli".
ROOMS = ("model", "plant", "vision", "runtime", "calibration", "servo", "studies", "cli")
FOLDERS = {room: ("lvs" if room == "cli" else room) for room in ROOMS}
#: Which rooms each room may import: dependencies point down only.
ALLOWED = {"model": {"model"}, "plant": {"model", "plant"}, "vision": {"model", "vision"},
           "runtime": {"model", "plant", "vision", "runtime"}}
ALLOWED["calibration"] = ALLOWED["runtime"] | {"calibration"}
ALLOWED["servo"] = ALLOWED["calibration"] | {"servo"}
ALLOWED["studies"] = ALLOWED["servo"] | {"studies"}
ALLOWED["cli"] = set(ROOMS)
#: Third-party libraries only one room may import.
OWNER = {"pybullet": "plant", "cv2": "vision", "filterpy": "vision", "rosbags": "runtime"}
#: Top-level names that must never be imported: the rooms are reached only through ``lvs``.
BARE = {"model", "plant", "vision", "runtime", "calibration", "servo", "studies", "commands", "cli"}


def room(module: str) -> str:
    """The room of a dotted module name: ``lvs.servo.loop`` -> ``servo``; ``lvs.cli`` -> ``cli``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ROOMS[:-1] else "cli"


def _modules(root: Path, rooms=ROOMS) -> dict[str, Path]:
    """Dotted module name (``lvs.<room>.<module>``) -> file, for every module of the rooms."""
    out = {}
    for r in rooms:
        folder = root / FOLDERS[r]
        for path in sorted(folder.rglob("*.py")):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            prefix = ["lvs"] if r == "cli" else ["lvs", r]
            out[".".join(prefix + parts)] = path
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return skip


def import_graph(root: Path, rooms=ROOMS) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module -> project modules it imports, module -> top-level names of everything it imports)."""
    modules = _modules(root, rooms)
    edges: dict[str, set[str]] = {m: set() for m in modules}
    external: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_nodes(tree)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                           for a in node.names]
            else:
                continue
            for t in targets:
                external[name].add(t.split(".")[0])
                if t in modules and t != name:
                    edges[name].add(t)
    return edges, external


def find_cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (a -> ... -> a) per strongly connected group of modules (Tarjan)."""
    index, low, stack, on, groups = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                on.discard(w)
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    for v in sorted(edges):
        if v not in index:
            visit(v)
    cycles = []
    for group in groups:  # the shortest way from the group's first module back to it
        start = min(group)
        came: dict[str, str] = {}  # module -> the module it was reached from
        frontier = [start]
        while start not in came:
            nxt = []
            for v in frontier:
                for w in sorted(edges[v] & group):
                    if w not in came:
                        came[w] = v
                        nxt.append(w)
            frontier = nxt
        path = [start]
        while path[-1] != start or len(path) == 1:
            path.append(came[path[-1]])
        cycles.append(path[::-1])
    return cycles


EDGES, EXTERNAL = import_graph(ROOT)


def test_no_import_cycle_among_the_projects_modules():
    cycles = find_cycles(EDGES)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_dependencies_point_one_way():
    wrong = [f"{m} imports {t}" for m, ts in EDGES.items() for t in ts if room(t) not in ALLOWED[room(m)]]
    assert not wrong, wrong


def test_no_room_is_imported_by_a_bare_name():
    wrong = [f"{m} imports {lib}" for m, libs in EXTERNAL.items() for lib in libs & BARE]
    assert not wrong, wrong


def test_only_plant_imports_pybullet_and_only_vision_cv2_and_filterpy():
    wrong = [f"{m} imports {lib}" for m, libs in EXTERNAL.items() for lib in libs & set(OWNER)
             if room(m) != OWNER[lib]]
    assert not wrong, wrong
    assert any("pybullet" in EXTERNAL[m] for m in EDGES if room(m) == "plant")  # the walk sees them


def test_only_runtime_bag_imports_rosbags():
    """The optional extra .[ros] is imported in one module, which says how to install it."""
    assert [m for m, libs in EXTERNAL.items() if "rosbags" in libs] == ["lvs.runtime.bag"]


def test_the_walk_finds_a_cycle_through_a_function_level_import(tmp_path):
    pkg = tmp_path / "plant"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from lvs.plant.b import f\n")
    (pkg / "b.py").write_text("def f():\n    from lvs.plant import c\n")
    (pkg / "c.py").write_text("import lvs.plant.a\nfrom typing import TYPE_CHECKING\n"
                              "if TYPE_CHECKING:\n    from lvs.plant import d\n")
    (pkg / "d.py").write_text("from . import c\n")
    edges, _ = import_graph(tmp_path, ("plant",))
    assert edges["lvs.plant.b"] == {"lvs.plant.c"} and edges["lvs.plant.c"] == {"lvs.plant.a"}
    assert edges["lvs.plant.d"] == {"lvs.plant.c"}  # relative import resolved; TYPE_CHECKING skipped
    assert find_cycles(edges) == [["lvs.plant.a", "lvs.plant.b", "lvs.plant.c", "lvs.plant.a"]]


def test_the_rule_catches_an_upward_import():
    assert room("lvs.model.camera") == "model" and room("lvs.commands.servo") == "cli"
    assert "servo" not in ALLOWED["plant"] and "vision" not in ALLOWED["plant"]
    assert "plant" not in ALLOWED["vision"] and ALLOWED["model"] == {"model"}


@pytest.mark.parametrize("module", ["lvs.studies.experiments", "lvs.calibration.design", "lvs.servo.loop",
                                    "lvs.cli"])
def test_the_walk_sees_every_room(module):
    assert module in EDGES and EDGES[module]
