"""The hot-path SO(3) maps against scipy, near-degenerate angles included."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from vfal.spatial.so3 import (
    exp3,
    exp_so3,
    log3,
    log_so3,
    mat_mul,
    mat_mul_nt,
    mat_mul_tn,
    mat_t_vec,
    mat_to_quat,
    mat_vec,
    quat_exp,
    quat_log,
    quat_mul,
    quat_mul_conj,
    quat_to_mat,
)

unit = st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3)
angles = st.one_of(
    st.floats(0.0, 1e-8),
    st.floats(1e-8, 1e-3),
    st.floats(1e-3, 3.0),
    st.floats(3.0, math.pi),
    st.floats(math.pi - 2e-4, math.pi),
)


@given(axis=unit, angle=angles)
@settings(max_examples=300, deadline=None)
def test_exp_and_log_match_scipy(axis: tuple[float, float, float], angle: float) -> None:
    rv = angle * np.asarray(axis) / np.linalg.norm(axis)
    R = exp_so3(rv)
    # Both closed forms in double precision: 1e-12 is ~1e4 ulp of headroom.
    np.testing.assert_allclose(R, Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)
    back = log_so3(R)
    if angle < math.pi - 1e-6:
        # Away from pi the log is unique and well conditioned (error ~ eps / sin(theta)).
        np.testing.assert_allclose(back, rv, atol=1e-9)
    # At and near pi, rv and -rv are the same rotation: compare rotations instead.
    np.testing.assert_allclose(exp_so3(back), R, atol=1e-9)


@given(
    a=st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    b=st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    v=st.tuples(*[st.floats(-10.0, 10.0)] * 3),
)
@settings(max_examples=100, deadline=None)
def test_float_products_match_numpy(
    a: tuple[float, float, float], b: tuple[float, float, float], v: tuple[float, float, float]
) -> None:
    A, B = exp3(*a), exp3(*b)
    An, Bn = np.array(A).reshape(3, 3), np.array(B).reshape(3, 3)
    # Same sums of three products as NumPy's, possibly in another order or without FMA:
    # agreement to a few ulp of O(1) entries; 1e-14 leaves margin, a wrong index is O(1).
    np.testing.assert_allclose(np.array(mat_mul(A, B)).reshape(3, 3), An @ Bn, atol=1e-14)
    np.testing.assert_allclose(np.array(mat_mul_tn(A, B)).reshape(3, 3), An.T @ Bn, atol=1e-14)
    np.testing.assert_allclose(np.array(mat_mul_nt(A, B)).reshape(3, 3), An @ Bn.T, atol=1e-14)
    np.testing.assert_allclose(mat_vec(A, *v), An @ np.array(v), atol=1e-13)
    np.testing.assert_allclose(mat_t_vec(A, *v), An.T @ np.array(v), atol=1e-13)
    # The array forms are the float forms (one implementation): bit-identical.
    assert np.array_equal(exp_so3(np.array(a)), An)
    assert np.array_equal(log_so3(An), np.array(log3(A)))


@given(axis=unit, angle=angles, other=st.tuples(*[st.floats(-3.0, 3.0)] * 3))
@settings(max_examples=300, deadline=None)
def test_quaternions_match_scipy(
    axis: tuple[float, float, float], angle: float, other: tuple[float, float, float]
) -> None:
    rv = angle * np.asarray(axis) / np.linalg.norm(axis)
    q = quat_exp(*rv)
    R = Rotation.from_rotvec(rv).as_matrix()
    # Closed forms in double precision, as in test_exp_and_log_match_scipy.
    np.testing.assert_allclose(np.array(quat_to_mat(q)).reshape(3, 3), R, atol=1e-12)
    back = mat_to_quat(tuple(R.ravel()))
    assert back[0] >= 0.0
    np.testing.assert_allclose(np.abs(np.dot(back, q)), 1.0, atol=1e-12)  # q or -q
    if angle < math.pi - 1e-6:
        np.testing.assert_allclose(quat_log(q), rv, atol=1e-9)  # as log_so3 away from pi
        np.testing.assert_allclose(quat_log(tuple(-c for c in q)), rv, atol=1e-9)  # either sign
    p = quat_exp(*other)
    P = np.array(quat_to_mat(p)).reshape(3, 3)
    np.testing.assert_allclose(
        np.array(quat_to_mat(quat_mul(p, q))).reshape(3, 3), P @ R, atol=1e-12
    )
    np.testing.assert_allclose(
        np.array(quat_to_mat(quat_mul_conj(p, q))).reshape(3, 3), P @ R.T, atol=1e-12
    )
