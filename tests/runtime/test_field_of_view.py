"""Where the fast estimator sees the hole: the camera's image less a margin, measured on the
CAD estimator (docs/perception.md, "Field of view"); and the 1D carriage's upstream start that
keeps a trial's travel inside that view and the robot's workspace."""

import cv2
import numpy as np
import pytest

from vfal.interfaces import CameraIntrinsics
from vfal.perception.fast_estimator import FieldOfView
from vfal.runtime.trial import field_of_view, make_vision, run_trial
from vfal.runtime.vision import TruthPlusNoiseVision
from vfal.scenario import Scenario, load_scenario, scenario_from_dict
from vfal.sim.base_motion import BaseDrive
from vfal.sim.camera import intrinsics_from_fovy
from vfal.sim.cell import SimCell
from vfal.spatial import Pose


def _camera() -> tuple[Pose, CameraIntrinsics]:
    """A camera 0.5 m above the origin looking straight down (its x along the world's x)."""
    R = np.diag([1.0, -1.0, -1.0])  # optical z = world -z, optical y = world -y
    return Pose(np.array([0.0, 0.0, 0.5]), R), intrinsics_from_fovy(320, 240, 58.0)


def test_projection_is_opencvs_pinhole_projection() -> None:
    T_base_camera, intr = _camera()
    view = FieldOfView(T_base_camera, intr, 0.0)
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.3, -0.3, -0.2], [0.3, 0.3, 0.3], (50, 3))
    # Independently: cv2.projectPoints with the camera's extrinsics (world -> optical frame).
    T_cb = T_base_camera.inverse()
    rvec, _ = cv2.Rodrigues(T_cb.rotation)
    uv, _ = cv2.projectPoints(pts, rvec, T_cb.position_m, intr.K, None)
    for p, (u_cv, v_cv) in zip(pts, uv[:, 0], strict=True):
        u, v, z = view.project(p)
        assert z == pytest.approx(0.5 - p[2], abs=1e-12)  # depth along the optical axis
        # Both are the same few float operations; 1e-9 px is roundoff.
        assert (u, v) == pytest.approx((u_cv, v_cv), abs=1e-9)


def test_the_margin_is_counted_from_every_edge_and_nothing_behind_is_seen() -> None:
    T_base_camera, intr = _camera()
    f = intr.K[0, 0]
    margin = 24.0
    view = FieldOfView(T_base_camera, intr, margin)

    def at(u: float, v: float, depth: float = 0.4) -> np.ndarray:
        """The world point that projects to pixel (u, v) at ``depth`` [m]."""
        x, y = (u - intr.K[0, 2]) * depth / f, (v - intr.K[1, 2]) * depth / f
        return np.asarray(T_base_camera.position_m + T_base_camera.rotation @ [x, y, depth])

    # The image spans [-0.5, W - 0.5] x [-0.5, H - 0.5] (pixel centres are integers).
    lo, hi_u, hi_v = margin - 0.5, 320 - 0.5 - margin, 240 - 0.5 - margin
    d = 1e-3  # px either side of each edge: far above the projection's roundoff (~1e-12 px)
    for u, v in ((lo + d, 120.0), (hi_u - d, 120.0), (160.0, lo + d), (160.0, hi_v - d)):
        assert view.contains(at(u, v))
    for u, v in ((lo - d, 120.0), (hi_u + d, 120.0), (160.0, lo - d), (160.0, hi_v + d)):
        assert not view.contains(at(u, v))
    assert view.contains(at(160.0, 120.0, 1e-6))  # any depth in front of the camera
    behind = np.array([0.0, 0.0, 0.9])  # above the camera, which looks down
    assert not view.contains(behind)
    with pytest.raises(ValueError, match="margin_px"):
        FieldOfView(T_base_camera, intr, -1.0)


def _toward_camera(start_upstream_s: float, limit_stage: str = "saturate") -> Scenario:
    """The built-in 1D cell on seed 50 (whose carriage drives towards the camera), with the
    carriage starting ``start_upstream_s`` of travel upstream, under ``limit_stage``."""
    s = load_scenario("1d")
    cable = s.base.cable.model_copy(update={"start_upstream_s": start_upstream_s})
    ctl = s.controller.model_copy(update={"limit_stage": limit_stage})
    base = s.base.model_copy(update={"cable": cable})
    return s.model_copy(update={"base": base, "controller": ctl})


def test_a_hole_outside_the_view_gives_lost_estimates_and_the_noise_stream_is_unchanged() -> None:
    # No dropped frames: a dropout gives no estimate at all, one outside the view a lost one.
    scn = _toward_camera(0.0)
    no_drops = scn.vision.model_copy(update={"dropout_probability": 0})
    scn = scn.model_copy(update={"vision": no_drops})
    cell = SimCell(scn, 50)
    view = field_of_view(cell)
    assert view is not None
    wired = make_vision(cell, "fast")  # the trial's own source carries the cell's view
    assert isinstance(wired, TruthPlusNoiseVision) and isinstance(wired.view, FieldOfView)
    # Two sources on the same noise stream, one with the view and one without.
    seeing = TruthPlusNoiseVision(cell.scenario, cell, np.random.default_rng(1), view=view)
    blind = TruthPlusNoiseVision(cell.scenario, cell, np.random.default_rng(1))
    outside = inside = 0
    t = 0.0
    for _ in range(round(12.0 / 0.008)):
        cell.sleep_until(t)
        a, b = seeing.poll(t), blind.poll(t)
        for oa, ob in zip(a, b, strict=True):
            assert not ob.lost or oa.lost  # the view only ever takes estimates away
            if oa.lost and not ob.lost:
                outside += 1
                assert not view.contains(oa.T_base_hole.position_m)  # the truth, outside
            elif not ob.lost:
                inside += 1
                assert np.array_equal(oa.T_base_hole.position_m, ob.T_base_hole.position_m)
        t += 0.008
    # The carriage drives ~0.45 m towards the camera in 12 s; the view ends at ~0.3 m.
    assert inside > 100 and outside > 30


def test_the_view_ends_where_the_cad_estimator_lost_the_base() -> None:
    # Measured with the CAD estimator in VFAL's closed loop (seeds 39 and 50, the carriage
    # starting at the nominal position): tracking lost at hole y = -0.305 / -0.306 m. The
    # fitted margin puts the view's edge there to within 1 cm of the carriage's travel.
    cell = SimCell(load_scenario("1d"), 0)
    view = field_of_view(cell)
    assert view is not None
    p = cell.scenario.base.hole_position_m
    edge = [y for y in np.arange(-0.40, 0.0, 0.001) if view.contains(np.array([p[0], y, p[2]]))]
    assert -0.316 < min(edge) < -0.296
    # None turns the view off.
    v = cell.scenario.vision.model_copy(update={"view_margin_fraction": None})
    off = SimCell(cell.scenario.model_copy(update={"vision": v}), 0)
    assert field_of_view(off) is None


def test_a_trial_that_drives_out_of_view_loses_tracking_and_one_centred_in_it_does_not() -> None:
    # Seed 50 in the cell it was measured in (the former start at the nominal position, the
    # re-planning limit stage, the default then): the fast estimator now loses the hole where
    # the CAD estimator did (this trial with the CAD estimator: tracking lost at 7.18 s,
    # ejected); without the view it inserted. With the upstream start it inserts.
    former = _toward_camera(0.0, "replan")
    old = run_trial(former, "vfal", 50)
    assert old.events.get("tracking_lost", 0) >= 1 and not old.success
    v = former.vision.model_copy(update={"view_margin_fraction": None})
    blind = run_trial(former.model_copy(update={"vision": v}), "vfal", 50)
    assert blind.success and "tracking_lost" not in blind.events
    centred = run_trial(load_scenario("1d"), "vfal", 50)
    assert centred.success and "tracking_lost" not in centred.events


def test_the_carriage_starts_upstream_by_its_speed_times_the_lead() -> None:
    cfg = scenario_from_dict(
        {"name": "c", "base": {"kind": "cable_1d", "cable": {"speed_mm_s": 40.0}}}
    ).base
    for seed in range(8):
        nominal = cfg.model_copy(
            update={"cable": cfg.cable.model_copy(update={"start_upstream_s": 0.0})}
        )
        at_nominal = BaseDrive(nominal, 1, np.random.default_rng(seed))
        upstream = BaseDrive(cfg, 1, np.random.default_rng(seed))
        # The same draws (offset, jitter, direction): the same speed, the start moved against it.
        assert np.array_equal(upstream.velocity_m_s, at_nominal.velocity_m_s)
        direction = np.sign(upstream.velocity_m_s[0])
        shift = upstream.start_m[0] - at_nominal.start_m[0]
        # 40 mm/s * 3.75 s = 150 mm, upstream: against the direction of travel.
        assert shift == pytest.approx(-direction * 0.150, abs=1e-12)
        assert np.array_equal(upstream.setpoint_m, upstream.start_m)
