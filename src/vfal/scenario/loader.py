"""Loading scenarios by built-in name or from a user's YAML file."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from vfal.config import ConfigError, load_yaml_model, validate_model
from vfal.scenario.schema import Scenario


class ScenarioError(ConfigError):
    """A scenario that cannot be loaded; the message names the field, value and what is allowed."""


def builtin_names() -> list[str]:
    root = resources.files("vfal.scenario").joinpath("builtin")
    return sorted(p.name.removesuffix(".yaml") for p in root.iterdir() if p.name.endswith(".yaml"))


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    return validate_model(Scenario, data, source, kind="scenario", error=ScenarioError)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (``vfal scenarios`` lists them) or a YAML file by path."""
    key = str(name_or_path)
    if key in builtin_names():
        text = resources.files("vfal.scenario").joinpath("builtin", f"{key}.yaml").read_text()
        return load_yaml_model(
            Scenario, text, f"'{key}' (built-in)", kind="scenario", error=ScenarioError
        )
    path = Path(key)
    if not path.is_file():
        raise ScenarioError(
            f"unknown scenario '{key}': not a file, and not one of the built-ins {builtin_names()}"
        )
    return load_yaml_model(Scenario, path, f"'{path}'", kind="scenario", error=ScenarioError)
