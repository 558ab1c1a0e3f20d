"""The safety layer between every controller and every robot backend (simulator included)."""

from vfal.safety.config import ForceLimits, SafetyConfig, WorkspaceBox
from vfal.safety.guard import HoleEstimate, SafetyEvent, SafetyLayer, SafetyState

__all__ = [
    "ForceLimits",
    "HoleEstimate",
    "SafetyConfig",
    "SafetyEvent",
    "SafetyLayer",
    "SafetyState",
    "WorkspaceBox",
]
