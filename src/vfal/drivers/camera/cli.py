"""``vfal record``: write an RGB-D recording (docs/perception.md, "Recordings").

Examples:
    vfal record --scenario 1d --seed 1 --seconds 3 --out recordings/base_1d
    vfal record --source realsense --seconds 10 --out recordings/cell
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def record_cmd(
    out: Annotated[Path, typer.Option(help="Folder to write (must not hold a recording).")],
    source: Annotated[str, typer.Option(help="`sim` (the scenario's camera) or `realsense`.")] = (
        "sim"
    ),
    scenario: Annotated[str, typer.Option(help="Built-in scenario or YAML file (sim).")] = "1d",
    seed: Annotated[int, typer.Option(help="Trial seed (sim).", min=0)] = 1,
    seconds: Annotated[float, typer.Option(help="Length on the camera's clock [s].")] = 3.0,
    depth: Annotated[str, typer.Option(help="Depth encoding: `png16` (mm) or `npy_m`.")] = (
        "png16"
    ),
    serial: Annotated[str | None, typer.Option(help="RealSense serial (realsense).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Record the RGB-D stream of the simulated cell's camera or of a RealSense D4xx.

    A simulated recording stores the camera's true pose as T_base_camera (and, of the fixed
    base, the true hole as T_base_hole, for the fake cell's contact plant); `vfal robot`
    replays it with a cell file's `vision: {source: replay, ...}` (examples/cell_replay.yaml).

    Example: vfal record --scenario 1d --seed 1 --seconds 3 --out recordings/base_1d
    """
    from vfal.drivers.camera.recording import RecordingError, RecordingWriter, record

    if source not in ("sim", "realsense"):
        raise typer.BadParameter(f"{source!r}: expected sim or realsense", param_hint="--source")
    try:
        if source == "sim":
            from vfal.scenario import ScenarioError, load_scenario
            from vfal.sim.cell import SimCell

            try:
                scn = load_scenario(scenario)
            except ScenarioError as e:
                raise typer.BadParameter(str(e), param_hint="--scenario") from e
            cell = SimCell(scn, seed=seed)
            cam = cell.camera()
            writer = RecordingWriter(
                out,
                cam.intrinsics,
                cam.frame_rate_hz,
                clock="sim",
                depth_encoding=depth,
                T_base_camera=cam.T_world_camera(),
                # The true hole, where the base stands still (a moving base's would need the
                # replay's clock offset to be of use).
                T_base_hole=cell.hole_pose() if scn.base.kind == "fixed" else None,
                source=f"vfal record --scenario {scn.name} --seed {seed}",
            )
            n = record(cam, cell, writer, seconds)
        else:
            from vfal.drivers.camera.realsense import RealSenseCamera, RealSenseConfig
            from vfal.drivers.realtime_clock import MonotonicClock

            clock = MonotonicClock()
            with RealSenseCamera(RealSenseConfig(serial=serial), clock) as rs_cam:
                writer = RecordingWriter(
                    out,
                    rs_cam.intrinsics,
                    rs_cam.frame_rate_hz,
                    clock="host",
                    depth_encoding=depth,
                    source=f"vfal record --source realsense --serial {serial}",
                )
                n = record(rs_cam, clock, writer, seconds)
        writer.close()
    except (RecordingError, RuntimeError) as e:
        typer.echo(f"record failed: {e}", err=True)
        raise typer.Exit(code=2) from e
    if as_json:
        typer.echo(json.dumps({"out": str(out), "frames": n, "source": source}))
    else:
        typer.echo(f"{n} frames in {out}")
