"""Test-wide settings, applied before any test module imports MuJoCo."""

import os
import sys
from collections.abc import Iterator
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


@pytest.fixture(autouse=True)
def _short_gil_switch(request: pytest.FixtureRequest) -> Iterator[None]:
    """A real-time test's fake controller, client threads and loop share one interpreter: the
    default 5 ms GIL switch interval is most of an 8 ms cycle, so these tests run at 0.5 ms
    (what `vfal robot` and `vfal fake-controller` set for themselves)."""
    if request.node.get_closest_marker("realtime") is None:
        yield
        return
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(old)
