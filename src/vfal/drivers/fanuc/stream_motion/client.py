"""The Stream Motion client: one UDP session with a FANUC controller, as a ``RobotMotion``.

Life cycle (each step raises a specific :class:`StreamMotionError` before any motion)::

    client = StreamMotionClient(StreamMotionConfig(host="127.0.0.1", port=60015), chain)
    client.connect()   # capability get/set, threshold tables, force sensor config
    client.start()     # start packet, first status checked, background thread answers statuses
    ...                # runtime: client.command(T_base_tool_target, twist) once per cycle
    client.stop()      # decelerate, is_last_command, stop packet
    client.close()

Threads: a receive thread answers every status packet with exactly one command (same
``sequence_no``). What it sends comes from a :class:`vfal.safety.joint_streamer.JointStreamer`
that moves the wire set-point toward the latest target set by :meth:`command` (IK of the pose
there); it runs below the controller's threshold tables times ``limit_margin``, so a velocity,
acceleration or jerk limit is never exceeded on the wire, and a TCP step above the speed cap is
replaced by a braking step. If :meth:`command` goes quiet for ``command_timeout_s`` the thread
brakes to a stop by itself: the controller only coasts (the reference: 70-120 ms at the last
velocity), so the client is the backstop.

Faults (documented in docs/hardware.md): a duplicate or older status is ignored; a gap in the
status sequence (lost or reordered packets) is filled by also sending the commands for the
missed sequence numbers that the controller can still use (``start_move`` buffering); a
malformed datagram is counted and dropped; a status with the error or e-stop bit set, or no
status for ``status_timeout_s``, stops all commanding (``fault`` is set; no exception is raised
in the runtime's thread).

Units: the controller speaks mm, deg and W-P-R; everything public here is SI (m, rad, s) in the
robot base frame. Only ``config.host:config.port`` is ever sent to (the socket is connected).
"""

from __future__ import annotations

import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Literal, TypeVar

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from vfal.config import StrictModel
from vfal.drivers.addresses import IPLiteral
from vfal.drivers.fanuc.stream_motion import packets as pk
from vfal.drivers.fanuc.stream_motion.limits import StreamLimits
from vfal.drivers.fanuc.stream_motion.units import (
    joints_deg,
    joints_rad,
    pose_to_xyzwpr,
)
from vfal.drivers.pose_config import PoseConfig
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.interfaces import Clock, ToolState
from vfal.kinematics import Chain
from vfal.safety.joint_streamer import JointStreamer, JointStreamerStats
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]

STREAM_MOTION_PORT = 60015

_HALTED = pk.RobotStatusBits.IN_ERROR | pk.RobotStatusBits.E_STOPPED
"""robot_status bits that mean the arm is halted (in error or e-stopped)."""
STOP_RESEND_S = 0.05  # the stop packet is sent again this often while statuses still come [s]
STOP_LINGER_S = 1.0  # ... for at most this long [s]
STOP_QUIET_SLACK_S = 0.004  # silence counted as ended: two cycles plus this (a late status) [s]

_Reply = TypeVar("_Reply", pk.CapabilityPacket, pk.ThresholdResponse)
_Packet = TypeVar("_Packet", pk.StatusPacket, pk.CapabilityPacket, pk.ThresholdResponse)


class StreamMotionError(RuntimeError):
    """Base class of the client's errors; raised only by connect/start, never mid-stream."""


class ControllerUnreachableError(StreamMotionError):
    """No answer from the controller's address within the reply timeout."""


class ProtocolVersionError(StreamMotionError):
    """The controller speaks another Stream Motion version than this client."""


class ForceUnavailableError(StreamMotionError):
    """Force in the status was asked for, and the controller's protocol version has none."""


class RobotNotReadyError(StreamMotionError):
    """The first status shows the robot in error or e-stopped."""


class StreamMotionConfig(StrictModel):
    """Client settings. Defaults suit a CRX on an R-30iB Mini Plus.

    Attributes:
        host: Controller IP address (a literal; no name lookup).
        port: Controller UDP port [1, 65535].
        command_mode: ``joint`` or ``cartesian`` for the whole session.
        start_move: Commands the controller buffers before motion starts [1, 9]; also how many
            cycles late a command may be (a lost status can be filled while < start_move).
        reply_timeout_s: Wait for a query reply or the first status [s].
        query_retries: Tries per query (UDP may drop one).
        status_timeout_s: No status for this long while streaming -> fault [s].
        command_timeout_s: No :meth:`~StreamMotionClient.command` for this long -> brake [s].
        stop_timeout_s: Longest deceleration before is_last_command is sent anyway [s].
        ready_timeout_s: Wait after the start packet for a status with the ready-for-command
            bit (bit 0) before streaming, as FANUC's driver does [s].
        limit_margin: Fraction of the controller's limits the client uses (0, 1].
        tcp_speed_cap_m_s: A TCP speed the wire must stay under, below the controller's own
            cap (the cell's ``safety.tcp_speed_m_s``); None: the controller's cap times
            ``limit_margin`` only [m/s].
        request_force: Ask for status type 204 (force) with a type-205 packet.
        force_sensor_type: 1 embedded, 2 external (with ``request_force``).
        tau_position_s, tau_velocity_s: Tracker time constants [s].
        T_userframe_base: Robot base in the controller's active user frame (Cartesian mode).
        T_tool_utool: The controller's active UTOOL in the project's tool frame (Cartesian
            mode and status Cartesian positions).
    """

    host: IPLiteral
    port: int = Field(default=STREAM_MOTION_PORT, ge=1, le=65535)
    command_mode: Literal["joint", "cartesian"] = "joint"
    start_move: int = Field(default=3, ge=1, le=9)
    reply_timeout_s: float = Field(default=0.5, gt=0.0, le=10.0)
    query_retries: int = Field(default=3, ge=1, le=10)
    status_timeout_s: float = Field(default=0.1, gt=0.0, le=1.0)
    command_timeout_s: float = Field(default=0.05, gt=0.0, le=1.0)
    stop_timeout_s: float = Field(default=3.0, gt=0.0, le=30.0)
    ready_timeout_s: float = Field(default=2.0, gt=0.0, le=30.0)
    limit_margin: float = Field(default=0.95, gt=0.0, le=1.0)
    tcp_speed_cap_m_s: float | None = Field(default=None, gt=0.0, le=2.0)
    request_force: bool = False
    force_sensor_type: Literal[1, 2] = 1
    tau_position_s: float = Field(default=0.064, gt=0.0, le=1.0)
    tau_velocity_s: float = Field(default=0.016, gt=0.0, le=1.0)
    T_userframe_base: PoseConfig = PoseConfig()
    T_tool_utool: PoseConfig = PoseConfig()


@dataclass
class StreamStats(JointStreamerStats):
    """Counters of one session (read them after :meth:`StreamMotionClient.stop`); the
    streamer's (TCP interventions, command timeouts, IK failures, rejected targets) included."""

    packets_sent: int = 0
    packets_received: int = 0
    statuses: int = 0
    malformed: int = 0
    duplicates_or_stale: int = 0
    sequence_gaps: int = 0
    gap_commands_sent: int = 0
    stop_packets: int = 0
    faults: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class ForceSample:
    """Raw type-204 force: receipt time [s] on the client's clock, (6,) [N, N m]."""

    time_s: float
    force: FloatArray


class StreamMotionClient:
    """Implements :class:`vfal.interfaces.RobotMotion` over Stream Motion.

    Args:
        config: Where and how to stream.
        chain: Arm kinematics with the project's tool (poses <-> joints, TCP speed check).
        clock: Time base for the runtime's time stamps.
    """

    def __init__(self, config: StreamMotionConfig, chain: Chain, clock: Clock | None = None):
        self.config = config
        self.chain = chain
        self.clock: Clock = clock if clock is not None else MonotonicClock()
        self.stats = StreamStats()
        self.limits: StreamLimits | None = None
        self.capability: pk.CapabilityPacket | None = None
        self._n = chain.spec.n
        self._T_uf_base = config.T_userframe_base.to_pose()
        self._T_tool_utool = config.T_tool_utool.to_pose()
        self._dt_s = chain.spec.cycle_s
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()
        self._new_status = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None
        self._stop_thread = threading.Event()
        self._stopping = False
        self._stop_started_s = 0.0
        self._finished = threading.Event()
        self._fault: str | None = None
        self._last_seq: int | None = None
        self._last_sent_seq: int | None = None
        self._streamer: JointStreamer | None = None  # from start(): the target and the tracker
        self._q_meas: FloatArray | None = None
        self._qdot_meas = np.zeros(self._n)
        self._meas_time_s = 0.0
        self._meas_stamp_ms: int | None = None
        self._status_time_s = 0.0
        self._forces: deque[ForceSample] = deque(maxlen=1024)
        self._tool_cache: tuple[int, ToolState] | None = None
        self.protocol_version = pk.PROTOCOL_VERSION
        """The version negotiated at connect: min(controller's available, MAX_PROTOCOL_VERSION)."""
        self._commanding = False  # a command has been sent this session
        self._last_command_sent = False  # ... and one with is_last_command
        self._data_style = (
            pk.JOINT_DATA_STYLE if config.command_mode == "joint" else pk.CARTESIAN_DATA_STYLE
        )

    # ----------------------------------------------------------------- RobotMotion interface

    @property
    def control_period_s(self) -> float:
        return self._dt_s

    def command(self, T_base_tool_target: Pose, twist_base_tool_terminal: FloatArray) -> None:
        """Sets the target the tracker moves toward; ignored (counted) if non-finite, if IK
        does not converge, or before :meth:`start`, so the previous target stays."""
        streamer = self._streamer
        if streamer is None:
            self.stats.rejected_targets += 1
            return
        streamer.set_pose_target(T_base_tool_target, twist_base_tool_terminal)

    def command_joints(self, q_target_rad: FloatArray, qdot_ff_rad_s: FloatArray) -> None:
        """Joint-space variant of :meth:`command` (setup moves, tests)."""
        streamer = self._streamer
        if streamer is None:
            self.stats.rejected_targets += 1
            return
        streamer.set_joint_target(q_target_rad, qdot_ff_rad_s)

    def tool_state(self) -> ToolState:
        """Tool pose from the latest status's joint angles (FK of the project's chain) and the
        twist from the joint-angle difference of the last two statuses."""
        with self._lock:
            q, qdot, t = self._q_meas, self._qdot_meas.copy(), self._meas_time_s
            n = self.stats.statuses
        if q is None:
            raise StreamMotionError("no status received yet: call connect() and start() first")
        if self._tool_cache is not None and self._tool_cache[0] == n:
            return self._tool_cache[1]
        T = self.chain.fk(q)
        state = ToolState(t, T, self.chain.jacobian(q) @ qdot)
        self._tool_cache = (n, state)
        return state

    # ----------------------------------------------------------------- extra accessors

    def joint_positions_rad(self) -> FloatArray:
        with self._lock:
            if self._q_meas is None:
                raise StreamMotionError("no status received yet")
            return self._q_meas.copy()

    @property
    def fault(self) -> str | None:
        """Why commanding stopped (error/e-stop bit, status timeout), None while healthy."""
        return self._fault

    @property
    def is_streaming(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and self._fault is None

    def wait_for_status(self, timeout_s: float) -> bool:
        """Blocks until the next status arrives (to phase-lock a loop); False on timeout."""
        with self._new_status:
            n = self.stats.statuses
            return self._new_status.wait_for(lambda: self.stats.statuses > n, timeout_s)

    def take_force_samples(self) -> list[ForceSample]:
        """Type-204 force samples received since the previous call, oldest first."""
        with self._lock:
            out = list(self._forces)
            self._forces.clear()
        return out

    def reset_force_sensor(self) -> None:
        """Sends the type-205 packet with ``do_reset = 1`` (zeroes the controller's sensor)."""
        self._send(pk.ForceSensorConfigPacket(1, self.config.force_sensor_type).to_bytes())

    # ----------------------------------------------------------------- session

    def connect(self) -> None:
        """Opens the socket and reads capability and limits; raises before any motion."""
        if self._sock is not None:
            raise StreamMotionError("connect() called twice")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect((self.config.host, self.config.port))
        self._sock = sock
        try:
            cap = self._query(
                pk.CapabilityPacket(pk.PacketType.GET_CAPABILITY, pk.CAPABILITY_REQUEST_ID),
                pk.CapabilityPacket,
            )
            if cap.available_version < pk.PROTOCOL_VERSION:
                raise ProtocolVersionError(
                    f"controller {self._address} speaks Stream Motion version "
                    f"{cap.available_version} (reply version {cap.version_no}); this client "
                    f"needs version {pk.PROTOCOL_VERSION} or newer"
                )
            self.protocol_version = min(cap.available_version, pk.MAX_PROTOCOL_VERSION)
            if self.config.request_force and self.protocol_version < pk.FORCE_PROTOCOL_VERSION:
                raise ForceUnavailableError(
                    f"controller {self._address} speaks Stream Motion version "
                    f"{cap.available_version}: its status (type 202) carries no force, and a "
                    f"force configuration (type 205) would raise HOST-380 (force needs version "
                    f"{pk.FORCE_PROTOCOL_VERSION}); use another force source (ft.source netft) "
                    "or none"
                )
            if cap.sampling_rate <= 0:
                raise StreamMotionError(f"controller reports sampling_rate {cap.sampling_rate} ms")
            self._dt_s = cap.sampling_rate / 1000.0
            self.capability = self._query(
                pk.CapabilityPacket(
                    pk.PacketType.SET_CAPABILITY,
                    pk.CAPABILITY_REQUEST_ID,
                    start_move=self.config.start_move,
                    rob_status_use_tcp=1,
                    version_no=self.protocol_version,
                ),
                pk.CapabilityPacket,
            )
            tables: dict[tuple[int, int], pk.ThresholdResponse] = {}
            for axis in range(1, self._n + 1):
                for ttype in pk.ThresholdType:
                    r = self._query(
                        pk.ThresholdRequest(axis, ttype, version_no=self.protocol_version),
                        pk.ThresholdResponse,
                    )
                    if (r.axis_number, r.threshold_type) != (axis, ttype):
                        raise StreamMotionError(
                            f"threshold reply for axis {r.axis_number} type {r.threshold_type}, "
                            f"asked for axis {axis} type {int(ttype)}"
                        )
                    tables[(axis, int(ttype))] = r
            self.limits = StreamLimits.from_thresholds(tables, self._n)
        except BaseException:
            self.close()
            raise

    def start(self) -> None:
        """Sends a stop packet (a session a crashed client left open ends: a restart without one
        raises MOTN-607), then the start packet; checks the first status; sends the force
        configuration (``request_force``, version >= 4); starts answering statuses."""
        if self._sock is None or self.limits is None:
            raise StreamMotionError("start() before connect()")
        ver = self.protocol_version
        self._send_stop()
        self._send(pk.StartPacket(version_no=ver).to_bytes())
        status = self._next_status(time.monotonic() + self.config.reply_timeout_s)
        if status is None:
            raise ControllerUnreachableError(
                f"no status from {self._address} within {self.config.reply_timeout_s} s of "
                "the start packet: is the STREAM_MOTN program running (launch it over RMI)?"
            )
        if status.version_no != ver:
            self._send_stop()
            raise ProtocolVersionError(
                f"status packet version {status.version_no} from {self._address}; the session "
                f"was started at version {ver}"
            )
        if status.robot_status & _HALTED:
            self._send_stop()
            raise RobotNotReadyError(
                f"robot_status {status.robot_status:#04x} (error or e-stop) at start; reset the "
                "controller before streaming"
            )
        status = self._wait_until_ready(status)
        self._streamer = self._new_streamer(joints_rad(status.joint_angle_deg[: self._n]))
        if self.config.request_force:
            self._send(
                pk.ForceSensorConfigPacket(
                    0, self.config.force_sensor_type, version_no=ver
                ).to_bytes()
            )
        self._on_status(status)
        self._thread = threading.Thread(target=self._run, name="stream-motion-rx", daemon=True)
        self._thread.start()

    def _new_streamer(self, q_start_rad: FloatArray) -> JointStreamer:
        """The target and the tracker of a session that starts at rest at ``q_start_rad``,
        within the controller's limits and TCP cap at ``limit_margin`` (or the cell's lower
        cap), counting in :attr:`stats`."""
        assert self.limits is not None
        margin = self.config.limit_margin
        tcp_cap_m_s = self.limits.tcp_speed_m_s * margin
        if self.config.tcp_speed_cap_m_s is not None:
            tcp_cap_m_s = min(tcp_cap_m_s, self.config.tcp_speed_cap_m_s)
        return JointStreamer(
            self.chain,
            self.limits.joints.scaled(margin),
            tcp_cap_m_s,
            self._dt_s,
            q_start_rad,
            tau_position_s=self.config.tau_position_s,
            tau_velocity_s=self.config.tau_velocity_s,
            target_timeout_s=self.config.command_timeout_s,
            stats=self.stats,
        )

    def _wait_until_ready(self, status: pk.StatusPacket) -> pk.StatusPacket:
        """The first status with the ready-for-command bit, within ``ready_timeout_s``;
        otherwise the stop packet and :class:`RobotNotReadyError`. No command goes out before
        it (FANUC's driver waits for the bit up to 2 s)."""
        deadline = time.monotonic() + self.config.ready_timeout_s
        while not status.status & pk.StatusBits.WAITING_FOR_COMMAND:
            nxt = self._next_status(deadline)
            if nxt is None:
                self._send_stop()
                raise RobotNotReadyError(
                    f"{self._address} did not report ready for command (status bit 0) within "
                    f"{self.config.ready_timeout_s} s of the start packet (status "
                    f"{status.status:#04x})"
                )
            if nxt.robot_status & _HALTED:
                self._send_stop()
                raise RobotNotReadyError(
                    f"robot_status {nxt.robot_status:#04x} (error or e-stop) before ready"
                )
            status = nxt
        return status

    def _next_status(self, deadline: float) -> pk.StatusPacket | None:
        """The next status packet before ``deadline``, None if none came."""
        return self._next_packet(pk.StatusPacket, deadline)

    def _next_packet(self, kind: type[_Packet], deadline: float) -> _Packet | None:
        """The next packet of type ``kind`` before ``deadline`` (other and malformed datagrams
        skipped, the malformed counted), None if none came."""
        while (data := self._recv_until(deadline)) is not None:
            try:
                pkt = pk.decode_robot_packet(data)
            except pk.PacketError:
                self.stats.malformed += 1
                continue
            if isinstance(pkt, kind):
                return pkt
        return None

    def _send_stop(self) -> None:
        self._send(pk.StopPacket(version_no=self.protocol_version).to_bytes())

    def stop(self) -> None:
        """Decelerates to rest, sends ``is_last_command = 1``, then the stop packet, again every
        ``STOP_RESEND_S`` until the statuses stop (at most ``STOP_LINGER_S``). Safe to call in
        any state; never raises because of the robot's state. A session that sent commands
        always ends with one that has ``is_last_command`` (after a fault too: the held
        position)."""
        if self._thread is not None and self._thread.is_alive() and self._fault is None:
            self._stop_started_s = time.monotonic()
            self._stopping = True
            self._finished.wait(self.config.stop_timeout_s + 1.0)
        self._stop_thread.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._sock is None:
            return
        if self._commanding and not self._last_command_sent:
            self._answer_with_last_command()
        self._stop_until_silent()

    def _answer_with_last_command(self) -> None:
        """Answers the next status (within STOP_LINGER_S: a link blackout may be ending) with
        the held position and ``is_last_command``: the end of a session a fault cut short."""
        deadline = time.monotonic() + STOP_LINGER_S
        while (s := self._next_status(deadline)) is not None:
            if self._last_seq is None or s.sequence_no > self._last_seq:
                self._last_seq = s.sequence_no
                assert self._streamer is not None  # a command was sent
                self._send_command(s.sequence_no, self._streamer.state.position, True)
                return

    def _stop_until_silent(self) -> None:
        """The stop packet, repeated until no status has come for two cycles (the controller
        ended the session), for at most STOP_LINGER_S; counts the packets in ``stop_packets``."""
        assert self._sock is not None
        t_end = time.monotonic() + STOP_LINGER_S
        quiet_s = 2.0 * self._dt_s + STOP_QUIET_SLACK_S
        while True:
            self._send_stop()
            self.stats.stop_packets += 1
            t_resend = min(t_end, time.monotonic() + STOP_RESEND_S)
            last_status = time.monotonic()
            while time.monotonic() < t_resend:
                data = self._recv_until(min(t_resend, time.monotonic() + quiet_s))
                now = time.monotonic()
                if data is None:
                    if now - last_status >= quiet_s:
                        return  # silent: the session is over
                    continue
                last_status = now
            if time.monotonic() >= t_end:
                self.stats.faults.append("statuses kept coming after the stop packets")
                return

    def close(self) -> None:
        self._stop_thread.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> StreamMotionClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self.close()

    # ----------------------------------------------------------------- internals

    @property
    def _address(self) -> str:
        return f"{self.config.host}:{self.config.port}"

    def _send(self, data: bytes) -> None:
        if self._sock is None:
            return
        try:
            self._sock.send(data)
            self.stats.packets_sent += 1
        except OSError as e:
            self._set_fault(f"send to {self._address} failed: {e}")

    def _recv_until(self, deadline: float) -> bytes | None:
        assert self._sock is not None
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self._sock.settimeout(remaining)
            try:
                data = self._sock.recv(2048)
            except TimeoutError:
                return None
            except ConnectionRefusedError:
                # ICMP port unreachable from an earlier send: nothing listens there.
                continue
            self.stats.packets_received += 1
            return data

    def _query(self, request: pk.ClientPacket, reply_type: type[_Reply]) -> _Reply:
        for _ in range(self.config.query_retries):
            self._send(request.to_bytes())
            reply = self._next_packet(reply_type, time.monotonic() + self.config.reply_timeout_s)
            if reply is not None:
                return reply
        raise ControllerUnreachableError(
            f"no {reply_type.__name__} from {self._address} after {self.config.query_retries} "
            f"tries of {self.config.reply_timeout_s} s: wrong address or port, or Stream Motion "
            "(J519) is not enabled"
        )

    def _set_fault(self, why: str) -> None:
        if self._fault is None:
            self._fault = why
            self.stats.faults.append(why)

    def _run(self) -> None:
        assert self._sock is not None
        while not self._stop_thread.is_set() and not self._finished.is_set():
            data = self._recv_until(time.monotonic() + self.config.status_timeout_s)
            if data is None:
                if self._fault is None:
                    self._set_fault(f"no status for {self.config.status_timeout_s} s")
                if self._stop_thread.wait(self.config.status_timeout_s):
                    return
                continue
            try:
                pkt = pk.decode_robot_packet(data)
            except pk.PacketError:
                self.stats.malformed += 1
                continue
            if isinstance(pkt, pk.StatusPacket):
                self._on_status(pkt)

    def _on_status(self, s: pk.StatusPacket) -> None:
        if self._last_seq is not None and s.sequence_no <= self._last_seq:
            self.stats.duplicates_or_stale += 1
            return
        now = time.monotonic()
        q = joints_rad(s.joint_angle_deg[: self._n])
        with self._lock:
            if self._q_meas is not None and self._meas_stamp_ms is not None:
                dt = (s.time_stamp_ms - self._meas_stamp_ms) / 1000.0
                if dt > 0:
                    self._qdot_meas = (q - self._q_meas) / dt
            self._q_meas, self._meas_stamp_ms = q, s.time_stamp_ms
            self._meas_time_s = self.clock.now_s()
            if s.force is not None:
                self._forces.append(ForceSample(self._meas_time_s, s.force.copy()))
            self.stats.statuses += 1
            self._new_status.notify_all()
        first = self._last_seq is None
        gap = 0 if self._last_seq is None else s.sequence_no - self._last_seq - 1
        self._last_seq = s.sequence_no
        if s.robot_status & _HALTED:
            self._set_fault(f"robot_status {s.robot_status:#04x} (error or e-stop): stopped")
        if self._fault is not None or self._finished.is_set():
            return
        if self._last_sent_seq is not None:
            # The controller executes command n start_move cycles after status n: wait for it
            # to run the final command before the stop packet is sent.
            if s.sequence_no >= self._last_sent_seq + self.config.start_move:
                self._finished.set()
            return
        if not s.status & pk.StatusBits.WAITING_FOR_COMMAND:
            # No longer ready, and no error bit: the controller stopped taking commands. Going on
            # would stream targets the arm does not follow, and it would jump on resuming.
            self._set_fault(
                f"status {s.status:#04x}: ready for command (bit 0) dropped without an error: "
                "the controller stopped taking commands"
            )
            return
        if gap > 0:
            self.stats.sequence_gaps += 1
        # Commands for sequence numbers the controller can still use: it executes command n
        # start_move cycles after status n, so the last start_move - 1 missed ones are in time.
        fill = 0 if first else min(gap, self.config.start_move - 1)
        assert self._streamer is not None  # set by start() before the first status
        for seq in range(s.sequence_no - fill, s.sequence_no + 1):
            stopping = self._stopping
            step = self._streamer.advance(now, stopping)
            timed_out = stopping and now - self._stop_started_s > self.config.stop_timeout_s
            last = step.done or timed_out
            self._send_command(seq, step.state.position, last)
            if seq != s.sequence_no:
                self.stats.gap_commands_sent += 1
            if last:
                self._last_sent_seq = seq
                return

    def _send_command(self, seq: int, q: FloatArray, last: bool) -> None:
        """The command answering status ``seq``: joint angles ``q`` (n,) [rad] on the wire
        in the session's data style."""
        if self.config.command_mode == "joint":
            pos = np.zeros(pk.N_AXES)
            pos[: self._n] = joints_deg(q)
        else:
            T_wire = self._T_uf_base @ self.chain.fk(q) @ self._T_tool_utool
            pos = np.zeros(pk.N_AXES)
            pos[:6] = pose_to_xyzwpr(T_wire)
        self._send(
            pk.CommandPacket(
                seq, pos, self._data_style, is_last_command=last, version_no=self.protocol_version
            ).to_bytes()
        )
        self._commanding = True
        if last:
            self._last_command_sent = True
