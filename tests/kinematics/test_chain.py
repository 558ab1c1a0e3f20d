"""CRX-10iA/L kinematics: the YAML's figures, finite-difference Jacobians, IK round trips."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vfal.kinematics import Chain, load_crx10ia_l, solve_ik
from vfal.kinematics.chain import _axis_angle, joint_frames_reference
from vfal.spatial import Pose, pose_error


@pytest.fixture(scope="module")
def chain() -> Chain:
    spec = load_crx10ia_l()
    return Chain(spec, spec.T_flange_toolplate)


def test_flange_at_zero_matches_the_yaml_note(chain: Chain) -> None:
    # crx10ia_l.yaml: "at all-zero joints it sits at (0.70, -0.15, 0.955) in base_link".
    T = chain.fk(np.zeros(6))
    assert np.allclose(T.position_m, [0.70, -0.15, 0.955], atol=1e-12)
    # FANUC's tool frame at the flange points its +z out of the flange (URDF flange +x).
    assert np.allclose(T.rotation[:, 2], [1.0, 0.0, 0.0], atol=1e-12)


def test_jacobian_matches_finite_differences(chain: Chain) -> None:
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(-2, 2, 6)
        J = chain.jacobian(q)
        h = 1e-6
        Jfd = np.zeros((6, 6))
        T0 = chain.fk(q)
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            Jfd[:, i] = pose_error(chain.fk(q + dq), T0) / h
        # Central differences would do better; forward ones err by O(h * |d2 fk|) ~ 1e-6.
        assert np.allclose(J, Jfd, atol=1e-5)


def _assert_frames_equal(chain: Chain, q: np.ndarray) -> None:
    o, a, T = chain.joint_frames(q)
    o_ref, a_ref, T_ref = joint_frames_reference(chain, q)
    # The same products summed in another order: a few float64 roundings of unit-size terms
    # (1e-15 is 4.5 ulp of 1.0; a wrong sign or a swapped column is off by order 1).
    assert np.allclose(o, o_ref, rtol=0, atol=1e-15)
    assert np.allclose(a, a_ref, rtol=0, atol=1e-15)
    assert np.allclose(T.position_m, T_ref.position_m, rtol=0, atol=1e-15)
    assert np.allclose(T.rotation, T_ref.rotation, rtol=0, atol=1e-15)
    T_fk, J = chain.fk_jacobian(q)
    assert np.array_equal(T_fk.position_m, T.position_m)
    J_ref = np.zeros((6, len(q)))
    for i in range(len(q)):
        J_ref[:3, i] = np.cross(a_ref[i], T_ref.position_m - o_ref[i])
        J_ref[3:, i] = a_ref[i]
    assert np.allclose(J, J_ref, rtol=0, atol=1e-15)


def test_float_kinematics_match_the_matrix_products(chain: Chain) -> None:
    """The float implementation (coordinate-axis joints: two columns turned per joint) against
    the joint-by-joint matrix products, on the CRX with a base placement and a tool."""
    rng = np.random.default_rng(7)
    base = Pose(np.array([0.1, -0.2, 0.3]), Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix())
    tool = Pose(np.array([0.12, 0.01, -0.02]), Rotation.from_rotvec([0.1, 0.4, 0]).as_matrix())
    placed = Chain(chain.spec, tool, base)
    for _ in range(50):
        _assert_frames_equal(placed, rng.uniform(-np.pi, np.pi, 6))


def test_float_kinematics_of_arbitrary_axes_match_the_matrix_products(chain: Chain) -> None:
    """Joints whose axes are no coordinate axis take the full Rodrigues path; negative-axis
    joints (the CRX's J3-J6) and a mix of both are covered too."""
    rng = np.random.default_rng(8)
    for _ in range(5):
        axes = rng.normal(size=(6, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        axes[rng.integers(6)] = [0.0, 0.0, -1.0]
        spec = replace(
            chain.spec,
            joints=tuple(
                replace(j, axis=ax) for j, ax in zip(chain.spec.joints, axes, strict=True)
            ),
        )
        skew = Chain(spec, chain.T_flange_tool)
        for _ in range(10):
            q = rng.uniform(-np.pi, np.pi, 6)
            _assert_frames_equal(skew, q)
            # The Rodrigues matrix both sides share, against scipy's rotation vector (entries
            # of unit size computed two ways: a few ulps; a wrong sign is off by order 1).
            for ax, qi in zip(axes, q, strict=True):
                R = np.array(_axis_angle(ax.tolist(), float(qi))).reshape(3, 3)
                R_ref = Rotation.from_rotvec(ax * qi).as_matrix()
                assert np.allclose(R, R_ref, rtol=0, atol=2e-15)


def test_ik_round_trip(chain: Chain) -> None:
    rng = np.random.default_rng(1)
    q_true = np.array([0.24, 0.48, -0.56, 0.0, -0.53, -0.24])
    for _ in range(10):
        q_goal = q_true + rng.uniform(-0.2, 0.2, 6)
        res = solve_ik(chain, chain.fk(q_goal), q_true, max_iterations=200)
        assert res.converged
        e = pose_error(chain.fk(q_goal), chain.fk(res.q))
        assert np.linalg.norm(e[:3]) < 1e-6 and np.linalg.norm(e[3:]) < 1e-5  # the tolerances


def test_ik_reports_unreachable(chain: Chain) -> None:
    far = Pose(np.array([5.0, 0.0, 0.5]), np.eye(3))
    res = solve_ik(chain, far, np.zeros(6), max_iterations=50)
    assert not res.converged and res.position_error_m > 3.0
