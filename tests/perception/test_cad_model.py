"""The CAD model from boxes, and the simulated base's boxes handed over as plain data."""

import numpy as np
import pytest

from vfal.perception.cad_model import cad_model_of_boxes
from vfal.runtime.sim_perception import sim_base_cad_model
from vfal.scenario import load_scenario
from vfal.sim.base_geometry import body_boxes
from vfal.sim.cell import SimCell
from vfal.sim.probe import _still
from vfal.spatial import Pose


def test_a_square_plate_has_four_quarter_turn_symmetries_and_a_long_one_two() -> None:
    """A 40 x 40 x 4 mm plate maps onto itself under every quarter turn about z; a 60 x 40 mm
    one only under the half turn (and the identity)."""
    I = Pose.identity()
    hole = Pose(np.array([0.0, 0.0, 0.002]), np.eye(3))
    square = cad_model_of_boxes([np.array([0.02, 0.02, 0.002])], [I], hole)
    long = cad_model_of_boxes([np.array([0.03, 0.02, 0.002])], [I], hole)
    assert len(square.symmetries) == 4
    assert len(long.symmetries) == 2
    assert np.array_equal(square.symmetries[0], np.eye(3))  # identity first


def test_sizes_and_poses_must_pair_up() -> None:
    with pytest.raises(ValueError, match="2 box sizes for 1 box poses"):
        cad_model_of_boxes([np.ones(3), np.ones(3)], [Pose.identity()], Pose.identity())


def test_the_simulated_base_reaches_perception_as_its_mujoco_boxes() -> None:
    """Every box of the base body, with its half extents and pose, and the hole site's frame,
    exactly as the MuJoCo model holds them."""
    cell = SimCell(_still(load_scenario("1d")), seed=0)
    b = body_boxes(cell.model)
    model = sim_base_cad_model(cell.model)
    assert len(model.boxes) == len(b.half_sizes_m) > 1
    for box, s, T in zip(model.boxes, b.half_sizes_m, b.T_body_boxes, strict=True):
        assert np.array_equal(box.half_size_m, s)
        assert np.array_equal(box.T_object_box.as_matrix(), T.as_matrix())
    assert np.array_equal(model.T_object_hole.as_matrix(), b.T_body_site.as_matrix())
    with pytest.raises(ValueError, match="not on body"):
        body_boxes(cell.model, site="tcp")
