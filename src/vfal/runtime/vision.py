"""Vision sources: where a trial's target estimates come from.

A :class:`VisionSource` is polled once per control cycle with the runtime's clock; it captures
at its own rate and hands back the estimates whose compute finished since the last poll, each
stamped with its capture time (the target filter folds it in there, paper: Asynchronous Visual
Referencing).

:class:`TruthPlusNoiseVision` is the quick source for large simulated sweeps (the perception
package's ``fast`` estimator): the simulator's true hole pose at the capture instant, perturbed
by :class:`vfal.perception.fast_estimator.FastPoseEstimator` (Gaussian position and rotation
noise, dropped frames), occlusion and a hole outside the camera's field of view reported as
lost, delivered ``latency_s`` after capture. Its
parameters are the scenario's ``vision`` section. The estimator applies its perturbation to
whatever pose it is given; here that is the hole's pose in the robot base frame.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

import numpy as np

from vfal.control import TargetObservation
from vfal.interfaces import RGBDFrame
from vfal.perception.estimator import PoseEstimator, to_observation
from vfal.perception.fast_estimator import FastPoseEstimator, FieldOfView
from vfal.scenario import Scenario
from vfal.spatial import Pose


class VisionSource(Protocol):
    def poll(self, now_s: float) -> list[TargetObservation]:
        """Estimates that became available in (last poll, now_s], oldest first."""
        ...


class HolePoseOracle(Protocol):
    """What a truth-based source needs from the simulator."""

    def hole_pose(self) -> Pose: ...


class CaptureSchedule:
    """Capture instants at a fixed rate on a polled clock: a capture is due at the first poll
    at or after each tick ``k * period_s``; ticks passed during a long gap between polls are
    skipped, not burst.

    Args:
        period_s: Capture period [s].
    """

    def __init__(self, period_s: float):
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.period_s = period_s
        self.next_capture_s = 0.0

    def due(self, now_s: float) -> bool:
        """Whether to capture at ``now_s``; advances to the next tick when it is."""
        # 1 ns of slack: a tick and the clock's whole-step time can differ by rounding.
        if now_s + 1e-9 < self.next_capture_s:
            return False
        self.next_capture_s += self.period_s
        while self.next_capture_s <= now_s:
            self.next_capture_s += self.period_s
        return True


class TruthPlusNoiseVision:
    """Ground truth with the errors and timing of a pose estimator (simulation only).

    Args:
        scenario: Its ``vision``, ``camera.rate_hz`` and ``occlusions`` are used.
        oracle: The simulator (for the hole's true pose at capture).
        rng: The trial's vision noise stream.
        T_bias: A calibration error as the rigid map from the true base frame to the one the
            pipeline believes in (``T_base_camera @ dT @ T_base_camera^-1``), applied to every
            estimate; None for an exact calibration.
        view: Where the camera sees the hole (the true camera); a capture with the hole's
            centre outside gives a lost estimate. None: everywhere.
    """

    def __init__(
        self,
        scenario: Scenario,
        oracle: HolePoseOracle,
        rng: np.random.Generator,
        T_bias: Pose | None = None,
        view: FieldOfView | None = None,
    ):
        v = scenario.vision
        self.T_bias = T_bias
        self.view = view
        self.schedule = CaptureSchedule(1.0 / scenario.camera.rate_hz)
        self.latency_s = v.latency_s
        self.estimator = FastPoseEstimator(
            v.position_noise_mm, v.rotation_noise_deg, v.latency_s, v.dropout_probability, rng
        )
        self.occlusions = [(o.start_s, o.start_s + o.duration_s) for o in scenario.occlusions]
        self.oracle = oracle
        self._in_flight: deque[TargetObservation] = deque()
        self.captures = 0

    def _occluded(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.occlusions)

    def poll(self, now_s: float) -> list[TargetObservation]:
        if self.schedule.due(now_s):
            self._capture(now_s)
        out = []
        while self._in_flight and self._in_flight[0].available_time_s <= now_s + 1e-9:
            out.append(self._in_flight.popleft())
        return out

    def _capture(self, t: float) -> None:
        self.captures += 1
        T = self.oracle.hole_pose()
        est = self.estimator.estimate(T, t)  # draws its noise whatever happens next
        avail = t + self.latency_s
        if self._occluded(t) or (self.view is not None and not self.view.contains(T.position_m)):
            self._in_flight.append(TargetObservation(t, avail, T, lost=True))
            return
        if est.lost:
            return  # a dropped frame gives no estimate at all
        T_est = est.T_camera_object if self.T_bias is None else self.T_bias @ est.T_camera_object
        self._in_flight.append(TargetObservation(t, avail, T_est, lost=False))


class RenderingCamera(Protocol):
    """What the CAD source needs from a camera: frames, and where it is (calibration)."""

    def capture(self) -> RGBDFrame: ...


class CadVision:
    """The CAD-based RGB-D estimator on the camera's frames (issue: perception).

    Each 20 Hz capture is rendered, registered against the base's CAD model, and turned into a
    hole pose in the robot base frame with the camera-to-base transform (from a calibration
    file, or the simulator's true camera pose when none is given). It becomes available at
    capture time plus ``latency_s`` when configured (reproducible sweeps), else plus the
    measured compute time.

    Args:
        camera: The RGB-D camera.
        estimator: A :class:`vfal.perception.PoseEstimator`.
        T_base_camera: The camera's optical frame in the robot base frame.
        T_object_hole: The hole frame on the tracked object (``CadModel.T_object_hole``).
        rate_hz: Capture rate [Hz].
        latency_s: Configured capture-to-availability delay [s], or None for measured.
    """

    def __init__(
        self,
        camera: RenderingCamera,
        estimator: PoseEstimator,
        T_base_camera: Pose,
        T_object_hole: Pose,
        rate_hz: float,
        latency_s: float | None,
    ):
        self.camera = camera
        self.estimator = estimator
        self.T_base_camera = T_base_camera
        self.T_object_hole = T_object_hole
        self.schedule = CaptureSchedule(1.0 / rate_hz)
        self.latency_s = latency_s
        self._in_flight: deque[TargetObservation] = deque()
        self.captures = 0

    def poll(self, now_s: float) -> list[TargetObservation]:
        if self.schedule.due(now_s):
            frame = self.camera.capture()
            est = self.estimator.track(
                frame.intrinsics.K, frame.rgb, frame.depth_m, frame.capture_time_s
            )
            self.captures += 1
            obs = to_observation(est, self.T_base_camera, self.T_object_hole, self.latency_s)
            self._in_flight.append(obs)
        out = []
        while self._in_flight and self._in_flight[0].available_time_s <= now_s + 1e-9:
            out.append(self._in_flight.popleft())
        return out
