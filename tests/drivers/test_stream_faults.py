"""Every fault the fake injects is handled as docs/hardware.md says: retry (fill the missed
sequence numbers), ignore, or stop; no exception escapes and nothing unsafe reaches the wire."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pytest

from vfal.drivers.fakes.fanuc import (
    FakeController,
    FakeControllerConfig,
    FaultInjection,
)
from vfal.drivers.fanuc.stream_motion.client import StreamMotionClient, StreamMotionConfig
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.kinematics import Chain
from vfal.spatial import Pose

DT = 0.008
# 72 ms of command buffering (the protocol's most) instead of the default 24: these tests share two
# CPU cores with the rest of the suite (pytest -n 2); see test_stream_session.py.
TEST_START_MOVE = 9
WireRatios = Callable[[list[np.ndarray], float], dict[str, float]]


def stream(client: StreamMotionClient, seconds: float) -> None:
    """A slow line (2 cm/s along x) at 125 Hz; never raises whatever the robot does."""
    T0 = client.tool_state().T_base_tool
    clock = MonotonicClock()
    t0 = clock.now_s()
    v = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0])
    for k in range(round(seconds / DT)):
        p = T0.position_m + v[:3] * k * DT
        client.command(Pose(p, T0.rotation), v)
        clock.sleep_until(t0 + (k + 1) * DT)


# (faults, alarms the fake may raise, expected client outcome). "tolerate": a status one cycle
# late is still in order and its command still in time (start_move buffering).
CASES = [
    (FaultInjection(seed=1, status_loss=0.05), set(), "retry"),
    (FaultInjection(seed=2, status_duplicate=0.1), set(), "ignore"),
    (FaultInjection(seed=3, status_reorder=0.05), set(), "retry"),
    (FaultInjection(seed=4, status_late=0.05, status_late_cycles=1), set(), "tolerate"),
    (FaultInjection(seed=4, status_late=0.05, status_late_cycles=2), set(), "retry"),
    (FaultInjection(seed=5, status_truncated=0.05), set(), "retry"),
    (FaultInjection(seed=6, status_malformed=0.05), set(), "retry"),
    (FaultInjection(seed=7, command_loss=0.03), {"MOTN-603"}, "stop"),
    (FaultInjection(error_at_s=0.4), {"FAKE-ERROR"}, "stop"),
    (FaultInjection(estop_at_s=0.4), {"SRVO-001"}, "stop"),
]


@pytest.mark.parametrize(
    ("faults", "allowed_alarms", "outcome"), CASES, ids=[c[2] + str(i) for i, c in enumerate(CASES)]
)
def test_fault_is_handled(
    chain: Chain,
    wire_ratios: WireRatios,
    faults: FaultInjection,
    allowed_alarms: set[str],
    outcome: str,
) -> None:
    with FakeController(FakeControllerConfig(faults=faults)) as fake:
        client = StreamMotionClient(
            StreamMotionConfig(host="127.0.0.1", port=fake.port, start_move=TEST_START_MOVE), chain
        )
        client.connect()
        client.start()
        stream(client, 1.2)
        sent_after_stream = client.stats.packets_sent
        time.sleep(0.1)  # 12 cycles: a stopped client must stay silent meanwhile
        sent_later = client.stats.packets_sent
        client.stop()
        client.close()
        codes = set(fake.alarm_codes())
        st = client.stats
        assert codes <= allowed_alarms, fake.alarms
        if outcome == "stop":
            assert codes == allowed_alarms
            assert client.fault is not None and "error or e-stop" in client.fault
            assert sent_later == sent_after_stream  # no command after the fault
        else:
            assert client.fault is None, st.faults
            assert fake.last_command_received
        if outcome == "retry":
            assert st.sequence_gaps > 0 or st.malformed > 0 or st.duplicates_or_stale > 0
        if faults.status_loss or faults.status_truncated or faults.status_malformed:
            assert st.gap_commands_sent > 0
        if outcome == "ignore":
            assert st.duplicates_or_stale > 0
        # Whatever happened, no executed command broke a limit (0.96: the 0.95 margin + f32).
        ratios = wire_ratios(fake.executed_deg, fake.cycle_s)
        assert max(ratios.values()) < 0.96, ratios


def test_controller_going_silent_is_a_fault_not_an_exception(chain: Chain) -> None:
    fake = FakeController().start()
    client = StreamMotionClient(
        StreamMotionConfig(host="127.0.0.1", port=fake.port, start_move=TEST_START_MOVE), chain
    )
    client.connect()
    client.start()
    stream(client, 0.3)
    fake.close()  # the controller vanishes mid-stream
    stream(client, 0.3)  # the runtime keeps calling; nothing raises
    assert client.fault is not None and "no status" in client.fault
    client.stop()
    client.close()


def test_nan_and_unreachable_targets_are_refused(chain: Chain) -> None:
    with FakeController() as fake:
        client = StreamMotionClient(
            StreamMotionConfig(host="127.0.0.1", port=fake.port, start_move=TEST_START_MOVE), chain
        )
        client.connect()
        client.start()
        T = client.tool_state().T_base_tool
        client.command(Pose(np.array([np.nan, 0.0, 0.0]), T.rotation), np.zeros(6))
        client.command(T, np.array([0.0, 0.0, np.inf, 0.0, 0.0, 0.0]))
        client.command(Pose(np.array([5.0, 0.0, 0.0]), T.rotation), np.zeros(6))  # 5 m away
        stream(client, 0.2)
        client.stop()
        client.close()
        assert client.stats.rejected_targets == 2 and client.stats.ik_failures == 1
        assert fake.alarms == []
