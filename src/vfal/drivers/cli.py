"""Driver commands (registered on the main ``vfal`` app by the integrator).

Examples:
    vfal fake-controller --port 60015
    vfal fake-controller --port 60015 --rmi-port 16001 --require-program --force
    python -m vfal.drivers.cli fake-controller --port 0 --seconds 5 --summary-json
    vfal fake-controller --plant examples/cell_plant.yaml
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer
from numpy.typing import NDArray

from vfal.drivers.fakes.fanuc import FakeController, FakeControllerConfig, FaultInjection
from vfal.drivers.fakes.netft import FakeNetFT, SensorWrenchModel
from vfal.drivers.fakes.plant import ContactPlant
from vfal.drivers.fakes.rmi import FakeRMIServer

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__)


@app.callback()
def _drivers() -> None:
    """Hardware drivers and their fakes."""


@app.command("fake-controller")
def fake_controller(
    port: int = typer.Option(60015, help="Stream Motion UDP port on 127.0.0.1 (0: any free)."),
    host: str = typer.Option("127.0.0.1", help="Loopback address to bind (127.0.0.0/8 only)."),
    rmi_port: int | None = typer.Option(None, help="Also serve RMI (TCP) on this port."),
    require_program: bool = typer.Option(
        False, help="Ignore start packets until STREAM_MOTN is launched over RMI."
    ),
    force: bool = typer.Option(
        False,
        help="A force sensor is fitted: status type 204 (zero force) after a type-205 "
        "configuration (needs --protocol-version 4, the default with --force).",
    ),
    protocol_version: int | None = typer.Option(
        None, help="The Stream Motion version it speaks (default: 4 with --force, else 3)."
    ),
    force_lost_at: float | None = typer.Option(
        None, help="Fault: statuses carry no force from this many seconds after start on."
    ),
    seconds: float | None = typer.Option(None, help="Stop after this long (default: Ctrl-C)."),
    summary_json: bool = typer.Option(False, help="Print a JSON summary on exit."),
    plant: str | None = typer.Option(
        None,
        help="A cell file: serve its controller (ports, tool) with a contact plant at the hole "
        "of its replayed recording (vfal.drivers.fakes.plant), the force through a fake Net "
        "F/T at the cell's ft ports (ft.source netft) or in status type 204 (stream_motion). "
        "Replaces --port, --rmi-port, --require-program and --force.",
    ),
    free_ports: bool = typer.Option(
        False, help="With --plant: any free ports instead of the cell's (printed; tests)."
    ),
) -> None:
    """Runs the fake FANUC controller (Stream Motion, optionally RMI) on loopback.

    Example: vfal fake-controller --port 60015 --rmi-port 16001
    With contact: vfal fake-controller --plant examples/cell_plant.yaml
    """
    if seconds is not None and seconds <= 0:
        raise typer.BadParameter(f"{seconds} must be > 0", param_hint="--seconds")
    # The fake's tick thread and its socket handling share one interpreter; a short GIL
    # switch interval keeps its 8 ms cadence (this process runs nothing else).
    sys.setswitchinterval(0.0005)
    netft: FakeNetFT | None = None
    contact: ContactPlant | None = None
    netft_kw: dict[str, Any] | None = None
    try:
        kw: dict[str, Any] = {
            "host": host,
            "port": port,
            "require_program": require_program,
            "force_in_status": force,
            "protocol_version": protocol_version or (4 if force else 3),
        }
        if plant is not None:
            contact, kw, rmi_port, netft_kw = _plant_setup(Path(plant), host, free_ports)
        fake = FakeController(
            FakeControllerConfig(**kw, faults=FaultInjection(force_lost_at_s=force_lost_at))
        )
        if contact is not None and netft_kw is not None:
            netft = FakeNetFT(plant_netft_model(contact, fake), **netft_kw)
    except (ValueError, OSError) as e:
        raise typer.BadParameter(str(e), param_hint="--host/--port/--plant") from e
    rmi = FakeRMIServer(fake, rmi_port) if rmi_port is not None else None
    where = f"{host}:{fake.port}" + (f", RMI on {host}:{rmi.port}" if rmi else "")
    if netft is not None:
        where += f", Net F/T on {host}:{netft.port} (HTTP {netft.http_port})"
    typer.echo(f"fake controller on {where}", err=True)
    fake.start()
    if rmi is not None:
        rmi.__enter__()
    if netft is not None:
        netft.__enter__()
    try:
        deadline = None if seconds is None else time.monotonic() + seconds
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        if netft is not None:
            netft.__exit__(None, None, None)
        if rmi is not None:
            rmi.__exit__(None, None, None)
        fake.close()
    if summary_json:
        summary = {
            "port": fake.port,
            "sessions": fake.sessions,
            "statuses_sent": fake.statuses_sent,
            "commands_received": fake.commands_received,
            "alarms": [
                {"code": a.code, "message": a.message, "time_s": a.time_s} for a in fake.alarms
            ],
            "stalls": fake.stalls,
            "commands_too_late": fake.commands_too_late,
            # The first commands after an alarm: (sequence, latency [ms]).
            "commands_after_alarm": [
                (seq, round(lat * 1e3, 3)) for seq, lat in fake.commands_after_alarm[:5]
            ],
            "command_latency_ms": _latency_ms(fake.command_latency_s),
        }
        if contact is not None:
            summary["plant"] = {"insertions": contact.insertions, "ejections": contact.ejections}
        typer.echo(json.dumps(summary))


def plant_netft_model(contact: ContactPlant, fake: FakeController) -> SensorWrenchModel:
    """The fake Net F/T's load: the plant's reading at the fake arm's current pose."""

    def model(_t_s: float) -> NDArray[np.float64]:
        return contact.sensor_wrench(fake.chain.fk(fake.joint_positions_rad()))

    return model


def _plant_setup(
    cell_path: Path, host: str, free_ports: bool = False
) -> tuple[ContactPlant, dict[str, Any], int | None, dict[str, Any] | None]:
    """The plant, the fake controller's settings, its RMI port and the fake Net F/T's settings
    (RDT and HTTP ports, and the RDT rate the cell says the sensor is set to; None: force in
    the status) from a cell file (``free_ports``: every port 0)."""
    from vfal.drivers.cell import CellFileError, ReplayVisionSection, load_cell

    try:
        cell = load_cell(cell_path)
    except CellFileError as e:
        raise ValueError(str(e)) from e
    if not isinstance(cell.vision, ReplayVisionSection):
        raise ValueError(f"{cell_path}: the plant needs a `vision: {{source: replay}}` section")
    ft = cell.ft
    if ft.source == "none":
        raise ValueError(f"{cell_path}: ft.source none: the plant's force has nowhere to go")
    contact = ContactPlant.from_recording(cell.vision.recording, ft.mounting())
    in_status = ft.source == "stream_motion"
    ctrl = cell.controller
    kw: dict[str, Any] = {
        "host": host,
        "port": 0 if free_ports else ctrl.port,
        "require_program": ctrl.use_rmi,
        "force_in_status": in_status,
        "protocol_version": 4 if in_status else 3,
        "T_flange_tool": cell.tool.T_flange_tool.to_pose(),
        "wrench_model": contact.sensor_wrench if in_status else None,
    }
    rmi_port = (0 if free_ports else ctrl.rmi_port) if ctrl.use_rmi else None
    netft_kw = {
        "port": 0 if free_ports else ft.port,
        "http_port": 0 if free_ports else ft.http_port,
        "rate_hz": ft.sample_rate_hz,
    }
    return contact, kw, rmi_port, None if in_status else netft_kw


def _latency_ms(latency_s: list[float]) -> dict[str, float | int]:
    """p50/p99/max [ms] and count of the fake's command latencies."""
    if not latency_s:
        return {"count": 0}
    ms = sorted(x * 1e3 for x in latency_s)

    def q(f: float) -> float:
        return ms[min(len(ms) - 1, int(f * len(ms)))]

    return {"count": len(ms), "p50": q(0.5), "p99": q(0.99), "max": ms[-1]}


if __name__ == "__main__":
    app()
