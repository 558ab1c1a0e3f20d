"""The fakes stay out of the production path: importing the drivers, the robot runtime or the
CLI's robot command pulls in no fake (only `vfal fake-controller`'s module uses them)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src" / "vfal"
ALLOWED = {SRC / "drivers" / "cli.py"}  # the `vfal fake-controller` command


def test_no_production_module_imports_a_fake() -> None:
    offenders = []
    for path in SRC.rglob("*.py"):
        if path in ALLOWED or (SRC / "drivers" / "fakes") in path.parents:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            if any(n.startswith("vfal.drivers.fakes") for n in names):
                offenders.append(str(path.relative_to(SRC)))
    assert offenders == []


def test_importing_the_robot_runtime_loads_no_fake() -> None:
    code = (
        "import sys, vfal.drivers.ft, vfal.drivers.fanuc.rmi, vfal.runtime.robot_session; "
        "print(','.join(m for m in sys.modules if m.startswith('vfal.drivers.fakes')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
