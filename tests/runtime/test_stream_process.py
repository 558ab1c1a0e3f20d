"""The Stream Motion client in a child process (vfal.runtime.stream_process): the shared memory
carries targets and state bit for bit, the child's errors are raised in the parent with their
type and message, and its death is a fault; the sessions run against the fake controller on
127.0.0.1 (marked ``realtime``: they hold the 8 ms cycle)."""

from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import signal
import time
from collections.abc import Callable, Iterator
from multiprocessing.shared_memory import SharedMemory

import numpy as np
import pytest

from vfal.drivers.fakes.fanuc import FakeController, FakeControllerConfig, FaultInjection
from vfal.drivers.fanuc.stream_motion.client import (
    ControllerUnreachableError,
    ForceSample,
    ForceUnavailableError,
    ProtocolVersionError,
    RobotNotReadyError,
    StreamMotionClient,
    StreamMotionConfig,
    StreamMotionError,
)
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.interfaces import RobotMotion
from vfal.kinematics import Chain, load_crx10ia_l
from vfal.runtime.stream_process import (
    FORCE_RING_SAMPLES,
    SEQLOCK_READ_TIMEOUT_S,
    StreamMotionProcess,
    _read_forces,
    _Segment,
    _write_forces,
    read_command,
    write_command,
)
from vfal.spatial import Pose

DT = 0.008
# The protocol's longest command buffer (72 ms), as the other session tests: this 2-core machine
# is shared with other test processes.
TEST_START_MOVE = 9


@pytest.fixture(scope="module")
def chain() -> Chain:
    return Chain(load_crx10ia_l(), Pose.identity())


@pytest.fixture
def segment() -> Iterator[tuple[memoryview, _Segment]]:
    seg = _Segment(6)
    shm = SharedMemory(create=True, size=seg.size)
    assert shm.buf is not None
    shm.buf[:] = bytes(seg.size)
    try:
        yield shm.buf, seg
    finally:
        shm.close()
        shm.unlink()


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _awkward_floats(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random 64-bit patterns (every exponent, subnormals, -0.0) with the non-finite ones
    replaced: those are refused before they are written."""
    v = rng.integers(0, 2**63, size=n, dtype=np.uint64) * np.uint64(2)
    v |= rng.integers(0, 2, size=n, dtype=np.uint64)
    f = v.view(np.float64).copy()
    f[~np.isfinite(f)] = -0.0
    f[:3] = (5e-324, -0.0, np.nextafter(1.0, 2.0))  # the smallest subnormal, -0, 1 + ulp
    return f


def test_the_command_block_round_trips_bit_for_bit(segment: tuple[memoryview, _Segment]) -> None:
    buf, seg = segment
    rng = np.random.default_rng(0)
    for k in range(200):
        f = _awkward_floats(rng, 19)
        pose, twist = Pose(f[0:3].copy(), f[3:12].reshape(3, 3).copy()), f[12:18].copy()
        seq = write_command(buf, seg, pose, twist, float(f[18]))
        got = read_command(buf, seg)
        assert got is not None and got.seq == seq == 2 * (k + 1)
        assert _same_bits(got.T_base_tool_target.position_m, pose.position_m)
        assert _same_bits(got.T_base_tool_target.rotation, pose.rotation)
        assert _same_bits(got.twist_base_tool_terminal, twist)
        assert _same_bits(np.float64(got.written_s), f[18])


def test_a_block_left_mid_write_is_not_read(segment: tuple[memoryview, _Segment]) -> None:
    buf, seg = segment
    write_command(buf, seg, Pose.identity(), np.zeros(6), 0.0)
    buf[seg.cmd_seq] = 3  # an odd counter: a writer that died between its two counter writes
    t0 = time.monotonic()
    assert read_command(buf, seg) is None
    # Bounded: the reader gives up after its timeout (+ 50 ms for a descheduled test process).
    assert time.monotonic() - t0 < SEQLOCK_READ_TIMEOUT_S + 0.05


def test_the_force_ring_keeps_order_and_drops_the_oldest(
    segment: tuple[memoryview, _Segment],
) -> None:
    buf, seg = segment
    n = FORCE_RING_SAMPLES + 100
    samples = [ForceSample(0.008 * i, np.arange(6.0) + i) for i in range(n)]
    _write_forces(buf, seg, samples[:10])
    got, nxt = _read_forces(buf, seg, 0)
    assert [s.time_s for s in got] == [s.time_s for s in samples[:10]] and nxt == 10
    _write_forces(buf, seg, samples[10:])  # more than the ring holds before the next read
    got, nxt = _read_forces(buf, seg, nxt)
    assert nxt == n and len(got) == FORCE_RING_SAMPLES
    assert all(
        _same_bits(a.force, b.force)
        for a, b in zip(got, samples[-FORCE_RING_SAMPLES:], strict=True)
    )


# ------------------------------------------------------------------ against the fake


def _config(fake: FakeController, **kw: object) -> StreamMotionConfig:
    kw.setdefault("start_move", TEST_START_MOVE)
    return StreamMotionConfig(host="127.0.0.1", port=fake.port, **kw)  # type: ignore[arg-type]


def _circle(
    client: StreamMotionProcess,
    seconds: float,
    each_cycle: Callable[[int], None] = lambda _k: None,
) -> None:
    """A horizontal circle of 30 mm radius (period 2 s) at 125 Hz on a real clock."""
    T0 = client.tool_state().T_base_tool
    clock = MonotonicClock()
    t0 = clock.now_s()
    w = np.pi  # [rad/s]
    for k in range(round(seconds / DT)):
        t = k * DT
        p = T0.position_m + 0.03 * np.array([np.sin(w * t), 1.0 - np.cos(w * t), 0.0])
        v = 0.03 * w * np.array([np.cos(w * t), np.sin(w * t), 0.0, 0.0, 0.0, 0.0])
        client.command(Pose(p, T0.rotation), v)
        each_cycle(k)
        clock.sleep_until(t0 + (k + 1) * DT)


def _wait_until(predicate: Callable[[], bool], timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not predicate():
        time.sleep(0.002)
    return predicate()


def _children() -> list[str]:
    return [p.name for p in mp.active_children() if p.name == "vfal-stream-motion"]


@pytest.mark.realtime
def test_a_session_in_the_child_ends_with_is_last_command(chain: Chain) -> None:
    cfg = FakeControllerConfig(protocol_version=4, force_in_status=True)
    with FakeController(cfg) as fake:
        client = StreamMotionProcess(_config(fake, request_force=True), chain)
        assert isinstance(client, RobotMotion)
        client.connect()
        client.start()
        _circle(client, 2.0)
        forces = client.take_force_samples()
        client.stop()
        client.close()
        assert _wait_until(lambda: fake.stop_received)
        assert fake.last_command_received and fake.alarms == []
    assert client.fault is None and client.stats.faults == []
    st = client.stats
    # Half of the 250 cycles: the fake's clock pauses while this shared machine starves it
    # (as in tests/drivers/test_stream_session.py), but most statuses must have been answered.
    assert st.statuses > 125 and st.packets_sent >= st.statuses
    assert client.commands_taken > 125
    # One force sample per status (type 204), time-stamped on the session's clock.
    assert len(forces) > 125 and all(a.time_s < b.time_s for a, b in itertools.pairwise(forces))
    # The hop's cost as the child measured it: one entry per command taken and per status.
    assert client.hops["command_pickup"]["count"] == client.commands_taken
    assert client.hops["state_publish"]["count"] > 125
    assert _children() == []


@pytest.mark.realtime
def test_tool_state_and_commands_cross_bit_for_bit(chain: Chain) -> None:
    rng = np.random.default_rng(1)
    with FakeController() as fake:
        client = StreamMotionProcess(_config(fake), chain)
        client.connect()
        client.start()
        T0 = client.tool_state().T_base_tool
        sent: list[tuple[Pose, np.ndarray]] = []
        for k in range(5):
            # Reachable targets (within 0.1 mm of the start) whose low bits are random.
            p = T0.position_m + 1e-4 * (_awkward_floats(rng, 3) % 1.0)
            twist = _awkward_floats(rng, 6) % 1e-3
            sent.append((Pose(p, T0.rotation.copy()), twist))
            client.command(*sent[-1])
            assert _wait_until(lambda k=k: client.commands_taken == k + 1)  # type: ignore[misc]
            got = client.child_view().last_command
            assert got is not None
            assert _same_bits(got[0].position_m, sent[-1][0].position_m)
            assert _same_bits(got[0].rotation, sent[-1][0].rotation)
            assert _same_bits(got[1], twist)
        # A bad value never crosses: refused here, the child keeps the previous target.
        bad = Pose(np.array([np.nan, 0.0, 0.0]), np.eye(3))
        client.command(bad, np.zeros(6))
        client.command(T0, np.array([0.0, np.inf, 0.0, 0.0, 0.0, 0.0]))
        assert client.stats.rejected_targets == 2
        time.sleep(5 * DT)  # several statuses: a command that crossed would show by now
        assert client.commands_taken == 5
        client.stop()  # at rest: no status changes the state from here on
        view = client.child_view()
        mine = client.tool_state()
        client.close()
        assert fake.alarms == []
    assert view.tool_state is not None and view.statuses == client.stats.statuses
    assert mine.time_s == view.tool_state.time_s
    assert _same_bits(mine.T_base_tool.position_m, view.tool_state.T_base_tool.position_m)
    assert _same_bits(mine.T_base_tool.rotation, view.tool_state.T_base_tool.rotation)
    assert _same_bits(mine.twist_base_tool, view.tool_state.twist_base_tool)


def _exited(pid: int) -> bool:
    """Every thread of the process has ended (it is a zombie until its parent reaps it), read
    from /proc, not through waitpid, which would take the exit status from multiprocessing.
    The main thread shows as a zombie as soon as it has ended: the process is not waitable
    until its other threads have ended too."""
    try:
        threads = os.listdir(f"/proc/{pid}/task")
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return threads == [str(pid)] and state in ("Z", "X")


@pytest.mark.realtime
@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="reads /proc (Linux)")
def test_the_childs_death_is_a_fault_within_a_cycle(chain: Chain) -> None:
    killed_at: list[int] = []
    dead_at: list[int] = []
    seen_at: list[int] = []

    with FakeController() as fake:
        client = StreamMotionProcess(_config(fake), chain)
        client.connect()
        client.start()
        pid = client.pid
        assert pid is not None

        def each_cycle(k: int) -> None:
            if k == 25:
                # A terminal's Ctrl-C reaches the child too: it streams on (the parent brakes).
                os.kill(pid, signal.SIGINT)
            if k == 50:
                os.kill(pid, signal.SIGKILL)
                killed_at.append(k)
            if killed_at and not dead_at and _exited(pid):
                dead_at.append(k)
            if not seen_at and client.fault is not None:
                seen_at.append(k)

        _circle(client, 1.0, each_cycle)
        t0 = time.monotonic()
        client.stop()
        client.close()
        end_s = time.monotonic() - t0
    assert killed_at == [50] and client.fault is not None
    assert "Stream Motion process ended" in client.fault and "exit code -9" in client.fault
    # Not before the kill (the SIGINT was ignored), and within a cycle of the child having
    # ended: the kernel completes a SIGKILL asynchronously (the last thread ended one or two
    # cycles after the kill on this loaded machine), and the kernel may let the parent wait
    # for it a moment after /proc shows it ended (+1 cycle: never seen here, but not excluded).
    assert dead_at and seen_at and 50 <= seen_at[0] <= dead_at[0] + 1, (dead_at, seen_at)
    # No hang: stop and close return at once for a dead child (1 s: a loaded machine).
    assert end_s < 1.0
    assert client.fault in client.stats.faults
    assert _children() == []


def _connect_and_start(client: StreamMotionClient | StreamMotionProcess) -> None:
    try:
        client.connect()
        client.start()
    finally:
        client.close()


@pytest.mark.realtime
@pytest.mark.parametrize(
    ("fake_config", "client_kw", "error"),
    [
        (None, {"reply_timeout_s": 0.05, "query_retries": 1}, ControllerUnreachableError),
        (FakeControllerConfig(protocol_version=2), {}, ProtocolVersionError),
        (FakeControllerConfig(protocol_version=3), {"request_force": True}, ForceUnavailableError),
        (
            FakeControllerConfig(faults=FaultInjection(estop_at_s=0.0)),
            {},
            RobotNotReadyError,
        ),
    ],
    ids=["unreachable", "version", "force", "not-ready"],
)
def test_an_error_in_the_child_is_raised_in_the_parent(
    chain: Chain,
    fake_config: FakeControllerConfig | None,
    client_kw: dict[str, object],
    error: type[StreamMotionError],
) -> None:
    """The same type and message as the in-process client's, at connect or start."""
    fake = FakeController(fake_config)
    if fake_config is None:
        fake.close()  # bound, then closed: nothing answers on its port
    else:
        fake.__enter__()
    try:
        cfg = _config(fake, **client_kw)
        with pytest.raises(error) as in_thread:
            _connect_and_start(StreamMotionClient(cfg, chain))
        with pytest.raises(error) as in_child:
            _connect_and_start(StreamMotionProcess(cfg, chain))
    finally:
        if fake_config is not None:
            fake.__exit__(None, None, None)
    assert type(in_child.value) is type(in_thread.value)
    assert str(in_child.value) == str(in_thread.value)
    assert fake.commands_received == 0 and _children() == []
