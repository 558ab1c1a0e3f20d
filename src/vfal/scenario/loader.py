"""Loading scenarios by built-in name or from a user's YAML file."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from vfal.scenario.schema import Scenario


class ScenarioError(ValueError):
    """A scenario that cannot be loaded; the message names the field, value and what is allowed."""


def builtin_names() -> list[str]:
    root = resources.files("vfal.scenario").joinpath("builtin")
    return sorted(p.name.removesuffix(".yaml") for p in root.iterdir() if p.name.endswith(".yaml"))


def _format(err: ValidationError, source: str) -> str:
    lines = [f"invalid scenario {source}:"]
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"]) or "<root>"
        value = e.get("input")
        shown = "(missing)" if e["type"] == "missing" else repr(value)
        msg = e["msg"]
        if e["type"] == "literal_error" and "expected" in e.get("ctx", {}):
            msg = f"allowed values: {e['ctx']['expected']}"
        elif e["type"] == "extra_forbidden":
            msg = "unknown field"
        elif e["type"] == "finite_number" or (
            isinstance(value, float) and not math.isfinite(value)
        ):
            msg = "must be a finite number"
        lines.append(f"  {loc} = {shown}: {msg}")
    return "\n".join(lines)


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(f"invalid scenario {source}: top level must be a mapping")
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format(err, source)) from None


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (``vfal scenarios`` lists them) or a YAML file by path."""
    text: str
    key = str(name_or_path)
    if key in builtin_names():
        text = resources.files("vfal.scenario").joinpath("builtin", f"{key}.yaml").read_text()
        source = f"'{key}' (built-in)"
    else:
        path = Path(key)
        if not path.is_file():
            raise ScenarioError(
                f"unknown scenario '{key}': not a file, and not one of the built-ins "
                f"{builtin_names()}"
            )
        text = path.read_text()
        source = f"'{path}'"
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ScenarioError(f"invalid scenario {source}: not valid YAML: {err}") from None
    return scenario_from_dict(data, source)
