"""Poses, rotation logs and the cross product against independent references."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from vfal.spatial import Pose, cross3, integrate_twist, pose_error
from vfal.spatial.so3 import rotation_log

unit = st.floats(-1.0, 1.0, allow_nan=False)
# Angles across the closed-form branches, including near 0 and near pi (the degenerate ends).
angles = st.one_of(
    st.floats(0.0, 1e-6),
    st.floats(1e-6, 5e-3),
    st.floats(5e-3, np.pi - 1e-3),
    st.floats(np.pi - 1e-3, np.pi),
)


@settings(max_examples=300, deadline=None)
@given(x=unit, y=unit, z=unit, theta=angles)
def test_rotation_log_inverts_exp(x: float, y: float, z: float, theta: float) -> None:
    axis = np.array([x, y, z])
    if np.linalg.norm(axis) < 1e-3:
        axis = np.array([0.0, 0.0, 1.0])
    axis /= np.linalg.norm(axis)
    R = Rotation.from_rotvec(axis * theta).as_matrix()
    rv = rotation_log(R)
    # Compare rotations, not vectors: at theta = pi, rv and -rv are the same rotation.
    # 1e-9: double-precision round-off of acos/sin near the branch ends.
    assert np.allclose(Rotation.from_rotvec(rv).as_matrix(), R, atol=1e-9)
    assert np.linalg.norm(rv) <= np.pi + 1e-12


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=6, max_size=6))
def test_cross3_matches_numpy(v: list[float]) -> None:
    a, b = np.array(v[:3]), np.array(v[3:])
    assert np.allclose(cross3(a, b), np.cross(a, b), rtol=0, atol=1e-12)


def test_compose_inverse_and_apply() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        T = Pose.from_position_rotvec(rng.normal(size=3), rng.normal(size=3))
        U = Pose.from_position_rotvec(rng.normal(size=3), rng.normal(size=3))
        assert np.allclose((T @ T.inverse()).as_matrix(), np.eye(4), atol=1e-12)
        assert np.allclose((T @ U).as_matrix(), T.as_matrix() @ U.as_matrix(), atol=1e-12)
        p = rng.normal(size=(5, 3))
        hom = np.c_[p, np.ones(5)] @ T.as_matrix().T
        assert np.allclose(T.apply(p), hom[:, :3], atol=1e-12)
        q = T.quat_wxyz()
        assert q[0] >= 0 and np.isclose(np.linalg.norm(q), 1.0)
        assert np.allclose(Pose.from_position_quat_wxyz(T.position_m, q).rotation, T.rotation)


def test_pose_error_and_integrate_twist_are_inverse() -> None:
    rng = np.random.default_rng(4)
    T = Pose.from_position_rotvec(rng.normal(size=3), rng.normal(size=3))
    twist = np.r_[rng.normal(size=3), 0.3 * rng.normal(size=3)]
    U = integrate_twist(T, twist, 0.5)
    assert np.allclose(pose_error(U, T), 0.5 * twist, atol=1e-12)


def test_pose_rejects_bad_shapes() -> None:
    import pytest

    with pytest.raises(ValueError, match="position_m"):
        Pose(np.zeros(2), np.eye(3))
    with pytest.raises(ValueError, match="rotation"):
        Pose(np.zeros(3), np.eye(4))
