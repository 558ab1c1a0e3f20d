"""Camera frames of a trial, handed to frame sinks (a video, a recording with images).

A trial that renders anyway (the CAD estimator) hands its sinks the very frames the estimator
registered: :class:`TappedCamera` sits between the camera and the estimator and keeps each
capture. A trial whose estimator does not render (``fast``) renders them for the sinks with
:class:`RenderingVision`, on the vision source's own schedule (``camera.rate_hz``, 20 Hz),
at the start of the control cycle, as the CAD source does. Either way the frames never reach
the controller, and the camera draws its depth noise from its own stream: a trial's results
are the same with and without sinks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from vfal.control import TargetObservation
from vfal.interfaces import RGBDFrame
from vfal.runtime.vision import CaptureSchedule, RenderingCamera, VisionSource

if TYPE_CHECKING:
    from vfal.runtime.loop import Cycle


class FrameSink(Protocol):
    """What :func:`vfal.runtime.run_trial` hands each camera frame to, after the control cycle
    during which it was captured (``cycle`` gives the stage and the averaged wrench)."""

    def on_frame(self, frame: RGBDFrame, cycle: Cycle) -> None: ...


class TappedCamera:
    """A camera that keeps every frame it captures until :meth:`take` collects them.

    Args:
        camera: The camera rendering the frames.
    """

    def __init__(self, camera: RenderingCamera):
        self.camera = camera
        self._pending: list[RGBDFrame] = []

    def capture(self) -> RGBDFrame:
        frame = self.camera.capture()
        self._pending.append(frame)
        return frame

    def take(self) -> list[RGBDFrame]:
        """The frames captured since the last call, oldest first."""
        out, self._pending = self._pending, []
        return out


class RenderingVision:
    """A vision source that also renders the camera at ``rate_hz`` (for frame sinks); the
    estimates are those of ``vision``, untouched.

    Args:
        vision: The trial's vision source (one that does not render).
        camera: Where the frames go.
        rate_hz: Capture rate [Hz].
    """

    def __init__(self, vision: VisionSource, camera: TappedCamera, rate_hz: float):
        self.vision = vision
        self.camera = camera
        self.schedule = CaptureSchedule(1.0 / rate_hz)

    def poll(self, now_s: float) -> list[TargetObservation]:
        if self.schedule.due(now_s):
            self.camera.capture()
        return self.vision.poll(now_s)
