"""Vision in its own thread for the real-time loop: :class:`VisionWorker` runs a
:class:`TargetEstimator` at its rate and hands time-stamped estimates to the loop, which polls
them without blocking; :class:`SyntheticHoleCamera` is the estimator of a cell with no camera
(the fake cell's synthetic target)."""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from vfal.control import TargetObservation
from vfal.interfaces import Clock
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]


class TargetEstimator(Protocol):
    """One capture and estimate: what the vision worker runs at its rate.

    ``estimate(capture_time_s)`` captures (or is told the capture time of) one frame and
    returns the hole estimate stamped with its capture time, and with the time it becomes
    available if that is later than when the call returns (a modelled latency); None for a
    dropped frame.
    """

    def estimate(self, capture_time_s: float) -> TargetObservation | None: ...


class VisionWorker:
    """Implements :class:`vfal.runtime.vision.VisionSource` with the estimator in its own thread.

    Each capture runs ``estimator.estimate`` in the worker thread; the result is stamped
    available no earlier than when it was actually finished, and :meth:`poll` (the control
    loop, never blocking on vision) hands over those available by ``now_s``, oldest first.
    An estimator exception is counted (``errors``) and the worker carries on.

    Args:
        estimator: The capture-and-estimate step.
        clock: The runtime's clock (time stamps).
        rate_hz: Capture rate [Hz].
    """

    def __init__(self, estimator: TargetEstimator, clock: Clock, rate_hz: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz: {rate_hz} must be > 0")
        self.estimator = estimator
        self.clock = clock
        self.period_s = 1.0 / rate_hz
        self.captures = 0
        self.delivered = 0
        self.errors = 0
        self.last_error: str | None = None
        self._pending: deque[TargetObservation] = deque(maxlen=256)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> VisionWorker:
        self._thread = threading.Thread(target=self._run, name="vfal-vision", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def __enter__(self) -> VisionWorker:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def poll(self, now_s: float) -> list[TargetObservation]:
        out = []
        with self._lock:
            while self._pending and self._pending[0].available_time_s <= now_s:
                out.append(self._pending.popleft())
        self.delivered += len(out)
        return out

    def _run(self) -> None:
        t_next = self.clock.now_s()
        while not self._stop.is_set():
            t_cap = self.clock.now_s()
            try:
                obs = self.estimator.estimate(t_cap)
            except Exception as e:
                self.errors += 1
                self.last_error = f"{type(e).__name__}: {e}"
                obs = None
            self.captures += 1
            if obs is not None:
                done = self.clock.now_s()
                if obs.available_time_s < done:
                    obs = replace(obs, available_time_s=done)
                with self._lock:
                    self._pending.append(obs)
            t_next += self.period_s
            now = self.clock.now_s()
            while t_next <= now:  # fell behind: skip captures rather than burst
                t_next += self.period_s
            # A plain sleep, not the clock's spin: the control loop needs the CPU more.
            self._stop.wait(t_next - now)


@dataclass
class SyntheticHoleCamera:
    """The fake cell's stand-in for a camera (there is none on the fake controller).

    The hole is ``T_base_hole`` moved by ``amplitude_m * sin(2 pi t / period_s)`` (base frame);
    each estimate adds white Gaussian noise of std ``position_noise_m`` per position component
    and ``rotation_noise_rad`` per rotation-vector component, and becomes available
    ``latency_s`` after capture.

    Attributes:
        T_base_hole: Hole frame at rest in the robot base frame (+z into the hole).
        amplitude_m: (3,) motion amplitude per base axis [m].
        period_s: Motion period [s].
        latency_s: Capture-to-availability delay [s].
        position_noise_m: Position noise std [m].
        rotation_noise_rad: Rotation noise std [rad].
        seed: Noise seed.
    """

    T_base_hole: Pose
    amplitude_m: FloatArray = field(default_factory=lambda: np.zeros(3))
    period_s: float = 10.0
    latency_s: float = 0.08
    position_noise_m: float = 7e-4
    rotation_noise_rad: float = math.radians(0.3)
    seed: int = 0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def true_pose(self, t_s: float) -> Pose:
        s = math.sin(2.0 * math.pi * t_s / self.period_s)
        return Pose(self.T_base_hole.position_m + self.amplitude_m * s, self.T_base_hole.rotation)

    def estimate(self, capture_time_s: float) -> TargetObservation:
        T = self.true_pose(capture_time_s)
        dp = self._rng.normal(0.0, self.position_noise_m, 3)
        dr = self._rng.normal(0.0, self.rotation_noise_rad, 3)
        R = Pose.from_position_rotvec(np.zeros(3), dr).rotation @ T.rotation
        return TargetObservation(
            capture_time_s,
            capture_time_s + self.latency_s,
            Pose(T.position_m + dp, R),
        )
