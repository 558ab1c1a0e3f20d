"""Registration maths on synthetic clouds (no rendering): a known transform is recovered."""

import numpy as np
import pytest

from vfal.perception.cad_estimator import CadPoseEstimator
from vfal.perception.cad_model import CadBox, CadModel
from vfal.perception.estimator import PoseEstimate, check_inputs
from vfal.spatial import Pose


def _model() -> CadModel:
    # A plate on a block, offset so that no axis is unconstrained from a corner view.
    plate = CadBox(np.array([0.06, 0.06, 0.001]), Pose(np.array([0.0, 0.0, -0.001]), np.eye(3)))
    block = CadBox(np.array([0.02, 0.03, 0.03]), Pose(np.array([0.02, 0.0, -0.032]), np.eye(3)))
    return CadModel((plate, block), Pose.identity())


def test_inner_faces_are_dropped() -> None:
    m = _model()
    # The plate's underside where the block touches it and the block's top are inside.
    under = (np.abs(m.points_m[:, 2] + 0.002) < 1e-6) & (np.abs(m.points_m[:, 0] - 0.02) < 0.019)
    under &= np.abs(m.points_m[:, 1]) < 0.029
    assert not np.any(under)


def test_hidden_points_are_not_visible() -> None:
    m = _model()
    camera = np.array([0.0, 0.0, 0.5])  # straight above: only the plate's top is seen
    vis = m.visible_points(camera)
    assert np.allclose(vis[:, 2], 0.0, atol=1e-9)


def test_gicp_recovers_a_known_transform() -> None:
    rng = np.random.default_rng(3)
    model = _model()
    est = CadPoseEstimator(model)
    T_true = Pose.from_position_rotvec([0.01, -0.05, 0.6], [2.3, 0.2, -0.1])
    c_obj = T_true.inverse().position_m
    pts_obj = model.visible_points(c_obj)
    # 0.5 mm depth-like noise: about the simulated camera's at 0.6 m.
    pts = T_true.apply(pts_obj) + rng.normal(0.0, 0.0005, pts_obj.shape)
    # Start 8 mm and 4 degrees off, inside the coarse pass's capture range (12 mm).
    T0 = T_true @ Pose.from_position_rotvec([0.006, -0.005, 0.003], np.radians([3.0, -2.0, 1.5]))
    vm = est._visible_for(T0)
    fit = est._refine(pts, T0, vm)
    dp = np.linalg.norm(fit.T_camera_object.position_m - T_true.position_m)
    dR = fit.T_camera_object.rotation.T @ T_true.rotation
    ang = np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
    # Noise of 0.5 mm over ~2000 points leaves well under 0.3 mm and 0.2 deg.
    assert dp < 3e-4 and ang < 0.2
    assert fit.score > 0.95


@pytest.mark.parametrize(
    ("K", "depth", "reason"),
    [
        (np.eye(2), np.ones((4, 4)), "bad K"),
        (np.diag([100.0, 100.0, 1.0]), np.zeros((0, 0)), "bad depth"),
        (np.diag([100.0, 100.0, 1.0]), np.full((4, 4), np.nan), "no valid depth"),
    ],
)
def test_bad_frames_give_a_reason(K: np.ndarray, depth: np.ndarray, reason: str) -> None:
    rgb = np.zeros((*depth.shape, 3), np.uint8)
    assert check_inputs(K, rgb, depth)[0].startswith(reason)
    est = CadPoseEstimator(_model())
    r = est.track(K, rgb, depth, capture_time_s=1.5)
    assert isinstance(r, PoseEstimate) and r.lost and r.reason.startswith(reason)
    assert r.capture_time_s == 1.5


def test_empty_mask_is_lost_not_an_exception() -> None:
    est = CadPoseEstimator(_model())
    d = np.full((8, 8), 0.5, np.float32)
    r = est.register(
        np.diag([100.0, 100.0, 1.0]), np.zeros((8, 8, 3), np.uint8), d, np.zeros((8, 8), bool)
    )
    assert r.lost and "mask" in r.reason
