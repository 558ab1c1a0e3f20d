"""The import graph: every arrow points down the layers, MuJoCo stays in the simulator, and the
packages import each other without circles. Imports inside functions count too (a lazy import
is still an arrow)."""

from __future__ import annotations

import ast
import runpy
from collections import defaultdict
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "vfal"

# Bottom (0) to top: a package may import its own layer and the ones below.
LAYERS = {
    "config": 0,
    "interfaces": 0,
    "spatial": 0,
    "scenario": 0,
    "kinematics": 1,
    "control": 1,
    "sim": 1,
    "safety": 1,
    "perception": 2,
    "drivers": 2,
    "runtime": 3,
    "envs": 4,
    "experiments": 4,
    "cli": 5,
}
# Where MuJoCo may be imported: the simulator alone (the simulated base's geometry reaches
# perception as plain data, vfal.sim.base_geometry, composed in vfal.runtime.sim_perception).
MUJOCO_ALLOWED = {"sim"}


def _imports() -> list[tuple[str, str, str]]:
    """(importing file relative to src/vfal, its package, imported module) for every import."""
    out = []
    for f in sorted(SRC.rglob("*.py")):
        rel = f.relative_to(SRC)
        pkg = rel.parts[0].removesuffix(".py")
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                out.append((rel.as_posix(), pkg, node.module))
            elif isinstance(node, ast.Import):
                out += [(rel.as_posix(), pkg, a.name) for a in node.names]
    return out


def _target(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "vfal" and len(parts) > 1 else None


def test_every_package_has_a_layer() -> None:
    packages = {p.name.removesuffix(".py") for p in SRC.iterdir() if not p.name.startswith("_")}
    assert packages - {"data", "py.typed"} == set(LAYERS)


def test_every_import_points_down_the_layers() -> None:
    up = [
        f"{f} imports {m}"
        for f, pkg, m in _imports()
        if pkg in LAYERS and (t := _target(m)) in LAYERS and LAYERS[t] > LAYERS[pkg]
    ]
    assert up == []


def test_only_the_simulator_imports_mujoco() -> None:
    users = {
        f
        for f, pkg, m in _imports()
        if m.split(".")[0] == "mujoco" and pkg not in MUJOCO_ALLOWED and f not in MUJOCO_ALLOWED
    }
    assert users == set()


def test_perception_knows_no_simulator() -> None:
    """Perception serves the real camera as it serves the simulated one: it imports neither
    the simulator nor MuJoCo (the simulated cell's side lives in runtime)."""
    users = {f for f, pkg, m in _imports() if pkg == "perception" and _target(m) == "sim"}
    assert users == set()


def test_the_packages_import_each_other_without_circles() -> None:
    graph: dict[str, set[str]] = defaultdict(set)
    for _, pkg, m in _imports():
        t = _target(m)
        if t is not None and t != pkg and t in LAYERS:
            graph[pkg].add(t)
    try:
        TopologicalSorter(graph).prepare()
    except CycleError as err:  # pragma: no cover - the failure's message
        raise AssertionError(f"import circle between packages: {err.args[1]}") from None


def _module_level_imports() -> dict[str, set[str]]:
    """Module -> the vfal modules it imports when it is loaded: statements at the top of the
    file, outside ``if TYPE_CHECKING:`` (a lazy import inside a function, or one for the type
    checker only, runs after both modules have loaded and makes no circle)."""
    files = {
        ".".join(f.relative_to(SRC.parent).with_suffix("").parts).removesuffix(".__init__"): f
        for f in sorted(SRC.rglob("*.py"))
    }
    graph: dict[str, set[str]] = defaultdict(set)
    for name, f in files.items():
        for node in ast.parse(f.read_text(), str(f)).body:
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                # "from package import module" imports the module.
                targets = [
                    m if (m := f"{node.module}.{a.name}") in files else node.module
                    for a in node.names
                ]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            graph[name].update(t for t in targets if t.startswith("vfal.") and t != name)
    return graph


def test_the_modules_load_without_circles() -> None:
    try:
        TopologicalSorter(_module_level_imports()).prepare()
    except CycleError as err:  # pragma: no cover - the failure's message
        raise AssertionError(f"module-level import circle: {err.args[1]}") from None


def test_the_drawn_graph_is_the_code_s() -> None:
    """docs/architecture.md's diagram is what scripts/import_graph.py draws from the code."""
    script = runpy.run_path(str(SRC.parents[1] / "scripts" / "import_graph.py"))
    doc = (SRC.parents[1] / "docs" / "architecture.md").read_text()
    want = script["mermaid"](script["package_graph"](SRC), LAYERS)
    assert script["drawn"](doc) == want, "redraw it: python scripts/import_graph.py --write"
    # and the drawing's arrows all point down the layers (the graph test above, on the picture)
    for line in want.splitlines():
        if "-->" in line:
            a, b = (x.strip() for x in line.split("-->"))
            assert LAYERS[b] <= LAYERS[a], line
