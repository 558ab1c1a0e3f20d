"""Scenario files: the typed schema of a simulated cell, and loading by name or path."""

from vfal.scenario.loader import ScenarioError, builtin_names, load_scenario, scenario_from_dict
from vfal.scenario.schema import Range, Scenario

__all__ = [
    "Range",
    "Scenario",
    "ScenarioError",
    "builtin_names",
    "load_scenario",
    "scenario_from_dict",
]
