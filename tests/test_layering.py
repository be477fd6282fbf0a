"""The package layering: no import cycles between auvpf's packages, and every import
goes down the declared layer order.

Every module under ``src/auvpf`` is parsed with :mod:`ast` (nothing is imported),
and each ``import auvpf.x...`` / ``from auvpf.x... import ...`` anywhere in it —
at the top, inside functions, under ``TYPE_CHECKING`` — is an edge from the
module's unit to unit ``x``. A unit is a subpackage (``auvpf.tasks``) or a
top-level module (``auvpf.storage``). Function-level imports count: a lazy import
still ties the two packages together (and a cycle through one is one refactor
away from an import-time cycle). Excluded: imports inside a unit, and
``from auvpf import __version__`` (the root facade's one constant, which every
unit may read; the facade itself, ``auvpf/__init__.py``, is the top).
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "auvpf"

#: the declared order, bottom first: a unit may import only from units in lower layers
LAYERS: list[set[str]] = [
    {"storage", "seeds", "registration", "mapping", "mlp", "xla"},  # utilities, no auvpf imports
    {"vehicle"},  # parameters and 5-DOF dynamics
    {"guidance"},  # paths and 3D line-of-sight
    {"tasks", "trajectory"},  # the task core; the recorded-run type
    {"envs", "agents", "control", "plotting"},  # Gymnasium envs; TD3/DDPG; PID & policies; figures
    {"evaluation"},  # scenarios, engine, metrics, comparison
    {"training"},  # trainer, run config, run folders, ship, SB3
    {"deploy", "sweep"},  # ONNX export; config sweeps
    {"cli"},  # one module per command
    {"__init__"},  # the root facade (auvpf/__init__.py)
]


def unit_of(path: Path, root: Path = SRC) -> str:
    """``tasks`` for ``auvpf/tasks/core.py``, ``storage`` for ``auvpf/storage.py``."""
    rel = path.relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imported_units(tree: ast.AST) -> set[str]:
    """The auvpf units a module's source imports (anywhere in it)."""
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "auvpf":
                names = [f"auvpf.{a.name}" for a in node.names if a.name != "__version__"]
            else:
                names = [node.module]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "auvpf" and len(parts) > 1:
                found.add(parts[1])
    return found


def import_graph(root: Path = SRC) -> dict[str, set[str]]:
    """unit -> the other units it imports."""
    graph: dict[str, set[str]] = {}
    for path in sorted(root.rglob("*.py")):
        unit = unit_of(path, root)
        deps = imported_units(ast.parse(path.read_text(encoding="utf-8"), str(path)))
        graph.setdefault(unit, set()).update(deps - {unit})
    return graph


def module_of(path: Path, root: Path = SRC) -> str:
    """``tasks.core`` for ``auvpf/tasks/core.py``, ``tasks`` for ``auvpf/tasks/__init__.py``."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def module_graph(root: Path = SRC) -> dict[str, set[str]]:
    """module -> the other modules of its own unit that it imports (anywhere in it).

    ``from auvpf.x import name`` is an edge to the module ``x.name`` when there is one,
    else to ``x`` itself; a module's own package (``x`` for ``x.y``) is not an edge, since
    importing ``x.y`` runs ``x/__init__.py`` first whatever ``x.y`` does."""
    paths = sorted(root.rglob("*.py"))
    modules = {module_of(p, root) for p in paths}
    graph: dict[str, set[str]] = {}
    for path in paths:
        me = module_of(path, root)
        unit = me.split(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                for a in node.names:
                    full = f"{node.module}.{a.name}"
                    targets.append(full if full.removeprefix("auvpf.") in modules else node.module)
            for t in targets:
                name = t.removeprefix("auvpf.")
                if t.startswith("auvpf.") and name in modules and name.split(".")[0] == unit:
                    deps.add(name)
        parents = {".".join(me.split(".")[:i]) for i in range(1, me.count(".") + 1)}
        graph[me] = deps - {me} - parents
    return graph


def find_cycle(graph: Mapping[str, Iterable[str]]) -> list[str] | None:
    """One cycle of ``graph`` as ``[a, b, ..., a]``, or None when it is acyclic."""
    state: dict[str, int] = {}  # 1 = on the current path, 2 = done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)) is not None:
            return cycle
    return None


def layer_violations(graph: Mapping[str, Iterable[str]], layers: list[set[str]]) -> list[str]:
    """Each edge that does not go to a strictly lower layer, or touches an undeclared unit."""
    level = {unit: i for i, units in enumerate(layers) for unit in units}
    bad = [f"{u}: not in any layer" for u in sorted(graph) if u not in level]
    for unit in sorted(graph):
        for dep in sorted(graph[unit]):
            if dep not in level:
                bad.append(f"{unit} -> {dep}: {dep} is not in any layer")
            elif unit in level and level[dep] >= level[unit]:
                bad.append(f"{unit} (layer {level[unit]}) -> {dep} (layer {level[dep]})")
    return bad


def test_the_checker_finds_a_cycle_and_an_upward_import():
    fake = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycle(fake) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None
    assert layer_violations({"low": {"high"}, "high": set()}, [{"low"}, {"high"}]) == [
        "low (layer 0) -> high (layer 1)"
    ]
    assert layer_violations({"x": {"y"}, "y": set()}, [{"x", "y"}]) == [
        "x (layer 0) -> y (layer 0)"
    ]


def test_the_checker_reads_function_level_and_from_imports(tmp_path):
    pkg = tmp_path / "auvpf"
    (pkg / "low").mkdir(parents=True)
    (pkg / "high").mkdir()
    (pkg / "low" / "mod.py").write_text("def f():\n    from auvpf.high.mod import g\n")
    (pkg / "high" / "mod.py").write_text("from auvpf import low\nfrom auvpf import __version__\n")
    (pkg / "tool.py").write_text("import auvpf.low.mod\n")
    graph = import_graph(pkg)
    assert graph == {"high": {"low"}, "low": {"high"}, "tool": {"low"}}
    assert find_cycle(graph) == ["high", "low", "high"]


def test_no_package_imports_one_that_depends_on_it():
    graph = import_graph()
    assert find_cycle(graph) is None, f"import cycle: {' -> '.join(find_cycle(graph) or [])}"


def test_no_module_imports_one_that_imports_it_inside_a_package():
    """Inside each package, no import circle either (function-level imports count)."""
    graph = module_graph()
    cycle = find_cycle(graph)
    assert cycle is None, f"import cycle: {' -> '.join(cycle or [])}"


def test_the_module_checker_sees_a_circle_through_a_function_level_import(tmp_path):
    pkg = tmp_path / "auvpf" / "p"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("from auvpf.p.a import f\n")
    (pkg / "a.py").write_text("from auvpf.p import b\n\ndef f():\n    pass\n")
    (pkg / "b.py").write_text("def g():\n    from auvpf.p.a import f\n")
    graph = module_graph(tmp_path / "auvpf")
    assert graph == {"p": {"p.a"}, "p.a": {"p.b"}, "p.b": {"p.a"}}
    assert find_cycle(graph) == ["p.a", "p.b", "p.a"]


def test_imports_follow_the_declared_layers():
    graph = import_graph()
    assert layer_violations(graph, LAYERS) == []
    assert set(graph) == {u for layer in LAYERS for u in layer}  # no stale layer names


def test_no_private_name_is_imported_from_another_package():
    """``from auvpf.x import _name`` only inside unit x (a leading underscore is x's business)."""
    bad = []
    for path in sorted(SRC.rglob("*.py")):
        unit = unit_of(path)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("auvpf."):
                private = [a.name for a in node.names if a.name.startswith("_")]
                if private and node.module.split(".")[1] != unit:
                    bad.append(f"{path.relative_to(SRC)}: from {node.module} import {private}")
    assert bad == []
