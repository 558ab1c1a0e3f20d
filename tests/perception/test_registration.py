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


def _blocked_brute_force(model: CadModel, camera: np.ndarray) -> np.ndarray:
    """Visibility by testing every front-facing sample's segment against every box."""
    P, N = model.points_m, model.normals
    front = np.einsum("ij,ij->i", N, camera - P) > 0
    O = P + 2e-5 * N  # off the sample's own face, as in CadModel
    D = camera - O
    blocked = np.zeros(len(P), dtype=bool)
    for b in model.boxes:
        R, t, h = b.T_object_box.rotation, b.T_object_box.position_m, b.half_size_m
        o, d = (O - t) @ R, D @ R
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-h - o) / d, (h - o) / d
        lo = np.where(d == 0, np.where(np.abs(o) <= h, -np.inf, np.inf), np.minimum(t1, t2))
        hi = np.where(d == 0, np.where(np.abs(o) <= h, np.inf, -np.inf), np.maximum(t1, t2))
        blocked |= (hi.min(axis=1) >= np.maximum(lo.max(axis=1), 0.0)) & (lo.max(axis=1) <= 1.0)
    return front & ~blocked


def test_visibility_matches_a_brute_force_ray_test() -> None:
    # A plate with three blocks standing on it, so that blocks hide parts of the plate and
    # of each other from oblique views.
    plate = CadBox(np.array([0.06, 0.06, 0.002]), Pose(np.array([0.0, 0.0, -0.002]), np.eye(3)))
    blocks = tuple(
        CadBox(np.array([0.01, 0.015, 0.02]), Pose(np.array([x, y, 0.02]), np.eye(3)))
        for x, y in ((-0.03, 0.0), (0.0, 0.02), (0.03, -0.02))
    )
    model = CadModel((plate, *blocks), Pose.identity())
    rng = np.random.default_rng(4)
    for _ in range(8):
        direction = rng.normal(size=3)
        direction[2] = abs(direction[2]) + 0.2  # above the plate, from grazing to overhead
        camera = 0.5 * direction / np.linalg.norm(direction)
        expected = _blocked_brute_force(model, camera)
        got = model.visible_mask(camera)
        # The projection test only skips segments that cannot meet a box: the same mask.
        assert np.array_equal(got, expected)
        assert (
            0
            < got.sum()
            < np.count_nonzero(np.einsum("ij,ij->i", model.normals, camera - model.points_m) > 0)
        )  # something is hidden, something seen


def test_a_side_face_seen_edge_on_leaves_its_axis_weak() -> None:
    # A 120 x 40 x 20 mm block: from a camera 5 deg off the plane of its +x face, that face
    # holds 10 % of the visible samples but 1.2 % of the visible area (under the 5 % of
    # CadPoseEstimator); from 30 deg off, 9 %.
    model = CadModel((CadBox(np.array([0.06, 0.02, 0.01]), Pose.identity()),), Pose.identity())
    est = CadPoseEstimator(model)
    edge_on = est._visible_for(Pose(np.array([0.10, -0.3, 0.4]), np.eye(3)).inverse())
    assert edge_on.weak[0] and not edge_on.weak[1] and not edge_on.weak[2]
    oblique = est._visible_for(Pose(np.array([0.35, -0.3, 0.4]), np.eye(3)).inverse())
    assert not np.any(oblique.weak)


def test_gicp_recovers_a_known_transform() -> None:
    model = _model()
    est = CadPoseEstimator(model)
    T_true = Pose.from_position_rotvec([0.01, -0.05, 0.6], [2.3, 0.2, -0.1])
    c_obj = T_true.inverse().position_m
    pts_obj = model.visible_points(c_obj)
    # Start 8 mm and 4 degrees off, inside the coarse pass's capture range (12 mm).
    T0 = T_true @ Pose.from_position_rotvec([0.006, -0.005, 0.003], np.radians([3.0, -2.0, 1.5]))
    dps, angs = [], []
    for seed in range(3, 9):
        rng = np.random.default_rng(seed)
        # 0.5 mm depth-like noise: about the simulated camera's at 0.6 m.
        pts = T_true.apply(pts_obj) + rng.normal(0.0, 0.0005, pts_obj.shape)
        fit = est._refine(pts, T0, est._visible_for(T0))
        dps.append(np.linalg.norm(fit.T_camera_object.position_m - T_true.position_m))
        dR = fit.T_camera_object.rotation.T @ T_true.rotation
        angs.append(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))))
        assert fit.score > 0.95
    # Over the noise draws: positions within 0.03-0.2 mm; the rotation about the plate's
    # normal rests on the small side faces in view and is the loosest (measured 0.01-0.18 deg
    # over these seeds, and up to 0.36 deg with a GICP fine pass), so the bound is on the
    # median, with the worst draw kept under the 0.5 deg tracking goal.
    assert max(dps) < 3e-4
    assert np.median(angs) < 0.2 and max(angs) < 0.5


@pytest.mark.parametrize(
    ("K", "depth", "reason"),
    [
        (np.eye(2), np.ones((4, 4)), "bad K"),
        (np.diag([100.0, 100.0, 1.0]), np.zeros((0, 0)), "bad depth"),
        (np.diag([100.0, 100.0, 1.0]), np.full((4, 4), np.nan), "no valid depth"),
        (np.diag([100.0, 100.0, 1.0]), np.full((4, 4), np.inf), "no valid depth"),
        (np.full((3, 3), np.nan), np.ones((4, 4)), "bad K"),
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
