"""The VFAL controller family (pure NumPy/SciPy; imports neither MuJoCo nor any driver).

Entry point: :class:`VFALController` with :meth:`VFALController.step` once per control cycle,
configured by :func:`method_config` for one of the paper's methods. The pieces live one concept
per module: the LML contact model (``lml``), the target filter (``target_filter``), the approach
tracker (``approach_tracker``), the control solve (``vision_regularised``), the fin-peak detector
(``fin_peaks``), the stage machine (``stages``), the methods (``methods``), the configuration
(``config``). docs/control.md documents every decision.
"""

from vfal.control.config import ControllerConfig
from vfal.control.controller import ControlCommand, StepInfo, VFALController
from vfal.control.fin_peaks import FinEvent, FinPeakDetector
from vfal.control.lml import LinearForceModel
from vfal.control.methods import (
    METHODS,
    MethodSpec,
    method_config,
    method_names,
    method_problem,
    parse_method,
)
from vfal.control.stages import Event, Stage, StageInputs, StageMachine
from vfal.control.target_filter import (
    ObservationOutcome,
    TargetFilter,
    TargetObservation,
    TargetPrediction,
    TrackingHealth,
)

__all__ = [
    "METHODS",
    "ControlCommand",
    "ControllerConfig",
    "Event",
    "FinEvent",
    "FinPeakDetector",
    "LinearForceModel",
    "MethodSpec",
    "ObservationOutcome",
    "Stage",
    "StageInputs",
    "StageMachine",
    "StepInfo",
    "TargetFilter",
    "TargetObservation",
    "TargetPrediction",
    "TrackingHealth",
    "VFALController",
    "method_config",
    "method_names",
    "method_problem",
    "parse_method",
]
