"""A protocol-faithful fake FANUC controller for Stream Motion, on loopback only.

Behaviour (the robot side of shared/reference/fanuc_stream_motion.md; docs/hardware.md lists
it with every fault):

* answers capability get/set (types 7/8: ``available_version`` is ``protocol_version``) and
  threshold requests (type 3, tables from crx10ia_l.yaml);
* after a start packet (type 200) at a version it speaks (3 up to ``protocol_version``) it
  sends one status per cycle (8 ms) to the sender, with ``sequence_no`` 1, 2, ..., at that
  version: type 202 (no force); from version 4 on, once a force sensor configuration (type 205)
  has come in the session and ``force_in_status`` (a sensor is fitted), type 204 with force. A
  205 at version 3 raises HOST-380, as FANUC's driver documents;
* command ``n`` (answering status ``n``) is executed ``start_move`` cycles after status ``n``
  was sent: the controller buffers ``start_move`` commands before motion starts, and a command
  may be up to ``start_move - 1`` cycles late;
* a command missing when due raises MOTN-603; the arm then keeps its last velocity for
  ``coast_s`` (the reference: 70-120 ms) and hard-stops;
* every executed command is checked as the controller does: joint velocity, acceleration and
  jerk from finite differences of the commanded angles against the threshold tables
  (MOTN-609/610/611), TCP speed against the collaborative cap (SYST-323), joint range
  (MOTN-017). On an alarm the arm stops where it is;
* after an alarm, ``is_last_command`` or an e-stop, statuses continue (with the error bits)
  until a stop packet, or ``linger_s`` has passed;
* Cartesian commands are solved with the project's own IK seeded at the current angles, so the
  fake and the simulator agree on every pose.

Fault injection (:class:`FaultInjection`): status loss, duplicates, reordering, late statuses,
truncated and malformed datagrams, command loss, error / e-stop bits and the loss of force data
at given times.
"""

from __future__ import annotations

import ipaddress
import random
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vfal.drivers.fanuc.stream_motion import packets as pk
from vfal.drivers.fanuc.stream_motion.limits import StreamLimits
from vfal.drivers.fanuc.stream_motion.units import (
    joints_deg,
    joints_rad,
    pose_to_xyzwpr,
    xyzwpr_to_pose,
)
from vfal.drivers.socket_thread import SocketThread
from vfal.kinematics import Chain, load_crx10ia_l, solve_ik
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]

# A mid-workspace, non-singular configuration [deg] (tool pointing down).
DEFAULT_Q_INIT_DEG = (0.0, 10.0, -20.0, 0.0, -80.0, 0.0)


@dataclass(frozen=True)
class FaultInjection:
    """Faults the fake injects (probabilities per packet, in [0, 1]; times since start [s]).

    Attributes:
        seed: Seed of the fault generator (same seed, same fault pattern per packet count).
        status_loss: A status is not sent.
        status_duplicate: A status is sent twice.
        status_reorder: A status is held back and sent after the next one.
        status_late: A status is sent ``status_late_cycles`` cycles late.
        status_truncated: Only the first half of a status is sent.
        status_malformed: A status is sent with a corrupted ``packet_type``.
        command_loss: A received command is dropped.
        error_at_s: Set the in-error bit (alarm FAKE-ERROR) this long after the start packet.
        estop_at_s: E-stop (SRVO-001): the arm stops dead and the e-stop bit is set.
        force_lost_at_s: From this time on statuses carry no force (type 202 instead of 204):
            the force sensor dropped out while the arm keeps streaming (a stale sensor).
        ready_after_s: The ready-for-command bit (status bit 0) is set only from this long after
            the start packet; before, commands are ignored and the arm holds.
        ready_drop_s: (from, to) since start: the bit is cleared in between, without an error:
            commands are ignored (counted in ``commands_while_not_ready``), the arm holds.
        stop_loss: The first this many stop packets of a session are lost.
        blackout_s: (from, to) since start: no status is sent in between (a link blackout;
            the controller's cycle and its MOTN-603 go on).
    """

    seed: int = 0
    status_loss: float = 0.0
    status_duplicate: float = 0.0
    status_reorder: float = 0.0
    status_late: float = 0.0
    status_late_cycles: int = 1
    status_truncated: float = 0.0
    status_malformed: float = 0.0
    command_loss: float = 0.0
    error_at_s: float | None = None
    estop_at_s: float | None = None
    force_lost_at_s: float | None = None
    ready_after_s: float = 0.0
    ready_drop_s: tuple[float, float] | None = None
    stop_loss: int = 0
    blackout_s: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in (
            "status_loss",
            "status_duplicate",
            "status_reorder",
            "status_late",
            "status_truncated",
            "status_malformed",
            "command_loss",
        ):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name}: {v} is outside [0, 1]")
        if self.status_late_cycles < 1:
            raise ValueError(f"status_late_cycles: {self.status_late_cycles} must be >= 1")


@dataclass(frozen=True)
class Alarm:
    """A controller alarm: code (e.g. MOTN-603), message, time since session start [s]."""

    code: str
    message: str
    time_s: float


WrenchModel = Callable[[Pose], FloatArray]
"""Maps the tool pose in the base frame to the (6,) force [N, N m] reported in type 204."""


@dataclass
class FakeControllerConfig:
    """Settings of the fake.

    Attributes:
        host: Loopback address to bind (only 127.0.0.0/8 is accepted).
        port: UDP port (0 picks a free one; read :attr:`FakeController.port`).
        protocol_version: The version it speaks (3; another value tests the client's check).
        force_in_status: A force sensor is fitted: at version >= 4, after a type-205
            configuration, statuses are type 204 with force.
        coast_s: How long the arm keeps its last velocity after a missed command [s].
        linger_s: Statuses continue this long after the session ends without a stop [s].
        missed_commands_allowed: Consecutive missed commands before MOTN-603 (0 as the real one).
        require_program: Ignore start packets until :meth:`FakeController.launch_program`
            (the STREAM_MOTN program waiting at IBGN, launched over RMI).
        q_init_deg: Initial joint angles [deg].
        limits: Threshold tables; the published CRX-10iA/L values by default.
        T_flange_tool: The project's tool (must match the client's chain).
        T_userframe_base, T_tool_utool: As in the client's config (Cartesian mode).
        wrench_model: Force reported in type 204 (zeros if None).
        faults: What to inject.
    """

    host: str = "127.0.0.1"
    port: int = 0
    protocol_version: int = pk.PROTOCOL_VERSION
    force_in_status: bool = False
    coast_s: float = 0.096
    linger_s: float = 2.0
    missed_commands_allowed: int = 0
    require_program: bool = False
    q_init_deg: tuple[float, ...] = DEFAULT_Q_INIT_DEG
    limits: StreamLimits | None = None
    T_flange_tool: Pose = field(default_factory=Pose.identity)
    T_userframe_base: Pose = field(default_factory=Pose.identity)
    T_tool_utool: Pose = field(default_factory=Pose.identity)
    wrench_model: WrenchModel | None = None
    faults: FaultInjection = field(default_factory=FaultInjection)

    def __post_init__(self) -> None:
        if not ipaddress.ip_address(self.host).is_loopback:
            raise ValueError(f"host: {self.host} is not a loopback address; the fake is local")
        if not 0.07 <= self.coast_s <= 0.12:
            raise ValueError(f"coast_s: {self.coast_s} is outside the reported [0.07, 0.12] s")


class FakeController(SocketThread):
    """The fake robot. Use as a context manager (runs in a thread) or :meth:`serve_forever`."""

    def __init__(self, config: FakeControllerConfig | None = None) -> None:
        super().__init__("fake-fanuc")
        self.config = config if config is not None else FakeControllerConfig()
        spec = load_crx10ia_l()
        self.chain = Chain(spec, self.config.T_flange_tool)
        self.limits = self.config.limits or StreamLimits.from_arm_spec(spec)
        self.cycle_s = spec.cycle_s
        self._n = spec.n
        self._rng = random.Random(self.config.faults.seed)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((self.config.host, self.config.port))
        self._sock.setblocking(False)
        self._port = int(self._sock.getsockname()[1])
        self._lock = threading.Lock()
        self.program_running = not self.config.require_program
        self.start_move = 1
        self.alarms: list[Alarm] = []
        self.executed_deg: list[FloatArray] = []  # every executed command, joint angles [deg]
        self.commands_received = 0
        self.statuses_sent = 0
        self.sessions = 0
        self.stalls = 0
        self.missed_cycles = 0  # due cycles with motion under way but no command, all sessions
        self.last_command_received = False
        self.stop_received = False
        self.stop_packets_received = 0
        self.commands_while_not_ready = 0
        # Per command taken for its slot: arrival minus the send time of the status it answers [s]
        # (packets are read as they arrive, between ticks too); and commands that came after
        # their slot had passed (MOTN-603 unless a later one fills it).
        self.command_latency_s: list[float] = []
        self.commands_too_late = 0
        # (sequence, arrival minus its status's send time [s]) of each command that came after
        # an alarm had stopped the commanding (not counted above: no slot takes it).
        self.commands_after_alarm: list[tuple[int, float]] = []
        self.capability_request_ids: list[int] = []
        self.packet_log: list[int] = []  # the type of every client packet parsed, in order
        self._q = self._settled(np.deg2rad(np.array(self.config.q_init_deg, float)))
        self._v = np.zeros(self._n)
        self._a = np.zeros(self._n)
        self._reset_session()

    # ----------------------------------------------------------------- public

    @property
    def port(self) -> int:
        return self._port

    @property
    def address(self) -> tuple[str, int]:
        return (self.config.host, self.port)

    def joint_positions_rad(self) -> FloatArray:
        with self._lock:
            return self._q.copy()

    def set_joint_positions_rad(self, q_rad: FloatArray) -> None:
        """Puts the arm at ``q_rad`` (a completed RMI setup move); refused while streaming."""
        with self._lock:
            if self._active:
                raise RuntimeError("setup move refused: a Stream Motion session is active")
            self._q = self._settled(np.asarray(q_rad, dtype=np.float64).reshape(self._n))

    def launch_program(self) -> None:
        """The STREAM_MOTN teach-pendant program is running and waits at IBGN."""
        self.program_running = True

    def alarm_codes(self) -> list[str]:
        with self._lock:
            return [a.code for a in self.alarms]

    def _serve(self) -> None:
        self.serve_forever()

    def serve_forever(self, duration_s: float | None = None) -> None:
        """Runs the 8 ms tick loop until :meth:`close` (or ``duration_s``).

        A real controller never runs late. When this thread does (GIL, CPU load), its clock
        pauses instead of catching up with a burst of statuses that no client could answer in
        time: a tick more than one cycle late re-bases the schedule (counted in ``stalls``).
        """
        t_end = None if duration_s is None else time.monotonic() + duration_s
        t_tick = time.monotonic()
        while not self._stop.is_set():
            t_tick += self.cycle_s
            if t_end is not None and t_tick > t_end:
                return
            now = time.monotonic()
            if now < t_tick:
                if not self._wait_reading(t_tick):
                    return
            elif now - t_tick > self.cycle_s:
                self.stalls += 1
                t_tick = now
            with self._lock:
                self._drain()
                self._tick()

    def _wait_reading(self, t_until: float) -> bool:
        """Handles packets as they arrive until ``t_until`` (so that a command's arrival time
        is known to well under a cycle); False once the socket is closed."""
        while (left := t_until - time.monotonic()) > 0:
            try:
                ready, _, _ = select.select([self._sock], [], [], left)
            except (OSError, ValueError):
                return False
            if ready:
                with self._lock:
                    self._drain()
        return True

    # ----------------------------------------------------------------- session state

    def _reset_session(self) -> None:
        self._peer: tuple[str, int] | None = None
        self._seq = 0
        self._t_start = 0.0
        self._commands: dict[int, FloatArray] = {}
        self._status_sent_s: dict[int, float] = {}  # sequence -> when its status went out
        self._last_seq_flagged: int | None = None
        self._active = False
        self._accepting = False  # commands expected (no alarm, no last command yet)
        self._ended_at: float | None = None
        self._coast_until: float | None = None
        self._missed = 0
        self._robot_status = 0
        self._motion_started = False
        self._held: bytes | None = None
        self._late: list[tuple[int, bytes]] = []
        self._error_injected = False
        self._estop_injected = False
        self._session_version = self.config.protocol_version
        self._force_configured = False
        self._stops_lost = 0

    @staticmethod
    def _settled(q_rad: FloatArray) -> FloatArray:
        """A resting arm's angles as the f32 status reports them, so that the client's first
        command (built from the status) starts exactly where the arm is."""
        out: FloatArray = np.deg2rad(np.rad2deg(q_rad).astype(np.float32).astype(np.float64))
        return out

    def _alarm(self, code: str, message: str) -> None:
        self.alarms.append(Alarm(code, message, time.monotonic() - self._t_start))
        self._robot_status |= pk.RobotStatusBits.IN_ERROR
        self._end_commanding()

    def _end_commanding(self) -> None:
        self._accepting = False
        if self._ended_at is None:
            self._ended_at = time.monotonic()

    # ----------------------------------------------------------------- incoming

    def _drain(self) -> None:
        while True:
            try:
                data, addr = self._sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            try:
                pkt = pk.decode_client_packet(data)
            except pk.PacketError:
                continue  # the real controller ignores what it cannot parse
            self.packet_log.append(pk.packet_type_of(data))
            self._handle(pkt, addr)

    def _reply(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            self._sock.sendto(data, addr)
        except OSError:
            pass  # the client is gone; a controller does not care

    def _handle(self, pkt: pk.ClientPacket, addr: tuple[str, int]) -> None:
        ver = self.config.protocol_version
        if isinstance(pkt, pk.CapabilityPacket):
            self.capability_request_ids.append(pkt.id)
            if pkt.packet_type == pk.PacketType.SET_CAPABILITY and not self._active:
                self.start_move = max(1, min(9, pkt.start_move))
            reply = pk.CapabilityPacket(
                pkt.packet_type,
                pkt.id,
                sampling_rate=round(self.cycle_s * 1000),
                start_move=self.start_move,
                available_version=ver,
                rob_status_use_tcp=1,
                version_no=ver,
            )
            self._reply(reply.to_bytes(), addr)
        elif isinstance(pkt, pk.ThresholdRequest):
            self._reply(self._threshold(pkt).to_bytes(), addr)
        elif isinstance(pkt, pk.StartPacket):
            if (
                self._active
                or not self.program_running
                or not pk.PROTOCOL_VERSION <= pkt.version_no <= ver
            ):
                return
            self._reset_session()
            self._session_version = pkt.version_no
            self._peer, self._active, self._accepting = addr, True, True
            self._t_start = time.monotonic()
            self._q = self._settled(self._q)
            self._v, self._a = np.zeros(self._n), np.zeros(self._n)
            self.sessions += 1
        elif isinstance(pkt, pk.StopPacket):
            if self._active and addr == self._peer:
                if self._stops_lost < self.config.faults.stop_loss:
                    self._stops_lost += 1
                else:
                    self.stop_received = True
                    self._active = False
        elif isinstance(pkt, pk.CommandPacket):
            if not (self._active and addr == self._peer and self._accepting):
                t_sent = self._status_sent_s.get(pkt.sequence_no)
                if self._active and addr == self._peer and self.alarms and t_sent is not None:
                    # A command that came after an alarm had ended the commanding: how late it
                    # was tells a MOTN-603 from a late reply from one never sent.
                    self.commands_after_alarm.append((pkt.sequence_no, time.monotonic() - t_sent))
                return
            if not self._ready(time.monotonic()):
                self.commands_while_not_ready += 1
                return
            if self._rng.random() < self.config.faults.command_loss:
                return
            self.commands_received += 1
            due_passed = pkt.sequence_no <= self._seq - self.start_move
            if pkt.sequence_no in self._commands or due_passed or pkt.sequence_no > self._seq:
                self.commands_too_late += int(due_passed)
                return  # duplicate, too late for its slot, or answering no status sent
            t_sent = self._status_sent_s.get(pkt.sequence_no)
            if t_sent is not None:
                self.command_latency_s.append(time.monotonic() - t_sent)
            self._commands[pkt.sequence_no] = self._command_to_q(pkt)
            if pkt.is_last_command:
                self._last_seq_flagged = pkt.sequence_no
                self.last_command_received = True
        elif isinstance(pkt, pk.ForceSensorConfigPacket):
            if pkt.version_no < pk.FORCE_PROTOCOL_VERSION or ver < pk.FORCE_PROTOCOL_VERSION:
                self._alarm("HOST-380", f"force configuration at version {pkt.version_no}")
            elif self._active and addr == self._peer:
                self._force_configured = True
        if isinstance(pkt, pk.StopPacket):
            self.stop_packets_received += 1

    def _threshold(self, req: pk.ThresholdRequest) -> pk.ThresholdResponse:
        i = req.axis_number - 1
        table = {
            pk.ThresholdType.VELOCITY: self.limits.joints.velocity,
            pk.ThresholdType.ACCELERATION: self.limits.joints.acceleration,
            pk.ThresholdType.JERK: self.limits.joints.jerk,
        }.get(pk.ThresholdType(req.threshold_type), self.limits.joints.velocity)
        value = float(np.rad2deg(table[i])) if 0 <= i < self._n else 0.0
        # Constant tables: crx10ia_l.yaml gives one value per joint, with no payload dependence.
        entries = np.full(pk.THRESHOLD_TABLE_LEN, value)
        return pk.ThresholdResponse(
            axis_number=req.axis_number,
            threshold_type=req.threshold_type,
            max_cartesian_speed=round(self.limits.tcp_speed_m_s * 1000),
            interval=5,
            no_payload=entries,
            full_payload=entries,
            version_no=self.config.protocol_version,
        )

    def _command_to_q(self, pkt: pk.CommandPacket) -> FloatArray:
        if pkt.data_style == pk.JOINT_DATA_STYLE:
            return joints_rad(pkt.command_pos[: self._n])
        T_wire = xyzwpr_to_pose(pkt.command_pos[:6])
        T_base_tool = (
            self.config.T_userframe_base.inverse() @ T_wire @ self.config.T_tool_utool.inverse()
        )
        seed = self._q if not self._commands else self._commands[max(self._commands)]
        # Tolerances 1e-11 m/rad: IK noise would otherwise show up as jerk (a 1e-7 rad error
        # is 0.8 rad/s^3 through the third difference at 8 ms).
        ik = solve_ik(self.chain, T_base_tool, seed, tol_position_m=1e-11, tol_rotation_rad=1e-11)
        return ik.q if ik.converged else np.full(self._n, np.nan)

    # ----------------------------------------------------------------- the cycle

    def _tick(self) -> None:
        if not self._active:
            return
        now = time.monotonic()
        t = now - self._t_start
        f = self.config.faults
        if f.estop_at_s is not None and t >= f.estop_at_s and not self._estop_injected:
            self._estop_injected = True
            self._robot_status |= pk.RobotStatusBits.E_STOPPED
            self._v, self._a = np.zeros(self._n), np.zeros(self._n)
            self._coast_until = None
            self._alarm("SRVO-001", "e-stop (injected)")
        if f.error_at_s is not None and t >= f.error_at_s and not self._error_injected:
            self._error_injected = True
            self._alarm("FAKE-ERROR", "error bit (injected)")
            self._start_coast(now, 0.0)
        if self._ended_at is not None and now - self._ended_at > self.config.linger_s:
            self._active = False
            return
        self._seq += 1
        self._execute(now)
        self._status_sent_s[self._seq] = now
        self._status_sent_s.pop(self._seq - 64, None)
        self._send_status(now)

    def _ready(self, now: float) -> bool:
        """The controller takes commands (status bit 0) at ``now`` (fault injection aside)."""
        f = self.config.faults
        t = now - self._t_start
        if t < f.ready_after_s:
            return False
        d = f.ready_drop_s
        return d is None or not d[0] <= t < d[1]

    def _start_coast(self, now: float, duration_s: float) -> None:
        self._coast_until = now + duration_s
        self._a = np.zeros(self._n)

    def _execute(self, now: float) -> None:
        if self._coast_until is not None:
            if now < self._coast_until:
                self._q = self._q + self._v * self.cycle_s
            else:
                self._v, self._coast_until = np.zeros(self._n), None
            return
        if not self._accepting or not self._ready(now):
            return
        due = self._seq - self.start_move
        if due < 1:
            return
        q_new = self._commands.pop(due, None)
        if q_new is None:
            self._missed += 1
            self.missed_cycles += int(self._motion_started)
            if self._motion_started and self._missed > self.config.missed_commands_allowed:
                self._alarm("MOTN-603", f"next command not received (sequence {due})")
                self._start_coast(now, self.config.coast_s)
                self._q = self._q + self._v * self.cycle_s
            elif self._motion_started:
                self._q = self._q + self._v * self.cycle_s
            return
        self._missed = 0
        self._motion_started = True
        self._check_and_move(q_new)
        if self._last_seq_flagged is not None and due >= self._last_seq_flagged:
            self._end_commanding()

    def _check_and_move(self, q_new: FloatArray) -> None:
        dt = self.cycle_s
        if not np.all(np.isfinite(q_new)):
            self._alarm("FAKE-IK", "Cartesian command out of reach")
            return
        spec = self.chain.spec
        if np.any(q_new < spec.lower_rad) or np.any(q_new > spec.upper_rad):
            self._alarm("MOTN-017", f"joint position limit: {np.round(joints_deg(q_new), 3)}")
            return
        v = (q_new - self._q) / dt
        a = (v - self._v) / dt
        j = (a - self._a) / dt
        lim = self.limits.joints
        checks = (
            ("MOTN-609", "velocity", v, lim.velocity),
            ("MOTN-610", "acceleration", a, lim.acceleration),
            ("MOTN-611", "jerk", j, lim.jerk),
        )
        for code, what, value, limit in checks:
            over = np.abs(value) > limit
            if np.any(over):
                i = int(np.argmax(np.abs(value) / limit))
                self._alarm(
                    code,
                    f"J{i + 1} {what} {np.rad2deg(value[i]):.3f} exceeds {np.rad2deg(limit[i]):.3f}"
                    " (deg units)",
                )
                self._v, self._a = np.zeros(self._n), np.zeros(self._n)
                return
        tcp = np.linalg.norm(self.chain.fk(q_new).position_m - self.chain.fk(self._q).position_m)
        if tcp / dt > self.limits.tcp_speed_m_s:
            self._alarm("SYST-323", f"TCP speed {tcp / dt * 1000:.1f} mm/s over the cap")
            self._v, self._a = np.zeros(self._n), np.zeros(self._n)
            return
        self._q, self._v, self._a = q_new, v, a
        self.executed_deg.append(joints_deg(q_new))

    def _status(self, now: float) -> pk.StatusPacket:
        T = self.chain.fk(self._q)
        T_wire = self.config.T_userframe_base @ T @ self.config.T_tool_utool
        pos = np.zeros(pk.N_AXES)
        pos[:6] = pose_to_xyzwpr(T_wire)
        joints = np.zeros(pk.N_AXES)
        joints[: self._n] = joints_deg(self._q)
        bits = pk.StatusBits.SYSTEM_READY
        if self._accepting and self._ready(now):
            bits |= pk.StatusBits.WAITING_FOR_COMMAND
        if self._motion_started and np.any(self._v != 0):
            bits |= pk.StatusBits.IN_MOTION
        force = None
        lost_at = self.config.faults.force_lost_at_s
        force_lost = lost_at is not None and now - self._t_start >= lost_at
        if self.config.force_in_status and self._force_configured and not force_lost:
            model = self.config.wrench_model
            force = model(T) if model is not None else np.zeros(6)
        return pk.StatusPacket(
            sequence_no=self._seq,
            status=int(bits),
            robot_status=int(self._robot_status),
            contact_stop_status=0,
            time_stamp_ms=int((now - self._t_start) * 1000) & 0xFFFFFFFF,
            position=pos,
            joint_angle_deg=joints,
            current=np.zeros(pk.N_AXES),
            force=force,
            fs_type=pk.ForceSensorType.EMBEDDED if force is not None else None,
            version_no=self._session_version,
        )

    def _send_status(self, now: float) -> None:
        assert self._peer is not None
        data = self._status(now).to_bytes()
        for seq_due, late in [x for x in self._late if x[0] <= self._seq]:
            self._out(late)
            self._late.remove((seq_due, late))
        f, r = self.config.faults, self._rng.random
        b = f.blackout_s
        if b is not None and b[0] <= now - self._t_start < b[1]:
            return
        if r() < f.status_loss:
            pass
        elif r() < f.status_late:
            self._late.append((self._seq + f.status_late_cycles, data))
        elif r() < f.status_reorder and self._held is None:
            self._held = data
            return
        elif r() < f.status_truncated:
            self._out(data[: len(data) // 2])
        elif r() < f.status_malformed:
            self._out(b"\xde\xad\xbe\xef" + data[4:])
        else:
            self._out(data)
            if r() < f.status_duplicate:
                self._out(data)
        if self._held is not None:
            self._out(self._held)
            self._held = None

    def _out(self, data: bytes) -> None:
        assert self._peer is not None
        try:
            self._sock.sendto(data, self._peer)
            self.statuses_sent += 1
        except OSError:
            pass
