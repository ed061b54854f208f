"""survive's import graph has no cycle: every import counts, wherever it sits.

Module-level imports, those under ``if TYPE_CHECKING:`` and those inside functions all count: a lazy import
hides a cycle from the interpreter but not from the reader, and a cycle under TYPE_CHECKING breaks the type
checker's view the same way. ``from survive import X`` and ``import survive`` import the package's
``__init__``, whose lazy table ``_WHERE`` (name -> module) counts as importing each module it names.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).parents[1] / "survive"


def module_names(root: Path = PACKAGE) -> dict[str, Path]:
    """Dotted name -> file of every module under ``root`` (a package's ``__init__.py`` is the package)."""
    names = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return names


def imports_of(source: str, module: str, known: set[str], is_package: bool = False) -> set[str]:
    """The modules of ``known`` that ``source`` (the text of ``module``) imports, anywhere in it."""
    package = module if is_package else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package
            for _ in range(node.level - 1):
                base = base.rpartition(".")[0]
            origin = ".".join(part for part in (base if node.level else "", node.module or "") if part)
            for alias in node.names:  # a submodule if there is one by that name, else a name of ``origin``
                found.add(f"{origin}.{alias.name}" if f"{origin}.{alias.name}" in known else origin)
        elif isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "_WHERE" for t in node.targets):
            if isinstance(node.value, ast.Dict):  # the lazy table of a package's __getattr__: name -> module
                found |= _strings(node.value.values)
        elif isinstance(node, ast.Call) and _called(node) == "import_module":
            found |= _strings(node.args[:1])
    return (found & known) - {module}


def _strings(nodes: list) -> set[str]:
    return {node.value for node in nodes if isinstance(node, ast.Constant) and isinstance(node.value, str)}


def _called(call: ast.Call) -> str | None:
    """The name a call calls: ``f`` of ``f(...)`` and of ``module.f(...)``."""
    return getattr(call.func, "attr", getattr(call.func, "id", None))


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the modules it imports, for every module under ``root``."""
    names = module_names(root)
    known = set(names)
    return {
        name: imports_of(path.read_text(), name, known, is_package=path.name == "__init__.py")
        for name, path in names.items()
    }


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One shortest cycle per strongly connected component that has one: [a, b, ..., a] each, sorted."""
    found = []
    for component in _components(graph):
        start = min(component)
        # breadth-first from start within the component, back to start: the shortest cycle through it
        paths, seen, queue = {start: [start]}, {start}, [start]
        while queue:
            node = queue.pop(0)
            if start in graph[node]:
                found.append([*paths[node], start])
                break
            for after in sorted(graph[node] & component - seen):
                seen.add(after)
                paths[after] = [*paths[node], after]
                queue.append(after)
    return sorted(found)


def _components(graph: dict[str, set[str]]) -> list[set[str]]:
    """Tarjan's strongly connected components with a cycle (more than one module, or one importing itself)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    result = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for after in sorted(graph.get(node, ())):
            if after not in index:
                visit(after)
                low[node] = min(low[node], low[after])
            elif after in on_stack:
                low[node] = min(low[node], index[after])
        if low[node] == index[node]:
            component = set()
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.add(member)
                if member == node:
                    break
            if len(component) > 1 or node in graph.get(node, ()):
                result.append(component)

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return result


def test_survive_imports_no_module_that_imports_it_back():
    found = cycles(import_graph())
    assert not found, "import cycles:\n" + "\n".join(" -> ".join(cycle) for cycle in found)


def test_every_kind_of_import_is_an_edge_of_the_graph():
    known = {"survive", "survive.a", "survive.b", "survive.c", "survive.d", "survive.e", "survive.sub", "survive.sub.f"}
    source = """
from __future__ import annotations
from typing import TYPE_CHECKING
import numpy
import survive.a
if TYPE_CHECKING:
    from survive.b import Thing
def later():
    from survive import c
    from .sub import f
    from . import Name
_WHERE = {"Other": "survive.d"}
importlib.import_module("survive.e")
"""
    edges = imports_of(source, "survive.x", known)
    assert edges == {"survive", "survive.a", "survive.b", "survive.c", "survive.d", "survive.e", "survive.sub.f"}
    assert imports_of("from .. import a\nfrom . import f", "survive.sub", known, is_package=True) == {
        "survive.a",
        "survive.sub.f",
    }


def test_a_cycle_is_named_module_by_module():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}, "f": {"d"}}
    assert cycles(graph) == [["a", "b", "c", "a"], ["e", "e"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


LAYERS = [
    # foundations: no learned model in them
    {"_format", "actions", "batch_random", "cli_help", "config", "envs", "episodes", "evaluation", "failure",
     "files", "folder_lock", "games",
     "labels", "logger", "seeding", "signals", "state_dicts", "suite", "threads", "version", "zoo"},
    {"models"},  # the networks, what they train on (models.batches) and their NumPy snapshot
    {"buffers", "planning"},  # the memories that feed the models, and the planners that use them
    {"callbacks", "experience", "policy", "serialization", "vec_env"},  # the agent's parts
    {"agent"},
    {"cli", "compare", "diagnostics", "plots", "shield", "tune", "vec_shield", "survive"},  # built on the agent
]  # fmt: skip
"""survive's modules from the bottom layer up, by their first name under survive (``models`` is every
``survive.models.*``): a module imports only modules of its own layer or of those below."""


def layer_of(module: str) -> int:
    top = module.split(".")[1] if "." in module else module
    found = [rank for rank, layer in enumerate(LAYERS) if top in layer]
    assert found, f"{module} is in no layer of LAYERS: put it in one"
    return found[0]


def test_no_module_imports_one_that_stands_above_it():
    upward = sorted(
        f"{module} (layer {layer_of(module)}) imports {other} (layer {layer_of(other)})"
        for module, imported in import_graph().items()
        for other in imported
        if layer_of(other) > layer_of(module)
    )
    assert not upward, "imports that reach up a layer:\n" + "\n".join(upward)
