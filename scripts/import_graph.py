#!/usr/bin/env python3
"""The project's import graph, module by module, from the sources (ast; lazy imports inside
functions included, TYPE_CHECKING blocks too): the picture and the lines-per-package table of
docs/architecture.md, and the graph tests/test_import_graph.py checks (layers, no cycle).

Usage: .venv/bin/python scripts/import_graph.py [--png docs/figures/import_graph.png]
       [--table]   (prints the markdown table of packages, modules and lines)
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
# bottom first: a module may import only modules of its own package or of packages before it
LAYERS = ("scara_common", "scara_sim", "scara_traj", "scara_control", "scara_cell",
          "scara_study")


def modules(src: Path = SRC, layers: tuple[str, ...] = LAYERS) -> dict[str, Path]:
    """{dotted module name: file} of every module of the packages `layers` under `src`."""
    out = {}
    for pkg in layers:
        for f in sorted((src / pkg / pkg).rglob("*.py")):
            parts = list(f.relative_to(src / pkg).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = f
    return out


def _resolve(name: str, known: dict[str, Path]) -> str | None:
    """The longest known module that `name` is or lies in ('a.b.c' -> 'a.b' if only that)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def module_graph(src: Path = SRC, layers: tuple[str, ...] = LAYERS) -> dict[str, set[str]]:
    """{module: modules of the project it imports}, self-imports left out."""
    known = modules(src, layers)
    graph: dict[str, set[str]] = {}
    for name, f in known.items():
        package = name if f.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                targets = [f"{base}.{a.name}" for a in node.names] + [base]
            for t in targets:
                hit = _resolve(t, known)
                if hit and hit != name:
                    deps.add(hit)
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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
                found.append(sorted(comp))

    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def upward_imports(graph: dict[str, set[str]],
                   layers: tuple[str, ...] = LAYERS) -> list[tuple[str, str]]:
    """(module, imported module) pairs where a package imports a package above it."""
    rank = {p: i for i, p in enumerate(layers)}
    return sorted((m, d) for m, ds in graph.items() for d in ds
                  if rank[d.split(".")[0]] > rank[m.split(".")[0]])


def package_table(src: Path = SRC, layers: tuple[str, ...] = LAYERS) -> str:
    """Markdown: per package its modules, lines, and the packages it imports."""
    graph = module_graph(src, layers)
    known = modules(src, layers)
    rows = ["| package | modules | lines | imports |", "|---|---|---|---|"]
    for pkg in layers:
        mods = [m for m in known if m.split(".")[0] == pkg]
        lines = sum(len(known[m].read_text().splitlines()) for m in mods)
        uses = sorted({d.split(".")[0] for m in mods for d in graph[m]} - {pkg},
                      key=layers.index)
        rows.append(f"| `{pkg}` | {len(mods)} | {lines} | {', '.join(uses) or '-'} |")
    return "\n".join(rows)


def draw(png: Path, src: Path = SRC, layers: tuple[str, ...] = LAYERS) -> None:
    """The module graph as a picture: one row per package (bottom layer at the bottom),
    arrows from importer to imported, coloured by the importer's package."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    graph = module_graph(src, layers)
    pos: dict[str, tuple[float, float]] = {}
    for row, pkg in enumerate(layers):
        mods = sorted(m for m in graph if m.split(".")[0] == pkg)
        for i, m in enumerate(mods):
            pos[m] = ((i + 0.5) / len(mods), row + 0.25 * (i % 2))
    colours = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(18, 11), dpi=80)
    for m, ds in graph.items():
        c = colours(layers.index(m.split(".")[0]))
        for d in ds:
            ax.annotate("", xy=pos[d], xytext=pos[m], arrowprops=dict(
                arrowstyle="->", color=c, alpha=0.25, lw=0.7, shrinkA=4, shrinkB=4))
    for m, (x, y) in pos.items():
        ax.text(x, y, m.split(".", 1)[1] if "." in m else m, fontsize=7, ha="center",
                va="center", bbox=dict(boxstyle="round,pad=0.2", alpha=0.9,
                                       fc=colours(layers.index(m.split(".")[0])), ec="none"))
    ax.set_yticks(range(len(layers)), layers)
    ax.set_xticks([])
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.6, len(layers) - 0.2)
    ax.set_title("Import graph by module (arrow: importer -> imported; generated by "
                 "scripts/import_graph.py)")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", type=Path, help="write the picture here")
    ap.add_argument("--table", action="store_true", help="print the package table")
    args = ap.parse_args(argv)
    graph = module_graph()
    if args.png:
        draw(args.png)
    if args.table:
        print(package_table())
    bad = cycles(graph)
    up = upward_imports(graph)
    for c in bad:
        print("cycle:", " <-> ".join(c), file=sys.stderr)
    for m, d in up:
        print(f"upward import: {m} -> {d}", file=sys.stderr)
    return 1 if bad or up else 0


if __name__ == "__main__":
    sys.exit(main())
