"""Calibration in the simulator: the arm visits poses, the camera renders the tag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vfal.perception.apriltag import TagConfig, detect_tag_corners
from vfal.perception.calibration import (
    CalibrationError,
    EyeToHandResult,
    calibrate_eye_to_hand,
    pose_errors,
)
from vfal.perception.calibration_recording import write_calibration_recording
from vfal.scenario import Scenario
from vfal.sim.camera import SimCamera
from vfal.sim.cell import SimCell
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]
SETTLE_S = 1.0  # time at each pose before the capture [s]: the reference filter's lag is 0.2 s


def calibration_poses(T_start: Pose, n: int, seed: int = 0) -> list[Pose]:
    """``n`` tool poses about ``T_start``: up to 60 mm away (lifted, towards the camera) and
    tilted up to 15 deg about each axis, so the hand-eye problem is well conditioned."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        dp = rng.uniform([-0.06, -0.06, 0.02], [0.06, 0.02, 0.10])
        rv = np.radians(rng.uniform(-15.0, 15.0, 3))
        out.append(
            Pose(
                T_start.position_m + dp,
                T_start.rotation @ Pose.from_position_rotvec(np.zeros(3), rv).rotation,
            )
        )
    return out


def _capture_views(
    scenario: Scenario, poses: list[Pose] | None, views: int, width_px: int, height_px: int
) -> tuple[list[Pose], list[NDArray[np.uint8]], FloatArray, Pose]:
    """The arm at each pose (``calibration_poses`` unless given), one render there:
    (reached tool poses, RGB images, K, the true T_base_camera)."""
    cell = SimCell(scenario)
    cam = SimCamera(cell, width_px, height_px)
    T_start = cell.robot.tool_state().T_base_tool
    targets = poses if poses is not None else calibration_poses(T_start, views, scenario.seed)
    reached, images = [], []
    for T in targets:
        t_end = cell.now_s() + SETTLE_S
        while cell.now_s() < t_end:
            cell.robot.command(T, np.zeros(6))
            cell.sleep_until(cell.now_s() + cell.robot.control_period_s)
        images.append(cam.capture().rgb)
        reached.append(cell.robot.tool_state().T_base_tool)
    T_true = cam.T_world_camera()
    K = cam.intrinsics.K
    cam.close()
    return reached, images, K, T_true


def calibrate_sim(
    scenario: Scenario, views: int = 15, width_px: int = 1280, height_px: int = 960
) -> tuple[EyeToHandResult, Pose]:
    """Runs a calibration in the simulated cell.

    Returns:
        (the calibration, the true T_base_camera).

    Raises:
        CalibrationError: Too few views saw the tag.
    """
    tag = TagConfig()
    reached, images, K, T_true = _capture_views(scenario, None, views, width_px, height_px)
    robot_poses, corners = [], []
    for T, rgb in zip(reached, images, strict=True):
        c = detect_tag_corners(rgb, tag)
        if c is not None:
            robot_poses.append(T)
            corners.append(c)
    if len(robot_poses) < 3:
        raise CalibrationError(f"the tag was seen in {len(robot_poses)} of {views} views")
    return calibrate_eye_to_hand(robot_poses, corners, K, tag), T_true


def record_sim_calibration(
    scenario: Scenario,
    out: str | Path,
    views: int = 15,
    width_px: int = 1280,
    height_px: int = 960,
    poses: list[Pose] | None = None,
) -> Pose:
    """Writes a calibration folder (vfal.perception.calibration_recording) from the simulated
    cell: the tag rendered at ``views`` arm poses (or at ``poses``), with the robot's reached
    tool poses standing in for the flange's (the tag is rigid to both). Returns the true
    T_base_camera."""
    reached, images, K, T_true = _capture_views(scenario, poses, views, width_px, height_px)
    write_calibration_recording(out, images, reached, K, TagConfig())
    return T_true


__all__ = ["calibrate_sim", "calibration_poses", "pose_errors", "record_sim_calibration"]
