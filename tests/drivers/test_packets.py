"""Pack/parse of every Stream Motion packet against byte layouts written out here by hand.

The expected bytes are built field by field with ``struct`` from the reference's tables
(shared/reference/fanuc_stream_motion.md), independently of the packer under test.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest

from vfal.drivers.fanuc.stream_motion import packets as pk


def be_u32(*v: int) -> bytes:
    return b"".join(struct.pack(">I", x) for x in v)


def be_f32(*v: float) -> bytes:
    return b"".join(struct.pack(">f", x) for x in v)


def be_f64(*v: float) -> bytes:
    return b"".join(struct.pack(">d", x) for x in v)


IO = bytes(range(256))  # a recognisable, non-symmetric 256-byte I/O array


def test_start_and_stop_are_type_then_version() -> None:
    assert pk.StartPacket().to_bytes() == b"\x00\x00\x00\xc8\x00\x00\x00\x03"  # 200, 3
    assert pk.StopPacket().to_bytes() == b"\x00\x00\x00\x02\x00\x00\x00\x03"  # 2, 3
    assert pk.StartPacket.from_bytes(be_u32(200, 3)).version_no == 3
    assert pk.StopPacket.from_bytes(be_u32(2, 7)).version_no == 7


def _status_body(ptype: int, seq: int) -> bytes:
    pos = [float(i) + 0.5 for i in range(9)]
    joints = [-float(i) - 0.25 for i in range(9)]
    cur = [float(i) * 2.0 for i in range(9)]
    return (
        be_u32(ptype, 3, seq)
        + bytes([0b0111, 0b100, 2, 0])  # status, robot_status, contact_stop_status, unused
        + be_u32(123456)  # time_stamp ms
        + be_f32(*pos)
        + be_f32(*joints)
        + be_f32(*cur)
        + be_f32(0.75)  # safety_scale
    )


def test_status_202_parse_and_pack() -> None:
    raw = _status_body(202, 42) + IO
    assert len(raw) == 388  # reference: 388 bytes
    s = pk.StatusPacket.from_bytes(raw)
    assert s.sequence_no == 42
    assert s.status == 0b0111 and s.robot_status == 0b100 and s.contact_stop_status == 2
    assert s.time_stamp_ms == 123456
    np.testing.assert_array_equal(s.position, [i + 0.5 for i in range(9)])
    np.testing.assert_array_equal(s.joint_angle_deg, [-i - 0.25 for i in range(9)])
    np.testing.assert_array_equal(s.current, [2.0 * i for i in range(9)])
    assert s.safety_scale == 0.75
    assert s.force is None and s.fs_type is None
    assert s.io_status == IO
    assert s.to_bytes() == raw


def test_status_204_carries_force_and_sensor_type() -> None:
    force = [1.5, -2.5, 3.5, 0.125, -0.25, 0.5]  # exactly representable in f32
    raw = _status_body(204, 7) + be_f32(*force) + be_u32(1) + IO
    assert len(raw) == 416  # reference: 416 bytes
    s = pk.StatusPacket.from_bytes(raw)
    assert s.force is not None
    np.testing.assert_array_equal(s.force, force)
    assert s.fs_type == 1
    assert s.to_bytes() == raw


def test_command_layout() -> None:
    q = [10.0, -20.0, 30.5, 0.0, 45.25, -90.0, 0.0, 0.0, 0.0]
    expected = be_u32(201, 3, 99) + bytes([1, 1]) + struct.pack(">H", 0xFFFF) + be_f64(*q) + IO
    assert len(expected) == 344  # reference: 344 bytes
    c = pk.CommandPacket(99, q, pk.JOINT_DATA_STYLE, is_last_command=True, io_command=IO)
    assert c.to_bytes() == expected
    back = pk.CommandPacket.from_bytes(expected)
    assert back.sequence_no == 99 and back.is_last_command and back.data_style == 0xFFFF
    np.testing.assert_array_equal(back.command_pos, q)


def test_threshold_request_and_response() -> None:
    assert pk.ThresholdRequest(4, pk.ThresholdType.JERK).to_bytes() == be_u32(3, 3, 4, 2)
    r = pk.ThresholdRequest.from_bytes(be_u32(3, 3, 6, 1))
    assert (r.axis_number, r.threshold_type) == (6, 1)

    no_pl = [100.0 + i for i in range(20)]
    full = [50.0 + i for i in range(20)]
    raw = be_u32(3, 3, 2, 0, 750, 5) + be_f32(*no_pl) + be_f32(*full)
    assert len(raw) == 184  # reference: 184 bytes
    t = pk.ThresholdResponse.from_bytes(raw)
    assert (t.axis_number, t.threshold_type, t.max_cartesian_speed, t.interval) == (2, 0, 750, 5)
    np.testing.assert_array_equal(t.no_payload, no_pl)
    np.testing.assert_array_equal(t.full_payload, full)
    assert t.limit() == 50.0  # smallest positive entry of both tables
    assert t.to_bytes() == raw


@pytest.mark.parametrize("ptype", [7, 8])
def test_capability_get_and_set(ptype: int) -> None:
    raw = be_u32(ptype, 3, 1, 8, 3, 3, 1)
    assert len(raw) == 28  # reference: 28 bytes
    c = pk.CapabilityPacket.from_bytes(raw)
    assert (c.packet_type, c.id, c.sampling_rate, c.start_move) == (ptype, 1, 8, 3)
    assert (c.available_version, c.rob_status_use_tcp) == (3, 1)
    assert c.to_bytes() == raw


def test_force_sensor_config() -> None:
    assert pk.ForceSensorConfigPacket(1, 2).to_bytes() == be_u32(205, 3, 1, 2)
    f = pk.ForceSensorConfigPacket.from_bytes(be_u32(205, 3, 0, 1))
    assert (f.do_reset, f.fs_type) == (0, 1)


@pytest.mark.parametrize(
    "raw",
    [
        b"",
        b"\x00\x00",
        be_u32(202, 3, 1),  # truncated status
        _status_body(202, 1) + IO + b"\x00",  # one byte too long
        be_u32(999, 3),  # unknown type
        _status_body(204, 1) + IO,  # says 204 but has the 202 length
    ],
)
def test_malformed_robot_packets_raise_packet_error(raw: bytes) -> None:
    with pytest.raises(pk.PacketError):
        pk.decode_robot_packet(raw)


def test_decoders_dispatch_on_type() -> None:
    assert isinstance(pk.decode_robot_packet(_status_body(202, 1) + IO), pk.StatusPacket)
    assert isinstance(pk.decode_robot_packet(be_u32(7, 3, 0, 8, 0, 3, 0)), pk.CapabilityPacket)
    assert isinstance(pk.decode_client_packet(be_u32(200, 3)), pk.StartPacket)
    assert isinstance(pk.decode_client_packet(be_u32(205, 3, 1, 1)), pk.ForceSensorConfigPacket)
    with pytest.raises(pk.PacketError):
        pk.decode_client_packet(be_u32(202, 3))
