"""Full Stream Motion sessions against the fake controller on 127.0.0.1."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pytest
from pydantic import ValidationError

from vfal.drivers.fakes.fanuc import (
    FakeController,
    FakeControllerConfig,
    FaultInjection,
)
from vfal.drivers.fanuc.stream_motion.client import (
    ControllerUnreachableError,
    ProtocolVersionError,
    RobotNotReadyError,
    StreamMotionClient,
    StreamMotionConfig,
)
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.interfaces import RobotMotion
from vfal.kinematics import Chain
from vfal.spatial import Pose

DT = 0.008  # 125 Hz


def wait_until(predicate: Callable[[], bool], timeout_s: float = 1.0) -> bool:
    """Polls ``predicate`` (the fake handles packets on its 8 ms tick, so a sent packet shows
    there within a cycle or two); bounded."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


# 72 ms of command buffering (the protocol's most) instead of the default 24: these tests share two
# CPU cores with the rest of the suite (pytest -n 2), and a starved test process would miss
# commands as a starved runtime would on the real arm. The protocol handling under test is the
# same.
TEST_START_MOVE = 9


def make_client(fake: FakeController, chain: Chain, **kw: object) -> StreamMotionClient:
    kw.setdefault("start_move", TEST_START_MOVE)
    cfg = StreamMotionConfig(host="127.0.0.1", port=fake.port, **kw)  # type: ignore[arg-type]
    return StreamMotionClient(cfg, chain)


CIRCLE_RADIUS_M = 0.03


def stream_circle(
    client: StreamMotionClient, seconds: float, radius_m: float = CIRCLE_RADIUS_M
) -> None:
    """A horizontal circle (period 2 s) at the runtime's 125 Hz, on a real clock."""
    T0 = client.tool_state().T_base_tool
    clock = MonotonicClock()
    t0 = clock.now_s()
    w = np.pi  # [rad/s]
    for k in range(round(seconds / DT)):
        t = k * DT
        p = T0.position_m + radius_m * np.array([np.sin(w * t), 1.0 - np.cos(w * t), 0.0])
        v = radius_m * w * np.array([np.cos(w * t), np.sin(w * t), 0.0, 0.0, 0.0, 0.0])
        client.command(Pose(p, T0.rotation), v)
        clock.sleep_until(t0 + (k + 1) * DT)


WireRatios = Callable[[list[np.ndarray], float], dict[str, float]]


def assert_wire_within_limits(fake: FakeController, wire_ratios: WireRatios) -> None:
    ratios = wire_ratios(fake.executed_deg, fake.cycle_s)
    # Exactly <= 1 would do on the wire; 0.96 checks the client's 0.95 margin held, with 1 %
    # for the f32 rounding of the first status angle (see FakeController._settled).
    assert max(ratios.values()) < 0.96, ratios


def run_session(
    fake: FakeController, chain: Chain, wire_ratios: WireRatios, seconds: float, **kw: object
) -> None:
    client = make_client(fake, chain, **kw)
    assert isinstance(client, RobotMotion)
    client.connect()
    client.start()
    stream_circle(client, seconds)
    client.stop()
    client.close()
    assert client.fault is None, client.stats.faults
    assert fake.alarms == []
    assert wait_until(lambda: fake.stop_received)
    assert fake.last_command_received
    # One command per status, +2 packets per query round (capability get/set, 18 thresholds).
    assert client.stats.packets_sent >= client.stats.statuses
    assert_wire_within_limits(fake, wire_ratios)


def test_session_2s_joint(chain: Chain, wire_ratios: WireRatios) -> None:
    with FakeController() as fake:
        run_session(fake, chain, wire_ratios, 2.0)
        executed = fake.executed_deg
        # The fake's clock pauses while its thread is starved (see serve_forever), so on a
        # loaded machine it runs fewer than 2 s / 8 ms cycles (a CI run saw 199 of 250): the
        # count is checked against the fake's own cycles, not against the wall clock.
        # 10 %: cycles the client could not answer in time, which the protocol tolerates.
        assert fake.missed_cycles <= 0.1 * (len(executed) + fake.missed_cycles)
        # Half the wall-clock cycles: a starved fake still runs most of them, and a session
        # that stopped early (after a second or less) fails.
        assert len(executed) > 0.5 * 2.0 / DT
        # And the arm really went round the circle, whatever the scheduling: the client tracks
        # the newest target, so the executed path spans the circle's 60 mm diameter (90 %:
        # the tracker's lag behind a target moving at 94 mm/s, a few mm; 60.3 mm measured).
        p_m = np.array([chain.fk(np.deg2rad(q)).position_m for q in executed])
        span_m = float(np.max(np.linalg.norm(p_m - p_m[0], axis=1)))
        assert span_m > 0.9 * 2 * CIRCLE_RADIUS_M, span_m
        # ... and came back round: the circle closes at 2 s; the tracker's lag and the brake
        # from 94 mm/s leave about 6 mm, a session cut off at 1.5 s would end 42 mm away.
        closure_m = float(np.linalg.norm(p_m[-1] - p_m[0]))
        assert closure_m < 0.5 * CIRCLE_RADIUS_M, closure_m


def test_session_cartesian_poses_agree(chain: Chain, wire_ratios: WireRatios) -> None:
    with FakeController() as fake:
        client = make_client(fake, chain, command_mode="cartesian")
        client.connect()
        client.start()
        stream_circle(client, 1.0)
        client.stop()  # returns once the arm has executed the last command, at rest
        measured = client.tool_state().T_base_tool
        truth = chain.fk(fake.joint_positions_rad())
        client.close()
        assert fake.alarms == [] and client.fault is None
        # 1e-5 m: status angles are f32 (~1e-5 deg, 2e-7 m at 1 m reach) and the arm at rest.
        assert np.linalg.norm(measured.position_m - truth.position_m) < 1e-5
        # 1e-5 rad: the same f32 rounding of the angles.
        assert np.linalg.norm((measured.inverse() @ truth).rotvec_rad()) < 1e-5
        assert_wire_within_limits(fake, wire_ratios)


def test_session_10s_zero_missed_commands(chain: Chain, wire_ratios: WireRatios) -> None:
    with FakeController() as fake:
        run_session(fake, chain, wire_ratios, 10.0)
        assert "MOTN-603" not in fake.alarm_codes()


def test_extreme_targets_never_exceed_a_limit_on_the_wire(
    chain: Chain, wire_ratios: WireRatios
) -> None:
    """A 1 rad jump on every joint at once: the tracker must ride the velocity, acceleration,
    jerk and TCP limits without the controller ever alarming."""
    with FakeController() as fake:
        client = make_client(fake, chain)
        client.connect()
        client.start()
        q0 = client.joint_positions_rad()
        clock = MonotonicClock()
        t0 = clock.now_s()
        for k in range(round(1.5 / DT)):
            target = q0 + (1.0 if k < 60 else -0.5) * np.array([1, 0.5, -0.5, 1, 0.5, 1])
            client.command_joints(target, np.zeros(6))
            clock.sleep_until(t0 + (k + 1) * DT)
        client.stop()
        client.close()
        assert fake.alarms == [], fake.alarms
        ratios = wire_ratios(fake.executed_deg, fake.cycle_s)
        assert max(ratios.values()) < 0.96, ratios  # margin 0.95 + 1 % as above
        # The TCP rule bound: the joint velocity limits were scaled for the cap (the scaling
        # bounds the TCP by sum |J_i| |qdot_i|, conservative: 0.43 of the cap measured here).
        assert client.stats.tcp_scaled_cycles > 0
        assert ratios["tcp"] > 0.3


def test_command_timeout_brakes_to_rest_without_alarm(
    chain: Chain, wire_ratios: WireRatios
) -> None:
    with FakeController() as fake:
        client = make_client(fake, chain)
        client.connect()
        client.start()
        stream_circle(client, 0.5)
        # The runtime goes quiet: the client brakes by itself and keeps answering statuses.
        for _ in range(100):
            client.wait_for_status(0.1)
        assert client.stats.command_timeouts > 0
        assert np.linalg.norm(client.tool_state().twist_base_tool) < 1e-6  # at rest [m/s]
        client.stop()
        client.close()
        assert fake.alarms == []
        assert_wire_within_limits(fake, wire_ratios)


def test_unreachable_controller_is_a_clear_error(chain: Chain) -> None:
    fake = FakeController()  # bound but not serving: nothing answers
    port = fake.port
    fake.close()
    client = StreamMotionClient(
        StreamMotionConfig(host="127.0.0.1", port=port, reply_timeout_s=0.05, query_retries=1),
        chain,
    )
    with pytest.raises(ControllerUnreachableError, match=f"127.0.0.1:{port}"):
        client.connect()
    assert client.stats.packets_sent == 1  # the capability query only, no start


def test_other_protocol_version_is_refused_before_motion(chain: Chain) -> None:
    with FakeController(FakeControllerConfig(protocol_version=2)) as fake:
        client = make_client(fake, chain)
        with pytest.raises(ProtocolVersionError, match="version 2"):
            client.connect()
        assert fake.sessions == 0 and fake.commands_received == 0


def test_start_without_the_streaming_program_times_out(chain: Chain) -> None:
    with FakeController(FakeControllerConfig(require_program=True)) as fake:
        client = make_client(fake, chain, reply_timeout_s=0.1)
        client.connect()
        with pytest.raises(ControllerUnreachableError, match="STREAM_MOTN"):
            client.start()
        client.close()
        assert fake.commands_received == 0


def test_robot_in_error_at_start_is_refused(chain: Chain) -> None:
    cfg = FakeControllerConfig(faults=FaultInjection(estop_at_s=0.0))
    with FakeController(cfg) as fake:
        client = make_client(fake, chain)
        client.connect()
        with pytest.raises(RobotNotReadyError):
            client.start()
        client.close()
        assert fake.commands_received == 0


@pytest.mark.parametrize("host", ["localhost", "robot.local", "300.1.1.1", ""])
def test_host_must_be_an_ip_literal(host: str) -> None:
    with pytest.raises(ValidationError, match="host"):
        StreamMotionConfig(host=host)


def test_bad_config_value_names_field_value_and_range() -> None:
    with pytest.raises(ValidationError) as e:
        StreamMotionConfig(host="127.0.0.1", start_move=12)
    text = str(e.value)
    assert "start_move" in text and "12" in text and "less than or equal to 9" in text
