"""Draws the package import graph of src/vfal as a Mermaid flowchart, the layers as rows.

    python scripts/import_graph.py            # prints the diagram
    python scripts/import_graph.py --write    # rewrites the diagram in docs/architecture.md

Every import counts, lazy ones inside functions too (a lazy import is still an arrow). The
layers are tests/test_layers.py's; that test also checks that docs/architecture.md's diagram is
this script's output, so the drawing cannot drift from the code.
"""

from __future__ import annotations

import argparse
import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "vfal"
DOC = ROOT / "docs" / "architecture.md"
BEGIN, END = "```mermaid", "```"


def package_graph(src: Path = SRC) -> dict[str, set[str]]:
    """Package -> the other vfal packages it imports (top-level modules count as packages)."""
    graph: dict[str, set[str]] = defaultdict(set)
    for f in sorted(src.rglob("*.py")):
        pkg = f.relative_to(src).parts[0].removesuffix(".py")
        if pkg.startswith("_"):
            continue
        graph.setdefault(pkg, set())  # every package is a node, importing or not
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            mods = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                mods = [node.module]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            for m in mods:
                parts = m.split(".")
                if parts[0] == "vfal" and len(parts) > 1 and parts[1] != pkg:
                    graph[pkg].add(parts[1])
    return graph


def mermaid(graph: dict[str, set[str]], layers: dict[str, int]) -> str:
    """The graph as a Mermaid flowchart, bottom layer last, one subgraph per layer."""
    lines = [BEGIN, "flowchart TB"]
    for level in sorted(set(layers.values()), reverse=True):
        members = sorted(p for p, lv in layers.items() if lv == level and p in graph)
        lines.append(f'  subgraph L{level}["layer {level}"]')
        lines += [f"    {p}" for p in members]
        lines.append("  end")
    for p in sorted(graph):
        lines += [f"  {p} --> {t}" for t in sorted(graph[p]) if t in graph]
    lines.append(END)
    return "\n".join(lines)


def _layers() -> dict[str, int]:
    tree = ast.parse((ROOT / "tests" / "test_layers.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "LAYERS" for t in node.targets
        ):
            layers: dict[str, int] = ast.literal_eval(node.value)
            return layers
    raise SystemExit("tests/test_layers.py defines no LAYERS")


def drawn(doc: str) -> str:
    """The Mermaid block of ``doc`` (the first one)."""
    start = doc.index(BEGIN)
    return doc[start : doc.index(END, start + len(BEGIN)) + len(END)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="rewrite docs/architecture.md's diagram")
    args = ap.parse_args()
    diagram = mermaid(package_graph(), _layers())
    if args.write:
        doc = DOC.read_text()
        DOC.write_text(doc.replace(drawn(doc), diagram))
    else:
        print(diagram)


if __name__ == "__main__":
    main()
