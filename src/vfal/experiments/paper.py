"""The paper's reported numbers (``paper_results.yaml``, a copy of
shared/reference/paper_results.yaml shipped as package data)."""

from __future__ import annotations

from functools import cache
from importlib import resources
from typing import Any

import yaml


@cache
def paper_results() -> dict[str, Any]:
    """Every table of the paper and its claims C1-C11, as loaded from the YAML file."""
    text = resources.files("vfal.experiments").joinpath("paper_results.yaml").read_text()
    data: dict[str, Any] = yaml.safe_load(text)
    return data


def paper_entry(path: tuple[str, ...] | None) -> dict[str, Any] | None:
    """The paper's row at ``path`` (keys into the YAML), or None for rows the paper lacks."""
    if path is None:
        return None
    node: Any = paper_results()
    for key in path:
        node = node[key]
    out: dict[str, Any] = node
    return out


def claims() -> dict[str, str]:
    """The claims C1-C11 by id, in the paper's words."""
    out: dict[str, str] = paper_results()["claims"]
    return out
