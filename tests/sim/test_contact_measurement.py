"""The contact tracker's measurement in the simulated cell: with the nut in the bore, the tool
point plus the lateral force over the gripper's stiffness is where the nut is (the project's
wrench convention: F is the reaction on the tool, so the spring pulls the tool toward the nut;
vfal.control.contact_tracker)."""

import numpy as np

from vfal.scenario import load_scenario
from vfal.sim.cell import SimCell
from vfal.sim.probe import _still
from vfal.spatial.pose import pose_from_arrays
from vfal.spatial.wrench import average_wrench


def test_tool_point_plus_force_over_stiffness_is_the_nut() -> None:
    scn = _still(load_scenario("fixed"))
    cell = SimCell(scn, seed=0)
    cell.reset(0)
    k = scn.gripper.lateral_stiffness_n_m
    period = cell.robot.control_period_s
    T_hole = cell.hole_pose()
    R, p_hole = T_hole.rotation, T_hole.position_m
    h0, v = scn.trial.approach_height_mm * 1e-3, 0.01
    # 1.5 mm / 1 mm off the axis: the bore takes the nut over, the spring carries the rest.
    offset = np.array([1.5e-3, -1.0e-3, 0.0])
    twist = np.concatenate([R @ np.array([0.0, 0.0, v]), np.zeros(3)])
    errors, forces = [], []
    for _ in range(round(5.0 / period)):
        t = cell.now_s()
        z = -h0 + v * (t + period)
        target = R @ (offset + np.array([0.0, 0.0, z])) + p_hole
        cell.robot.command(pose_from_arrays(target, R.copy()), twist)
        cell.sleep_until(t + period)
        w = average_wrench(cell.ft.read())
        if w is None or cell.truth().depth_m < 3e-3:  # the nut's lead-in is in the bore
            continue
        T_tool = cell.robot.tool_state().T_base_tool
        F_base = T_tool.rotation @ w.wrench_tool[:3]
        nut = cell.data.site_xpos[cell.s_tip]
        errors.append((R.T @ (T_tool.position_m + F_base / k - nut))[:2])
        forces.append(np.hypot(*(R.T @ F_base)[:2]))
        if cell.truth().seated:
            break
    e = np.array(errors)
    assert len(e) > 100 and cell.truth().seated
    # The spring is really loaded (2 N is a 1 mm deflection): a sign error in the
    # measurement would be off by twice the deflection.
    assert max(forces) > 2.0
    # What is left: the averaged sensor noise over k (~0.06 mm RMS, measured), the spring's
    # damping and the nut's inertia; 0.5 mm is a third of the largest deflection here.
    assert np.abs(e).max() < 0.5e-3
