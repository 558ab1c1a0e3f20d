"""The cell file schema, and the fake controller as a separate process via the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from vfal.drivers.cell import CellFileError, cell_from_dict, load_cell
from vfal.drivers.cli import app
from vfal.drivers.fanuc.stream_motion.client import StreamMotionClient
from vfal.kinematics import Chain, load_crx10ia_l

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "cell_fake.yaml"


def example() -> dict:
    return yaml.safe_load(EXAMPLE.read_text())


def test_example_cell_loads_and_names_only_loopback() -> None:
    cell = load_cell(EXAMPLE)
    assert cell.controller.port == 60015  # the UDP port under the key `port`
    assert {h for h, _, _ in cell.addresses()} == {"127.0.0.1"}
    sm = cell.controller.stream_motion(request_force=cell.ft.source == "stream_motion")
    assert sm.host == "127.0.0.1" and sm.request_force
    assert sm.reply_timeout_s == cell.controller.reply_timeout_s == 0.5  # the default
    data = example()
    data["controller"]["reply_timeout_s"] = 2.0
    sm = cell_from_dict(data, "cell.yaml").controller.stream_motion(request_force=False)
    assert sm.reply_timeout_s == 2.0


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda d: d["controller"].update(host="robot.local"), "controller.host"),
        (lambda d: d["controller"].update(port=70000), "controller.port = 70000"),
        (lambda d: d["controller"].update(command_mode="velocity"), "controller.command_mode"),
        (lambda d: d["controller"].update(prot=1), "controller.prot = 1: unknown field"),
        (lambda d: d["controller"].update(reply_timeout_s=0.0), "controller.reply_timeout_s = 0.0"),
        (lambda d: d["safety"].update(tcp_speed_m_s=3.0), "allowed range (0.0, 0.75]"),
        (lambda d: d["ft"].update(source="netft"), "needs ft.host"),
        (lambda d: d.pop("controller"), "controller"),
        (lambda d: d.update(task={"insert_timeout_s": -1.0}), "task.insert_timeout_s = -1.0"),
        (lambda d: d.update(task={"method": "vfal_pls"}), "task.method = 'vfal_pls': unknown"),
    ],
)
def test_malformed_cell_names_the_field(edit, expected: str) -> None:  # type: ignore[no-untyped-def]
    data = example()
    edit(data)
    with pytest.raises(CellFileError) as e:
        cell_from_dict(data, "cell.yaml")
    assert expected in str(e.value) and str(e.value).startswith("cell.yaml: ")


def test_unreadable_and_non_yaml_files(tmp_path: Path) -> None:
    with pytest.raises(CellFileError, match="cannot read"):
        load_cell(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller: [unclosed")
    with pytest.raises(CellFileError, match="not valid YAML"):
        load_cell(bad)
    bad.write_text("- a list\n")
    with pytest.raises(CellFileError, match="mapping"):
        load_cell(bad)


def test_cli_refuses_a_non_loopback_host() -> None:
    result = CliRunner().invoke(app, ["fake-controller", "--host", "10.0.0.1", "--port", "0"])
    assert result.exit_code != 0 and "loopback" in result.output


def test_fake_controller_process_serves_a_session() -> None:
    """`fake-controller` in its own process, a client in this one: a real two-process run."""
    cmd = [sys.executable, "-m", "vfal.drivers.cli", "fake-controller", "--port", "0"]
    cmd += ["--seconds", "3", "--summary-json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        banner = proc.stderr.readline()  # "fake controller on 127.0.0.1:PORT"
        port = int(banner.strip().rsplit(":", 1)[1])
        cell = cell_from_dict(example() | {"controller": {"host": "127.0.0.1", "port": port}})
        client = StreamMotionClient(
            cell.controller.stream_motion(request_force=False),
            Chain(load_crx10ia_l(), cell.tool.T_flange_tool.to_pose()),
        )
        client.connect()
        client.start()
        q0 = client.joint_positions_rad()
        for _ in range(100):
            client.command_joints(q0 + np.deg2rad(2.0), np.zeros(6))
            client.wait_for_status(0.1)
        client.stop()
        client.close()
        out, _ = proc.communicate(timeout=10)
    finally:
        proc.kill()
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["sessions"] == 1 and summary["alarms"] == []
    assert client.fault is None


def test_the_real_crx_example_loads_with_every_address() -> None:
    from vfal.drivers.cell import RealSenseVisionSection

    cell = load_cell(EXAMPLE.parent / "cell_crx.yaml")
    assert isinstance(cell.vision, RealSenseVisionSection)
    assert cell.ft.source == "netft" and cell.controller.start_move == 9
    assert cell.addresses() == [
        ("192.168.1.10", 60015, "udp"),
        ("192.168.1.10", 16001, "tcp"),
        ("192.168.1.20", 49152, "udp"),
        ("192.168.1.20", 80, "tcp"),
    ]


def test_the_cell_task_section_reaches_the_session_controller() -> None:
    from vfal.control import method_config
    from vfal.runtime.robot_session import task_config

    # Default: a 15 s insert time-out and 3 retries, everything else the paper's VFAL.
    cfg = task_config(load_cell(EXAMPLE))
    assert cfg.recovery.insert_timeout_s == 15.0 and cfg.recovery.max_retries == 3
    paper = method_config("vfal")
    assert paper.recovery.insert_timeout_s is None  # the paper's machine has none
    assert cfg.model_copy(update={"recovery": paper.recovery}) == paper
    data = example()
    data["task"] = {"insert_timeout_s": None, "max_retries": 0}
    cfg = task_config(cell_from_dict(data, "cell.yaml"))
    assert cfg.recovery.insert_timeout_s is None and cfg.recovery.max_retries == 0
    # The method is the cell's to choose; its own configuration, the cell's recovery settings.
    data["task"] = {"method": "vfal_plus"}
    cfg = task_config(cell_from_dict(data, "cell.yaml"))
    plus = method_config("vfal_plus")
    assert cfg.method == plus.method and cfg.recovery.insert_timeout_s == 15.0
    assert cfg.model_copy(update={"recovery": plus.recovery}) == plus
