"""A trial's video: the simulated RGB-D camera's colour frames with a text overlay.

:class:`TrialVideo` is a :class:`vfal.runtime.frames.FrameSink`: :func:`vfal.runtime.run_trial`
hands it one frame per vision capture (``camera.rate_hz``, 20 Hz), and the file plays at that
rate, so it runs in simulated real time. Each frame shows the capture time, the controller's
stage and the averaged Fz of the cycle it was captured in (tool frame [N], negative while the
tool pushes: vfal.spatial.wrench). ``.mp4`` files are MPEG-4 Part 2 (fourcc ``mp4v``, which
OpenCV's bundled FFmpeg writes everywhere); ``.avi`` files are Motion JPEG (``MJPG``).

Example:
    vfal run --method vfal --scenario fixed --seed 0 --video runs/fixed.mp4
"""

from __future__ import annotations

import math
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from vfal.interfaces import RGBDFrame
    from vfal.runtime.loop import Cycle
    from vfal.scenario import Scenario

FOURCC_BY_SUFFIX = {".mp4": "mp4v", ".avi": "MJPG"}
FONT = cv2.FONT_HERSHEY_SIMPLEX
# Glyph height as a fraction of the frame height: 10 px on the default 240 px frame, the
# smallest size at which the Hershey font stays legible after MPEG-4 compression.
TEXT_HEIGHT_FRACTION = 1.0 / 24.0
# A dark outline under the white text keeps it readable over the bright table and the dark
# background alike.
TEXT_COLOUR_BGR = (255, 255, 255)
OUTLINE_COLOUR_BGR = (0, 0, 0)
TEXT_THICKNESS_PX = 1
OUTLINE_THICKNESS_PX = 3
LINE_SPACING = 1.5  # baseline to baseline, in glyph heights


class VideoError(ValueError):
    """The video file cannot be written (unknown suffix, unwritable path, no encoder)."""


class TrialVideo:
    """Writes a trial's camera frames to ``path``, one video frame per capture.

    Args:
        path: ``.mp4`` (mp4v) or ``.avi`` (MJPG); missing folders are created.
        width_px: Frame width [px] (the camera's).
        height_px: Frame height [px].
        fps: Playback rate [frames/s]: the capture rate plays in simulated real time.

    Raises:
        VideoError: At construction, before any frame, when the file cannot be written.
    """

    def __init__(self, path: Path, width_px: int, height_px: int, fps: float):
        path = Path(path)
        fourcc = FOURCC_BY_SUFFIX.get(path.suffix.lower())
        if fourcc is None:
            raise VideoError(
                f"video {path}: suffix {path.suffix!r} not supported: allowed values "
                f"{list(FOURCC_BY_SUFFIX)}"
            )
        if not (math.isfinite(fps) and fps > 0):
            raise VideoError(f"video {path}: fps must be > 0, got {fps}")
        if path.is_dir():
            raise VideoError(f"video {path}: is a directory")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise VideoError(f"video {path}: cannot create its folder: {err}") from None
        self.path = path
        self.size_px = (int(width_px), int(height_px))
        self._writer = cv2.VideoWriter(
            str(path), cv2.VideoWriter.fourcc(*fourcc), fps, self.size_px
        )
        if not self._writer.isOpened():
            raise VideoError(f"video {path}: cannot be opened for writing ({fourcc} encoder)")
        self.frames_written = 0
        text_px = max(1, round(self.size_px[1] * TEXT_HEIGHT_FRACTION))
        self._scale = cv2.getFontScaleFromHeight(FONT, text_px, TEXT_THICKNESS_PX)
        self._line_px = round(LINE_SPACING * text_px)

    @classmethod
    def for_scenario(cls, path: Path, scenario: Scenario) -> TrialVideo:
        """A video of the scenario's camera frames at its capture rate."""
        cam = scenario.camera
        return cls(path, cam.width_px, cam.height_px, cam.rate_hz)

    def on_frame(self, frame: RGBDFrame, cycle: Cycle) -> None:
        """Draws the overlay on the frame and appends it."""
        h, w = frame.rgb.shape[:2]
        if (w, h) != self.size_px:
            raise VideoError(f"video {self.path}: frame {w}x{h} px, expected {self.size_px}")
        bgr = np.ascontiguousarray(frame.rgb[:, :, ::-1])
        fz = "n/a" if cycle.wrench is None else f"{cycle.wrench.wrench_tool[2]:+7.2f} N"
        lines = (f"t {frame.capture_time_s:6.2f} s  {cycle.command.stage.value}", f"Fz {fz}")
        for i, text in enumerate(lines):
            org = (self._line_px // 2, (i + 1) * self._line_px)
            for colour, thickness in (
                (OUTLINE_COLOUR_BGR, OUTLINE_THICKNESS_PX),
                (TEXT_COLOUR_BGR, TEXT_THICKNESS_PX),
            ):
                cv2.putText(bgr, text, org, FONT, self._scale, colour, thickness, cv2.LINE_AA)
        self._writer.write(bgr)
        self.frames_written += 1

    def close(self) -> None:
        """Finishes the file (idempotent)."""
        self._writer.release()

    def __enter__(self) -> TrialVideo:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
