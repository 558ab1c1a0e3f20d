"""``vfal calibrate``: camera-to-robot calibration with the AprilTag, in the simulated cell
(:mod:`vfal.runtime.sim_calibration`) or from recorded frames and robot poses.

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
    from_dir: Annotated[
        Path | None,
        typer.Option(
            "--from",
            help="A recorded folder (images, flange poses, intrinsics; docs/perception.md): "
            "calibrate from it instead of the simulator; --out writes a cell-file snippet.",
        ),
    ] = None,
) -> None:
    """Calibrate the camera to the robot base from AprilTag views (hand-eye, eye-to-hand): in
    the simulated cell, compared with its true camera pose, or from a recorded folder, with
    per-view residuals. Exit 2 when it cannot (bad folder, degenerate poses, no tag).

    Examples:
        vfal calibrate --scenario fixed --json --out calibration.json
        vfal calibrate --from recordings/calib --json --out T_base_camera.yaml
    """
    if from_dir is not None:
        _calibrate_recording(from_dir, out, as_json)
        return
    from vfal.perception.calibration import CalibrationError, pose_errors, write_calibration
    from vfal.runtime.sim_calibration import calibrate_sim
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


def _calibrate_recording(path: Path, out: Path | None, as_json: bool) -> None:
    from vfal.perception.calibration import CalibrationError
    from vfal.perception.calibration_recording import (
        calibrate_from_recording,
        cell_pose,
        write_cell_calibration,
    )

    try:
        cal = calibrate_from_recording(path)
    except CalibrationError as e:
        if as_json:
            typer.echo(json.dumps({"failed": True, "exit_code": 2, "reason": str(e)}))
        typer.echo(f"calibration failed: {e}", err=True)
        raise typer.Exit(code=2) from e
    if out is not None:
        write_cell_calibration(out, cal, str(path))
    t_rms, r_rms = cal.rms()
    T = cal.result.T_base_camera
    row = {
        "recording": str(path),
        "views": cal.result.views,
        "skipped": cal.skipped,
        "T_base_camera": cell_pose(T),
        "T_base_camera_position_m": [float(x) for x in T.position_m],
        "T_base_camera_quat_wxyz": [float(x) for x in T.quat_wxyz()],
        "T_flange_tag": cell_pose(cal.result.T_tool_tag),
        "residual_translation_rms_mm": t_rms,
        "residual_rotation_rms_deg": r_rms,
        "reprojection_rms_px": cal.result.reprojection_rms_px,
        "residuals": [r.__dict__ for r in cal.residuals],
    }
    if as_json:
        typer.echo(json.dumps(row))
        return
    for r in cal.residuals:
        typer.echo(
            f"{r.image:<24} {r.translation_mm:8.3f} mm {r.rotation_deg:8.4f} deg "
            f"{r.reprojection_rms_px:7.3f} px"
        )
    typer.echo(
        f"{cal.result.views} views ({len(cal.skipped)} without the tag): residual RMS "
        f"{t_rms:.3f} mm, {r_rms:.4f} deg; T_base_camera: {cell_pose(T)}"
    )
