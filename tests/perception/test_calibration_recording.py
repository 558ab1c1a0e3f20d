"""`vfal calibrate --from DIR`: a calibration folder recorded in the simulated cell (the tag
rendered at the arm's calibration poses, the reached poses written as the flange's), solved
from the files alone and checked against the simulator's true camera pose; bad and degenerate
folders are clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from vfal.cli import app
from vfal.drivers.pose_config import PoseConfig
from vfal.perception.apriltag import TagConfig
from vfal.perception.calibration import CalibrationError, pose_errors
from vfal.perception.calibration_recording import (
    MIN_AXIS_SPREAD_DEG,
    check_rotation_spread,
    read_calibration_recording,
    write_calibration_recording,
)
from vfal.spatial import Pose

VIEWS = 12
K = np.array([[866.0, 0.0, 639.5], [0.0, 866.0, 479.5], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Pose]:
    from vfal.runtime.sim_calibration import record_sim_calibration
    from vfal.scenario import load_scenario

    out = tmp_path_factory.mktemp("calib") / "rec"
    T_true = record_sim_calibration(load_scenario("fixed"), out, views=VIEWS)
    return out, T_true


@pytest.mark.render
@pytest.mark.slow
def test_calibration_from_a_recorded_folder_recovers_the_camera(
    recorded: tuple[Path, Pose], tmp_path: Path
) -> None:
    rec, T_true = recorded
    out = tmp_path / "T_base_camera.yaml"
    r = CliRunner().invoke(app, ["calibrate", "--from", str(rec), "--json", "--out", str(out)])
    assert r.exit_code == 0, r.output
    row = json.loads(r.stdout.strip().splitlines()[-1])
    assert row["views"] == VIEWS and row["skipped"] == []
    assert len(row["residuals"]) == VIEWS
    # The written snippet is what a cell file's `vision.T_base_camera` takes.
    T = PoseConfig(**yaml.safe_load(out.read_text())["T_base_camera"]).to_pose()
    dt_mm, dr_deg = pose_errors(T, T_true)
    # Edge-fitted corners are within ~0.02 px of the truth on these renders (reprojection RMS
    # below); over 12 views x 4 corners at 0.5-0.7 m with f = 866 px, 0.02 px is 0.014 mm at
    # the tag, and the refinement's parallax over the poses' 10-16 cm spread fixes the depth
    # to a few times that: measured 0.027 mm and 0.002 deg from this folder. 1 mm and
    # 0.2 deg is the goal and 30 times the measurement, and the snippet's rounding
    # (1 um, 1e-5 deg) is far below it.
    assert dt_mm < 1.0 and dr_deg < 0.2
    assert row["reprojection_rms_px"] < 0.05
    # Per-view residuals: one view's PnP pose against the calibration's prediction. PnP on a
    # 40 mm tag is poor in depth and rotation (~0.1 deg, module docstring of calibration.py),
    # so these are the single views' noise, not the calibration's error (measured RMS
    # 0.12 mm, 0.14 deg; worst view 0.04 px).
    assert row["residual_translation_rms_mm"] < 2.0
    assert row["residual_rotation_rms_deg"] < 0.5
    assert all(v["reprojection_rms_px"] < 0.1 for v in row["residuals"])


def _degenerate_poses() -> list[Pose]:
    """Tool poses all rotated about the base's z axis (and shifted): parallel axes."""
    out = []
    for i in range(6):
        R = Pose.from_position_rotvec(np.zeros(3), [0.0, 0.0, np.radians(10.0 * i)]).rotation
        out.append(Pose(np.array([0.5 + 0.02 * i, 0.0, 0.3]), R))
    return out


def test_degenerate_poses_are_a_clear_error(tmp_path: Path) -> None:
    poses = _degenerate_poses()
    blank = [np.full((96, 128, 3), 255, dtype=np.uint8) for _ in poses]
    rec = write_calibration_recording(tmp_path / "rec", blank, poses, K, TagConfig())
    r = CliRunner().invoke(app, ["calibrate", "--from", str(rec), "--json"])
    assert r.exit_code == 2
    row = json.loads(r.stdout.strip().splitlines()[-1])
    assert row["failed"] and "degenerate poses" in row["reason"] and "parallel" in row["reason"]
    # A second axis, tilted well past the threshold, makes the same set usable.
    tilt = Pose.from_position_rotvec(np.zeros(3), [np.radians(3 * MIN_AXIS_SPREAD_DEG), 0, 0])
    check_rotation_spread([*poses, poses[-1] @ tilt])


def test_a_folder_without_the_tag_and_bad_folders_are_errors(tmp_path: Path) -> None:
    poses = [
        Pose.from_position_rotvec([0.5, 0.0, 0.3], np.radians([10.0 * (i % 2), 10.0 * i, 0.0]))
        for i in range(4)
    ]
    blank = [np.full((96, 128, 3), 255, dtype=np.uint8) for _ in poses]
    rec = write_calibration_recording(tmp_path / "rec", blank, poses, K, TagConfig())
    r = CliRunner().invoke(app, ["calibrate", "--from", str(rec)])
    assert r.exit_code == 2 and "found in 0 of 4 images" in r.output
    with pytest.raises(CalibrationError, match="no such calibration folder"):
        read_calibration_recording(tmp_path / "missing")
    (rec / "poses.csv").write_text("image,x_m\n")
    with pytest.raises(CalibrationError, match="columns"):
        read_calibration_recording(rec)
