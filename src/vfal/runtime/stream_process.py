"""The Stream Motion client in a child process, offered to the control loop as a ``RobotMotion``.

Why: in one process the client's receive thread, which must answer every 8 ms status with a
command, shares the interpreter lock with the control loop, the vision worker and the F/T
thread; a long controller step delays the reply (``runtime.streaming: thread``). Here the
:class:`~vfal.drivers.fanuc.stream_motion.client.StreamMotionClient` runs unchanged in a child
process (``runtime.streaming: process``), with its own interpreter lock, scheduling and garbage
collector; the parent sees :class:`StreamMotionProcess`, which has the client's interface.

Exchange (one ``multiprocessing.shared_memory`` segment; each block has one writer; nothing is
pickled per cycle)::

    command  parent -> child   seq, the target pose (position 3, rotation 9), twist (6) and the
                               write's time, f64
    state    child -> parent   seq, the status count, the client's counters, the commands taken,
                               tool_state() (time, position 3, rotation 9, twist 6) and the
                               measured joints (n), f64 / u64
    fault    child -> parent   the client's fault text (written once: text, then its length)
    forces   child -> parent   a ring of FORCE_RING_SAMPLES (time, 6 f64) and a write count

The command and state blocks are seqlocks: the writer makes ``seq`` odd, writes the payload
and makes it even; the reader copies the payload and keeps the copy only if ``seq`` was even
and unchanged around it (else it reads again, for at most SEQLOCK_READ_TIMEOUT_S). Each field
is written by ``struct.pack_into`` as a plain store; the readers rely on stores becoming
visible in program order, which x86-64 (TSO) guarantees (a weakly ordered CPU, such as ARM,
would need memory barriers that Python does not offer). Floats are copied as their 8 bytes, so
a pose and a twist arrive bit for bit.

The child is started with the ``spawn`` method (the parent has threads running: a fork would
copy their locks in whatever state they are). Threads of the child: the client's
``stream-motion-rx`` (the replies), ``stream-motion-cmd`` (woken by a semaphore the parent
releases after each command; it passes the newest command to ``client.command``, which runs
the IK there) and ``stream-motion-pub`` (after each status, copies the client's state into the
state block; with ``gc: idle`` it also runs the child's generation-0 collections, after the
publication, when the next status is at least the collector's slack away). Its main thread
answers the parent's few control messages over a pipe (connect, start, stop, close: pickled, a
handful per session).

Failures: an exception of the client's connect or start in the child is raised in the parent
with its type and message. A child that ends mid-session (killed, crashed) is a ``fault`` on the
parent's next read of it (the real-time loop reads it every cycle): the controller then gets no
further command, raises MOTN-603 and stops the arm, as it does when a whole one-process session
dies. The child ignores SIGINT (a terminal's Ctrl-C reaches it too: the parent brakes and then
stops it). A parent that ends leaves the child's pipe at end of file: the child stops the client
(brake, ``is_last_command``, stop packet) and exits. A non-finite target is refused in the
parent (counted in ``rejected_targets``) and never written to the shared memory.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import signal
import struct
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from multiprocessing.connection import Connection, wait
from multiprocessing.shared_memory import SharedMemory
from multiprocessing.synchronize import Semaphore
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vfal.drivers.fanuc.stream_motion import packets as pk
from vfal.drivers.fanuc.stream_motion.client import (
    STOP_LINGER_S,
    ForceSample,
    StreamMotionClient,
    StreamMotionConfig,
    StreamMotionError,
    StreamStats,
)
from vfal.drivers.fanuc.stream_motion.limits import StreamLimits
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.interfaces import ToolState
from vfal.kinematics import Chain
from vfal.runtime.layout import GcMode, IdleCollector, Priority, apply_scheduling
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]

SPAWN_TIMEOUT_S = 120.0
"""Longest wait for the child to import the project and say ready [s] (about 2 s on this 2-core
machine with both cores busy; the bound only keeps a broken start from hanging the session)."""

REPLY_SLACK_S = 5.0
"""Added to the client's own worst case (its reply timeouts and retries) when the parent waits
for the child's answer to connect, start or stop [s]: the child's scheduling under load."""

SEQLOCK_READ_TIMEOUT_S = 0.002
"""A reader that finds a block mid-write for this long keeps its previous copy [s]: a write is a
few microseconds, so only a writer that died mid-write leaves one (its death is the fault)."""

FORCE_RING_SAMPLES = 1024
"""Force samples the ring holds (8 s at 125 Hz), as the client's own buffer."""

FAULT_TEXT_BYTES = 1024
"""Room for the fault's text [bytes, UTF-8]; a longer one is cut."""

HOP_SAMPLES = 100_000
"""Hop times the child keeps per kind for the session's summary (13 min at 125 Hz)."""

COMMAND_WAIT_S = 0.05
"""The child's command thread wakes at least this often to see whether it should end [s]."""

PUBLISH_WAIT_S = 0.05
"""The child's publisher waits this long for a status before it looks again [s]."""

_COUNTERS = tuple(f.name for f in fields(StreamStats) if f.name != "faults")
"""StreamStats' integer counters, in the order the state block holds them."""

_U64 = struct.Struct("<Q")
_TOOL_F64 = 1 + 3 + 9 + 6  # time, position, rotation, twist
_CMD_F64 = 3 + 9 + 6 + 1  # position, rotation, twist, the write's time.monotonic() [s]
_FORCE = struct.Struct("<7d")  # time [s], force (6) [N, N m]


@dataclass(frozen=True)
class ChildLayout:
    """How the child process shares the host (the cell's ``runtime`` section, see
    :mod:`vfal.runtime.layout`); the child applies it to itself before any of its threads
    starts.

    Attributes:
        priority: ``normal``, ``nice`` or ``fifo``.
        fifo_priority: SCHED_FIFO priority [1, 99].
        nice: Nice value [-20, 19].
        cpus: CPUs the child may run on (None: all).
        gc: ``idle``: setup objects frozen, automatic collection off, generation 0 collected
            by the publisher after a status; ``auto``: CPython's own.
        switch_interval_s: The child's interpreter switch interval [s].
    """

    priority: Priority = "normal"
    fifo_priority: int = 50
    nice: int = -10
    cpus: tuple[int, ...] | None = None
    gc: GcMode = "auto"
    switch_interval_s: float = 0.0005


@dataclass(frozen=True)
class ChildView:
    """What the child's client itself holds (for checks that the exchange is exact).

    Attributes:
        statuses: The client's status count when read.
        tool_state: The client's own ``tool_state()``.
        last_command: The last (pose, twist) the child passed to ``client.command``.
    """

    statuses: int
    tool_state: ToolState | None
    last_command: tuple[Pose, FloatArray] | None


class _Segment:
    """Offsets of the blocks in the shared segment for an arm of ``n`` joints."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.cmd_seq = 0
        self.cmd_data = 8
        self.cmd_struct = struct.Struct(f"<{_CMD_F64}d")
        state = _align(self.cmd_data + self.cmd_struct.size)
        self.state_seq = state
        # statuses, commands taken, the counters; then tool_state and the joints.
        self.state_ints = struct.Struct(f"<{2 + len(_COUNTERS)}Q")
        self.state_floats = struct.Struct(f"<{_TOOL_F64 + n}d")
        self.state_data = state + 8
        self.state_floats_at = self.state_data + self.state_ints.size
        fault = _align(self.state_floats_at + self.state_floats.size)
        self.fault_len = fault
        self.fault_text = fault + 8
        ring = _align(self.fault_text + FAULT_TEXT_BYTES)
        self.ring_count = ring
        self.ring_data = ring + 8
        self.size = self.ring_data + FORCE_RING_SAMPLES * _FORCE.size


def _buffer(shm: SharedMemory) -> memoryview:
    buf = shm.buf
    assert buf is not None  # None only after close()
    return buf


def _align(offset: int, to: int = 64) -> int:
    """The next multiple of ``to`` (a cache line: the two writers never share one)."""
    return (offset + to - 1) // to * to


def _read_u64(buf: memoryview, at: int) -> int:
    return int(_U64.unpack_from(buf, at)[0])


def _write_u64(buf: memoryview, at: int, value: int) -> None:
    _U64.pack_into(buf, at, value)


class Command(NamedTuple):
    """A command block's content: ``seq`` (2, 4, ... per write), the target, the terminal twist
    (6,) [m/s, rad/s] and when it was written (``time.monotonic()``, system-wide) [s]."""

    seq: int
    T_base_tool_target: Pose
    twist_base_tool_terminal: FloatArray
    written_s: float


def write_command(
    buf: memoryview, seg: _Segment, pose: Pose, twist: FloatArray, written_s: float
) -> int:
    """Writes (pose, twist, written_s) into the command block (the parent's side); returns its
    seq."""
    seq = _read_u64(buf, seg.cmd_seq)
    _write_u64(buf, seg.cmd_seq, seq + 1)
    seg.cmd_struct.pack_into(
        buf, seg.cmd_data, *pose.position_m, *pose.rotation.reshape(-1), *twist, written_s
    )
    _write_u64(buf, seg.cmd_seq, seq + 2)
    return seq + 2


def read_command(buf: memoryview, seg: _Segment) -> Command | None:
    """The command block, bit for bit; None if it stayed mid-write."""
    got = _seqlock_read(buf, seg.cmd_seq, lambda: seg.cmd_struct.unpack_from(buf, seg.cmd_data))
    if got is None:
        return None
    seq, v = got
    a = np.array(v, dtype=np.float64)
    pose = Pose(a[0:3].copy(), a[3:12].reshape(3, 3).copy())
    return Command(seq, pose, a[12:18].copy(), float(a[18]))


def _seqlock_read(buf: memoryview, at: int, copy: Any) -> tuple[int, Any] | None:
    """``copy()`` of a seqlock block whose counter is at ``at``, with the counter."""
    deadline = time.monotonic() + SEQLOCK_READ_TIMEOUT_S
    while True:
        s1 = _read_u64(buf, at)
        if not s1 & 1:
            v = copy()
            if _read_u64(buf, at) == s1:
                return s1, v
        if time.monotonic() > deadline:
            return None
        time.sleep(0)


@dataclass
class _State:
    """A copy of the state block."""

    statuses: int
    commands_taken: int
    counters: tuple[int, ...]
    tool_state: ToolState | None
    q_rad: FloatArray | None


def _write_state(
    buf: memoryview, seg: _Segment, client: StreamMotionClient, taken: int
) -> tuple[int, ToolState]:
    """The child's publication of the client's state (after a status); returns the status
    count and the tool state written."""
    while True:
        n = client.stats.statuses
        ts = client.tool_state()
        q = client.joint_positions_rad()
        if client.stats.statuses == n:
            break  # a status came in between: read the pair again, from one status
    st = client.stats
    seq = _read_u64(buf, seg.state_seq)
    _write_u64(buf, seg.state_seq, seq + 1)
    seg.state_ints.pack_into(buf, seg.state_data, n, taken, *(getattr(st, c) for c in _COUNTERS))
    T = ts.T_base_tool
    seg.state_floats.pack_into(
        buf,
        seg.state_floats_at,
        ts.time_s,
        *T.position_m,
        *T.rotation.reshape(-1),
        *ts.twist_base_tool,
        *q,
    )
    _write_u64(buf, seg.state_seq, seq + 2)
    return n, ts


def _read_state(buf: memoryview, seg: _Segment) -> _State | None:
    def copy() -> tuple[tuple[int, ...], tuple[float, ...]]:
        return (
            seg.state_ints.unpack_from(buf, seg.state_data),
            seg.state_floats.unpack_from(buf, seg.state_floats_at),
        )

    got = _seqlock_read(buf, seg.state_seq, copy)
    if got is None:
        return None
    ints, floats = got[1]
    if ints[0] == 0:
        return _State(0, ints[1], ints[2:], None, None)
    f = np.array(floats, dtype=np.float64)
    T = Pose(f[1:4].copy(), f[4:13].reshape(3, 3).copy())
    ts = ToolState(float(f[0]), T, f[13:19].copy())
    return _State(ints[0], ints[1], ints[2:], ts, f[19 : 19 + seg.n].copy())


def _write_fault(buf: memoryview, seg: _Segment, text: str) -> None:
    data = text.encode("utf-8")[:FAULT_TEXT_BYTES]
    buf[seg.fault_text : seg.fault_text + len(data)] = data
    _write_u64(buf, seg.fault_len, len(data))  # after the text: a reader sees it whole


def _read_fault(buf: memoryview, seg: _Segment) -> str | None:
    n = _read_u64(buf, seg.fault_len)
    if n == 0:
        return None
    return bytes(buf[seg.fault_text : seg.fault_text + n]).decode("utf-8", "replace")


def _write_forces(buf: memoryview, seg: _Segment, samples: Sequence[ForceSample]) -> None:
    count = _read_u64(buf, seg.ring_count)
    for s in samples:
        at = seg.ring_data + (count % FORCE_RING_SAMPLES) * _FORCE.size
        _FORCE.pack_into(buf, at, s.time_s, *s.force)
        count += 1
        _write_u64(buf, seg.ring_count, count)  # after the sample: a reader sees it whole


def _read_forces(buf: memoryview, seg: _Segment, start: int) -> tuple[list[ForceSample], int]:
    """Samples from write count ``start`` on, oldest first, and the count to read from next.
    Samples the writer may have overwritten while they were read are dropped (as the client's
    own full buffer drops its oldest)."""
    end = _read_u64(buf, seg.ring_count)
    first = max(start, end - FORCE_RING_SAMPLES)
    raw = []
    for i in range(first, end):
        at = seg.ring_data + (i % FORCE_RING_SAMPLES) * _FORCE.size
        raw.append((i, _FORCE.unpack_from(buf, at)))
    safe_from = _read_u64(buf, seg.ring_count) - FORCE_RING_SAMPLES
    out = [ForceSample(v[0], np.array(v[1:], dtype=np.float64)) for i, v in raw if i >= safe_from]
    return out, end


# ---------------------------------------------------------------------------------- the child


class _Child:
    """The child's side: the client, its command and publisher threads (module docstring)."""

    def __init__(
        self,
        shm: SharedMemory,
        seg: _Segment,
        wake: Semaphore,
        client: StreamMotionClient,
        collector: IdleCollector | None,
    ) -> None:
        self.buf = _buffer(shm)
        self.seg = seg
        self.wake = wake
        self.client = client
        self.collector = collector
        self.taken = 0
        self.last_command: tuple[Pose, FloatArray] | None = None
        self.end = threading.Event()
        self.take_commands = True
        self.threads: list[threading.Thread] = []
        # The hop's cost, per command and per status [s] (HOP_SAMPLES at most each).
        self.pickup_s: list[float] = []
        self.ik_s: list[float] = []
        self.publish_s: list[float] = []

    def hops(self) -> dict[str, dict[str, float]]:
        """p50 / p99 / max [ms] and counts of: ``command_pickup`` (the parent's write to the
        child's ``client.command`` call), ``command_ik`` (that call, its IK), ``state_publish``
        (a status's receipt to the end of its publication)."""
        out = {}
        for name, v in (
            ("command_pickup", self.pickup_s),
            ("command_ik", self.ik_s),
            ("state_publish", self.publish_s),
        ):
            a = np.asarray(v) * 1e3
            out[name] = {
                "count": float(a.size),
                "p50_ms": float(np.percentile(a, 50)) if a.size else 0.0,
                "p99_ms": float(np.percentile(a, 99)) if a.size else 0.0,
                "max_ms": float(a.max()) if a.size else 0.0,
            }
        return out

    def start_threads(self) -> None:
        for target, name in (
            (self._commands, "stream-motion-cmd"),
            (self._publish, "stream-motion-pub"),
        ):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self.threads.append(t)

    def _commands(self) -> None:
        seen = 0
        while not self.end.is_set():
            self.wake.acquire(timeout=COMMAND_WAIT_S)
            got = read_command(self.buf, self.seg)
            if got is None or got.seq == seen or not self.take_commands:
                continue
            t_pick = time.monotonic()
            self.client.command(got.T_base_tool_target, got.twist_base_tool_terminal)
            if len(self.ik_s) < HOP_SAMPLES:
                self.pickup_s.append(t_pick - got.written_s)
                self.ik_s.append(time.monotonic() - t_pick)
            seen = got.seq
            self.last_command = (got.T_base_tool_target, got.twist_base_tool_terminal)
            self.taken = seen // 2

    def _publish(self) -> None:
        client = self.client
        published_fault = False
        last_n = -1
        while not self.end.is_set():
            client.wait_for_status(PUBLISH_WAIT_S)
            n, ts = _write_state(self.buf, self.seg, client, self.taken)
            if n != last_n and len(self.publish_s) < HOP_SAMPLES:
                self.publish_s.append(client.clock.now_s() - ts.time_s)
            last_n = n
            forces = client.take_force_samples()
            if forces:
                _write_forces(self.buf, self.seg, forces)
            if client.fault is not None and not published_fault:
                _write_fault(self.buf, self.seg, client.fault)
                published_fault = True
            if self.collector is not None:
                self.collector.idle(client.tool_state().time_s + client.control_period_s)

    def stop_threads(self) -> None:
        self.end.set()
        for t in self.threads:
            t.join(timeout=1.0)
        self.threads = []


def _picklable(e: BaseException) -> BaseException:
    """``e`` itself if it crosses the pipe, else a StreamMotionError naming it."""
    try:
        pickle.loads(pickle.dumps(e))
        return e
    except Exception:
        return StreamMotionError(f"{type(e).__name__}: {e}")


def _serve(
    conn: Connection,
    shm_name: str,
    wake: Semaphore,
    config: StreamMotionConfig,
    chain: Chain,
    origin_s: float,
    layout: ChildLayout,
) -> None:
    """The child process: apply the layout, then answer the parent's control messages."""
    # Ctrl-C in a terminal reaches the whole process group: the parent answers it with a braked
    # stop (RealtimeLoop.run), which needs this process streaming until the parent stops it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.setswitchinterval(layout.switch_interval_s)
    sched = apply_scheduling(
        layout.priority, fifo_priority=layout.fifo_priority, nice=layout.nice, cpus=layout.cpus
    )
    shm = SharedMemory(name=shm_name)
    seg = _Segment(chain.spec.n)
    client = StreamMotionClient(config, chain, MonotonicClock(origin_s=origin_s))
    collector = IdleCollector(client.clock) if layout.gc == "idle" else None
    child = _Child(shm, seg, wake, client, collector)
    conn.send(("ready", sched.notes))
    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                msg = "close"  # the parent is gone: stop the arm and end
            if msg == "connect":
                try:
                    client.connect()
                except Exception as e:
                    conn.send(("error", _picklable(e)))
                    continue
                conn.send(
                    (
                        "ok",
                        (
                            client.limits,
                            client.capability,
                            client.protocol_version,
                            client.control_period_s,
                        ),
                    )
                )
            elif msg == "start":
                if collector is not None:
                    # The setup's objects collected and frozen, automatic collection off,
                    # before the first status must be answered (a full collection takes tens
                    # of milliseconds under load: MOTN-603 at start_move 3).
                    collector.start()
                try:
                    client.start()
                except Exception as e:
                    conn.send(("error", _picklable(e)))
                    continue
                _write_state(child.buf, seg, client, 0)
                child.start_threads()
                conn.send(("ok", None))
            elif msg == "view":
                ts = client.tool_state() if client.stats.statuses else None
                conn.send(("ok", ChildView(client.stats.statuses, ts, child.last_command)))
            elif msg == "reset_force_sensor":
                client.reset_force_sensor()
                conn.send(("ok", None))
            elif msg == "stop":
                child.take_commands = False
                client.stop()
                child.stop_threads()
                _write_state(child.buf, seg, client, child.taken)
                if client.fault is not None and _read_fault(child.buf, seg) is None:
                    _write_fault(child.buf, seg, client.fault)
                conn.send(("ok", (client.stats, child.hops())))
            else:  # close, or the parent is gone
                if child.threads:
                    child.take_commands = False
                    client.stop()
                child.stop_threads()
                client.close()
                if collector is not None:
                    collector.stop()
                try:
                    conn.send(("ok", (client.stats, child.hops())))
                except OSError:
                    pass
                return
    finally:
        del child.buf
        shm.close()


# --------------------------------------------------------------------------------- the parent


class StreamMotionProcess:
    """The client in a child process (module docstring), with the client's interface:
    :class:`vfal.interfaces.RobotMotion` plus ``connect``, ``start``, ``stop``, ``close``,
    ``fault``, ``stats``, ``joint_positions_rad``, ``take_force_samples`` and
    ``wait_for_status``.

    Args:
        config: Where and how to stream (as the client's).
        chain: Arm kinematics with the project's tool (sent to the child once).
        clock: The session's clock; the child reads the same times (its ``origin_s``).
        layout: The child's scheduling and collector.
    """

    def __init__(
        self,
        config: StreamMotionConfig,
        chain: Chain,
        clock: MonotonicClock | None = None,
        layout: ChildLayout | None = None,
    ) -> None:
        self.config = config
        self.chain = chain
        self.clock = clock if clock is not None else MonotonicClock()
        self.layout = layout if layout is not None else ChildLayout()
        self.limits: StreamLimits | None = None
        self.capability: pk.CapabilityPacket | None = None
        self.protocol_version = pk.PROTOCOL_VERSION
        self.child_notes: list[str] = []
        """The child's scheduling notes (what the host refused)."""
        self.hops: dict[str, dict[str, float]] = {}
        """The exchange's cost as the child measured it (:meth:`_Child.hops`), after stop."""
        self._dt_s = chain.spec.cycle_s
        self._seg = _Segment(chain.spec.n)
        self._ctx = mp.get_context("spawn")  # no fork of a process with threads running
        self._shm: SharedMemory | None = None
        self._buf: memoryview | None = None
        self._proc: Any = None
        self._conn: Connection | None = None
        self._wake: Semaphore | None = None
        self._streaming = False  # between a successful start and stop/close
        self._fault: str | None = None
        self._final_stats: StreamStats | None = None
        self._rejected = 0
        self._faults: list[str] = []
        self._state: _State | None = None
        self._state_seq = -1
        self._force_next = 0
        self._closed = False

    # ----------------------------------------------------------------- RobotMotion interface

    @property
    def control_period_s(self) -> float:
        return self._dt_s

    def command(self, T_base_tool_target: Pose, twist_base_tool_terminal: FloatArray) -> None:
        """Hands the target to the child's client (its IK runs there); a non-finite or
        misshapen target is refused here and counted (``rejected_targets``), the previous one
        stays."""
        twist = np.asarray(twist_base_tool_terminal, dtype=np.float64).reshape(-1)
        if (
            not T_base_tool_target.is_finite()
            or twist.shape != (6,)
            or not np.all(np.isfinite(twist))
            or self._buf is None
            or self._wake is None
        ):
            self._rejected += 1
            return
        write_command(self._buf, self._seg, T_base_tool_target, twist, time.monotonic())
        self._wake.release()

    def tool_state(self) -> ToolState:
        """The child's client's ``tool_state()`` after its newest status, bit for bit."""
        st = self._read()
        if st is None or st.tool_state is None:
            raise StreamMotionError("no status received yet: call connect() and start() first")
        return st.tool_state

    # ----------------------------------------------------------------- extra accessors

    def joint_positions_rad(self) -> FloatArray:
        st = self._read()
        if st is None or st.q_rad is None:
            raise StreamMotionError("no status received yet")
        return st.q_rad.copy()

    @property
    def fault(self) -> str | None:
        """Why commanding stopped: the child's client's fault, or the child's end mid-session;
        None while healthy."""
        if self._fault is None and self._buf is not None:
            text = _read_fault(self._buf, self._seg)
            if text is not None:
                self._fault = text
            elif self._streaming and not self._proc.is_alive():
                self._fault = (
                    f"the Stream Motion process ended (exit code {self._proc.exitcode}) while "
                    "streaming: no command reaches the controller"
                )
                self._faults.append(self._fault)
        return self._fault

    @property
    def is_streaming(self) -> bool:
        return self._streaming and self.fault is None

    @property
    def stats(self) -> StreamStats:
        """The child's counters: live from the state block while streaming, the client's own
        after :meth:`stop`; ``rejected_targets`` includes the parent's refusals."""
        if self._final_stats is not None:
            s = StreamStats()
            for c in _COUNTERS:
                setattr(s, c, getattr(self._final_stats, c))
            s.faults = list(self._final_stats.faults)
        else:
            st = self._read()
            s = StreamStats()
            for c, v in zip(_COUNTERS, st.counters if st else (), strict=False):
                setattr(s, c, v)
            if (f := self.fault) is not None:
                s.faults = [f]
        s.rejected_targets += self._rejected
        s.faults += [f for f in self._faults if f not in s.faults]
        return s

    @property
    def pid(self) -> int | None:
        """The child's process id (None before :meth:`connect`)."""
        return None if self._proc is None else int(self._proc.pid)

    @property
    def commands_taken(self) -> int:
        """The number of the newest command the child has passed to its client, as of its
        newest status (commands are numbered 1, 2, ... as :meth:`command` writes them; of
        several written between two of the child's wake-ups only the newest is passed)."""
        st = self._read()
        return 0 if st is None else st.commands_taken

    def wait_for_status(self, timeout_s: float) -> bool:
        """Blocks until the child publishes a newer status; False on timeout."""
        st = self._read()
        n = 0 if st is None else st.statuses
        deadline = time.monotonic() + timeout_s
        poll_s = self._dt_s / 16.0  # 0.5 ms at 125 Hz: a fraction of a cycle
        while time.monotonic() < deadline:
            st = self._read()
            if st is not None and st.statuses > n:
                return True
            if self.fault is not None and not self._proc.is_alive():
                return False
            time.sleep(poll_s)
        return False

    def take_force_samples(self) -> list[ForceSample]:
        """Type-204 force samples received since the previous call, oldest first."""
        if self._buf is None:
            return []
        out, self._force_next = _read_forces(self._buf, self._seg, self._force_next)
        return out

    def reset_force_sensor(self) -> None:
        """Has the child send the type-205 packet with ``do_reset = 1``."""
        self._request("reset_force_sensor", REPLY_SLACK_S)

    def child_view(self) -> ChildView:
        """The child's client's own ``tool_state()`` and last command, over the control pipe
        (pickled: exact), to check the shared memory against."""
        view = self._request("view", REPLY_SLACK_S)
        assert isinstance(view, ChildView)
        return view

    # ----------------------------------------------------------------- session

    def connect(self) -> None:
        """Starts the child, which opens the socket and reads capability and limits; raises
        the client's exception (type and message) before any motion."""
        if self._proc is not None:
            raise StreamMotionError("connect() called twice")
        self._shm = SharedMemory(create=True, size=self._seg.size)
        self._buf = _buffer(self._shm)
        self._buf[:] = bytes(self._seg.size)
        self._wake = self._ctx.Semaphore(0)
        self._conn, child_conn = self._ctx.Pipe()
        self._proc = self._ctx.Process(
            target=_serve,
            args=(
                child_conn,
                self._shm.name,
                self._wake,
                self.config,
                self.chain,
                self.clock.origin_s,
                self.layout,
            ),
            name="vfal-stream-motion",
            daemon=True,
        )
        try:
            self._proc.start()
            child_conn.close()
            notes = self._receive("start-up", SPAWN_TIMEOUT_S)
            self.child_notes = list(notes)
            n = self.chain.spec.n
            queries = (2 + 3 * n) * self.config.query_retries * self.config.reply_timeout_s
            reply = self._request("connect", queries + REPLY_SLACK_S)
        except BaseException:
            self.close()
            raise
        self.limits, self.capability, self.protocol_version, self._dt_s = reply

    def start(self) -> None:
        """The child's client's start (stop packet, start packet, first status checked, force
        configuration); raises its exception before any motion."""
        if self._proc is None or self.limits is None:
            raise StreamMotionError("start() before connect()")
        c = self.config
        self._request("start", 2 * c.reply_timeout_s + c.ready_timeout_s + REPLY_SLACK_S)
        self._streaming = True

    def stop(self) -> None:
        """The child's client's stop (brake, ``is_last_command``, stop packets); its final
        counters become ``stats``. Never raises; returns at once if the child is gone."""
        if not self._streaming or self._final_stats is not None:
            return
        c = self.config
        bound_s = c.stop_timeout_s + 2.0 + 2.0 * STOP_LINGER_S + REPLY_SLACK_S
        try:
            self._final_stats, self.hops = self._request("stop", bound_s)
        except StreamMotionError as e:
            self._faults.append(str(e))
        self._read()  # the child's final publication, kept for reads after close()
        self.fault  # noqa: B018 (a fault the child published at its end is read now)
        self._streaming = False

    def close(self) -> None:
        """Ends the child (it stops the client if it still streams) and frees the segment."""
        if self._closed:
            return
        self._closed = True
        proc, conn = self._proc, self._conn
        if proc is not None and conn is not None:
            if proc.is_alive():
                try:
                    conn.send("close")
                    if conn.poll(STOP_LINGER_S + REPLY_SLACK_S):
                        kind, payload = conn.recv()
                        if kind == "ok" and self._final_stats is None:
                            self._final_stats, self.hops = payload
                except (EOFError, OSError):
                    pass  # it ended meanwhile
            proc.join(timeout=REPLY_SLACK_S)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=1.0)
        self._streaming = False
        if conn is not None:
            conn.close()
        if self._shm is not None:
            self._read()
            self._buf = None
            self._shm.close()
            self._shm.unlink()
            self._shm = None

    def __enter__(self) -> StreamMotionProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self.close()

    # ----------------------------------------------------------------- internals

    def _read(self) -> _State | None:
        """The newest state block (the previous copy while it is mid-write)."""
        buf = self._buf
        if buf is None:
            return self._state
        if _read_u64(buf, self._seg.state_seq) != self._state_seq:
            st = _read_state(buf, self._seg)
            if st is not None:
                self._state = st
                self._state_seq = _read_u64(buf, self._seg.state_seq)
        return self._state

    def _request(self, msg: str, timeout_s: float) -> Any:
        if self._conn is None or self._proc is None:
            raise StreamMotionError(f"{msg}: the Stream Motion process is not running")
        try:
            self._conn.send(msg)
        except OSError as e:
            raise StreamMotionError(f"{msg}: the Stream Motion process is gone ({e})") from e
        return self._receive(msg, timeout_s)

    def _receive(self, what: str, timeout_s: float) -> Any:
        """The child's answer; its exception raised here; an error if it ends or is silent."""
        assert self._conn is not None and self._proc is not None
        ready = wait([self._conn, self._proc.sentinel], timeout_s)
        if self._conn in ready:
            try:
                kind, payload = self._conn.recv()
            except (EOFError, OSError):
                kind, payload = "gone", None
            if kind == "error":
                assert isinstance(payload, BaseException)
                raise payload
            if kind in ("ok", "ready"):
                return payload
        if not ready:
            raise StreamMotionError(
                f"{what}: no answer from the Stream Motion process within {timeout_s:g} s"
            )
        self._proc.join(timeout=1.0)
        raise StreamMotionError(
            f"{what}: the Stream Motion process ended (exit code {self._proc.exitcode})"
        )
