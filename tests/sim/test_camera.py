"""The RGB-D camera: intrinsics and depth agree with the scene's geometry."""

import numpy as np
import pytest

from vfal.scenario import load_scenario
from vfal.sim.cell import SimCell

pytestmark = pytest.mark.render


@pytest.fixture(scope="module")
def cell() -> SimCell:
    return SimCell(load_scenario("fixed"), seed=0)


def test_panel_point_projects_where_the_depth_says(cell: SimCell) -> None:
    cam = cell.camera()
    frame = cam.capture()
    K = frame.intrinsics.K
    assert frame.rgb.shape == (240, 320, 3) and frame.depth_m.shape == (240, 320)
    T_cw = cam.T_world_camera().inverse()
    H = cell.hole_pose()
    seg = cam.segmentation()
    for dx, dy in ((0.03, 0.0), (-0.03, 0.0), (0.0, -0.03)):
        # A point on the panel's top surface beside the hole (hole frame z points down).
        p_world = H.apply(np.array([dx, dy, 0.0]))
        p_cam = T_cw.apply(p_world)
        uvw = K @ p_cam
        u, v = uvw[0] / uvw[2], uvw[1] / uvw[2]
        iu, iv = round(u), round(v)
        # Depth is along the optical axis; the 0.7 mm noise at 0.6 m and the panel's slope
        # across one pixel (~1 mm at this view) bound the error well under 4 mm.
        assert frame.depth_m[iv, iu] == pytest.approx(p_cam[2], abs=4e-3)
        assert seg[iv, iu] == cell.b_base


def test_frames_carry_their_capture_time(cell: SimCell) -> None:
    cam = cell.camera()
    cell.sleep_until(cell.now_s() + 0.05)
    f = cam.capture()
    assert f.capture_time_s == cell.now_s()
    assert cam.frame_rate_hz == 20.0
