"""Vision sources: where a trial's target estimates come from.

A :class:`VisionSource` is polled once per control cycle with the runtime's clock; it captures
at its own rate and hands back the estimates whose compute finished since the last poll, each
stamped with its capture time (the target filter folds it in there, paper: Asynchronous Visual
Referencing).

:class:`TruthPlusNoiseVision` is the quick source for large simulated sweeps: the simulator's
true hole pose at the capture instant, plus Gaussian position and rotation noise, dropped
frames, occlusion (reported as lost), delivered ``latency_s`` after capture. Its parameters are
the scenario's ``vision`` section.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from vfal.control import TargetObservation
from vfal.scenario import Scenario
from vfal.spatial import Pose

MM = 1e-3


class VisionSource(Protocol):
    def poll(self, now_s: float) -> list[TargetObservation]:
        """Estimates that became available in (last poll, now_s], oldest first."""
        ...


class HolePoseOracle(Protocol):
    """What a truth-based source needs from the simulator."""

    def hole_pose(self) -> Pose: ...


class TruthPlusNoiseVision:
    """Ground truth with the errors and timing of a pose estimator (simulation only).

    Args:
        scenario: Its ``vision``, ``camera.rate_hz`` and ``occlusions`` are used.
        oracle: The simulator (for the hole's true pose at capture).
        rng: The trial's vision noise stream.
    """

    def __init__(self, scenario: Scenario, oracle: HolePoseOracle, rng: np.random.Generator):
        v = scenario.vision
        self.period_s = 1.0 / scenario.camera.rate_hz
        self.latency_s = v.latency_s
        self.sigma_p_m = v.position_noise_mm * MM
        self.sigma_r_rad = np.deg2rad(v.rotation_noise_deg)
        self.p_drop = v.dropout_probability
        self.occlusions = [(o.start_s, o.start_s + o.duration_s) for o in scenario.occlusions]
        self.oracle = oracle
        self.rng = rng
        self.next_capture_s = 0.0
        self._in_flight: deque[TargetObservation] = deque()
        self.captures = 0

    def _occluded(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.occlusions)

    def poll(self, now_s: float) -> list[TargetObservation]:
        if now_s + 1e-9 >= self.next_capture_s:
            self._capture(now_s)
            self.next_capture_s += self.period_s
            while self.next_capture_s <= now_s:  # a long gap between polls: skip, don't burst
                self.next_capture_s += self.period_s
        out = []
        while self._in_flight and self._in_flight[0].available_time_s <= now_s + 1e-9:
            out.append(self._in_flight.popleft())
        return out

    def _capture(self, t: float) -> None:
        self.captures += 1
        # Draw every random number whatever happens, so the noise stream does not depend on
        # which frames were dropped or occluded (paired trials see the same noise).
        dp = self.rng.normal(0.0, self.sigma_p_m, 3)
        dr = self.rng.normal(0.0, self.sigma_r_rad, 3)
        dropped = self.rng.uniform() < self.p_drop
        avail = t + self.latency_s
        T = self.oracle.hole_pose()
        if self._occluded(t):
            self._in_flight.append(TargetObservation(t, avail, T, lost=True))
            return
        if dropped:
            return
        noisy = Pose(T.position_m + dp, Rotation.from_rotvec(dr).as_matrix() @ T.rotation)
        self._in_flight.append(TargetObservation(t, avail, noisy, lost=False))
