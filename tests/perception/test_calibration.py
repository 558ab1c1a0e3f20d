"""Hand-eye calibration: the solver on exact synthetic poses, and the full loop on renders."""

import numpy as np
import pytest

from vfal.perception.calibration import (
    CalibrationError,
    TagConfig,
    detect_tag,
    pose_errors,
    solve_eye_to_hand,
)
from vfal.spatial import Pose


def test_eye_to_hand_recovers_the_camera_from_exact_poses() -> None:
    rng = np.random.default_rng(0)
    T_base_camera = Pose.from_position_rotvec([0.6, -0.55, 0.45], [2.1, 0.1, 0.05])
    T_tool_tag = Pose.from_position_rotvec([0.0, 0.07, -0.02], [0.2, -0.1, 1.0])
    robot, tags = [], []
    for _ in range(15):
        T_bt = Pose.from_position_rotvec(
            rng.uniform(-0.1, 0.1, 3) + np.array([0.6, 0.0, 0.2]), rng.normal(0, 0.3, 3)
        )
        robot.append(T_bt)
        tags.append(T_base_camera.inverse() @ T_bt @ T_tool_tag)
    dt_mm, dr_deg = pose_errors(solve_eye_to_hand(robot, tags), T_base_camera)
    # Exact data: only the solver's numerics remain (micrometres, millidegrees).
    assert dt_mm < 0.01 and dr_deg < 0.001


def test_too_few_views_and_no_tag_are_errors_not_crashes() -> None:
    with pytest.raises(CalibrationError):
        solve_eye_to_hand([Pose.identity()] * 2, [Pose.identity()] * 2)
    blank = np.full((120, 160, 3), 128, np.uint8)
    assert detect_tag(blank, np.diag([100.0, 100.0, 1.0]), TagConfig()) is None


@pytest.mark.render
@pytest.mark.slow
def test_calibration_from_15_rendered_views() -> None:
    from vfal.perception.sim_calibration import calibrate_sim
    from vfal.scenario import load_scenario

    T, T_true, n = calibrate_sim(load_scenario("fixed"), views=15)
    dt_mm, dr_deg = pose_errors(T, T_true)
    assert n == 15  # the tag faces the camera at every calibration pose
    # Measured 4.1-4.9 mm and 0.19-0.28 deg over runs (docs/perception.md); the goal
    # of 1 mm and 0.2 deg is not met yet. The bound keeps the present level from getting worse.
    assert dt_mm < 6.0 and dr_deg < 0.35
