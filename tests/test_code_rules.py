"""Code rules over every package under src/ (issue 20, item 5), by AST:

- no private attribute of another module's object: `x._name` (not a dunder) only on self
  or cls, or where `_name` is defined in the same module (its own classes' attributes, its
  module-private functions); no `from other import _name`;
- no module over MAX_LINES lines unless its opening docstring has a line starting with
  "Size:" that says why (LONG_TODO: the modules still to split or explain);
- no import cycle between modules (lazy imports inside functions count; imports only for
  type checking do not).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
MAX_LINES = 350
# namedtuple's public API has a leading underscore
NAMEDTUPLE_API = {"_replace", "_asdict", "_fields", "_make", "_field_defaults"}
# TODO(lead, issue 20): split these or give them a "Size:" line; keyed by the path inside
# the package, so the list survives moving a module to another package
# TODO(lead, issue 20): the cycles still to remove, as sets of module names without their
# package (so the list survives moving a module to another package)
KNOWN_CYCLES = [{"domains", "cell"},
                {"config", "preflight", "coordinator_node", "hold_floor", "controllers",
                 "gain_design", "engine", "controller_node"}]
LONG_TODO = {"controllers.py", "coordinator_node.py", "cell.py", "ros_io.py", "study.py",
             "diagnosis.py", "sweep/report.py", "path.py"}


def _modules() -> list[tuple[str, Path]]:
    """(path inside its package, file) of every module of every package under src/."""
    out = []
    for pkg in sorted(p for p in SRC.iterdir() if (p / p.name / "__init__.py").is_file()):
        root = pkg / pkg.name
        out += [(f.relative_to(root).as_posix(), f) for f in sorted(root.rglob("*.py"))]
    return out


MODULES = _modules()


def _defined_names(tree: ast.AST) -> set[str]:
    """Every name the module defines: functions, classes, assigned names and attributes."""
    out: set[str] = set()
    for n in ast.walk(tree):
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(n.name)
        elif isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Store):
            out.add(n.attr)
        elif isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
            out.add(n.id)
    return out


def private_accesses(source: str) -> list[str]:
    """'line: expression' of each cross-module private access in a module's source."""
    tree = ast.parse(source)
    own = _defined_names(tree)
    bad = []
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom):
            bad += [f"{n.lineno}: from {n.module} import {a.name}" for a in n.names
                    if a.name.startswith("_") and not a.name.startswith("__")]
        elif (isinstance(n, ast.Attribute) and n.attr.startswith("_")
              and not n.attr.startswith("__") and n.attr not in NAMEDTUPLE_API
              and n.attr not in own
              and not (isinstance(n.value, ast.Name) and n.value.id in ("self", "cls"))):
            bad.append(f"{n.lineno}: {ast.unparse(n)}")
    return bad


def test_the_rules_see_every_package() -> None:
    pkgs = {f.relative_to(SRC).parts[0] for _, f in MODULES}
    assert {"scara_common", "scara_sim", "scara_traj", "scara_control"} <= pkgs


def test_the_private_rule_flags_what_it_should() -> None:
    src = ("from scara_sim.stepper import _det4\n"
           "class A:\n    def __init__(self):\n        self._mine = 1\n"
           "    def f(self, other, st):\n        return other._mine + st._q1_list + self._x\n"
           "def _helper():\n    return A()._mine + _helper.__name__.__len__()\n")
    assert private_accesses(src) == ["1: from scara_sim.stepper import _det4",
                                     "6: st._q1_list"]


@pytest.mark.parametrize("name, path", MODULES, ids=[str(f.relative_to(SRC)) for _, f in MODULES])
def test_no_private_attribute_of_another_module(name: str, path: Path) -> None:
    assert private_accesses(path.read_text()) == []


def _long_without_reason() -> list[str]:
    out = []
    for name, path in MODULES:
        text = path.read_text()
        if len(text.splitlines()) <= MAX_LINES:
            continue
        doc = ast.get_docstring(ast.parse(text)) or ""
        if not any(line.startswith("Size:") for line in doc.splitlines()):
            out.append(name)
    return out


def test_long_modules_say_why() -> None:
    missing = sorted(set(_long_without_reason()) - LONG_TODO)
    assert missing == [], (f"modules over {MAX_LINES} lines without a 'Size:' line in their "
                           f"docstring: {missing}")


def test_the_long_module_todo_list_is_current() -> None:
    """Every LONG_TODO entry is still a long module without a reason (else: drop it)."""
    stale = sorted(LONG_TODO - set(_long_without_reason()))
    assert stale == [], f"LONG_TODO entries no longer needed: {stale}"


def _run_imports(tree: ast.AST) -> list[ast.AST]:
    """Every node but those under `if TYPE_CHECKING:` (lazy imports in functions count)."""
    skip = {id(m) for n in ast.walk(tree) if isinstance(n, ast.If)
            and isinstance(n.test, ast.Name) and n.test.id == "TYPE_CHECKING"
            for m in ast.walk(n)}
    return [n for n in ast.walk(tree) if id(n) not in skip]


def _import_graph() -> dict[str, set[str]]:
    """{module: the project's modules it imports} over every package (dotted names)."""
    names = {}
    for _, f in MODULES:
        parts = list(f.relative_to(SRC).with_suffix("").parts[1:])
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = f
    graph: dict[str, set[str]] = {}
    for mod, f in names.items():
        out = set()
        for n in _run_imports(ast.parse(f.read_text())):
            if isinstance(n, ast.Import):
                out |= {a.name for a in n.names}
            elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
                out.add(n.module)
                out |= {f"{n.module}.{a.name}" for a in n.names}
        graph[mod] = {m for m in out if m in names and m != mod}
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert import_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]
    assert import_cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_between_modules() -> None:
    cycles = [{m.split(".", 1)[1] for m in c} for c in import_cycles(_import_graph())]
    assert [c for c in cycles if c not in KNOWN_CYCLES] == []
    assert [c for c in KNOWN_CYCLES if c not in cycles] == []  # a removed one: drop it
