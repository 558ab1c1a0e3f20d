"""Test-wide settings, applied before any test module imports MuJoCo."""

import os
from pathlib import Path

import pytest

# Headless rendering on the CPU (Mesa); MuJoCo reads this at import.
os.environ.setdefault("MUJOCO_GL", "egl")

# Tests that hold real-time deadlines against loopback fakes (8 ms Stream Motion cycles): they
# are marked `realtime`, and scripts/test.sh runs them on their own after the parallel run, so
# that a simulation test on the other core cannot starve them into missed-command alarms.
_REALTIME_DIRS = ("drivers", "safety")
_REALTIME_FILES = ("test_realtime.py",)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        p = Path(str(item.fspath))
        if p.parent.name in _REALTIME_DIRS or p.name in _REALTIME_FILES:
            item.add_marker(pytest.mark.realtime)
