"""Code rules over every package under src/ (issue 20, item 5), by AST:

- no private attribute of another module's object: `x._name` (not a dunder) only on self
  or cls, or where `_name` is defined in the same module (its own classes' attributes, its
  module-private functions); no `from other import _name`;
- no module over MAX_LINES lines unless its opening docstring has a line starting with
  "Size:" that says why (LONG_TODO: the modules still to split or explain);
(the import graph's rules, layers and no cycle, are tests/test_import_graph.py's.)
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
LONG_TODO = {"coordinator_node.py", "cell.py"}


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
