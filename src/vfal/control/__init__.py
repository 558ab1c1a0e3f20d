"""The VFAL controller family (pure NumPy/SciPy; no MuJoCo, no drivers)."""

from vfal.control.lml import LinearForceModel
from vfal.control.target_filter import (
    ObservationOutcome,
    TargetFilter,
    TargetObservation,
    TargetPrediction,
    TrackingHealth,
)

__all__ = [
    "LinearForceModel",
    "ObservationOutcome",
    "TargetFilter",
    "TargetObservation",
    "TargetPrediction",
    "TrackingHealth",
]
