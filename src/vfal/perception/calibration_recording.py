"""Calibration from a recorded folder (``vfal calibrate --from DIR``): images of the AprilTag on
the tool, the robot's flange pose at each, and the camera's intrinsics.

Layout (docs/perception.md, "Calibration from recorded frames")::

    DIR/calibration.json   {"format": "vfal-calibration", "version": 1,
                            "width_px": 1280, "height_px": 960,
                            "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],
                            "dist": [k1, k2, p1, p2, k3],          (optional; OpenCV's order)
                            "tag": {"tag_id": 0, "black_square_m": 0.04}}
    DIR/poses.csv          image,x_m,y_m,z_m,qw,qx,qy,qz: T_base_flange per image, as the
                           controller reports it (base frame [m], unit quaternion w first)
    DIR/images/*.png       the camera's images (colour or grey), named in poses.csv

The tag must be rigid to the frame the poses are given in (the flange; any frame rigid to the
tag works, since the tag's pose on it is solved for). With distortion coefficients, each image
is undistorted before the tag is detected. The solve is
:func:`vfal.perception.calibration.calibrate_eye_to_hand` (OpenCV's hand-eye solver on the
inverse robot poses, then the corner-reprojection refinement); views without the tag are left
out and listed.

Residuals per view: the tag's pose predicted by the calibration,
``T_camera_tag = T_base_camera^-1 @ T_base_flange @ T_flange_tag``, against the one PnP gives
from that view's corners alone (translation [mm], rotation [deg]), and the view's corner
reprojection RMS [px].
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vfal.perception.apriltag import TagConfig, detect_tag_corners, tag_pose_from_corners
from vfal.perception.calibration import (
    CalibrationError,
    EyeToHandResult,
    calibrate_eye_to_hand,
    pose_errors,
)
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]
FORMAT = "vfal-calibration"
VERSION = 1
POSE_COLUMNS = ("image", "x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")

MIN_MOTION_ROTATION_DEG = 2.0
"""A relative motion rotating less than this has no usable rotation axis [deg]: with a tag's
pose good to ~0.1 deg, the axis of a 2 deg rotation is known to ~3 deg."""
MIN_AXIS_SPREAD_DEG = 5.0
"""Hand-eye needs two motions whose rotation axes differ (Tsai and Lenz): the largest angle
between any two motions' axes must exceed this [deg], else the rotation about the common axis
and the translation along it are not determined (the calibration poses of
:func:`vfal.runtime.sim_calibration.calibration_poses` spread theirs over tens of degrees)."""


@dataclass(frozen=True)
class CalibrationRecording:
    """A recorded calibration folder, read and checked.

    Attributes:
        path: The folder.
        width_px, height_px: Image size [px].
        K: (3, 3) camera matrix [px].
        dist: OpenCV distortion coefficients (zeros: none).
        tag: The tag.
        images: Image paths, one per pose.
        T_base_flange: The robot's flange poses, one per image.
    """

    path: Path
    width_px: int
    height_px: int
    K: FloatArray
    dist: FloatArray
    tag: TagConfig
    images: list[Path]
    T_base_flange: list[Pose]


@dataclass(frozen=True)
class ViewResidual:
    """One view's fit (module docstring)."""

    image: str
    translation_mm: float
    rotation_deg: float
    reprojection_rms_px: float


@dataclass(frozen=True)
class RecordedCalibration:
    """A calibration from a recorded folder.

    Attributes:
        result: The calibration (``T_base_camera``, ``T_tool_tag``: the tag on the flange).
        residuals: Per view used.
        skipped: Images in which no tag was found.
    """

    result: EyeToHandResult
    residuals: list[ViewResidual]
    skipped: list[str]

    def rms(self) -> tuple[float, float]:
        """RMS over views of the translation [mm] and rotation [deg] residuals."""
        t = np.array([r.translation_mm for r in self.residuals])
        a = np.array([r.rotation_deg for r in self.residuals])
        return float(np.sqrt(np.mean(t**2))), float(np.sqrt(np.mean(a**2)))


def write_calibration_recording(
    path: str | Path,
    images: list[NDArray[np.uint8]],
    T_base_flange: list[Pose],
    K: FloatArray,
    tag: TagConfig,
    dist: FloatArray | None = None,
) -> Path:
    """Writes a calibration folder (module docstring) from RGB images and flange poses."""
    if len(images) != len(T_base_flange):
        raise CalibrationError(f"{len(images)} images but {len(T_base_flange)} poses")
    if not images:
        raise CalibrationError("no images")
    p = Path(path)
    if (p / "calibration.json").exists():
        raise CalibrationError(f"{p}: already holds a calibration recording")
    (p / "images").mkdir(parents=True, exist_ok=True)
    h, w = images[0].shape[:2]
    rows = []
    for i, (img, T) in enumerate(zip(images, T_base_flange, strict=True)):
        name = f"images/{i:06d}.png"
        bgr = img[:, :, ::-1] if img.ndim == 3 else img
        if not cv2.imwrite(str(p / name), np.ascontiguousarray(bgr)):
            raise CalibrationError(f"{p / name}: cannot write")
        rows.append(
            [name, *map(repr, map(float, T.position_m)), *map(repr, map(float, T.quat_wxyz()))]
        )
    with open(p / "poses.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(POSE_COLUMNS)
        wr.writerows(rows)
    meta: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "width_px": int(w),
        "height_px": int(h),
        "K": np.asarray(K, dtype=float).tolist(),
        "dist": [] if dist is None else np.asarray(dist, dtype=float).ravel().tolist(),
        "tag": {"tag_id": tag.tag_id, "black_square_m": tag.black_square_m},
    }
    (p / "calibration.json").write_text(json.dumps(meta, indent=2) + "\n")
    return p


def cell_pose(T: Pose) -> dict[str, list[float]]:
    """``T`` as a cell file writes a pose (vfal.drivers.pose_config.PoseConfig): ``xyz_m`` [m]
    and ``rpy_deg``, extrinsic x-y-z angles [deg]."""
    rpy = Rotation.from_matrix(T.rotation).as_euler("xyz", degrees=True)
    return {
        "xyz_m": [round(float(x), 6) for x in T.position_m],  # 1 um, under any calibration's error
        "rpy_deg": [round(float(a), 5) for a in rpy],
    }


def write_cell_calibration(path: str | Path, cal: RecordedCalibration, source: str) -> None:
    """Writes ``T_base_camera`` as a cell file's ``vision`` section takes it, with the fit as
    comments (YAML)."""
    t_rms, r_rms = cal.rms()
    pose = cell_pose(cal.result.T_base_camera)
    lines = [
        f"# vfal calibrate --from {source}: {cal.result.views} views, residual RMS "
        f"{t_rms:.3f} mm / {r_rms:.4f} deg, reprojection {cal.result.reprojection_rms_px:.3f} px",
        "# Paste under the cell file's `vision:` section.",
        f"T_base_camera: {{xyz_m: {pose['xyz_m']}, rpy_deg: {pose['rpy_deg']}}}",
    ]
    Path(path).write_text("\n".join(lines) + "\n")


def _bad(where: Path, msg: str) -> CalibrationError:
    return CalibrationError(f"{where}: {msg}")


def read_calibration_recording(path: str | Path) -> CalibrationRecording:
    """Reads and checks a calibration folder; CalibrationError names the file and the field."""
    p = Path(path)
    meta_p, poses_p = p / "calibration.json", p / "poses.csv"
    if not p.is_dir():
        raise _bad(p, "no such calibration folder")
    try:
        meta = json.loads(meta_p.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise _bad(meta_p, f"cannot read: {e}") from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise _bad(meta_p, f"expected format {FORMAT!r} version {VERSION}")
    try:
        w, h = int(meta["width_px"]), int(meta["height_px"])
        K = np.asarray(meta["K"], dtype=np.float64)
        dist = np.asarray(meta.get("dist") or [], dtype=np.float64).ravel()
        tag = TagConfig(**meta.get("tag", {}))
    except (KeyError, TypeError, ValueError) as e:
        raise _bad(meta_p, f"bad field: {e}") from e
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise _bad(meta_p, f"K: expected a finite (3, 3) camera matrix, got {meta['K']!r}")
    if dist.size not in (0, 4, 5, 8, 12, 14):
        raise _bad(meta_p, f"dist: {dist.size} coefficients; OpenCV takes 4, 5, 8, 12 or 14")
    images, poses = [], []
    try:
        with open(poses_p, newline="") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != POSE_COLUMNS:
                raise _bad(poses_p, f"columns {reader.fieldnames}, expected {list(POSE_COLUMNS)}")
            for n, row in enumerate(reader, start=2):
                v = [float(row[k]) for k in POSE_COLUMNS[1:]]
                q = np.array(v[3:])
                if not all(math.isfinite(x) for x in v) or abs(np.linalg.norm(q) - 1.0) > 1e-3:
                    raise _bad(poses_p, f"line {n}: not a finite pose with a unit quaternion")
                img = p / row["image"]
                if not img.is_file():
                    raise _bad(poses_p, f"line {n}: no image {img}")
                images.append(img)
                poses.append(Pose.from_position_quat_wxyz(v[:3], q / np.linalg.norm(q)))
    except OSError as e:
        raise _bad(poses_p, f"cannot read: {e}") from e
    except ValueError as e:
        raise _bad(poses_p, f"not a number: {e}") from e
    return CalibrationRecording(p, w, h, K, dist, tag, images, poses)


def check_rotation_spread(T_base_flange: list[Pose]) -> None:
    """Raises CalibrationError unless two of the motions between poses rotate about axes at
    least :data:`MIN_AXIS_SPREAD_DEG` apart (hand-eye is degenerate otherwise)."""
    axes = []
    for T in T_base_flange[1:]:
        rv = (T_base_flange[0].inverse() @ T).rotvec_rad()
        if np.degrees(np.linalg.norm(rv)) >= MIN_MOTION_ROTATION_DEG:
            axes.append(rv / np.linalg.norm(rv))
    spread = 0.0
    for i in range(len(axes)):
        for j in range(i + 1, len(axes)):
            c = abs(float(axes[i] @ axes[j]))  # an axis and its opposite are the same line
            spread = max(spread, math.degrees(math.acos(min(1.0, c))))
    if spread < MIN_AXIS_SPREAD_DEG:
        raise CalibrationError(
            f"degenerate poses: the rotations between the {len(T_base_flange)} poses are about "
            f"parallel axes (largest angle between two of {len(axes)} motions' axes "
            f"{spread:.2f} deg < {MIN_AXIS_SPREAD_DEG} deg); tilt the tool about at least two "
            "different axes"
        )


def _grey(image: Path, rec: CalibrationRecording) -> NDArray[np.uint8]:
    img = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise CalibrationError(f"{image}: cannot read as an image")
    if img.shape != (rec.height_px, rec.width_px):
        raise CalibrationError(
            f"{image}: {img.shape[1]}x{img.shape[0]} px, calibration.json says "
            f"{rec.width_px}x{rec.height_px}"
        )
    if rec.dist.size and np.any(rec.dist != 0):
        img = cv2.undistort(img, rec.K, rec.dist)
    return np.asarray(img, dtype=np.uint8)


def calibrate_from_recording(path: str | Path) -> RecordedCalibration:
    """``T_base_camera`` from a recorded folder, with per-view residuals (module docstring).

    Raises:
        CalibrationError: A bad folder, degenerate poses, fewer than 3 views with the tag.
    """
    rec = read_calibration_recording(path)
    check_rotation_spread(rec.T_base_flange)
    poses, corners, names, skipped = [], [], [], []
    for img_p, T in zip(rec.images, rec.T_base_flange, strict=True):
        grey = _grey(img_p, rec)
        c = detect_tag_corners(np.repeat(grey[:, :, None], 3, axis=2), rec.tag)
        name = str(img_p.relative_to(rec.path))
        if c is None:
            skipped.append(name)
            continue
        poses.append(T)
        corners.append(c)
        names.append(name)
    if len(poses) < 3:
        raise CalibrationError(
            f"the tag (tag36h11 id {rec.tag.tag_id}) was found in {len(poses)} of "
            f"{len(rec.images)} images; at least 3 are needed"
        )
    check_rotation_spread(poses)
    cal = calibrate_eye_to_hand(poses, corners, rec.K, rec.tag)
    X_inv = cal.T_base_camera.inverse()
    obj = rec.tag.object_points_m()
    residuals = []
    for name, T, c in zip(names, poses, corners, strict=True):
        predicted = X_inv @ T @ cal.T_tool_tag
        observed = tag_pose_from_corners(c, rec.K, rec.tag)
        assert observed is not None  # solved once already inside calibrate_eye_to_hand
        dt_mm, dr_deg = pose_errors(observed, predicted)
        P = (predicted.rotation @ obj.T).T + predicted.position_m
        q = (rec.K @ P.T).T
        uv = q[:, :2] / q[:, 2:3]
        rms_px = float(np.sqrt(np.mean((uv - c) ** 2)))  # per coordinate, as the refinement's
        residuals.append(ViewResidual(name, dt_mm, dr_deg, rms_px))
    return RecordedCalibration(cal, residuals, skipped)
