"""Comparing nested model dumps (``model_dump()`` of the project's configs and scenarios)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def differing_paths(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> set[str]:
    """The dotted paths of the leaves where two nested dumps differ (a key on one side only
    counts as a difference)."""
    out: set[str] = set()
    for k in a.keys() | b.keys():
        x, y = a.get(k), b.get(k)
        if isinstance(x, Mapping) and isinstance(y, Mapping):
            out |= differing_paths(x, y, f"{prefix}{k}.")
        elif x != y:
            out.add(prefix + k)
    return out
