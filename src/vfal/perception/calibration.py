"""Camera-to-robot calibration with an AprilTag on the tool (eye-to-hand).

The camera is fixed and the tag rides on the tool. For each arm pose ``i`` the robot reports
``T_base_tool_i`` and the camera sees ``T_camera_tag_i``; the unknowns are ``T_base_camera`` and
``T_tool_tag``, with ``T_base_tool_i @ T_tool_tag = T_base_camera @ T_camera_tag_i`` (AX = XB).
OpenCV's hand-eye solver is written for a camera on the gripper; passing the inverse robot
poses (the base in the tool frame) turns its answer into ``T_base_camera`` (the eye-to-hand
form in OpenCV's documentation). The tag is tag36h11 from OpenCV's AprilTag dictionary.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from vfal.spatial import Pose

FloatArray = NDArray[np.float64]


class CalibrationError(RuntimeError):
    """Calibration could not be computed (too few views, no tag)."""


@dataclass(frozen=True)
class TagConfig:
    """The AprilTag.

    Attributes:
        tag_id: tag36h11 id.
        black_square_m: Edge of the tag's black square [m]. The simulated tag's texture is the
            200 px marker inside a 25 px white margin on a 50 mm face: 40 mm
            (vfal.sim.cell.tag_texture_png, vfal.sim.mjcf.TAG_SIZE_M).
    """

    tag_id: int = 0
    black_square_m: float = 0.04

    def __post_init__(self) -> None:
        if not self.black_square_m > 0:
            raise ValueError(f"black_square_m must be > 0, got {self.black_square_m}")


def detect_tag(rgb: NDArray[np.uint8], K: FloatArray, tag: TagConfig) -> Pose | None:
    """The tag's pose in the camera frame, or None when it is not seen.

    The tag frame is OpenCV's for square markers: origin at the centre, x right, y up in the
    tag's image, z out of the tag towards the viewer.
    """
    gray = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY) if rgb.ndim == 3 else rgb
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), params
    )
    corners, ids, _ = det.detectMarkers(gray)
    if ids is None:
        return None
    hit = np.flatnonzero(ids.reshape(-1) == tag.tag_id)
    if hit.size == 0:
        return None
    c = np.asarray(corners[hit[0]], dtype=np.float64).reshape(4, 2)
    s = tag.black_square_m / 2
    obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], dtype=np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, c, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, c, K, None, rvec, tvec)
    return Pose.from_position_rotvec(tvec.reshape(3), rvec.reshape(3))


def solve_eye_to_hand(T_base_tool: list[Pose], T_camera_tag: list[Pose]) -> Pose:
    """``T_base_camera`` from paired robot and tag poses (at least 3 with distinct rotations).

    Raises:
        CalibrationError: With fewer than 3 pairs or mismatched lists.
    """
    if len(T_base_tool) != len(T_camera_tag):
        raise CalibrationError(f"{len(T_base_tool)} robot poses but {len(T_camera_tag)} tag poses")
    if len(T_base_tool) < 3:
        raise CalibrationError(f"need at least 3 views with the tag, got {len(T_base_tool)}")
    inv = [T.inverse() for T in T_base_tool]
    R, t = cv2.calibrateHandEye(
        [T.rotation for T in inv],
        [T.position_m.reshape(3, 1) for T in inv],
        [T.rotation for T in T_camera_tag],
        [T.position_m.reshape(3, 1) for T in T_camera_tag],
        method=cv2.CALIB_HAND_EYE_PARK,
    )
    return Pose(np.asarray(t, dtype=np.float64).reshape(3), np.asarray(R, dtype=np.float64))


def pose_errors(T: Pose, T_true: Pose) -> tuple[float, float]:
    """Translation [mm] and rotation [deg] between two poses."""
    dR = T.rotation.T @ T_true.rotation
    ang = float(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1.0, 1.0))))
    return float(np.linalg.norm(T.position_m - T_true.position_m) * 1e3), ang


def write_calibration(path: Path, T_base_camera: Pose, views: int) -> None:
    """Writes ``T_base_camera`` as JSON (also valid YAML): position [m] and quaternion wxyz."""
    doc = {
        "T_base_camera": {
            "position_m": [float(x) for x in T_base_camera.position_m],
            "quat_wxyz": [float(x) for x in T_base_camera.quat_wxyz()],
        },
        "views": views,
        "method": "AprilTag tag36h11 on the tool, cv2.calibrateHandEye (Park), eye-to-hand",
    }
    path.write_text(json.dumps(doc, indent=2) + "\n")


def read_calibration(path: Path) -> Pose:
    """``T_base_camera`` from a file written by :func:`write_calibration`."""
    doc = json.loads(path.read_text())
    T = doc["T_base_camera"]
    return Pose.from_position_quat_wxyz(T["position_m"], T["quat_wxyz"])
