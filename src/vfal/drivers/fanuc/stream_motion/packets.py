"""Stream Motion (J519) packets: one immutable dataclass per packet, ``to_bytes``/``from_bytes``.

Layouts follow ``shared/reference/fanuc_stream_motion.md``: big-endian numeric fields, packed
structures, 256-byte I/O arrays carried as raw bytes. Units are FANUC's (mm, deg, ms, N, N m);
conversion to the project's SI poses happens in :mod:`.units`, nowhere else.

The GPIO configuration packet (type 203) is not implemented: the reference gives no layout and
this project streams no I/O.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum, IntFlag

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

PROTOCOL_VERSION = 3
"""The oldest protocol version the client speaks, and the packets' default: version 3 streams
status type 202 (no force)."""
FORCE_PROTOCOL_VERSION = 4
"""From this version the controller takes a type-205 force configuration and then streams
status type 204 with force; at version 3 a 205 raises HOST-380 (FANUC's driver sends it only
when ``available_version >= 4``)."""
MAX_PROTOCOL_VERSION = 4
"""The newest version whose packets the client knows; a newer controller is spoken to in it."""
CAPABILITY_REQUEST_ID = 1
"""The id of the client's capability requests (FANUC's and airo-fanuc's drivers send 1)."""

N_AXES = 9
"""Axis slots in every position array (6 arm joints + 3 extended axes)."""

IO_BYTES = 256
THRESHOLD_TABLE_LEN = 20

JOINT_DATA_STYLE = 0xFFFF
"""Command ``data_style`` for joint commands (airo-fanuc: 0 made a CRX read joints as XYZWPR)."""
CARTESIAN_DATA_STYLE = 0x0000


class PacketError(ValueError):
    """A datagram that is not a well-formed packet of the expected type."""


class PacketType(IntEnum):
    STOP = 2
    THRESHOLD = 3
    GET_CAPABILITY = 7
    SET_CAPABILITY = 8
    START = 200
    COMMAND = 201
    STATUS = 202
    GPIO_CONFIG = 203
    STATUS_WITH_FORCE = 204
    FORCE_SENSOR_CONFIG = 205


class StatusBits(IntFlag):
    """``status`` byte of a status packet (third-party notes, see the reference)."""

    WAITING_FOR_COMMAND = 1 << 0
    COMMAND_RECEIVED = 1 << 1
    SYSTEM_READY = 1 << 2
    IN_MOTION = 1 << 3


class RobotStatusBits(IntFlag):
    """``robot_status`` byte. The reference names the flags but not their bits; this order is
    our decision (documented in docs/hardware.md) and the fake controller uses the same."""

    IN_ERROR = 1 << 0
    TP_ENABLED = 1 << 1
    E_STOPPED = 1 << 2


class ThresholdType(IntEnum):
    VELOCITY = 0  # deg/s
    ACCELERATION = 1  # deg/s^2
    JERK = 2  # deg/s^3


class ForceSensorType(IntEnum):
    UNSELECTED = 0
    EMBEDDED = 1
    EXTERNAL = 2
    UNAVAILABLE = 0xFFFFFFFF


_START_STOP = struct.Struct(">II")
_STATUS_202 = struct.Struct(f">IIIBBBBI{N_AXES}f{N_AXES}f{N_AXES}ff{IO_BYTES}s")
_STATUS_204 = struct.Struct(f">IIIBBBBI{N_AXES}f{N_AXES}f{N_AXES}ff6fI{IO_BYTES}s")
_COMMAND = struct.Struct(f">IIIBBH{N_AXES}d{IO_BYTES}s")
_THRESHOLD_REQUEST = struct.Struct(">IIII")
_THRESHOLD_RESPONSE = struct.Struct(f">IIIIII{THRESHOLD_TABLE_LEN}f{THRESHOLD_TABLE_LEN}f")
_CAPABILITY = struct.Struct(">IIIIIII")
_FORCE_CONFIG = struct.Struct(">IIII")

STATUS_202_SIZE = _STATUS_202.size  # 388
STATUS_204_SIZE = _STATUS_204.size  # 416
COMMAND_SIZE = _COMMAND.size  # 344


def _header(data: bytes, expected: tuple[int, ...], size: int, name: str) -> int:
    if len(data) != size:
        raise PacketError(f"{name}: expected {size} bytes, got {len(data)}")
    (ptype,) = struct.unpack_from(">I", data, 0)
    if ptype not in expected:
        raise PacketError(f"{name}: expected packet_type in {expected}, got {ptype}")
    return int(ptype)


def _axes(values: object, name: str) -> FloatArray:
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.shape != (N_AXES,):
        raise ValueError(f"{name}: expected {N_AXES} values, got shape {a.shape}")
    return a


@dataclass(frozen=True)
class StartPacket:
    """Client -> robot: begin a streaming session (type 200)."""

    version_no: int = PROTOCOL_VERSION

    def to_bytes(self) -> bytes:
        return _START_STOP.pack(PacketType.START, self.version_no)

    @staticmethod
    def from_bytes(data: bytes) -> StartPacket:
        _header(data, (PacketType.START,), _START_STOP.size, "start")
        return StartPacket(_START_STOP.unpack(data)[1])


@dataclass(frozen=True)
class StopPacket:
    """Client -> robot: end the session (type 2), sent after the ``is_last_command`` command."""

    version_no: int = PROTOCOL_VERSION

    def to_bytes(self) -> bytes:
        return _START_STOP.pack(PacketType.STOP, self.version_no)

    @staticmethod
    def from_bytes(data: bytes) -> StopPacket:
        _header(data, (PacketType.STOP,), _START_STOP.size, "stop")
        return StopPacket(_START_STOP.unpack(data)[1])


@dataclass(frozen=True, eq=False)
class StatusPacket:
    """Robot -> client, once per cycle (type 202, or 204 with force).

    Attributes:
        sequence_no: Cycle counter; the command answering this status carries the same number.
        status: :class:`StatusBits`.
        robot_status: :class:`RobotStatusBits`.
        contact_stop_status: 0 none, 1 SAFE, 2 STOP, 3 DSBL, 4 ESCP.
        time_stamp_ms: Controller time [ms].
        position: (9,) Cartesian X Y Z [mm], W P R [deg], extended axes.
        joint_angle_deg: (9,) joint angles [deg].
        current: (9,) motor currents [A].
        safety_scale: Speed scaling applied by the controller's safety functions.
        force: (6,) Fx Fy Fz [N], Mx My Mz [N m] (type 204 only, else None).
        fs_type: :class:`ForceSensorType` (type 204 only, else None).
        io_status: 256 raw bytes.
    """

    sequence_no: int
    status: int
    robot_status: int
    contact_stop_status: int
    time_stamp_ms: int
    position: FloatArray
    joint_angle_deg: FloatArray
    current: FloatArray
    safety_scale: float = 1.0
    force: FloatArray | None = None
    fs_type: int | None = None
    io_status: bytes = bytes(IO_BYTES)
    version_no: int = PROTOCOL_VERSION

    def __post_init__(self) -> None:
        for name in ("position", "joint_angle_deg", "current"):
            object.__setattr__(self, name, _axes(getattr(self, name), name))
        if self.force is not None:
            f = np.asarray(self.force, dtype=np.float64).reshape(-1)
            if f.shape != (6,):
                raise ValueError(f"force: expected 6 values, got shape {f.shape}")
            object.__setattr__(self, "force", f)
        if len(self.io_status) != IO_BYTES:
            raise ValueError(f"io_status: expected {IO_BYTES} bytes, got {len(self.io_status)}")

    @property
    def packet_type(self) -> int:
        return PacketType.STATUS if self.force is None else PacketType.STATUS_WITH_FORCE

    def to_bytes(self) -> bytes:
        head = (
            self.packet_type,
            self.version_no,
            self.sequence_no,
            self.status,
            self.robot_status,
            self.contact_stop_status,
            0,
            self.time_stamp_ms,
            *self.position,
            *self.joint_angle_deg,
            *self.current,
            self.safety_scale,
        )
        if self.force is None:
            return _STATUS_202.pack(*head, self.io_status)
        fs = int(self.fs_type if self.fs_type is not None else ForceSensorType.UNAVAILABLE)
        return _STATUS_204.pack(*head, *self.force, fs, self.io_status)

    @staticmethod
    def from_bytes(data: bytes) -> StatusPacket:
        if len(data) < 4:
            raise PacketError(f"status: {len(data)} bytes is too short for a header")
        (ptype,) = struct.unpack_from(">I", data, 0)
        layout = _STATUS_204 if ptype == PacketType.STATUS_WITH_FORCE else _STATUS_202
        _header(data, (PacketType.STATUS, PacketType.STATUS_WITH_FORCE), layout.size, "status")
        v = layout.unpack(data)
        n = N_AXES
        force = np.array(v[36:42], float) if layout is _STATUS_204 else None
        fs_type = int(v[42]) if layout is _STATUS_204 else None
        return StatusPacket(
            version_no=v[1],
            sequence_no=v[2],
            status=v[3],
            robot_status=v[4],
            contact_stop_status=v[5],
            time_stamp_ms=v[7],
            position=np.array(v[8 : 8 + n], float),
            joint_angle_deg=np.array(v[8 + n : 8 + 2 * n], float),
            current=np.array(v[8 + 2 * n : 8 + 3 * n], float),
            safety_scale=float(v[35]),
            force=force,
            fs_type=fs_type,
            io_status=v[-1],
        )


@dataclass(frozen=True, eq=False)
class CommandPacket:
    """Client -> robot, one per status (type 201).

    Attributes:
        sequence_no: The ``sequence_no`` of the status this command answers.
        command_pos: (9,) joint angles [deg], or X Y Z [mm] W P R [deg] (+ extended axes).
        is_last_command: True on the session's final command.
        do_motn_ctrl: 1 motion, 0 I/O only.
        data_style: :data:`JOINT_DATA_STYLE` or :data:`CARTESIAN_DATA_STYLE`.
    """

    sequence_no: int
    command_pos: FloatArray
    data_style: int
    is_last_command: bool = False
    do_motn_ctrl: int = 1
    io_command: bytes = bytes(IO_BYTES)
    version_no: int = PROTOCOL_VERSION

    def __post_init__(self) -> None:
        object.__setattr__(self, "command_pos", _axes(self.command_pos, "command_pos"))
        if len(self.io_command) != IO_BYTES:
            raise ValueError(f"io_command: expected {IO_BYTES} bytes, got {len(self.io_command)}")

    def to_bytes(self) -> bytes:
        return _COMMAND.pack(
            PacketType.COMMAND,
            self.version_no,
            self.sequence_no,
            int(self.is_last_command),
            self.do_motn_ctrl,
            self.data_style,
            *self.command_pos,
            self.io_command,
        )

    @staticmethod
    def from_bytes(data: bytes) -> CommandPacket:
        _header(data, (PacketType.COMMAND,), _COMMAND.size, "command")
        v = _COMMAND.unpack(data)
        return CommandPacket(
            version_no=v[1],
            sequence_no=v[2],
            is_last_command=bool(v[3]),
            do_motn_ctrl=v[4],
            data_style=v[5],
            command_pos=np.array(v[6 : 6 + N_AXES], float),
            io_command=v[-1],
        )


@dataclass(frozen=True)
class ThresholdRequest:
    """Client -> robot: ask for one axis's limit table (type 3, 16 bytes).

    Attributes:
        axis_number: 1..9.
        threshold_type: :class:`ThresholdType`.
    """

    axis_number: int
    threshold_type: int
    version_no: int = PROTOCOL_VERSION

    def to_bytes(self) -> bytes:
        return _THRESHOLD_REQUEST.pack(
            PacketType.THRESHOLD, self.version_no, self.axis_number, self.threshold_type
        )

    @staticmethod
    def from_bytes(data: bytes) -> ThresholdRequest:
        _header(data, (PacketType.THRESHOLD,), _THRESHOLD_REQUEST.size, "threshold request")
        _, ver, axis, ttype = _THRESHOLD_REQUEST.unpack(data)
        return ThresholdRequest(axis, ttype, ver)


@dataclass(frozen=True, eq=False)
class ThresholdResponse:
    """Robot -> client: one axis's limit table (type 3, 184 bytes).

    Attributes:
        max_cartesian_speed: TCP speed cap [mm/s].
        interval: Spacing of the table entries (units as the controller defines them).
        no_payload, full_payload: (20,) limits [deg/s, deg/s^2 or deg/s^3 per threshold_type].
    """

    axis_number: int
    threshold_type: int
    max_cartesian_speed: int
    interval: int
    no_payload: FloatArray
    full_payload: FloatArray
    version_no: int = PROTOCOL_VERSION

    def __post_init__(self) -> None:
        for name in ("no_payload", "full_payload"):
            a = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if a.shape != (THRESHOLD_TABLE_LEN,):
                raise ValueError(f"{name}: expected {THRESHOLD_TABLE_LEN} values, got {a.shape}")
            object.__setattr__(self, name, a)

    def to_bytes(self) -> bytes:
        return _THRESHOLD_RESPONSE.pack(
            PacketType.THRESHOLD,
            self.version_no,
            self.axis_number,
            self.threshold_type,
            self.max_cartesian_speed,
            self.interval,
            *self.no_payload,
            *self.full_payload,
        )

    @staticmethod
    def from_bytes(data: bytes) -> ThresholdResponse:
        _header(data, (PacketType.THRESHOLD,), _THRESHOLD_RESPONSE.size, "threshold response")
        v = _THRESHOLD_RESPONSE.unpack(data)
        k = THRESHOLD_TABLE_LEN
        return ThresholdResponse(
            version_no=v[1],
            axis_number=v[2],
            threshold_type=v[3],
            max_cartesian_speed=v[4],
            interval=v[5],
            no_payload=np.array(v[6 : 6 + k], float),
            full_payload=np.array(v[6 + k : 6 + 2 * k], float),
        )

    def limit(self) -> float:
        """The smallest positive entry of both tables: the limit we never exceed at any speed
        or payload (the reference does not say how the entries depend on speed)."""
        t = np.concatenate([self.no_payload, self.full_payload])
        t = t[np.isfinite(t) & (t > 0)]
        if t.size == 0:
            raise PacketError(
                f"threshold table for axis {self.axis_number} type {self.threshold_type} "
                "has no positive entry"
            )
        return float(np.min(t))


@dataclass(frozen=True)
class CapabilityPacket:
    """Get (type 7) or set (type 8) controller capability, both directions (28 bytes).

    Attributes:
        sampling_rate: Cycle [ms] (read-only).
        start_move: Commands buffered before motion starts (0-9).
        available_version: Newest protocol version the controller speaks (read-only).
        rob_status_use_tcp: Status position is the face plate (0) or the TCP (1).
    """

    packet_type: int = PacketType.GET_CAPABILITY
    id: int = 0
    sampling_rate: int = 0
    start_move: int = 0
    available_version: int = 0
    rob_status_use_tcp: int = 0
    version_no: int = PROTOCOL_VERSION

    def to_bytes(self) -> bytes:
        return _CAPABILITY.pack(
            self.packet_type,
            self.version_no,
            self.id,
            self.sampling_rate,
            self.start_move,
            self.available_version,
            self.rob_status_use_tcp,
        )

    @staticmethod
    def from_bytes(data: bytes) -> CapabilityPacket:
        _header(
            data,
            (PacketType.GET_CAPABILITY, PacketType.SET_CAPABILITY),
            _CAPABILITY.size,
            "capability",
        )
        t, ver, ident, rate, start_move, avail, use_tcp = _CAPABILITY.unpack(data)
        return CapabilityPacket(t, ident, rate, start_move, avail, use_tcp, ver)


@dataclass(frozen=True)
class ForceSensorConfigPacket:
    """Client -> robot: force sensor configuration (type 205, 16 bytes).

    Attributes:
        do_reset: 1 zeroes the sensor.
        fs_type: :class:`ForceSensorType` (1 embedded, 2 external).
    """

    do_reset: int
    fs_type: int
    version_no: int = PROTOCOL_VERSION

    def to_bytes(self) -> bytes:
        return _FORCE_CONFIG.pack(
            PacketType.FORCE_SENSOR_CONFIG, self.version_no, self.do_reset, self.fs_type
        )

    @staticmethod
    def from_bytes(data: bytes) -> ForceSensorConfigPacket:
        _header(data, (PacketType.FORCE_SENSOR_CONFIG,), _FORCE_CONFIG.size, "force config")
        _, ver, reset, fs = _FORCE_CONFIG.unpack(data)
        return ForceSensorConfigPacket(reset, fs, ver)


RobotPacket = StatusPacket | ThresholdResponse | CapabilityPacket
ClientPacket = (
    StartPacket
    | StopPacket
    | CommandPacket
    | ThresholdRequest
    | CapabilityPacket
    | ForceSensorConfigPacket
)


def packet_type_of(data: bytes) -> int:
    """The leading u32 ``packet_type`` of a datagram."""
    if len(data) < 4:
        raise PacketError(f"{len(data)} bytes is too short for a packet_type")
    return int(struct.unpack_from(">I", data, 0)[0])


def decode_robot_packet(data: bytes) -> RobotPacket:
    """Parses any packet the controller sends; raises :class:`PacketError` otherwise."""
    t = packet_type_of(data)
    if t in (PacketType.STATUS, PacketType.STATUS_WITH_FORCE):
        return StatusPacket.from_bytes(data)
    if t == PacketType.THRESHOLD:
        return ThresholdResponse.from_bytes(data)
    if t in (PacketType.GET_CAPABILITY, PacketType.SET_CAPABILITY):
        return CapabilityPacket.from_bytes(data)
    raise PacketError(f"unexpected packet_type {t} from the controller")


def decode_client_packet(data: bytes) -> ClientPacket:
    """Parses any packet a client sends; raises :class:`PacketError` otherwise."""
    t = packet_type_of(data)
    decoders: dict[int, Callable[[bytes], ClientPacket]] = {
        PacketType.START: StartPacket.from_bytes,
        PacketType.STOP: StopPacket.from_bytes,
        PacketType.COMMAND: CommandPacket.from_bytes,
        PacketType.THRESHOLD: ThresholdRequest.from_bytes,
        PacketType.GET_CAPABILITY: CapabilityPacket.from_bytes,
        PacketType.SET_CAPABILITY: CapabilityPacket.from_bytes,
        PacketType.FORCE_SENSOR_CONFIG: ForceSensorConfigPacket.from_bytes,
    }
    decode = decoders.get(t)
    if decode is None:
        raise PacketError(f"unexpected packet_type {t} from a client")
    return decode(data)


__all__ = [
    "CARTESIAN_DATA_STYLE",
    "COMMAND_SIZE",
    "IO_BYTES",
    "JOINT_DATA_STYLE",
    "N_AXES",
    "PROTOCOL_VERSION",
    "STATUS_202_SIZE",
    "STATUS_204_SIZE",
    "THRESHOLD_TABLE_LEN",
    "CapabilityPacket",
    "ClientPacket",
    "CommandPacket",
    "ForceSensorConfigPacket",
    "ForceSensorType",
    "PacketError",
    "PacketType",
    "RobotPacket",
    "RobotStatusBits",
    "StartPacket",
    "StatusBits",
    "StatusPacket",
    "StopPacket",
    "ThresholdRequest",
    "ThresholdResponse",
    "ThresholdType",
    "decode_client_packet",
    "decode_robot_packet",
    "packet_type_of",
]
