"""The ``vfal`` command line. Each subcommand maps to something a user does.

Examples:
    vfal scenarios
    vfal sim probe --scenario fixed --json
    vfal run --method vfal --scenario 3d --seed 4 --json
    vfal run --method vfal --scenario fixed --record runs/fixed.npz
    vfal run --method vfal --scenario fixed --video runs/fixed.mp4 --record runs/fixed.rrd
    vfal bench main --trials 20 --workers 2 --out runs/main
    vfal view runs/fixed.npz
    vfal calibrate --scenario fixed --json
    vfal fake-controller --port 60015
    vfal robot --cell examples/cell_fake.yaml --dry-run
    vfal record --scenario 1d --seed 1 --seconds 3 --out examples/recordings/base_1d
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from vfal.scenario import ScenarioError, builtin_names, load_scenario

if TYPE_CHECKING:
    from vfal.experiments.recording import TrialRecorder
    from vfal.runtime.frames import FrameSink

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__)
sim_app = typer.Typer(
    no_args_is_help=True, help="The simulated cell: probes of what the world does."
)
app.add_typer(sim_app, name="sim")


def _fail(msg: str) -> None:
    typer.echo(msg, err=True)
    raise typer.Exit(code=2)


@app.command("scenarios")
def scenarios_cmd(
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON list.")] = False,
) -> None:
    """List the built-in scenarios (a path to your own YAML file works wherever a name does).

    Example: vfal scenarios --json
    """
    rows = []
    for name in builtin_names():
        s = load_scenario(name)
        rows.append(
            {"name": name, "base": s.base.kind, "nut": s.nut.kind, "description": s.description}
        )
    if as_json:
        typer.echo(json.dumps(rows))
        return
    for r in rows:
        typer.echo(f"{r['name']:<10} base={r['base']:<9} nut={r['nut']:<10} {r['description']}")


@sim_app.command("probe")
def probe_cmd(
    scenario: Annotated[str, typer.Option(help="Built-in scenario name or a YAML file.")] = "fixed",
    seed: Annotated[
        int | None, typer.Option(help="Trial seed (default: the scenario's).", min=0)
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Run the world's scripted probes: fin peaks of an aligned insertion, seating, penetration,
    the stock controller's tracking lag, the lateral error a straight push tolerates, speed.

    Example: vfal sim probe --scenario 1d --json
    """
    try:
        scn = load_scenario(scenario)
    except ScenarioError as err:
        _fail(str(err))
        return
    from vfal.sim.probe import run_probes

    result = run_probes(scn, seed=seed)
    if as_json:
        typer.echo(json.dumps(result))
        return
    width = max(len(k) for k in result)
    for k, v in result.items():
        shown = f"{v:.4g}" if isinstance(v, float) else str(v)
        typer.echo(f"{k:<{width}}  {shown}")


@app.command("run")
def run_cmd(
    method: Annotated[
        str,
        typer.Option(
            help="A method name (see vfal.control.method_names), or a variant of one: "
            "NAME[field=value,...] sets fields of its ControllerConfig (vfal.control.methods)."
        ),
    ] = "vfal",
    scenario: Annotated[str, typer.Option(help="Built-in scenario name or a YAML file.")] = "1d",
    seed: Annotated[
        int, typer.Option(help="Trial seed: fixes the base motion, the nut and the noise.", min=0)
    ] = 0,
    lambda_reg: Annotated[
        float | None,
        typer.Option("--lambda", help="Override lambda of a vision-regularised method.", min=0.0),
    ] = None,
    estimator: Annotated[
        str | None, typer.Option(help="Vision: 'fast' or 'cad' (default: the scenario's).")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the trial's results line as JSON.")
    ] = False,
    record: Annotated[
        Path | None,
        typer.Option(
            help="Write the trial's recording: FILE.npz (columnar); FILE.rrd also writes the "
            "Rerun file beside the NPZ."
        ),
    ] = None,
    video: Annotated[
        Path | None,
        typer.Option(
            help="Write the camera's view of the trial: FILE.mp4 (mp4v) or FILE.avi (MJPG), "
            "one frame per vision capture (the scenario's camera.rate_hz, played at that rate), "
            "with time, stage and Fz drawn on it."
        ),
    ] = None,
    record_images: Annotated[
        bool | None,
        typer.Option(
            "--record-images/--no-record-images",
            help="Store the camera frames in the --record file (default: when the trial "
            "renders anyway, i.e. with --estimator cad or --video).",
        ),
    ] = None,
) -> None:
    """Run one insertion trial of a method in the simulated cell.

    Example: vfal run --method vfal --scenario fixed --seed 0 --video runs/fixed.mp4 --json
    """
    from vfal.control import method_problem

    if (problem := method_problem(method)) is not None:
        _fail(problem)
    try:
        scn = load_scenario(scenario)
    except ScenarioError as err:
        _fail(str(err))
        return
    from vfal.runtime import run_trial
    from vfal.runtime.trial import ESTIMATORS

    if estimator is not None and estimator not in ESTIMATORS:
        _fail(f"unknown estimator '{estimator}': allowed values {list(ESTIMATORS)}")
    if record_images and record is None:
        _fail("--record-images needs --record FILE")
    recorder = None
    sinks: list[FrameSink] = []
    if record is not None:
        from vfal.experiments.recording import TrialRecorder

        recorder = TrialRecorder({"method": method, "scenario": scn.name, "seed": seed})
        renders = video is not None or (estimator or scn.vision.estimator) == "cad"
        if record_images or (record_images is None and renders):
            sinks.append(recorder)
    writer = None
    if video is not None:
        from vfal.experiments.video import TrialVideo, VideoError

        try:
            writer = TrialVideo.for_scenario(video, scn)
        except VideoError as err:
            _fail(str(err))
            return
        sinks.append(writer)
    try:
        result = run_trial(
            scn,
            method,
            seed,
            lambda_reg=lambda_reg,
            estimator=estimator,
            recorder=recorder,
            frame_sinks=sinks,
        )
    except ValueError as err:  # e.g. a lambda for a method without a regulariser
        if writer is not None:
            writer.close()
            writer.path.unlink(missing_ok=True)
        _fail(str(err))
        return
    finally:  # an interrupted trial still leaves a playable video of what it ran
        if writer is not None:
            writer.close()
    if writer is not None:
        typer.echo(f"video: {writer.path} ({writer.frames_written} frames)", err=True)
    from vfal.experiments.environment import environment

    line = {**result.to_json(), "environment": environment(scn)}
    if recorder is not None and record is not None:
        recorder.meta["result"] = line
        _save_recording(recorder, record)
    if as_json:
        typer.echo(json.dumps(line))
        return
    for k, v in line.items():
        typer.echo(f"{k:<15} {v}")


def _save_recording(recorder: TrialRecorder, record: Path) -> None:
    from vfal.experiments.recording import load_recording, save_rrd

    npz = recorder.save(record.with_suffix(".npz") if record.suffix == ".rrd" else record)
    typer.echo(f"recording: {npz}", err=True)
    if record.suffix == ".rrd":
        try:
            save_rrd(load_recording(npz), record)
        except RuntimeError as err:
            _fail(str(err))
        typer.echo(f"recording: {record}", err=True)


@app.command("bench")
def bench_cmd(
    tables: Annotated[
        list[str] | None,
        typer.Argument(help="Tables to run (default: all). See vfal.experiments.table_names."),
    ] = None,
    trials: Annotated[
        int, typer.Option(help="Seeds per cell, S..S+N-1 with S = --first-seed (paired trials).")
    ] = 10,
    first_seed: Annotated[
        int,
        typer.Option(
            help="The first seed (e.g. 1000 for tuning or fitting on seeds apart from the "
            "reported 0..99).",
            min=0,
        ),
    ] = 0,
    workers: Annotated[int, typer.Option(help="Local worker processes.")] = 1,
    scenario: Annotated[
        str | None, typer.Option(help="Run every cell on this scenario (name or YAML file).")
    ] = None,
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("runs/bench"),
    backend: Annotated[str, typer.Option(help="'local' (process pool) or 'ray'.")] = "local",
    estimator: Annotated[
        str | None, typer.Option(help="Vision: 'fast' or 'cad' (default: each scenario's).")
    ] = None,
    method: Annotated[
        list[str] | None, typer.Option(help="Only these methods of the tables (repeatable).")
    ] = None,
    record_seeds: Annotated[
        int, typer.Option(help="Record the trials of seeds below this (DIR/recordings).", min=0)
    ] = 1,
    plots: Annotated[bool, typer.Option(help="Draw the report's figures.")] = True,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
    allow_mixed: Annotated[
        bool,
        typer.Option(
            help="Add to a results folder written in another environment (other vfal, "
            "commit, Python, MuJoCo, NumPy, SciPy or scenario): its trials and the new ones "
            "are then not paired."
        ),
    ] = False,
    param: Annotated[
        str | None,
        typer.Option(help="`vfal bench sweep`: the scenario field to sweep (dotted path)."),
    ] = None,
    values: Annotated[
        str | None,
        typer.Option(help="`vfal bench sweep`: its values, comma-separated (e.g. 0,0.5,1)."),
    ] = None,
) -> None:
    """Run tables of the paper as a resumable sweep: DIR/results.jsonl, DIR/report.md,
    DIR/plots/. A restarted sweep skips the trials already in DIR/results.jsonl.

    Example: vfal bench main --trials 20 --workers 2 --out runs/main

    `vfal bench sweep --scenario S --param FIELD --values A,B,C --method M [--method M2]`
    runs the methods on S with FIELD set to each value instead (DIR/report.md: a table, a plot
    and the claims over the value; docs/experiments.md).
    """
    from vfal.experiments import BenchError, resolve_tables, run_sweep
    from vfal.experiments.report import write_report
    from vfal.experiments.sweep import SweepError, parse_values, sweep_tables, write_sweep_report

    sweep = tables == ["sweep"]
    if sweep and (scenario is None or param is None or values is None):
        _fail("error: `vfal bench sweep` needs --scenario, --param and --values")
    if not sweep and (param is not None or values is not None):
        _fail("error: --param and --values belong to `vfal bench sweep`")
    fields = None
    try:
        if sweep:
            assert scenario is not None and param is not None and values is not None
            defs, fields = sweep_tables(scenario, param, parse_values(values), method or [], out)
        else:
            defs = resolve_tables(tables or [], scenario, method or [])
        summary = run_sweep(
            defs,
            trials,
            out,
            workers=workers,
            backend=backend,
            estimator=estimator,
            record_seeds=record_seeds,
            progress=progress,
            allow_mixed=allow_mixed,
            line_fields=fields,
            first_seed=first_seed,
        )
    except (BenchError, SweepError) as err:
        _fail(f"error: {err}")
        return
    report = write_sweep_report(out, plots=plots) if sweep else write_report(out, defs, plots=plots)
    typer.echo(json.dumps({**summary.as_dict(), "report": str(report)}))


@app.command("view")
def view_cmd(
    file: Annotated[Path, typer.Argument(help="A recording: FILE.npz, or FILE.rrd (Rerun).")],
    rrd: Annotated[
        Path | None, typer.Option(help="Also export the NPZ recording to this Rerun file.")
    ] = None,
    spawn: Annotated[bool, typer.Option(help="Open the Rerun viewer on the recording.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Summarise a trial recording; with --rrd or --spawn, hand it to the Rerun viewer.

    Example: vfal view runs/fixed.npz --rrd runs/fixed.rrd
    """
    import shutil
    import subprocess

    from vfal.experiments.recording import load_recording, save_rrd

    if not file.is_file():
        _fail(f"no such recording: {file}")
    if file.suffix == ".rrd":
        viewer = shutil.which("rerun")
        if viewer is None:
            _fail("viewing .rrd needs the Rerun viewer: pip install 'rerun-sdk>=0.20'")
            return
        subprocess.run([viewer, str(file)], check=False)
        return
    try:
        rec = load_recording(file)
    except (OSError, ValueError, KeyError) as err:
        _fail(f"not a vfal recording: {file}: {err}")
        return
    summary = rec.summary()
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        for k, v in summary.items():
            typer.echo(f"{k:<22} {v}")
    if rrd is not None or spawn:
        target = rrd or file.with_suffix(".rrd")
        try:
            save_rrd(rec, target)
        except RuntimeError as err:
            _fail(str(err))
        typer.echo(f"rerun file: {target}", err=True)
        if spawn:
            viewer = shutil.which("rerun")
            if viewer is None:
                _fail("the Rerun viewer is not on PATH")
                return
            subprocess.Popen([viewer, str(target)])


@app.command("robot")
def robot_cmd(
    cell: Annotated[Path, typer.Option(help="Cell file (YAML); see examples/cell_fake.yaml.")],
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run", help="Check the file and the connections, print the limits; no motion."
        ),
    ] = False,
    seconds: Annotated[float, typer.Option(help="Longest task time on the real clock [s].")] = 60.0,
    duration_s: Annotated[
        float | None,
        typer.Option(
            "--duration-s",
            help="Repeat the task (insert, lift, re-approach) until this long has elapsed on "
            "the real clock [s]; replaces --seconds.",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the session summary.")] = False,
) -> None:
    """Run one insertion task with the VFAL controller on a robot cell (docs/hardware.md).

    Exit codes: 0 the session ran and stopped cleanly, 1 it stopped on a fault (watchdog,
    controller alarm, force abort), 2 refused before any motion (bad file, unreachable
    address, other protocol version, no force data).

    Example (the fake controller on this machine):
        vfal fake-controller --port 60015 --rmi-port 16001 --require-program --force &
        vfal robot --cell examples/cell_fake.yaml --dry-run
        vfal robot --cell examples/cell_fake.yaml --seconds 30 --json

    From a recorded RGB-D stream (the simulated 1D base) through the CAD estimator on a mesh:
        vfal record --scenario 1d --seed 1 --seconds 3 --out examples/recordings/base_1d
        vfal robot --cell examples/cell_replay.yaml --json

    With contact (the fakes' plant at the hole of the recorded still base), once or for 60 s:
        vfal fake-controller --plant examples/cell_plant.yaml &
        vfal robot --cell examples/cell_plant.yaml --json
        vfal robot --cell examples/cell_plant.yaml --duration-s 60 --json
    """
    from vfal.drivers.cell import CellFileError, load_cell
    from vfal.runtime.robot_session import RobotSession, SessionRefused

    def refuse(why: str, summary: dict[str, Any] | None = None) -> None:
        # With --json, a refusal is a JSON object on stdout too (exit status 2 either way),
        # with what the session got to (a dry run's `checks`, the limits read) where it began.
        if as_json:
            line = {**(summary or {}), "refused": True, "exit_code": 2, "reason": why}
            typer.echo(json.dumps(line))
        _fail(why)

    if not (math.isfinite(seconds) and seconds > 0):
        refuse(f"--seconds: {seconds} must be > 0")
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        refuse(f"--duration-s: {duration_s} must be > 0")
    try:
        cell_cfg = load_cell(cell)
    except CellFileError as err:
        refuse(str(err))
        return
    repeat = duration_s is not None
    session = RobotSession(cell_cfg, repeat=repeat, log=lambda m: typer.echo(m, err=True))
    try:
        if dry_run:
            summary = session.dry_run()
        else:
            summary = session.run(duration_s if duration_s is not None else seconds)
    except SessionRefused as err:
        refuse(f"refused before any motion: {err}", session.summary.to_json())
        return
    line = summary.to_json()
    if as_json:
        typer.echo(json.dumps(line))
    else:
        for k, v in line.items():
            if k == "vision" and isinstance(v, dict):
                v = {a: b for a, b in v.items() if a != "estimates"}  # per frame: --json only
            if k != "jitter_histogram":
                typer.echo(f"{k:<24} {v}")
    if summary.faulted:
        raise typer.Exit(code=1)


def _register_subcommands() -> None:
    from vfal.drivers.camera.cli import record_cmd
    from vfal.drivers.cli import fake_controller
    from vfal.runtime.calibrate_cli import calibrate_cmd

    app.command("fake-controller")(fake_controller)
    app.command("calibrate")(calibrate_cmd)
    app.command("record")(record_cmd)


_register_subcommands()


def main() -> None:
    try:
        app()
    except BrokenPipeError:
        sys.exit(0)


if __name__ == "__main__":
    main()
