"""The ``vfal`` command line. Each subcommand maps to something a user does.

Examples:
    vfal scenarios
    vfal sim probe --scenario fixed --json
    vfal run --method vfal --scenario 3d --seed 4 --json
    vfal calibrate --scenario fixed --json
    vfal fake-controller --port 60015
"""

from __future__ import annotations

import json
import sys
from typing import Annotated

import typer

from vfal.scenario import ScenarioError, builtin_names, load_scenario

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
        str, typer.Option(help="A method name (see vfal.control.method_names).")
    ] = "vfal",
    scenario: Annotated[str, typer.Option(help="Built-in scenario name or a YAML file.")] = "1d",
    seed: Annotated[
        int, typer.Option(help="Trial seed: fixes the base motion, the nut and the noise.", min=0)
    ] = 0,
    lambda_: Annotated[
        float | None,
        typer.Option("--lambda", help="Override lambda of a vision-regularised method.", min=0.0),
    ] = None,
    estimator: Annotated[
        str | None, typer.Option(help="Vision: 'fast' or 'cad' (default: the scenario's).")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the trial's results line as JSON.")
    ] = False,
) -> None:
    """Run one insertion trial of a method in the simulated cell.

    Example: vfal run --method vfal --scenario 3d --seed 4 --json
    """
    from vfal.control import method_names

    if method not in method_names():
        _fail(f"unknown method '{method}': allowed values {method_names()}")
    try:
        scn = load_scenario(scenario)
    except ScenarioError as err:
        _fail(str(err))
        return
    from vfal.runtime import run_trial
    from vfal.runtime.trial import ESTIMATORS

    if estimator is not None and estimator not in ESTIMATORS:
        _fail(f"unknown estimator '{estimator}': allowed values {list(ESTIMATORS)}")
    try:
        result = run_trial(scn, method, seed, lambda_reg=lambda_, estimator=estimator)
    except ValueError as err:  # e.g. a lambda for a method without a regulariser
        _fail(str(err))
        return
    line = result.to_json()
    if as_json:
        typer.echo(json.dumps(line))
        return
    for k, v in line.items():
        typer.echo(f"{k:<15} {v}")


def _register_subcommands() -> None:
    from vfal.drivers.cli import fake_controller
    from vfal.perception.cli import calibrate_cmd

    app.command("fake-controller")(fake_controller)
    app.command("calibrate")(calibrate_cmd)


_register_subcommands()


def main() -> None:
    try:
        app()
    except BrokenPipeError:
        sys.exit(0)


if __name__ == "__main__":
    main()
