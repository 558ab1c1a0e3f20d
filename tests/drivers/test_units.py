"""FANUC mm/deg/W-P-R <-> SI poses."""

from __future__ import annotations

import numpy as np

from vfal.drivers.fanuc.stream_motion.units import pose_to_xyzwpr, xyzwpr_to_pose
from vfal.spatial import Pose


def test_w_is_a_rotation_about_x() -> None:
    T = xyzwpr_to_pose([100.0, -200.0, 300.0, 90.0, 0.0, 0.0])
    np.testing.assert_allclose(T.position_m, [0.1, -0.2, 0.3])
    # Rx(90 deg) maps y to z: exact up to float rounding (1e-12).
    np.testing.assert_allclose(T.rotation @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=1e-12)


def test_wpr_is_fixed_axis_x_then_y_then_z() -> None:
    w, p, r = np.deg2rad([10.0, 20.0, 30.0])
    Rx = np.array([[1, 0, 0], [0, np.cos(w), -np.sin(w)], [0, np.sin(w), np.cos(w)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    T = xyzwpr_to_pose([0, 0, 0, 10.0, 20.0, 30.0])
    np.testing.assert_allclose(T.rotation, Rz @ Ry @ Rx, atol=1e-12)  # float rounding only


def test_round_trip() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        T = Pose.from_position_rotvec(rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3))
        back = xyzwpr_to_pose(pose_to_xyzwpr(T))
        np.testing.assert_allclose(back.position_m, T.position_m, atol=1e-12)
        # 1e-9: Euler extraction loses a few digits near P = +-90 deg.
        np.testing.assert_allclose(back.rotation, T.rotation, atol=1e-9)
