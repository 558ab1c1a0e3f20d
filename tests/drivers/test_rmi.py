"""RMI client against the fake RMI server, and the RMI -> Stream Motion hand-over."""

from __future__ import annotations

import json
import socket
import time

import numpy as np
import pytest
from pydantic import ValidationError

from vfal.drivers.fakes.fanuc import FakeController, FakeControllerConfig
from vfal.drivers.fakes.rmi import NOT_INITIALIZED_ERROR_ID, FakeRMIServer
from vfal.drivers.fanuc.rmi import (
    RMIClient,
    RMIConfig,
    RMIError,
)
from vfal.drivers.fanuc.stream_motion.client import StreamMotionClient, StreamMotionConfig
from vfal.kinematics import Chain
from vfal.spatial import Pose


def test_wire_format_is_crlf_json_and_connect_moves_to_the_named_port() -> None:
    with FakeController() as fake, FakeRMIServer(fake) as rmi:
        with socket.create_connection(("127.0.0.1", rmi.port), timeout=2.0) as s:
            s.sendall(b'{"Communication": "FRC_Connect"}\r\n')
            line = s.makefile("rb").readline()
        assert line.endswith(b"\r\n")
        reply = json.loads(line)
        assert reply["Communication"] == "FRC_Connect" and reply["ErrorID"] == 0
        assert reply["PortNumber"] != rmi.port


def test_setup_moves_and_reads(chain: Chain) -> None:
    with FakeController() as fake, FakeRMIServer(fake) as rmi:
        with RMIClient(RMIConfig(host="127.0.0.1", port=rmi.port, timeout_s=2.0)) as client:
            client.initialize()
            assert client.status()["ServoReady"] == 1
            q_goal = np.deg2rad([10.0, 20.0, -30.0, 5.0, -70.0, 15.0])
            client.move_joints(q_goal, speed_percent=10.0)
            # 1e-6 rad: f32 settling of the fake arm (1e-5 deg).
            np.testing.assert_allclose(client.joint_positions_rad(), q_goal, atol=1e-6)
            T = client.tool_pose()
            # 1e-6 m: the same f32 settling at < 1.5 m reach.
            np.testing.assert_allclose(T.position_m, chain.fk(q_goal).position_m, atol=1e-6)
            T_goal = Pose(T.position_m + np.array([0.0, 0.05, -0.02]), T.rotation)
            client.move_linear(T_goal, speed_mm_s=50.0)
            # 1e-5 m: IK at its 1e-7 m default plus the f32 settling, with margin.
            np.testing.assert_allclose(client.tool_pose().position_m, T_goal.position_m, atol=1e-5)
        deadline = time.monotonic() + 1.0  # the fake logs on its own thread: bounded wait
        while rmi.log[-1] != {"Communication": "FRC_Disconnect"} and time.monotonic() < deadline:
            time.sleep(0.01)
        assert rmi.log[-1] == {"Communication": "FRC_Disconnect"}
        sent = [r.get("Instruction") for r in rmi.log if "Instruction" in r]
        assert sent == ["FRC_JointMotionJRep", "FRC_LinearMotion"]
        assert [r["SequenceID"] for r in rmi.log if "Instruction" in r] == [1, 2]


def test_motion_before_initialize_is_refused_with_the_error_id() -> None:
    with FakeController() as fake, FakeRMIServer(fake) as rmi:
        with RMIClient(RMIConfig(host="127.0.0.1", port=rmi.port, timeout_s=2.0)) as client:
            with pytest.raises(RMIError, match=str(NOT_INITIALIZED_ERROR_ID)):
                client.move_joints(np.zeros(6), speed_percent=5.0)


def test_too_fast_setup_moves_are_refused_before_sending() -> None:
    with FakeController() as fake, FakeRMIServer(fake) as rmi:
        with RMIClient(RMIConfig(host="127.0.0.1", port=rmi.port, timeout_s=2.0)) as client:
            client.initialize()
            with pytest.raises(ValueError, match=r"speed_mm_s: 500\.0 is outside"):
                client.move_linear(Pose.identity(), speed_mm_s=500.0)
            with pytest.raises(ValueError, match="speed_percent"):
                client.move_joints(np.zeros(6), speed_percent=50.0)
        assert not any("Instruction" in r for r in rmi.log)


def test_unreachable_rmi_is_a_clear_error() -> None:
    with FakeController() as fake, FakeRMIServer(fake) as rmi:
        port = rmi.port
    with pytest.raises(RMIError, match=f"127.0.0.1:{port}"):
        RMIClient(RMIConfig(host="127.0.0.1", port=port, timeout_s=0.5)).connect()


def test_host_must_be_an_ip_literal() -> None:
    with pytest.raises(ValidationError, match="host"):
        RMIConfig(host="controller.local")


def test_rmi_launches_the_streaming_program(chain: Chain) -> None:
    with (
        FakeController(FakeControllerConfig(require_program=True)) as fake,
        FakeRMIServer(fake) as rmi,
    ):
        with RMIClient(RMIConfig(host="127.0.0.1", port=rmi.port, timeout_s=2.0)) as rmi_client:
            rmi_client.initialize()
            rmi_client.call_program()
            client = StreamMotionClient(
                # start_move 9: no missed-command alarm from a busy 2-core test machine.
                StreamMotionConfig(
                    host="127.0.0.1", port=fake.port, reply_timeout_s=1.0, start_move=9
                ),
                chain,
            )
            client.connect()
            client.start()  # would time out without the program (see test_stream_session)
            client.stop()
            client.close()
        assert fake.sessions == 1 and fake.alarms == []
