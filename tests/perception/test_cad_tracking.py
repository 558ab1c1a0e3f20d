"""The CAD estimator on rendered frames of the moving 1D base: accuracy, occlusion, recovery."""

import numpy as np
import pytest

from vfal.perception.cad_estimator import CadPoseEstimator
from vfal.perception.estimator import to_observation
from vfal.runtime.sim_perception import sim_base_cad_model
from vfal.scenario import load_scenario
from vfal.scenario.schema import OcclusionEvent
from vfal.sim.cell import SimCell
from vfal.spatial import Pose

pytestmark = pytest.mark.render
FRAME_S = 0.05  # 20 Hz


def _truth(cell: SimCell) -> Pose:
    d = cell.data
    T_wo = Pose(d.xpos[cell.b_base].copy(), d.xmat[cell.b_base].reshape(3, 3).copy())
    return cell.camera().T_world_camera().inverse() @ T_wo  # type: ignore[attr-defined]


def _errors(T: Pose, T_true: Pose) -> tuple[float, float]:
    dR = T.rotation.T @ T_true.rotation
    ang = float(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))))
    return float(np.linalg.norm(T.position_m - T_true.position_m)), ang


def test_tracks_the_moving_1d_base_and_gives_the_hole_pose() -> None:
    cell = SimCell(load_scenario("1d"), seed=1)
    cam = cell.camera()
    cad = sim_base_cad_model(cell.model)
    est = CadPoseEstimator(cad)
    errs, lost = [], 0
    y0 = cell.hole_pose().position_m[1]
    for _ in range(30):
        cell.sleep_until(cell.now_s() + FRAME_S)
        f = cam.capture()  # type: ignore[attr-defined]
        # No register call: the first track initialises itself from the model-free segmentation.
        r = est.track(f.intrinsics.K, f.rgb, f.depth_m, f.capture_time_s)
        lost += r.lost
        errs.append(_errors(r.T_camera_object, _truth(cell)))
    e = np.array(errs)
    # The base really moved (40 mm/s for 1.5 s), so this is tracking, not a still scene.
    assert abs(cell.hole_pose().position_m[1] - y0) > 0.03
    assert lost == 0
    # The goals: median <= 1 mm, p95 <= 3 mm, rotation median <= 0.5 deg.
    assert np.median(e[:, 0]) < 1e-3 and np.percentile(e[:, 0], 95) < 3e-3
    assert np.median(e[:, 1]) < 0.5
    obs = to_observation(r, cam.T_world_camera(), cad.T_object_hole, latency_s=0.03)  # type: ignore[attr-defined]
    # The hole pose in the base frame: within the same 3 mm and with +z into the hole (down).
    assert np.linalg.norm(obs.T_base_hole.position_m - cell.hole_pose().position_m) < 3e-3
    assert obs.T_base_hole.rotation[2, 2] < -0.99
    assert obs.available_time_s == pytest.approx(f.capture_time_s + 0.03)


def test_occlusion_is_flagged_within_two_frames_and_tracking_recovers() -> None:
    scn = load_scenario("1d").model_copy(
        update={"occlusions": (OcclusionEvent(start_s=0.5, duration_s=0.4),)}
    )
    cell = SimCell(scn, seed=2)
    cam = cell.camera()
    est = CadPoseEstimator(sim_base_cad_model(cell.model))
    first_lost, recovered = None, None
    for k in range(30):
        cell.sleep_until(cell.now_s() + FRAME_S)
        f = cam.capture()  # type: ignore[attr-defined]
        r = est.track(f.intrinsics.K, f.rgb, f.depth_m, f.capture_time_s)
        occluded = cell.occluded(f.capture_time_s)
        if k < 9:
            assert not r.lost, r.reason  # unoccluded frames before the event
        if occluded and r.lost and first_lost is None:
            first_lost = k
        if f.capture_time_s >= 0.9 + FRAME_S and recovered is None and not r.lost:
            recovered = k
    first_occluded = round(0.5 / FRAME_S) - 1  # frame k is captured at (k + 1) * 50 ms
    assert first_lost is not None and first_lost - first_occluded <= 2
    assert recovered is not None  # tracking resumes once the occluder has gone
