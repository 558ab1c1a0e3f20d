"""Shared fixtures of the safety tests."""

from __future__ import annotations

import sys
from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True)
def _short_gil_switch() -> Iterator[None]:
    # The fake controller, the client's thread and the test loop share one interpreter; the
    # default 5 ms GIL switch interval is most of an 8 ms cycle.
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(old)
