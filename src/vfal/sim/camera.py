"""The table-mounted RGB-D camera, rendered headless (set ``MUJOCO_GL=egl`` on a CPU machine).

Intrinsics follow OpenCV's pinhole convention (pixel centres at integer coordinates, optical
frame x right, y down, z forward): ``fy = (H / 2) / tan(fovy / 2)``, square pixels, principal
point at the image centre ``((W - 1) / 2, (H - 1) / 2)``. Depth is the distance along the
optical axis [m]; pixels that see nothing are 0.

Depth noise models a RealSense D435-class active stereo camera (the fields of
:class:`~vfal.scenario.schema.CameraConfig` give the numbers and their sources):

- per-pixel RMS error from Intel's stereo formula ``z^2 * subpixel / (f_native * baseline)``
  (:func:`depth_rms_m`), set by the physical imager (its native focal length in pixels), not by
  the render resolution;
- spatially correlated, as stereo matching aggregates over a window: white Gaussian noise
  smoothed by a Gaussian kernel and rescaled to unit per-pixel std
  (:func:`correlated_unit_noise`), so the correlation between pixels ``d`` apart is
  ``exp(-d^2 / L^2)`` with ``L`` the configured length converted to render pixels
  (:func:`correlation_length_render_px`);
- quantised to the depth unit (z16 at 1 mm).
"""

from __future__ import annotations

import math
from typing import Protocol

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from vfal.interfaces import CameraIntrinsics, RGBDFrame
from vfal.scenario.schema import CameraConfig, Scenario
from vfal.spatial import Pose


class CameraHost(Protocol):
    """What the camera needs of the cell it renders (:class:`vfal.sim.cell.SimCell` is one):
    the model and data, the scenario's camera section, the trial seed, the clock and the
    camera's true pose."""

    model: mujoco.MjModel
    data: mujoco.MjData
    seed: int

    @property
    def scenario(self) -> Scenario: ...

    @property
    def time_s(self) -> float: ...

    def camera_pose(self) -> Pose: ...


# MuJoCo's camera looks along its -z with y up; OpenCV's optical frame looks along +z, y down.
R_MJCAM_OPTICAL = np.diag([1.0, -1.0, -1.0])
FAR_M = 5.0  # depth beyond this is reported invalid (0): the room behind the table


def intrinsics_from_fovy(width_px: int, height_px: int, fovy_deg: float) -> CameraIntrinsics:
    f = 0.5 * height_px / math.tan(math.radians(fovy_deg) / 2.0)
    K = np.array([[f, 0.0, (width_px - 1) / 2.0], [0.0, f, (height_px - 1) / 2.0], [0.0, 0.0, 1.0]])
    return CameraIntrinsics(width_px, height_px, K)


def depth_rms_m(depth_m: NDArray[np.float32], cfg: CameraConfig) -> NDArray[np.float32]:
    """Per-pixel RMS depth error [m] at depth ``depth_m``: ``z^2 * subpixel / (f * baseline)``."""
    k = cfg.depth_subpixel_rms_px / (cfg.depth_focal_native_px * cfg.depth_baseline_m)
    return (np.float32(k) * depth_m * depth_m).astype(np.float32, copy=False)


def correlation_length_render_px(cfg: CameraConfig, focal_render_px: float) -> float:
    """The noise's correlation length in render pixels: the native length times the ratio of
    the render's focal length to the native imager's (both in pixels, i.e. per radian)."""
    return cfg.depth_correlation_native_px * focal_render_px / cfg.depth_focal_native_px


def noise_kernel(length_px: float) -> NDArray[np.float32]:
    """1D Gaussian kernel (``sigma = length / 2``) whose separable 2D convolution turns white
    noise into noise with correlation ``exp(-d^2 / length^2)``; normalised to unit sum of
    squares so that the 2D result has unit variance ((sum k^2)^2 = 1)."""
    sigma = 0.5 * length_px
    r = max(1, math.ceil(3.0 * sigma))
    x = np.arange(-r, r + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return (k / math.sqrt(float(np.sum(k * k)))).astype(np.float32)


def correlated_unit_noise(
    rng: np.random.Generator, shape: tuple[int, int], length_px: float
) -> NDArray[np.float32]:
    """Stationary Gaussian noise of unit per-pixel std and correlation length ``length_px``
    (white noise where the length is under a quarter pixel). Drawn on a grid padded by the
    kernel's radius and cropped, so the borders have the same statistics as the centre."""
    if length_px < 0.25:
        return rng.standard_normal(shape, dtype=np.float32)
    k = noise_kernel(length_px)
    r = (len(k) - 1) // 2
    h, w = shape
    white = rng.standard_normal((h + 2 * r, w + 2 * r), dtype=np.float32)
    smooth = cv2.sepFilter2D(white, cv2.CV_32F, k, k, borderType=cv2.BORDER_CONSTANT)
    return np.ascontiguousarray(smooth[r : r + h, r : r + w])


def add_depth_noise(
    depth_m: NDArray[np.float32],
    cfg: CameraConfig,
    focal_render_px: float,
    rng: np.random.Generator,
) -> NDArray[np.float32]:
    """Stereo depth noise, then quantisation, on a rendered depth image (0 = invalid, kept)."""
    valid = depth_m > 0
    out = depth_m
    if cfg.depth_subpixel_rms_px > 0:
        length = correlation_length_render_px(cfg, focal_render_px)
        h, w = depth_m.shape
        noise = correlated_unit_noise(rng, (h, w), length)
        out = depth_m + noise * depth_rms_m(depth_m, cfg)
    if cfg.depth_unit_m > 0:
        unit = np.float32(cfg.depth_unit_m)
        out = np.rint(out / unit) * unit
    return np.where(valid, out, np.float32(0.0)).astype(np.float32, copy=False)


class SimCamera:
    """An :class:`~vfal.interfaces.RGBDCamera` rendering the cell's ``rgbd`` camera."""

    def __init__(self, cell: CameraHost, width_px: int | None = None, height_px: int | None = None):
        cfg = cell.scenario.camera
        self._cell = cell
        self._w = int(width_px or cfg.width_px)
        self._h = int(height_px or cfg.height_px)
        self._intr = intrinsics_from_fovy(self._w, self._h, cfg.fovy_deg)
        self._renderer = mujoco.Renderer(cell.model, self._h, self._w)
        self._cam_id = mujoco.mj_name2id(cell.model, mujoco.mjtObj.mjOBJ_CAMERA, "rgbd")
        self._rng = np.random.default_rng(cell.seed + 7919)  # camera noise stream, per trial

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intr

    @property
    def frame_rate_hz(self) -> float:
        return self._cell.scenario.camera.rate_hz

    def T_world_camera(self) -> Pose:
        """True pose of the optical frame in the world (= robot base) frame."""
        return self._cell.camera_pose()

    def capture(self) -> RGBDFrame:
        cell = self._cell
        r = self._renderer
        r.disable_depth_rendering()
        r.update_scene(cell.data, camera=self._cam_id)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        r.update_scene(cell.data, camera=self._cam_id)
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        depth[depth > FAR_M] = 0.0
        depth = add_depth_noise(depth, cell.scenario.camera, self._intr.K[1, 1], self._rng)
        return RGBDFrame(cell.time_s, rgb, depth, self._intr)

    def segmentation(self) -> NDArray[np.int32]:
        """Per-pixel body id (-1 for background); ground truth for tests and masks."""
        r = self._renderer
        r.enable_segmentation_rendering()
        r.update_scene(self._cell.data, camera=self._cam_id)
        seg = r.render()
        r.disable_segmentation_rendering()
        geom_ids = seg[:, :, 0]
        body = np.where(geom_ids >= 0, self._cell.model.geom_bodyid[np.maximum(geom_ids, 0)], -1)
        return body.astype(np.int32)

    def close(self) -> None:
        self._renderer.close()
