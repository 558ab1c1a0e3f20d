"""The runtime: drives a controller through the project's interfaces on a clock."""

from vfal.runtime.frames import FrameSink
from vfal.runtime.loop import ControlLoop, Cycle
from vfal.runtime.trial import TrialResult, run_trial
from vfal.runtime.vision import TruthPlusNoiseVision, VisionSource

__all__ = [
    "ControlLoop",
    "Cycle",
    "FrameSink",
    "TrialResult",
    "TruthPlusNoiseVision",
    "VisionSource",
    "run_trial",
]
