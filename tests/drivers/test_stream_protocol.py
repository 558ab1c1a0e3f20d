"""Stream Motion as FANUC specifies it: version negotiation, force only from version 4, the
capability request's id, and stopping (a defensive stop before start, ``is_last_command``
after a fault, the stop packet repeated until the statuses stop). Fault injection on the
loopback fake, whose behaviour follows FANUC's published driver."""

from __future__ import annotations

import numpy as np
import pytest

from vfal.drivers.fakes.fanuc import FakeController, FakeControllerConfig, FaultInjection
from vfal.drivers.fanuc.stream_motion import packets as pk
from vfal.drivers.fanuc.stream_motion.client import ForceUnavailableError, RobotNotReadyError
from vfal.kinematics import Chain

from .test_stream_session import make_client, stream_circle, wait_until


def test_a_version_3_controller_streams_202_without_force(chain: Chain) -> None:
    with FakeController(FakeControllerConfig(protocol_version=3, force_in_status=True)) as fake:
        client = make_client(fake, chain)
        client.connect()
        assert client.protocol_version == 3
        client.start()
        stream_circle(client, 0.3)
        client.stop()
        client.close()
        assert fake.alarm_codes() == []
        assert fake.last_command_received and fake.stop_received
        assert pk.PacketType.FORCE_SENSOR_CONFIG not in fake.packet_log


def test_force_from_a_version_3_controller_is_refused_before_motion(chain: Chain) -> None:
    with FakeController(FakeControllerConfig(protocol_version=3, force_in_status=True)) as fake:
        client = make_client(fake, chain, request_force=True)
        with pytest.raises(ForceUnavailableError, match=r"version 3.*HOST-380"):
            client.connect()
        assert fake.sessions == 0 and fake.alarm_codes() == []
        assert pk.PacketType.FORCE_SENSOR_CONFIG not in fake.packet_log


def test_version_4_sends_the_force_configuration_after_start_and_gets_204(chain: Chain) -> None:
    wrench = np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3])
    cfg = FakeControllerConfig(
        protocol_version=4, force_in_status=True, wrench_model=lambda T: wrench
    )
    with FakeController(cfg) as fake:
        client = make_client(fake, chain, request_force=True)
        client.connect()
        assert client.protocol_version == 4
        client.start()
        stream_circle(client, 0.2)
        forces = client.take_force_samples()
        client.stop()
        client.close()
        log = fake.packet_log
        assert log.index(pk.PacketType.START) < log.index(pk.PacketType.FORCE_SENSOR_CONFIG)
        assert forces and np.allclose(forces[-1].force, wrench, atol=1e-6)  # f32 on the wire
        assert fake.alarm_codes() == []


def test_the_fake_raises_host_380_on_a_force_configuration_at_version_3() -> None:
    import socket

    with FakeController(FakeControllerConfig(protocol_version=3, force_in_status=True)) as fake:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(pk.ForceSensorConfigPacket(0, 1, version_no=3).to_bytes(), fake.address)
        assert wait_until(lambda: "HOST-380" in fake.alarm_codes())


def test_capability_requests_carry_id_1(chain: Chain) -> None:
    with FakeController() as fake:
        client = make_client(fake, chain)
        client.connect()
        client.close()
        assert fake.capability_request_ids and set(fake.capability_request_ids) == {1}


def test_a_stop_packet_goes_before_the_start(chain: Chain) -> None:
    with FakeController() as fake:
        client = make_client(fake, chain)
        client.connect()
        client.start()
        client.stop()
        client.close()
        log = fake.packet_log
        assert log.index(pk.PacketType.STOP) < log.index(pk.PacketType.START)


def test_lost_stop_packets_are_sent_again_until_the_statuses_stop(chain: Chain) -> None:
    with FakeController(FakeControllerConfig(faults=FaultInjection(stop_loss=3))) as fake:
        client = make_client(fake, chain)
        client.connect()
        client.start()
        stream_circle(client, 0.2)
        client.stop()
        client.close()
        assert fake.stop_received  # the fourth one ended the session
        assert client.stats.stop_packets >= 4
        assert fake.last_command_received


def test_a_link_blackout_ends_in_is_last_and_a_stop(chain: Chain) -> None:
    """300 ms without a status mid-stream: the client faults ("no status"), and its stop still
    ends the session with a command that has is_last_command and a stop the fake sees."""
    cfg = FakeControllerConfig(
        linger_s=2.0, faults=FaultInjection(blackout_s=(0.2, 0.5)), missed_commands_allowed=1000
    )
    with FakeController(cfg) as fake:
        client = make_client(fake, chain)
        client.connect()
        client.start()
        stream_circle(client, 0.35)
        assert client.fault is not None and "no status" in client.fault
        assert wait_until(lambda: fake.statuses_sent > 0)
        client.stop()
        client.close()
        assert fake.last_command_received and fake.stop_received


def test_streaming_waits_for_the_ready_bit(chain: Chain) -> None:
    cfg = FakeControllerConfig(faults=FaultInjection(ready_after_s=0.3))
    with FakeController(cfg) as fake:
        client = make_client(fake, chain)
        client.connect()
        client.start()  # returns once a status says ready for command
        assert fake.commands_while_not_ready == 0
        stream_circle(client, 0.2)
        client.stop()
        client.close()
        assert fake.alarm_codes() == [] and fake.last_command_received


def test_a_controller_never_ready_is_refused_before_any_command(chain: Chain) -> None:
    cfg = FakeControllerConfig(faults=FaultInjection(ready_after_s=10.0))
    with FakeController(cfg) as fake:
        client = make_client(fake, chain, ready_timeout_s=0.3)
        client.connect()
        with pytest.raises(RobotNotReadyError, match="bit 0"):
            client.start()
        client.close()
        assert fake.commands_received == 0 and fake.commands_while_not_ready == 0
        assert wait_until(lambda: fake.stop_received)


def test_a_ready_drop_without_an_error_stops_the_stream(chain: Chain) -> None:
    """500 ms without the ready bit and without an error: the client faults on the first such
    status, so at most a status's worth of commands reaches a controller that is not moving
    (they had 63 before), and the session still ends with is_last and a stop."""
    cfg = FakeControllerConfig(faults=FaultInjection(ready_drop_s=(0.3, 0.8)))
    with FakeController(cfg) as fake:
        client = make_client(fake, chain)
        client.connect()
        client.start()
        stream_circle(client, 0.5)
        assert client.fault is not None and "bit 0" in client.fault
        client.stop()
        client.close()
        # What reaches the controller while it is not ready: the command in flight when the
        # bit dropped and the closing is_last one (measured: 2 in three runs); 3 leaves one
        # status's answer of slack for a slow scheduler. (The dropped stream had 63.)
        assert fake.commands_while_not_ready <= 3
        assert client._last_command_sent  # is_last went out (the controller ignores it then)
        assert fake.stop_received


def test_a_command_after_a_motn_603_is_recorded_with_its_lateness() -> None:
    """A reply that misses its slot ends the commanding (MOTN-603); when it then arrives, no
    slot takes it and ``commands_too_late`` does not count it, so the fake records it apart,
    with how long after its status it came (a late reply, not one never sent)."""
    import socket
    import time

    with FakeController() as fake, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(1.0)
        s.sendto(pk.StartPacket(version_no=3).to_bytes(), fake.address)
        last = None
        for _ in range(20):  # answer 20 statuses on time: motion under way
            last = pk.decode_robot_packet(s.recv(2048))
            assert isinstance(last, pk.StatusPacket)
            pos = np.zeros(pk.N_AXES)
            pos[:6] = last.joint_angle_deg[:6]
            cmd = pk.CommandPacket(last.sequence_no, pos, pk.JOINT_DATA_STYLE, version_no=3)
            s.sendto(cmd.to_bytes(), fake.address)
        late = pk.decode_robot_packet(s.recv(2048))  # ... and hold this one back
        assert isinstance(late, pk.StatusPacket)
        assert wait_until(lambda: "MOTN-603" in fake.alarm_codes())
        time.sleep(0.05)
        pos = np.zeros(pk.N_AXES)
        pos[:6] = late.joint_angle_deg[:6]
        cmd = pk.CommandPacket(late.sequence_no, pos, pk.JOINT_DATA_STYLE, version_no=3)
        s.sendto(cmd.to_bytes(), fake.address)
        assert wait_until(lambda: len(fake.commands_after_alarm) == 1)
    seq, latency_s = fake.commands_after_alarm[0]
    # Sent 50 ms after the alarm was seen, and the alarm came after its status was sent (a
    # cycle later on time; less when the fake's own tick for the status ran late).
    assert seq == late.sequence_no and latency_s > 0.05
    assert fake.commands_too_late == 0
