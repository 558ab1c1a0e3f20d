"""The table-mounted RGB-D camera, rendered headless (set ``MUJOCO_GL=egl`` on a CPU machine).

Intrinsics follow OpenCV's pinhole convention (pixel centres at integer coordinates, optical
frame x right, y down, z forward): ``fy = (H / 2) / tan(fovy / 2)``, square pixels, principal
point at the image centre ``((W - 1) / 2, (H - 1) / 2)``. Depth is the distance along the
optical axis [m] with range-dependent noise (stereo-like, std grows with depth squared); pixels
that see nothing are 0.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from vfal.interfaces import CameraIntrinsics, RGBDFrame
from vfal.spatial import Pose

if TYPE_CHECKING:
    from vfal.sim.cell import SimCell

# MuJoCo's camera looks along its -z with y up; OpenCV's optical frame looks along +z, y down.
R_MJCAM_OPTICAL = np.diag([1.0, -1.0, -1.0])
FAR_M = 5.0  # depth beyond this is reported invalid (0): the room behind the table


def intrinsics_from_fovy(width_px: int, height_px: int, fovy_deg: float) -> CameraIntrinsics:
    f = 0.5 * height_px / math.tan(math.radians(fovy_deg) / 2.0)
    K = np.array([[f, 0.0, (width_px - 1) / 2.0], [0.0, f, (height_px - 1) / 2.0], [0.0, 0.0, 1.0]])
    return CameraIntrinsics(width_px, height_px, K)


class SimCamera:
    """An :class:`~vfal.interfaces.RGBDCamera` rendering the cell's ``rgbd`` camera."""

    def __init__(self, cell: SimCell, width_px: int | None = None, height_px: int | None = None):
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
        d = self._cell.data
        R = d.cam_xmat[self._cam_id].reshape(3, 3) @ R_MJCAM_OPTICAL
        return Pose(d.cam_xpos[self._cam_id].copy(), R)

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
        sigma0 = cell.scenario.camera.depth_noise_m
        if sigma0 > 0:
            valid = depth > 0
            noise = self._rng.standard_normal(depth.shape).astype(np.float32)
            depth = np.where(valid, depth + noise * sigma0 * (depth / 0.5) ** 2, 0.0).astype(
                np.float32
            )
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
