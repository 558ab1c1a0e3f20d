"""``vfal calibrate``: camera-to-robot calibration with the AprilTag in the simulated cell.

Example:
    vfal calibrate --scenario fixed --json --out calibration.json
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def calibrate_cmd(
    scenario: Annotated[str, typer.Option(help="Built-in scenario name or a YAML file.")] = "fixed",
    views: Annotated[int, typer.Option(help="Arm poses to visit.", min=3)] = 15,
    out: Annotated[Path | None, typer.Option(help="Calibration file to write (JSON).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Calibrate the camera to the robot base from AprilTag views (hand-eye, eye-to-hand) and
    compare with the simulator's true camera pose.

    Example: vfal calibrate --scenario fixed --json --out calibration.json
    """
    from vfal.perception.calibration import CalibrationError, pose_errors, write_calibration
    from vfal.perception.sim_calibration import calibrate_sim
    from vfal.scenario import ScenarioError, load_scenario

    try:
        scn = load_scenario(scenario)
        cal, T_true = calibrate_sim(scn, views)
    except (ScenarioError, CalibrationError) as e:
        typer.echo(f"calibration failed: {e}", err=True)
        raise typer.Exit(code=2) from e
    T, n = cal.T_base_camera, cal.views
    if out is not None:
        write_calibration(out, T, n)
    dt_mm, dr_deg = pose_errors(T, T_true)
    dt0_mm, dr0_deg = pose_errors(cal.T_base_camera_handeye, T_true)
    row = {
        "scenario": scn.name,
        "views": n,
        "translation_error_mm": dt_mm,
        "rotation_error_deg": dr_deg,
        "reprojection_rms_px": cal.reprojection_rms_px,
        "handeye_only_translation_error_mm": dt0_mm,
        "handeye_only_rotation_error_deg": dr0_deg,
        "T_base_camera_position_m": [float(x) for x in T.position_m],
        "T_base_camera_quat_wxyz": [float(x) for x in T.quat_wxyz()],
    }
    if as_json:
        typer.echo(json.dumps(row))
    else:
        typer.echo(f"{n} views: error {dt_mm:.2f} mm, {dr_deg:.3f} deg")
