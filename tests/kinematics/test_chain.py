"""CRX-10iA/L kinematics: the YAML's figures, finite-difference Jacobians, IK round trips."""

import numpy as np
import pytest

from vfal.kinematics import Chain, load_crx10ia_l, solve_ik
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
