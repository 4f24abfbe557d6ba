"""Layering of the package: the library never imports the application (softkoop.tasks), and the
module graph of softkoop has no import cycle.

The graph is read from the sources (``ast``), so it covers every module whether or not it can be
imported in this build. Two graphs: the module-level one (an edge ``a -> b`` is an ``import`` that
runs when ``a`` is imported: not inside a function, nor under ``if TYPE_CHECKING:``) and the full
one (function-local imports too: a deferred import is still a dependency, and a cycle through it
means two modules that cannot be understood, or moved, one without the other).
"""

import ast
import json
import os
import pathlib
import subprocess
import sys

import pytest

import softkoop

PKG = pathlib.Path(softkoop.__file__).resolve().parent
APP = "softkoop.tasks"
# Front ends above the application: the CLI runs the tasks (from inside its command functions).
FRONT_ENDS = ("softkoop.cli", "softkoop.commands", "softkoop.__main__")


def _within(name: str, *packages: str) -> bool:
    return any(name == p or name.startswith(p + ".") for p in packages)


def _module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _module_level_imports(tree: ast.Module):
    """Import nodes that run on import: the module body and its if/try/with/class blocks,
    skipping function bodies and ``if TYPE_CHECKING:`` blocks."""
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If):
            if not _is_type_checking(node.test):
                stack.extend(node.body)
            stack.extend(node.orelse)
        elif isinstance(node, ast.Try):
            stack.extend(node.body + node.orelse + node.finalbody)
            for h in node.handlers:
                stack.extend(h.body)
        elif isinstance(node, (ast.With, ast.ClassDef)):
            stack.extend(node.body)


def _all_imports(tree: ast.Module):
    """Every import node, function-local ones included, except under ``if TYPE_CHECKING:``."""
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
        else:
            stack.extend(ast.iter_child_nodes(node))


def _resolve(name: str, node: ast.ImportFrom | ast.Import, alias: ast.alias) -> list[str]:
    """The softkoop modules one import statement loads (submodules named in ``from x import y``)."""
    if isinstance(node, ast.Import):
        return [alias.name] if alias.name in MODULES else []
    if node.level:  # relative import
        base = name.split(".")
        if MODULES[name].name != "__init__.py":
            base = base[:-1]
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    sub = f"{target}.{alias.name}"
    if sub in MODULES:
        return [sub]
    return [target] if target in MODULES else []


def import_graph(*, function_local: bool = False) -> dict[str, set[str]]:
    """softkoop module -> the softkoop modules it imports (see the module docstring)."""
    walk = _all_imports if function_local else _module_level_imports
    graph: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        edges = set()
        for node in walk(ast.parse(path.read_text(), str(path))):
            for alias in node.names:
                edges.update(t for t in _resolve(name, node, alias) if t != name)
        graph[name] = edges
    return graph


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done
    path: list[str] = []

    def visit(n: str):
        state[n] = 1
        path.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return path[path.index(m) :] + [m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        path.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_the_graph_sees_the_imports_it_should():
    # guards the test itself: a parser that found no edges would pass everything below
    g = import_graph()
    assert "softkoop.rod.results" in g["softkoop.rod.model"]
    assert "softkoop.tasks.common" in g["softkoop.tasks.grid"]
    assert "softkoop.rod.model" not in g["softkoop.rod.simulator"]  # a TYPE_CHECKING import only
    full = import_graph(function_local=True)
    assert "softkoop.rod.simulator" in full["softkoop.rod.model"]  # RodModel.simulator()
    assert "softkoop.rod.model" not in full["softkoop.rod.simulator"]
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize(
    "function_local", [False, True], ids=["module-level", "with-function-local"]
)
def test_no_import_cycle_among_softkoop_modules(function_local):
    cycle = _find_cycle(import_graph(function_local=function_local))
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_library_never_imports_the_application():
    """Not even from inside a function: only the application and the CLI import softkoop.tasks."""
    g = import_graph(function_local=True)
    bad = {
        a: sorted(b for b in bs if _within(b, APP))
        for a, bs in g.items()
        if not _within(a, APP, *FRONT_ENDS)
    }
    assert not {a: b for a, b in bad.items() if b}
    assert any(_within(b, APP) for b in g["softkoop.commands.run"])  # the check sees such imports


def test_importing_any_library_module_leaves_softkoop_tasks_unimported():
    """In a fresh interpreter, import every library module (and touch every lazy attribute of
    softkoop); softkoop.tasks must not be in sys.modules afterwards."""
    library = [m for m in MODULES if not _within(m, APP, "softkoop.__main__")]
    code = (
        "import importlib, json, sys\n"
        "import softkoop\n"
        "failed, pulled = {}, {}\n"
        f"for m in {library!r}:\n"
        "    try:\n"
        "        importlib.import_module(m)\n"
        "    except ImportError as exc:  # optional dependency missing in this environment\n"
        "        failed[m] = str(exc)\n"
        "    hit = sorted(k for k in sys.modules if k == 'softkoop.tasks' or k.startswith('softkoop.tasks.'))\n"
        "    if hit and not pulled:\n"
        "        pulled[m] = hit\n"
        "for name in softkoop._LAZY:\n"
        "    try:\n"
        "        getattr(softkoop, name)\n"
        "    except ImportError:\n"
        "        pass\n"
        "hit = sorted(k for k in sys.modules if k == 'softkoop.tasks' or k.startswith('softkoop.tasks.'))\n"
        "print(json.dumps({'failed': failed, 'pulled': pulled, 'final': hit,\n"
        "                  'n': sum(1 for k in sys.modules if k.startswith('softkoop'))}))\n"
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(PKG.parent)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert not res["pulled"] and not res["final"], res
    if len(res["failed"]) > len(library) // 2:
        pytest.fail(f"most library modules failed to import: {res['failed']}")
    assert res["n"] >= len(library) - len(res["failed"])
