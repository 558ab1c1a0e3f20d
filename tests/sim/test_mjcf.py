"""The MJCF's orientations: the quaternions the model text prints, from vfal.spatial.so3, are
the ones scipy's ``Rotation`` gives, digit for digit as printed (a changed digit would change
the simulated cell)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from vfal.kinematics.chain import load_crx10ia_l
from vfal.sim.mjcf import _f, _quat
from vfal.spatial.so3 import quat_exp, quat_mul


def test_the_tool_mount_quaternion_prints_as_scipys() -> None:
    R = load_crx10ia_l().T_flange_toolplate.rotation
    assert _quat(R) == _f(Rotation.from_matrix(R).as_quat(scalar_first=True))


def test_the_chamfer_quaternions_print_as_scipys_for_every_allowed_ring() -> None:
    # hole.ring_segments is bounded to 8..64 by the scenario schema; box k sits at 2 pi k / n.
    for n in range(8, 65):
        for k in range(n):
            a = 2 * math.pi * k / n
            ours = quat_mul(quat_exp(0.0, 0.0, a), quat_exp(0.0, -math.pi / 4, 0.0))
            ref = (Rotation.from_euler("z", a) * Rotation.from_euler("y", -math.pi / 4)).as_quat(
                scalar_first=True
            )
            assert _f(ours) == _f(ref), (n, k)


def test_random_rotations_print_as_scipys() -> None:
    # Nine significant digits hide the last-bit differences of the two conversions (scipy's and
    # Shepperd's here); w >= 0 is taken on both sides as the sign convention.
    for R in Rotation.random(2000, random_state=7).as_matrix():
        ref = Rotation.from_matrix(R).as_quat(scalar_first=True)
        ref = ref if ref[0] >= 0 else -ref
        assert _quat(np.ascontiguousarray(R)) == _f(ref)
