"""The modules of psom talk to each other through public names only, and their imports
form no circle.

Read from the source (an AST walk), so a new reach or a new circle fails here, whichever
code path it is on:

- a module touches a private attribute (``obj._name``, ``getattr(obj, "_name")``) only of
  ``self``, ``cls`` or ``super()``, or where the name is one its own classes define (a
  module may use the privates of its own classes, e.g. a helper beside the class); it
  imports no private name from another module (private *modules* such as
  ``psom._validation`` are internal and fine: what they export has public names);
- the imports at module level form a DAG, and so do all imports, the ones inside
  functions included, apart from the model's conveniences that hand over to a module
  built on the model (``PSOM.adapt`` -> psom._learning, ``PSOM.save`` -> psom.persistence:
  the import circle of issue 20 ran through lazy imports in the library's core).
"""

from __future__ import annotations

import ast
import pkgutil
from pathlib import Path

import pytest

import psom

SRC = Path(psom.__file__).resolve().parent

#: The documented API of ``collections.namedtuple`` (public despite the underscore).
NAMEDTUPLE_API = {"_replace", "_asdict", "_fields", "_make", "_field_defaults"}

#: Functions whose lazy import may point back at a module that imports their own: the
#: model's conveniences (``model.adapt(...)`` is ``psom.adapt(model, ...)``). Nothing in
#: the completion, search or evaluation path is here.
CONVENIENCES = {("_manifold", "PSOM.adapt"), ("_manifold", "PSOM.save")}


def _modules() -> dict[str, Path]:
    """psom's Python modules by dotted name, below the package (``""`` is psom itself)."""
    found = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


MODULES = _modules()
#: Compiled extension modules (psom._core) are modules too, as import targets.
EXTENSIONS = {info.name for info in pkgutil.iter_modules(psom.__path__)
              if info.name not in MODULES and not (SRC / info.name).is_dir()} | {"_core"}
TARGETS = set(MODULES) | EXTENSIONS


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _defined_privates(tree: ast.Module) -> set[str]:
    """Private names that this module's classes define: methods, class attributes and
    ``self._x = ...`` assignments in their bodies."""
    names: set[str] = set()
    for cls in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
        for node in ast.walk(cls):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                names.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for target in targets:
                    for t in ast.walk(target):
                        if isinstance(t, ast.Name):
                            names.add(t.id)
                        elif isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) \
                                and t.value.id in ("self", "cls"):
                            names.add(t.attr)
    return {n for n in names if _private(n)}


def _own_object(node: ast.expr) -> bool:
    if isinstance(node, ast.Name):
        return node.id in ("self", "cls")
    return isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
        and node.func.id == "super"


def _package(module: str) -> list[str]:
    parts = ["psom"] + ([module] if module else [])
    dotted = ".".join(parts).split(".")
    return dotted if MODULES[module].name == "__init__.py" else dotted[:-1]


def _import_targets(module: str, node: ast.ImportFrom | ast.Import) -> list[tuple[str, str]]:
    """(target module below psom, imported name or "") for each name an import binds."""
    if isinstance(node, ast.Import):
        return [(a.name.removeprefix("psom.").removeprefix("psom"), "") for a in node.names
                if a.name == "psom" or a.name.startswith("psom.")]
    if node.level:
        base = _package(module)[:len(_package(module)) - (node.level - 1)]
        dotted = ".".join(base + ([node.module] if node.module else []))
    elif node.module and (node.module == "psom" or node.module.startswith("psom.")):
        dotted = node.module
    else:
        return []
    within = dotted.removeprefix("psom").removeprefix(".")
    out = []
    for alias in node.names:
        sub = f"{within}.{alias.name}" if within else alias.name
        out.append((sub, "") if sub in TARGETS else (within, alias.name))
    return out


def _reaches(module: str, source: str, filename: str) -> list[str]:
    tree = ast.parse(source, filename)
    own = _defined_privates(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr) \
                and node.attr not in NAMEDTUPLE_API and node.attr not in own \
                and not _own_object(node.value):
            found.append(f"{filename}:{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in ("getattr", "setattr", "hasattr", "delattr") \
                and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant) \
                and isinstance(node.args[1].value, str) and _private(node.args[1].value) \
                and node.args[1].value not in own and not _own_object(node.args[0]):
            found.append(f"{filename}:{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, (ast.ImportFrom, ast.Import)):
            for target, name in _import_targets(module, node):
                if name and _private(name):
                    found.append(f"{filename}:{node.lineno}: from psom.{target} import {name}")
    return found


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_reaches_a_private_member_of_another(module):
    path = MODULES[module]
    assert _reaches(module, path.read_text(), path.name) == []


def test_the_checker_sees_a_reach():
    # the test above would pass on a checker that finds nothing: it must see these
    code = ("from ._manifold import _check\n"
            "class A:\n    def f(self, model):\n        self._ok = 1\n"
            "        return model._ok, model._query(1), getattr(model, '_lock'), "
            "super()._config, self._x, model._replace()\n")
    assert _defined_privates(ast.parse(code)) == {"_ok"}
    found = _reaches("_summary", code, "probe.py")  # as if it were a module of psom
    assert sorted(f.split(": ", 1)[1] for f in found) == [
        "from psom._manifold import _check", "getattr(model, '_lock')", "model._query"]


def _imports(module: str, *, lazy: bool) -> dict[str, set[str]]:
    """Modules (below psom) that ``module`` imports: at module level only, or everywhere
    (``lazy``) except in the `CONVENIENCES`; ``if TYPE_CHECKING:`` blocks never count."""
    tree = ast.parse(MODULES[module].read_text())
    out: dict[str, set[str]] = {}

    def visit(body: list[ast.stmt], scope: str, top: bool) -> None:
        for node in body:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                visit(node.orelse, scope, top)
                continue
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                if top or lazy:
                    for target, _ in _import_targets(module, node):
                        if target != module:
                            out.setdefault(target, set()).add(f"{scope}:{node.lineno}")
                continue
            if isinstance(node, ast.ClassDef):
                visit(node.body, f"{scope}.{node.name}".lstrip("."), top)
                continue
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{scope}.{node.name}".lstrip(".")
                if (module, name) not in CONVENIENCES:
                    visit(node.body, name, False)
                continue
            for field in ("body", "orelse", "finalbody", "handlers"):
                inner = getattr(node, field, None)
                if isinstance(inner, list):
                    visit([n for n in inner if isinstance(n, ast.stmt)]
                          + [s for h in inner if isinstance(h, ast.ExceptHandler)
                             for s in h.body], scope, top)

    visit(tree.body, "", True)
    return out


def _cycle(lazy: bool) -> list[str] | None:
    graph = {m: _imports(m, lazy=lazy) for m in MODULES}
    state: dict[str, int] = {}
    stack: list[str] = []

    def walk(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in graph.get(m, {}):
            if state.get(t) == 1:
                return stack[stack.index(t):] + [t]
            if t in graph and t not in state:
                found = walk(t)
                if found:
                    return found
        state[m] = 2
        stack.pop()
        return None

    for m in sorted(graph):
        if m not in state:
            found = walk(m)
            if found:
                return [f"psom.{a} -> psom.{b} ({sorted(graph[a][b])})"
                        for a, b in zip(found, found[1:])]
    return None


def test_module_level_imports_form_a_dag():
    assert _cycle(lazy=False) is None


def test_imports_inside_functions_close_no_circle_either():
    assert _cycle(lazy=True) is None


def test_the_model_protocol_is_public_and_documented():
    from psom import KernelPSOM, LocalPSOM, PSOM

    protocol = ["query_arrays", "search", "ranked_starts", "ranked_start_table",
                "check_starts", "basis_at", "snapshot", "set_weights", "update_lock",
                "component_indices", "config", "flat_weights", "search_box",
                "compiled_completion"]
    for cls in (PSOM, LocalPSOM, KernelPSOM):
        for name in protocol:
            member = getattr(cls, name)
            assert member.__doc__, f"{cls.__name__}.{name} has no docstring"
    for name in protocol:
        assert f"`{name}" in PSOM.__doc__, f"PSOM's protocol section omits {name}"


def test_each_convenience_exists_and_closes_a_circle():
    # the exceptions above are not stale: without each, the lazy graph has a circle
    for entry in sorted(CONVENIENCES):
        CONVENIENCES.discard(entry)
        try:
            assert _cycle(lazy=True) is not None, f"{entry} is no longer needed"
        finally:
            CONVENIENCES.add(entry)
