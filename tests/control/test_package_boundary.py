"""vfal.control is hardware-agnostic: importing it pulls in neither MuJoCo, a driver nor the sim."""

from __future__ import annotations

import subprocess
import sys


def test_control_imports_no_simulator_or_driver() -> None:
    code = (
        "import sys, vfal.control; "
        "bad = [m for m in sys.modules if m.split('.')[0] == 'mujoco' "
        "or m.startswith(('vfal.sim', 'vfal.drivers'))]; "
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
