"""The one wrench convention: averaging and moving the torque reference point."""

import numpy as np
import pytest

from vfal.spatial import WRENCH_CONVENTION, Wrench, average_wrench
from vfal.spatial.wrench import shift_wrench_reference


def test_convention_is_stated() -> None:
    assert "environment on the tool" in WRENCH_CONVENTION
    assert "+z = insertion" in WRENCH_CONVENTION


def test_average_drops_non_finite_and_stamps_mean_time() -> None:
    s = [
        Wrench(0.000, np.ones(6)),
        Wrench(0.004, 3 * np.ones(6)),
        Wrench(0.006, np.full(6, np.nan)),
    ]
    w = average_wrench(s)
    assert w is not None
    assert np.allclose(w.wrench_tool, 2.0) and np.isclose(w.time_s, 0.002)
    assert average_wrench([Wrench(0.0, np.full(6, np.inf))]) is None
    assert average_wrench([]) is None


def test_shift_reference_is_rigid_body_statics() -> None:
    # A force F at point a has zero torque about a; about b it has (a - b) x F.
    F = np.array([1.0, -2.0, 3.0])
    a = np.array([0.1, 0.0, -0.2])
    b = np.array([-0.3, 0.2, 0.05])
    w_a = np.r_[F, 0.0, 0.0, 0.0]
    w_b = shift_wrench_reference(w_a, a - b)
    assert np.allclose(w_b[3:], np.cross(a - b, F))
    assert np.allclose(shift_wrench_reference(w_b, b - a), w_a)


def test_wrench_rejects_bad_shape() -> None:
    with pytest.raises(ValueError, match="wrench_tool"):
        Wrench(0.0, np.zeros(5))
