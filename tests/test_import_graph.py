"""The import graph module by module (scripts/import_graph.py, lazy imports included): no
cycle, no import of a higher package; the generator itself checked on a small tree whose
graph is known; docs/architecture.md's package table is the generator's current output."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("import_graph", ROOT / "scripts/import_graph.py")
ig = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ig)


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        f = tmp_path / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return tmp_path


def test_generator_finds_a_lazy_cycle_and_an_upward_import(tmp_path):
    src = _tree(tmp_path, {
        "low/low/__init__.py": "",
        "low/low/a.py": "def f():\n    from low import b\n",   # lazy, through the package
        "low/low/b.py": "from .a import f\nimport high.c\n",     # relative; upward
        "low/low/sub/__init__.py": "from ..a import f\n",
        "high/high/__init__.py": "",
        "high/high/c.py": "from low import nothing_here\n",  # the package only
    })
    layers = ("low", "high")
    graph = ig.module_graph(src, layers)
    assert graph == {"low": set(), "low.a": {"low", "low.b"}, "low.b": {"low.a", "high.c"},
                     "low.sub": {"low.a"}, "high": set(), "high.c": {"low"}}
    assert ig.cycles(graph) == [["low.a", "low.b"]]
    assert ig.upward_imports(graph, layers) == [("low.b", "high.c")]


def test_no_import_cycle_between_modules():
    assert ig.cycles(ig.module_graph()) == []


def test_no_module_imports_a_higher_package():
    assert ig.upward_imports(ig.module_graph()) == []


def test_architecture_doc_has_the_current_package_table():
    doc = (ROOT / "docs/architecture.md").read_text()
    assert ig.package_table() in doc, (
        "docs/architecture.md's package table is stale: paste the output of "
        "`.venv/bin/python scripts/import_graph.py --table`")
