"""The cell stays away from its integrator's edges: explicit modes inside the step's stability
limit, and nothing that needs MuJoCo to integrate an actuator's velocity derivative implicitly
(what MuJoCo 4.2.0 stopped doing for actuators between two kinematic trees)."""

import math

import mujoco
import numpy as np
import pytest

from vfal.scenario import builtin_names, load_scenario
from vfal.sim.cell import SimCell
from vfal.sim.probe import ProbeSettings, _still, count_fz_peaks, straight_push
from vfal.sim.stability import MAX_OMEGA_DT, StiffMode, check_step, stiff_modes


def test_omega_dt_is_the_closed_form() -> None:
    # 20 N/mm on 30 g: omega = sqrt(2e4 / 0.03) = 816.5 rad/s, 0.8165 per 1 ms step.
    mode = StiffMode("m", 2e4, 0.03, 1e-3, "f")
    assert mode.omega_dt == pytest.approx(math.sqrt(2e4 / 0.03) * 1e-3, rel=1e-12)
    assert mode.period_steps == pytest.approx(2 * math.pi / mode.omega_dt, rel=1e-12)


@pytest.mark.parametrize("name", builtin_names())
def test_builtin_scenarios_keep_their_margin(name: str) -> None:
    modes = stiff_modes(load_scenario(name))
    assert modes[0].omega_dt <= MAX_OMEGA_DT
    # The axial mode is the stiffest (gripper 20 N/mm + two fins at ~30 N/mm each).
    assert modes[0].name.startswith("axial")


def test_a_too_stiff_fin_is_refused_naming_the_fields() -> None:
    scn = load_scenario("fixed")
    stiff = scn.model_copy(update={"nut": scn.nut.model_copy(update={"jam_stiffness_n_mm": 60.0})})
    # 20 + 2 x 60 N/mm on 30 g: omega dt = sqrt(1.4e5 / 0.03) * 1e-3 = 2.16 > 1.8.
    with pytest.raises(ValueError, match=r"omega\*dt = 2\.16[\s\S]*nut\.jam_stiffness_n_mm"):
        check_step(stiff)
    with pytest.raises(ValueError, match="jam_stiffness_n_mm"):
        SimCell(stiff, seed=0)


@pytest.mark.parametrize("name, fins", [("3d", 6), ("1d", 8)])
def test_aligned_insertion_needs_no_implicit_actuator_derivative(name: str, fins: int) -> None:
    """Under MuJoCo's Euler integrator, which takes no actuator's velocity derivative
    implicitly (only joint damping), the aligned push still gives one peak per fin and seats:
    the cell's outcome does not rest on how an engine integrates actuator damping. (With the
    bore drag as a smoothed actuator force, the 3D push gave 1 peak of 6 and did not seat.)"""
    cell = SimCell(_still(load_scenario(name)), seed=0)
    cell.model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    st = ProbeSettings()
    push = straight_push(cell, np.zeros(2), st, seed=0)
    assert not cell.unstable
    assert count_fz_peaks(push.fz_n, st.f_max_n, st.peak_prominence_n) == fins
    assert push.seated and push.fins_outside == 0
