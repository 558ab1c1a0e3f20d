"""Nothing is ever sent to an address the cell file does not name."""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import yaml

from vfal.drivers.cell import cell_from_dict
from vfal.drivers.fakes.fanuc import FakeController, FakeControllerConfig
from vfal.drivers.fakes.netft import FakeNetFT
from vfal.drivers.fakes.rmi import FakeRMIServer
from vfal.drivers.fanuc.rmi import RMIClient
from vfal.drivers.fanuc.stream_motion.client import StreamMotionClient
from vfal.drivers.ft import NetFTSensor
from vfal.kinematics import Chain, load_crx10ia_l

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "cell_fake.yaml"


class RecordingSocket(socket.socket):
    """Records every destination a driver connects or sends to."""

    destinations: ClassVar[list[tuple[Any, ...]]] = []

    def connect(self, address: Any) -> None:
        RecordingSocket.destinations.append(tuple(address))
        super().connect(address)

    def sendto(self, data: Any, *args: Any) -> int:  # type: ignore[override]
        RecordingSocket.destinations.append(tuple(args[-1]))
        return super().sendto(data, *args)


def test_full_setup_talks_only_to_the_cell_addresses(monkeypatch: pytest.MonkeyPatch) -> None:
    with (
        FakeController(FakeControllerConfig(require_program=True)) as fake,
        FakeRMIServer(fake) as rmi,
        FakeNetFT(lambda t: np.zeros(6), rate_hz=250.0) as netft,
    ):
        data = yaml.safe_load(EXAMPLE.read_text())
        data["controller"] |= {"port": fake.port, "rmi_port": rmi.port}
        data["ft"] = {
            "source": "netft", "host": "127.0.0.1", "port": netft.port,
            "http_port": netft.http_port,
        }  # fmt: skip
        cell = cell_from_dict(data)
        # Patched after the fakes exist: only sockets the drivers open are recorded.
        RecordingSocket.destinations = []
        monkeypatch.setattr(socket, "socket", RecordingSocket)
        chain = Chain(load_crx10ia_l(), cell.tool.T_flange_tool.to_pose())
        rmi_client = RMIClient(cell.controller.rmi())
        rmi_client.connect()
        rmi_client.initialize()
        rmi_client.call_program()
        client = StreamMotionClient(cell.controller.stream_motion(request_force=False), chain)
        client.connect()
        client.start()
        sensor = NetFTSensor(cell.ft.netft(), cell.ft.mounting())
        sensor.start()
        for _ in range(30):
            client.command(client.tool_state().T_base_tool, np.zeros(6))
            client.wait_for_status(0.1)
        sensor.close()
        client.stop()
        client.close()
        rmi_client.close()
        monkeypatch.undo()
        session_port = rmi._session.getsockname()[1]  # the port FRC_Connect named
    allowed = {(h, p) for h, p, _ in cell.addresses()} | {("127.0.0.1", session_port)}
    seen = set(RecordingSocket.destinations)
    assert seen, "the recorder saw nothing: the patch did not take"
    # controller UDP, RMI connect + session ports, Net F/T RDT and its web server
    assert len(seen) == 5
    assert seen <= allowed, seen - allowed
