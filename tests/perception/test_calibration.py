"""Hand-eye calibration: the tag's corners on a synthetic image, the solver and its refinement
on synthetic poses, and the full loop on renders."""

import cv2
import numpy as np
import pytest

from vfal.perception.apriltag import TagConfig, detect_tag, detect_tag_corners
from vfal.perception.calibration import (
    CalibrationError,
    calibrate_eye_to_hand,
    pose_errors,
    solve_eye_to_hand,
)
from vfal.spatial import Pose

K_SIM = np.array([[866.0, 0.0, 639.5], [0.0, 866.0, 479.5], [0.0, 0.0, 1.0]])  # 1280x960, 58 deg
T_BASE_CAMERA = Pose.from_position_rotvec([0.6, -0.55, 0.45], [2.1, 0.1, 0.05])
T_TOOL_TAG = Pose.from_position_rotvec([0.0, 0.07, -0.02], [0.2, -0.1, 1.0])


def _tag_image(T_camera_tag: Pose, tag: TagConfig, supersample: int = 8) -> np.ndarray:
    """A 1280x960 grey image of the tag, each pixel the exact average over its area (rendered
    ``supersample`` times finer, then box-filtered)."""
    cell, margin = 32, 32  # texels per cell; white margin of one cell, like the simulated tag
    marker = cv2.aruco.generateImageMarker(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), tag.tag_id, 8 * cell, 1
    )
    tex = cv2.copyMakeBorder(marker, margin, margin, margin, margin, cv2.BORDER_CONSTANT, value=255)
    # Texel centre (x, y) -> tag plane (X right, Y up) [m]; the black square spans texel edges
    # margin .. margin + 8 cells, i.e. centres margin - 0.5 .. margin + 8 cells - 0.5.
    c = margin - 0.5 + 4 * cell
    k = tag.black_square_m / (8 * cell)
    M = np.array([[k, 0.0, -k * c], [0.0, -k, k * c], [0.0, 0.0, 1.0]])
    R, t = T_camera_tag.rotation, T_camera_tag.position_m
    H = K_SIM @ np.column_stack([R[:, 0], R[:, 1], t]) @ M
    s = supersample
    A = np.array([[s, 0.0, (s - 1) / 2], [0.0, s, (s - 1) / 2], [0.0, 0.0, 1.0]])
    hi = cv2.warpPerspective(
        tex.astype(np.float32),
        A @ H,
        (1280 * s, 960 * s),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=90.0,
    )
    lo = cv2.resize(hi, (1280, 960), interpolation=cv2.INTER_AREA)
    return np.asarray(np.clip(np.round(lo), 0, 255), dtype=np.uint8)


def test_edge_fitted_corners_are_unbiased_on_an_exactly_rendered_tag() -> None:
    tag = TagConfig()
    errs = []
    for rv in ([np.pi, 0.0, 0.0], [np.pi + 0.3, 0.2, 0.1], [np.pi - 0.2, -0.3, 0.6]):
        T_ct = Pose.from_position_rotvec([0.03, -0.02, 0.5], rv)
        img = _tag_image(T_ct, tag)
        c = detect_tag_corners(img, tag)
        assert c is not None
        # The same image as RGB and RGBA: the same grey levels, the same corners.
        rgba = np.dstack([img, img, img, np.full_like(img, 255)])
        assert np.allclose(detect_tag_corners(rgba[:, :, :3], tag), c)
        assert np.allclose(detect_tag_corners(rgba, tag), c)
        P = T_ct.apply(tag.object_points_m())
        truth = (P @ K_SIM.T)[:, :2] / P[:, 2:3]
        errs.append(np.linalg.norm(c - truth, axis=1))
    # The edge fit averages ~50 sub-pixel edge crossings per line on a noise-free image: the
    # corners land within a few hundredths of a pixel (the detector's cornerSubPix alone is
    # ~0.15-0.2 px off on such L-corners); measured 0.008 px at most, 0.05 px leaves room for
    # OpenCV's interpolation details.
    assert np.max(errs) < 0.05


def _synthetic_views(rng: np.random.Generator, n: int) -> list[Pose]:
    # Like vfal.runtime.sim_calibration.calibration_poses: +-60 mm and +-15 deg about a
    # start pose whose tag faces the camera.
    T_ct0 = Pose.from_position_rotvec([0.0, 0.0, 0.48], [np.pi, 0.0, 0.0])
    T_bt0 = T_BASE_CAMERA @ T_ct0 @ T_TOOL_TAG.inverse()
    out = []
    for _ in range(n):
        dp = rng.uniform(-0.06, 0.06, 3)
        dR = Pose.from_position_rotvec(np.zeros(3), np.radians(rng.uniform(-15, 15, 3)))
        out.append(Pose(T_bt0.position_m + dp, T_bt0.rotation @ dR.rotation))
    return out


def _project(T_base_tool: Pose, tag: TagConfig) -> np.ndarray:
    P = (T_BASE_CAMERA.inverse() @ T_base_tool @ T_TOOL_TAG).apply(tag.object_points_m())
    return (P @ K_SIM.T)[:, :2] / P[:, 2:3]


def test_eye_to_hand_recovers_the_camera_from_exact_poses() -> None:
    rng = np.random.default_rng(0)
    robot, tags = [], []
    for _ in range(15):
        T_bt = Pose.from_position_rotvec(
            rng.uniform(-0.1, 0.1, 3) + np.array([0.6, 0.0, 0.2]), rng.normal(0, 0.3, 3)
        )
        robot.append(T_bt)
        tags.append(T_BASE_CAMERA.inverse() @ T_bt @ T_TOOL_TAG)
    dt_mm, dr_deg = pose_errors(solve_eye_to_hand(robot, tags), T_BASE_CAMERA)
    # Exact data: only the solver's numerics remain (micrometres, millidegrees).
    assert dt_mm < 0.01 and dr_deg < 0.001


def test_refinement_on_noisy_corners_recovers_the_camera_and_the_tag() -> None:
    rng = np.random.default_rng(1)
    tag = TagConfig()
    robot = _synthetic_views(rng, 15)
    # 0.05 px of corner noise: the edge-fitted corners' error on the renders.
    corners = [_project(T, tag) + rng.normal(0.0, 0.05, (4, 2)) for T in robot]
    cal = calibrate_eye_to_hand(robot, corners, K_SIM, tag)
    dt_mm, dr_deg = pose_errors(cal.T_base_camera, T_BASE_CAMERA)
    dt0_mm, _ = pose_errors(cal.T_base_camera_handeye, T_BASE_CAMERA)
    # 120 corner coordinates with 0.05 px noise fix the 12 parameters to ~0.1 mm and ~0.01 deg
    # (measured 0.04-0.13 mm and 0.005-0.014 deg over seeds 1-5; 0.11 mm, 0.013 deg here);
    # 0.3 mm and 0.03 deg leave a factor of 2 over the worst seed.
    assert dt_mm < 0.3 and dr_deg < 0.03
    # The residual is the corner noise itself: 0.05 px * sqrt(1 - 12/120) = 0.047 px.
    assert cal.reprojection_rms_px < 0.06
    assert pose_errors(cal.T_tool_tag, T_TOOL_TAG)[0] < 0.3
    # The hand-eye step alone turns the per-view rotation noise into millimetres (measured
    # 4-7.5 mm over the same seeds, the size of the original calibration error): the
    # refinement is what brings it under the goal (60-110 times better measured).
    assert dt0_mm > 10 * dt_mm


def test_too_few_views_bad_K_and_no_tag_are_errors_not_crashes() -> None:
    with pytest.raises(CalibrationError):
        solve_eye_to_hand([Pose.identity()] * 2, [Pose.identity()] * 2)
    rng = np.random.default_rng(2)
    tag = TagConfig()
    robot = _synthetic_views(rng, 4)
    corners = [_project(T, tag) for T in robot]
    with pytest.raises(CalibrationError, match="bad K"):
        calibrate_eye_to_hand(robot, corners, np.eye(2), tag)
    with pytest.raises(CalibrationError, match="robot poses"):
        calibrate_eye_to_hand(robot, corners[:3], K_SIM, tag)
    blank = np.full((120, 160, 3), 128, np.uint8)
    assert detect_tag(blank, np.diag([100.0, 100.0, 1.0]), TagConfig()) is None
    # Images the detector cannot read are "no tag", not an OpenCV exception.
    assert detect_tag_corners(np.zeros((0, 0), np.uint8), TagConfig()) is None
    assert detect_tag_corners(np.zeros((120, 160, 3), np.float32), TagConfig()) is None
    assert detect_tag_corners(np.zeros((120, 160, 2), np.uint8), TagConfig()) is None


@pytest.mark.render
@pytest.mark.slow
def test_calibration_from_15_rendered_views() -> None:
    from vfal.runtime.sim_calibration import calibrate_sim
    from vfal.scenario import load_scenario

    cal, T_true = calibrate_sim(load_scenario("fixed"), views=15)
    dt_mm, dr_deg = pose_errors(cal.T_base_camera, T_true)
    assert cal.views == 15  # the tag faces the camera at every calibration pose
    # The goal: 1 mm and 0.2 deg. Measured 0.023-0.031 mm and 0.001-0.003 deg over
    # the built-in scenarios (docs/perception.md).
    assert dt_mm < 1.0 and dr_deg < 0.2
    # Edge-fitted corners reproject to a few hundredths of a pixel (measured 0.015-0.019 px);
    # with the detector's cornerSubPix corners it is 0.1 px.
    assert cal.reprojection_rms_px < 0.05
