"""Lateral relief (vfal.control.lateral_relief) and VFAL+ (vfal.control.methods)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from tests.model_dumps import differing_paths

from vfal.control import VFALController, method_config
from vfal.control.config import ControllerConfig
from vfal.control.lateral_relief import lateral_relief_velocity
from vfal.control.methods import METHODS

from .synthetic_cell import R_DOWN, SyntheticCell, run_closed_loop

forces = st.floats(-50.0, 50.0, allow_nan=False)


def test_within_the_deadband_the_relief_is_zero() -> None:
    assert lateral_relief_velocity(1.2, -1.5, 2.0, 0.01) == (0.0, 0.0)  # |F| = 1.92 N < 2 N


def test_beyond_the_deadband_the_relief_is_gain_times_the_excess_along_the_force() -> None:
    # |F| = 5 N (a 3-4-5 triangle), 3 N beyond a 2 N deadband, at 0.01 m/s/N: 30 mm/s along F.
    vx, vy = lateral_relief_velocity(-3.0, 4.0, 2.0, 0.01)
    assert math.isclose(vx, -0.018, rel_tol=1e-12) and math.isclose(vy, 0.024, rel_tol=1e-12)


@given(forces, forces)
def test_the_relief_moves_along_the_force_with_the_excess_as_its_size(fx: float, fy: float) -> None:
    vx, vy = lateral_relief_velocity(fx, fy, 2.0, 0.01)
    f = math.hypot(fx, fy)
    speed = math.hypot(vx, vy)
    # Size: the gain times the excess, to rounding (a few ulps of ~0.5 m/s).
    assert math.isclose(speed, 0.01 * max(0.0, f - 2.0), rel_tol=1e-9, abs_tol=1e-15)
    # Direction: never against the force (the dot product of v and F is |v| |F| >= 0).
    assert vx * fx + vy * fy >= -1e-15


@given(st.floats(0.0, 2 * math.pi))
def test_the_relief_is_continuous_at_the_deadband(angle: float) -> None:
    # Just past the deadband the relief is as small as the excess: no step at the edge.
    f = 2.0 + 1e-9
    vx, vy = lateral_relief_velocity(f * math.cos(angle), f * math.sin(angle), 2.0, 0.01)
    assert math.hypot(vx, vy) < 1e-10


def _dump(name: str) -> dict[str, Any]:
    return method_config(name).model_dump()


def test_vfal_plus_is_vfal_with_exactly_its_ingredients() -> None:
    diff = differing_paths(_dump("vfal"), _dump("vfal_plus")) - {"method.name"}
    assert diff == {
        "method.retreat_on_lost_in_contact",
        "method.lateral_relief",
        "terminal_velocity_smoothing_s",
        "target_filter.accel_psd_m2_s3",
        "insertion.insert_speed_m_s",
        "method.surface_search",
        "method.contact_tracking",
    }


def test_each_ablation_removes_one_ingredient_and_gives_it_vfals_value() -> None:
    vfal, plus = _dump("vfal"), _dump("vfal_plus")
    ablations = {
        "vfal_plus_retreat": "method.retreat_on_lost_in_contact",
        "vfal_plus_no_relief": "method.lateral_relief",
        "vfal_plus_slow_twist": "terminal_velocity_smoothing_s",
        "vfal_plus_steady_filter": "target_filter.accel_psd_m2_s3",
        "vfal_plus_slow_insert": "insertion.insert_speed_m_s",
        "vfal_plus_no_search": "method.surface_search",
        "vfal_plus_no_tracking": "method.contact_tracking",
    }
    assert set(ablations) == {n for n in METHODS if n.startswith("vfal_plus_")}
    for name, field in ablations.items():
        ab = _dump(name)
        assert differing_paths(plus, ab) - {"method.name"} == {field}, name
        assert differing_paths(vfal, ab) - {"method.name"} == differing_paths(vfal, plus) - {
            "method.name",
            field,
        }, name


def test_vfal_plus_takes_the_lambda_ablation_like_vfal() -> None:
    assert method_config("vfal_plus", lambda_reg=1.0).insertion.lambda_reg == 1.0


def _contact_twists(cfg: ControllerConfig) -> np.ndarray:
    cell = SyntheticCell()
    records = run_closed_loop(VFALController(cfg), cell)
    return np.array([r.cmd.twist_base_tool_terminal for r in records if r.cmd.info.u is not None])


def test_in_contact_the_relief_changes_nothing_while_the_lateral_force_is_small() -> None:
    # The synthetic cell's hole is where vision says (no lateral force beyond noise): with and
    # without the relief the commands are the same to the bit.
    on = method_config("vfal", lateral_relief=True)
    off = method_config("vfal")
    np.testing.assert_array_equal(_contact_twists(on), _contact_twists(off))


def test_the_first_cycle_beyond_the_deadband_adds_the_relief_along_the_force() -> None:
    # A 2 mm vision bias (inside the 2.5 mm capture radius): in contact the walls hold the nut
    # where the hole is, and the spring
    # (2000 N/m) pulls the tool toward it with up to 4 N. Both controllers see the same inputs
    # until the relief first acts; on that cycle the terminal twists differ by R_N v_relief.
    def run(cfg: ControllerConfig) -> tuple[np.ndarray, list[np.ndarray]]:
        wrenches: list[np.ndarray] = []

        def tap(k: int, cell: SyntheticCell, state: Any, wrench: Any) -> tuple[Any, Any]:
            wrenches.append(wrench.wrench_tool.copy())
            return state, wrench

        cell = SyntheticCell(vision_bias_m=np.array([0.002, 0.0, 0.0]))
        records = run_closed_loop(VFALController(cfg), cell, hook=tap)
        return np.array([r.cmd.twist_base_tool_terminal for r in records]), wrenches

    relief = ControllerConfig().lateral_relief
    on, w_on = run(method_config("vfal", lateral_relief=True))
    off, _ = run(method_config("vfal"))
    n = min(len(on), len(off))
    differs = np.flatnonzero(np.any(on[:n] != off[:n], axis=1))
    assert differs.size, "the relief never acted"
    i = int(differs[0])
    f_tool = w_on[i]
    assert math.hypot(f_tool[0], f_tool[1]) > relief.deadband_n
    # N is the hole's frame at contact, R_DOWN here, and the tool holds R_DOWN to within the
    # solve's small rotations (< 1e-3 rad), so F in N is F in the tool frame to ~1e-3.
    vx, vy = lateral_relief_velocity(f_tool[0], f_tool[1], relief.deadband_n, relief.gain_m_s_per_n)
    expected = R_DOWN @ np.array([vx, vy, 0.0])
    np.testing.assert_allclose(on[i, :3] - off[i, :3], expected, atol=2e-3 * np.abs(expected).max())
