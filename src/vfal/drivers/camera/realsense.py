"""Intel RealSense D4xx through pyrealsense2 (the optional extra ``realsense``).

Streams: depth (z16) and colour (rgb8) at the same size and rate, depth aligned to the colour
image (``rs.align``), so ``K`` is the colour stream's intrinsics. Depth in metres is the z16
count times the device's depth scale (1 mm by default); 0 stays invalid.

Clock mapping: every sensor is switched to the global time domain
(``rs.option.global_time_enabled``), in which librealsense maps the device's hardware clock onto
the host's system clock (milliseconds since the epoch) by a running linear fit. A frame's
capture time on the runtime's monotonic clock is then

    capture_time_s = depth_timestamp_ms / 1000 - (wall_now_s - clock_now_s)

with ``wall_now_s - clock_now_s`` read at each capture (the two clocks' offset: it only moves
when NTP slews the system clock). The depth frame's timestamp is used, since the pose comes
from the depth. A frame in another time domain, or whose mapped time is in the future or
older than ``max_frame_age_s``, raises :class:`RealSenseError` instead of becoming an estimate.

pyrealsense2 is imported when a camera is opened, never at import, so CI needs no SDK.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pydantic import Field, field_validator

from vfal.config import StrictModel
from vfal.interfaces import CameraIntrinsics, Clock, RGBDFrame

# What the D4xx offers at the colour sensor's sizes used here (Intel's D400 datasheet, table
# "Color stream"): 6, 15, 30 and 60 fps (60 up to 848x480).
FRAME_RATES_HZ = (6, 15, 30, 60)
# Host clock readings bracketing the wall-clock read differ by microseconds; a mapped time up
# to this far ahead of "now" is that rounding, further is a wrong clock.
_FUTURE_SLACK_S = 0.005


class RealSenseError(RuntimeError):
    """The camera cannot be opened, or a frame cannot be used (the message says why)."""


class RealSenseConfig(StrictModel):
    """The camera's streams.

    Attributes:
        serial: The device's serial number (None: the only one connected).
        width_px, height_px: Size of both streams [px].
        fps: Frame rate of both streams [Hz]; one of 6, 15, 30, 60.
        wait_timeout_ms: Longest wait for a frame set [ms].
        max_frame_age_s: A frame whose mapped capture time is older than this when it arrives
            is refused [s] (a stalled USB transfer; the estimate would be stale anyway).
    """

    serial: str | None = None
    width_px: int = Field(default=640, ge=320, le=1280)
    height_px: int = Field(default=480, ge=180, le=720)
    fps: int = Field(default=30)
    wait_timeout_ms: int = Field(default=1000, ge=10, le=10_000)
    max_frame_age_s: float = Field(default=0.2, gt=0.0, le=2.0)

    @field_validator("fps")
    @classmethod
    def _fps(cls, v: int) -> int:
        if v not in FRAME_RATES_HZ:
            raise ValueError(f"{v} fps is not one of {FRAME_RATES_HZ}")
        return v


def _import_rs() -> Any:
    try:
        import pyrealsense2 as rs  # optional extra `realsense`
    except ImportError as e:
        raise RealSenseError(
            "pyrealsense2 is not installed: pip install 'vfal[realsense]' (Intel RealSense SDK)"
        ) from e
    return rs


def connected_serials(rs: Any = None) -> list[str]:
    """Serial numbers of the RealSense devices pyrealsense2 lists (RealSenseError if it is
    not installed)."""
    rs = rs if rs is not None else _import_rs()
    return [str(d.get_info(rs.camera_info.serial_number)) for d in rs.context().query_devices()]


class RealSenseCamera:
    """An :class:`~vfal.interfaces.RGBDCamera` on a D4xx (see the module docstring).

    Args:
        config: Streams and limits.
        clock: The runtime's clock; capture times are mapped onto it.
        rs: The pyrealsense2 module (default: imported now); tests pass a fake.
        wall_clock: The host's system clock [s since the epoch] (what global time follows).
    """

    def __init__(
        self,
        config: RealSenseConfig,
        clock: Clock,
        *,
        rs: Any = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self.clock = clock
        self.rs = rs if rs is not None else _import_rs()
        self.wall_clock = wall_clock
        self.frames = 0
        self.colour_depth_skew_ms_max = 0.0
        rs = self.rs
        c = config
        cfg = rs.config()
        if c.serial is not None:
            cfg.enable_device(c.serial)
        cfg.enable_stream(rs.stream.depth, c.width_px, c.height_px, rs.format.z16, c.fps)
        cfg.enable_stream(rs.stream.color, c.width_px, c.height_px, rs.format.rgb8, c.fps)
        self.pipeline = rs.pipeline()
        try:
            profile = self.pipeline.start(cfg)
        except RuntimeError as e:
            which = c.serial or "the connected D4xx"
            raise RealSenseError(
                f"cannot start {which} at {c.width_px}x{c.height_px} {c.fps} fps: {e}"
            ) from e
        device = profile.get_device()
        for sensor in device.query_sensors():
            if sensor.supports(rs.option.global_time_enabled):
                sensor.set_option(rs.option.global_time_enabled, 1.0)
        self.depth_scale_m = float(device.first_depth_sensor().get_depth_scale())
        if not (np.isfinite(self.depth_scale_m) and self.depth_scale_m > 0):
            self.close()
            raise RealSenseError(f"depth scale {self.depth_scale_m} m per count is not > 0")
        intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])
        self._intrinsics = CameraIntrinsics(int(intr.width), int(intr.height), K)
        self._align = rs.align(rs.stream.color)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    @property
    def frame_rate_hz(self) -> float:
        return float(self.config.fps)

    def wall_minus_clock_s(self) -> float:
        """The system clock minus the runtime's clock now [s] (read between two clock reads)."""
        a = self.clock.now_s()
        w = self.wall_clock()
        b = self.clock.now_s()
        return w - 0.5 * (a + b)

    def to_clock_s(self, global_timestamp_ms: float) -> float:
        """A global-time-domain timestamp [ms] on the runtime's clock [s]."""
        return global_timestamp_ms * 1e-3 - self.wall_minus_clock_s()

    def capture(self) -> RGBDFrame:
        """Waits for the next frame set; depth aligned to colour, stamped on the clock."""
        rs = self.rs
        try:
            frames = self.pipeline.wait_for_frames(self.config.wait_timeout_ms)
        except RuntimeError as e:
            raise RealSenseError(
                f"no frame set within {self.config.wait_timeout_ms} ms: {e}"
            ) from e
        aligned = self._align.process(frames)
        depth, colour = aligned.get_depth_frame(), aligned.get_color_frame()
        if not depth or not colour:
            raise RealSenseError("a frame set without both depth and colour")
        for f, name in ((depth, "depth"), (colour, "colour")):
            domain = f.get_frame_timestamp_domain()
            if domain != rs.timestamp_domain.global_time:
                raise RealSenseError(
                    f"{name} frame timestamp in {domain}, not global_time: its capture time "
                    "cannot be mapped to the host clock (is global_time_enabled supported?)"
                )
        t_s = self.to_clock_s(float(depth.get_timestamp()))
        now = self.clock.now_s()
        age_s = now - t_s
        if not (-_FUTURE_SLACK_S <= age_s <= self.config.max_frame_age_s):
            raise RealSenseError(
                f"frame captured {age_s * 1e3:.1f} ms before now: outside "
                f"[{-_FUTURE_SLACK_S * 1e3:g}, {self.config.max_frame_age_s * 1e3:g}] ms"
            )
        skew = abs(float(colour.get_timestamp()) - float(depth.get_timestamp()))
        self.colour_depth_skew_ms_max = max(self.colour_depth_skew_ms_max, skew)
        W, H = self._intrinsics.width_px, self._intrinsics.height_px
        rgb = np.asanyarray(colour.get_data())
        z16 = np.asanyarray(depth.get_data())
        if rgb.shape != (H, W, 3) or rgb.dtype != np.uint8:
            raise RealSenseError(f"colour frame {rgb.shape} {rgb.dtype}, expected {(H, W, 3)}")
        if z16.shape != (H, W) or z16.dtype != np.uint16:
            raise RealSenseError(f"depth frame {z16.shape} {z16.dtype}, expected {(H, W)}")
        depth_m = z16.astype(np.float32) * np.float32(self.depth_scale_m)
        self.frames += 1
        return RGBDFrame(t_s, np.array(rgb, copy=True), depth_m, self._intrinsics)

    def close(self) -> None:
        try:
            self.pipeline.stop()
        except RuntimeError:
            pass  # not started, or already stopped

    def __enter__(self) -> RealSenseCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
