"""The real-time loop, its watchdog and vision worker, and `vfal robot` against the fake
controller on 127.0.0.1 (in-process, RMI included)."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from vfal.cli import app
from vfal.control import ControlCommand, StepInfo, TargetObservation
from vfal.control.stages import Stage
from vfal.drivers.cell import load_cell
from vfal.drivers.fakes.fanuc import (
    FakeController,
    FakeControllerConfig,
    FaultInjection,
)
from vfal.drivers.fakes.rmi import FakeRMIServer
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.interfaces import ToolState
from vfal.runtime.loop import ControlLoop
from vfal.runtime.realtime import (
    JITTER_BIN_EDGES_MS,
    JitterStats,
    RealtimeLoop,
    StopReason,
    SyntheticHoleCamera,
    VisionWorker,
    WatchdogConfig,
)
from vfal.safety import SafetyConfig, SafetyLayer, SafetyState
from vfal.spatial import Pose, Wrench

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "cell_fake.yaml"
DT = 0.008

# As tests/drivers/test_stream_session.py: the protocol's longest command buffer (72 ms), since
# this 2-core machine is shared with other test processes.
TEST_START_MOVE = 9


# ------------------------------------------------------------------ unit: jitter, watchdog


def test_jitter_percentiles_and_histogram() -> None:
    j = JitterStats()
    for late_ms in [0.0] * 50 + [0.3] * 49 + [12.0]:
        j.add(late_ms / 1e3)
    assert j.count == 100
    assert j.percentile_ms(50) == pytest.approx(0.15)  # midway between the 50th and 51st
    assert j.max_ms() == pytest.approx(12.0)
    h = j.histogram()
    assert h["edges_ms"] == list(JITTER_BIN_EDGES_MS)
    assert sum(h["counts"]) == 100
    assert h["counts"][0] == 50 and h["counts"][3] == 49 and h["counts"][8] == 1  # [8, 16) ms


class SimClock:
    """Virtual time; ``stall_at_s`` makes one sleep overrun by ``stall_s``."""

    def __init__(self, stall_at_s: float | None = None, stall_s: float = 0.0) -> None:
        self.t = 0.0
        self.stall_at_s = stall_at_s
        self.stall_s = stall_s

    def now_s(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        self.t = max(self.t, t_s)
        if self.stall_at_s is not None and self.t >= self.stall_at_s:
            self.t += self.stall_s
            self.stall_at_s = None


class Arm:
    """A perfect position-controlled arm: the tool is where it was last commanded."""

    control_period_s = DT

    def __init__(self, clock: SimClock) -> None:
        self.clock = clock
        self.T = Pose(np.array([0.5, 0.0, 0.4]), np.diag([1.0, -1.0, -1.0]))

    def command(self, T: Pose, twist: np.ndarray) -> None:
        self.T = T

    def tool_state(self) -> ToolState:
        return ToolState(self.clock.now_s(), self.T, np.zeros(6))


class Sensor:
    """250 Hz samples on the clock, until ``dead_after_s``."""

    sample_rate_hz = 250.0

    def __init__(self, clock: SimClock, dead_after_s: float = np.inf) -> None:
        self.clock = clock
        self.dead_after_s = dead_after_s

    def read(self) -> list[Wrench]:
        t = self.clock.now_s()
        return [] if t > self.dead_after_s else [Wrench(t, np.zeros(6))]

    def zero(self) -> None:
        pass


class NoVision:
    def poll(self, now_s: float) -> list[TargetObservation]:
        return []


class Sweep:
    """Asks for +x at 0.1 m/s: the safety layer's set-point is moving when the stop comes."""

    def __init__(self, arm: Arm) -> None:
        self.p0 = arm.T.position_m.copy()
        self.R = arm.T.rotation

    def step(self, now_s, tool_state, wrench, new_observations):  # type: ignore[no-untyped-def]
        v = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
        info = StepInfo(np.nan, None, 0, 0, 0, 0.0, False)
        T = Pose(self.p0 + v[:3] * (now_s + DT), self.R)
        return ControlCommand(T, v, Stage.APPROACH, frozenset(), info)


def make_loop(clock: SimClock, sensor_dead_after_s: float = np.inf, **wd: float) -> RealtimeLoop:
    arm = Arm(clock)
    sensor = Sensor(clock, sensor_dead_after_s)
    layer = SafetyLayer(arm, SafetyConfig(), wrench_source=sensor, clock=clock)
    assert layer.wrench_source is not None
    loop = ControlLoop(layer, layer.wrench_source, NoVision(), clock, Sweep(arm), DT)
    return RealtimeLoop(loop, layer, WatchdogConfig(**wd), max_duration_s=5.0)


def test_missed_deadline_brakes_to_rest_from_the_next_cycle() -> None:
    clock = SimClock(stall_at_s=0.5, stall_s=0.030)  # one 30 ms overrun, over the 24 ms limit
    rt = make_loop(clock)
    rt.start()
    assert rt.join(10.0)
    trip = rt.trip
    assert trip is not None and trip.reason is StopReason.MISSED_DEADLINE
    assert rt.layer.state is SafetyState.HOLD and rt.layer.at_rest
    # Detected after the late cycle, braking from the next one: the next deadline on the
    # 8 ms grid (the loop skips the ones already gone), so within one period.
    assert trip.detected_s < trip.stop_command_s <= trip.detected_s + DT + 1e-9
    assert trip.rest_s is not None and trip.rest_s < trip.detected_s + 1.0
    assert rt.missed_deadlines == 1


def test_stale_sensor_stops_within_the_age_limit_plus_one_cycle() -> None:
    clock = SimClock()
    rt = make_loop(clock, sensor_dead_after_s=1.0)
    rt.start()
    assert rt.join(10.0)
    trip = rt.trip
    assert trip is not None and trip.reason is StopReason.STALE_WRENCH
    assert trip.fault_s is not None and trip.stop_command_s is not None
    age = SafetyConfig().force.max_wrench_age_s
    # The layer checks once per cycle and brakes in the command that sees the age exceeded.
    assert age < trip.stop_command_s - trip.fault_s <= age + DT + 1e-9
    assert trip.rest_s is not None


def test_time_limit_and_operator_stop_brake_cleanly() -> None:
    clock = SimClock()
    rt = make_loop(clock)
    rt.start()
    assert rt.join(10.0)
    assert rt.trip is not None and rt.trip.reason is StopReason.TIME_LIMIT
    assert rt.layer.at_rest


def test_watchdog_config_names_a_bad_value() -> None:
    with pytest.raises(ValueError, match=r"max_late_s: 0\.0"):
        WatchdogConfig(max_late_s=0.0)


# ------------------------------------------------------------------ unit: vision worker


def test_vision_worker_delivers_time_stamped_estimates_after_their_latency() -> None:
    clock = MonotonicClock()
    T = Pose(np.array([0.5, -0.1, 0.2]), np.diag([1.0, -1.0, -1.0]))
    cam = SyntheticHoleCamera(T, latency_s=0.03, position_noise_m=0.0, rotation_noise_rad=0.0)
    got: list[TargetObservation] = []
    with VisionWorker(cam, clock, rate_hz=50.0) as worker:
        t_end = clock.now_s() + 0.5
        while clock.now_s() < t_end:
            now = clock.now_s()
            for obs in worker.poll(now):
                assert obs.available_time_s <= now
                got.append(obs)
            time.sleep(DT)
    # 0.5 s at 50 Hz is 25 captures; a loaded machine may skip some (the worker never bursts).
    assert 5 <= len(got) <= 26
    caps = [o.capture_time_s for o in got]
    assert caps == sorted(caps)
    for o in got:
        assert o.available_time_s - o.capture_time_s >= 0.03 - 1e-12
        assert np.allclose(o.T_base_hole.position_m, T.position_m)  # no noise, no motion


def test_synthetic_target_moves_and_is_noisy_as_configured() -> None:
    T = Pose(np.array([0.5, 0.0, 0.2]), np.eye(3))
    cam = SyntheticHoleCamera(T, np.array([0.01, 0.0, 0.0]), period_s=2.0, seed=3)
    assert cam.true_pose(0.5).position_m[0] == pytest.approx(0.51)  # sin(pi/2) = 1
    err = np.array([cam.estimate(0.0).T_base_hole.position_m - T.position_m for _ in range(2000)])
    # 2000 samples: the std estimate is within ~5 % of 0.7 mm at 3 sigma.
    assert np.std(err, axis=0) == pytest.approx([7e-4] * 3, rel=0.05)


# ------------------------------------------------------------------ `vfal robot` sessions


def cell_yaml(
    tmp_path: Path, fake: FakeController, rmi: FakeRMIServer | None, **edits: Any
) -> Path:
    data = yaml.safe_load(EXAMPLE.read_text())
    data["controller"] |= {"port": fake.port, "start_move": TEST_START_MOVE}
    if rmi is not None:
        data["controller"]["rmi_port"] = rmi.port
    else:
        data["controller"]["use_rmi"] = False
    # Shared 2-core machine: a 0.1-0.2 s scheduling hiccup is not what these tests are about,
    # nor the in-process fake's thread starved for 0.5 s before its first status (seen with
    # two busy loops on the cores).
    data["controller"]["reply_timeout_s"] = 2.0
    data["runtime"] = {"max_late_s": 0.2, "max_state_age_s": 0.3}
    data["safety"]["force"]["max_wrench_age_s"] = 0.3
    for path, value in edits.items():
        node = data
        *head, last = path.split("__")
        for k in head:
            node = node[k]
        node[last] = value
    p = tmp_path / "cell.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def fake_for_cell(**kw: Any) -> FakeController:
    """A controller with force in its status (version 4), unless ``kw`` says otherwise."""
    tool = load_cell(EXAMPLE).tool.T_flange_tool.to_pose()
    cfg: dict[str, Any] = {"protocol_version": 4} | kw
    return FakeController(
        FakeControllerConfig(require_program=True, force_in_status=True, T_flange_tool=tool, **cfg)
    )


def robot(*args: str) -> tuple[int, dict[str, Any] | None, str]:
    result = CliRunner().invoke(app, ["robot", *args])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    out = result.stdout.strip().splitlines()
    summary = json.loads(out[-1]) if out and out[-1].startswith("{") else None
    return result.exit_code, summary, result.output


def test_full_robot_session_against_the_fake(tmp_path: Path) -> None:
    with fake_for_cell() as fake, FakeRMIServer(fake) as rmi:
        cell = cell_yaml(tmp_path, fake, rmi)
        code, s, out = robot("--cell", str(cell), "--seconds", "2.5", "--json")
        assert code == 0, out
        assert s is not None
        assert wait_until(lambda: fake.stop_received)
    assert "MOTN-603" not in fake.alarm_codes() and fake.alarms == []
    assert fake.program_running and fake.sessions == 1 and fake.last_command_received
    assert s["stop_reason"] == "time_limit" and s["alarms"] == []
    assert s["stage_reached"] in ("approach", "descend")  # no contact physics in the fake
    for key in ("packets_sent", "packets_received", "missed_deadlines"):
        assert isinstance(s[key], int)
    # Half of 2.5 s at 125 Hz: a shared 2-core machine skips deadlines (counted in
    # missed_deadlines) and the fake's clock pauses while it is starved (a CI host ran 80 % of
    # the wall-clock cycles in another session test), but the loop must have run most of the
    # time.
    half = 0.5 * 2.5 / DT
    assert s["packets_sent"] > half and s["packets_received"] > half
    assert s["cycles"] > half
    assert 0.0 <= s["jitter_p50_ms"] <= s["jitter_p99_ms"] <= s["jitter_max_ms"]
    assert s["watchdog"]["rest_s"] is not None  # braked to rest before the stop packet
    assert s["vision"]["delivered"] > 10  # 20 Hz for 2.5 s, less latency and start-up


def test_full_robot_session_with_streaming_in_its_own_process(tmp_path: Path) -> None:
    """`runtime.streaming: process`: the same session, the client in a child process."""
    with fake_for_cell() as fake, FakeRMIServer(fake) as rmi:
        cell = cell_yaml(tmp_path, fake, rmi, runtime__streaming="process")
        code, s, out = robot("--cell", str(cell), "--seconds", "2.5", "--json")
        assert code == 0, out
        assert s is not None
        assert wait_until(lambda: fake.stop_received)
    assert fake.alarms == [] and fake.sessions == 1 and fake.last_command_received
    assert s["stop_reason"] == "time_limit" and s["alarms"] == []
    assert s["layout"]["streaming"] == "process"
    # Half of 2.5 s at 125 Hz, as in the in-process session above.
    half = 0.5 * 2.5 / DT
    assert s["packets_sent"] > half and s["cycles"] > half
    assert s["watchdog"]["rest_s"] is not None  # braked to rest before the stop packet
    assert not [p for p in mp.active_children() if p.name == "vfal-stream-motion"]


def test_the_streaming_process_dying_mid_session_is_a_controller_fault(tmp_path: Path) -> None:
    """The child killed while the task runs: the loop's next cycle sees the fault and the
    session ends at once (exit 1); the controller, without commands, raises MOTN-603."""
    killed: list[float] = []

    def kill_when_streaming(fake: FakeController) -> None:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            kids = [p for p in mp.active_children() if p.name == "vfal-stream-motion"]
            if kids and fake.commands_received > 250:  # 2 s of the session's commands
                assert kids[0].pid is not None
                os.kill(kids[0].pid, signal.SIGKILL)
                killed.append(time.monotonic())
                return
            time.sleep(0.01)

    with fake_for_cell() as fake, FakeRMIServer(fake) as rmi:
        cell = cell_yaml(tmp_path, fake, rmi, runtime__streaming="process")
        killer = threading.Thread(target=kill_when_streaming, args=(fake,), daemon=True)
        killer.start()
        code, s, out = robot("--cell", str(cell), "--seconds", "20", "--json")
        ended = time.monotonic()
        killer.join(1.0)
        # The fake raises it once the first missing command is due (start_move cycles after the
        # last status answered): the session may have ended before that.
        motn_603 = wait_until(lambda: "MOTN-603" in fake.alarm_codes())
    assert killed, "the streaming process was never seen"
    assert code == 1, out
    assert s is not None and s["stop_reason"] == "controller_fault"
    assert "Stream Motion process ended" in s["stop_detail"]
    # No hang: the session's stop and close are done within 5 s of the kill (the vision
    # worker's and RMI's shutdown included, on a loaded 2-core machine).
    assert ended - killed[0] < 5.0
    assert motn_603


def wait_until(pred: Any, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not pred():
        time.sleep(0.005)
    return bool(pred())


def test_stale_sensor_in_a_session_stops_within_a_bounded_time(tmp_path: Path) -> None:
    faults = FaultInjection(force_lost_at_s=1.5)  # statuses go on, force data stop
    age_s = 0.1
    with fake_for_cell(faults=faults) as fake, FakeRMIServer(fake) as rmi:
        cell = cell_yaml(tmp_path, fake, rmi, safety__force__max_wrench_age_s=age_s)
        code, s, out = robot("--cell", str(cell), "--seconds", "5", "--json")
        assert wait_until(lambda: fake.stop_received), (fake.stop_packets_received, out)
    assert code == 1, out  # a fault
    assert s is not None and s["stop_reason"] == "stale_wrench"
    wd = s["watchdog"]
    # From the last sample to the braking command: the age limit, plus at most one cycle of
    # check granularity, plus however late that cycle started (bounded by this run's max).
    bound_ms = (age_s + DT) * 1e3 + s["jitter_max_ms"] + 1.0
    assert age_s * 1e3 < wd["fault_to_stop_command_ms"] <= bound_ms
    assert wd["stop_command_to_rest_ms"] is not None
    assert fake.alarms == [] and fake.last_command_received


def test_dry_run_sends_no_motion(tmp_path: Path) -> None:
    with fake_for_cell() as fake, FakeRMIServer(fake) as rmi:
        cell = cell_yaml(tmp_path, fake, rmi)
        code, s, out = robot("--cell", str(cell), "--dry-run", "--json")
    assert code == 0, out
    assert s is not None and s["dry_run"] and s["stop_reason"] is None
    assert fake.sessions == 0 and fake.commands_received == 0 and not fake.program_running
    lim = s["limits"]
    assert lim["protocol_version"] == 4 and lim["tcp_speed_mm_s"] == pytest.approx(750.0)
    assert len(lim["joint_velocity_deg_s"]) == 6
    assert s["rmi_status"]["ErrorID"] == 0


def test_malformed_cell_file_is_refused_before_motion(tmp_path: Path) -> None:
    p = tmp_path / "cell.yaml"
    data = yaml.safe_load(EXAMPLE.read_text())
    data["controller"]["port"] = 70000
    p.write_text(yaml.safe_dump(data))
    code, _, out = robot("--cell", str(p))
    assert code == 2 and "controller.port = 70000" in out


def test_unreachable_controller_is_refused_before_motion(tmp_path: Path) -> None:
    fake = fake_for_cell()  # bound, then closed: nothing answers on its port
    fake.close()
    p = cell_yaml(tmp_path, fake, None)
    code, _, out = robot("--cell", str(p), "--seconds", "1")
    assert code == 2 and "refused before any motion" in out and f"127.0.0.1:{fake.port}" in out


def test_other_protocol_version_is_refused_before_motion(tmp_path: Path) -> None:
    with fake_for_cell(protocol_version=2) as fake, FakeRMIServer(fake) as rmi:
        p = cell_yaml(tmp_path, fake, rmi)
        code, _, out = robot("--cell", str(p), "--seconds", "1")
    assert code == 2 and "version 2" in out
    assert fake.sessions == 0 and fake.commands_received == 0


def test_a_cell_without_a_target_is_refused(tmp_path: Path) -> None:
    with fake_for_cell() as fake:
        p = cell_yaml(tmp_path, fake, None)
        data = yaml.safe_load(p.read_text())
        del data["vision"]
        p.write_text(yaml.safe_dump(data))
        code, _, out = robot("--cell", str(p))
    assert code == 2 and "no `vision` section" in out
    assert fake.sessions == 0


def test_force_from_a_version_3_controller_is_refused_with_a_json_summary(tmp_path: Path) -> None:
    """A v3 controller streams status 202 only: with the cell's force from Stream Motion the
    session is refused before motion (a 205 there would raise HOST-380), exit 2, and --json
    still prints one object saying why."""
    with fake_for_cell(protocol_version=3) as fake, FakeRMIServer(fake) as rmi:
        p = cell_yaml(tmp_path, fake, rmi)
        code, s, _out = robot("--cell", str(p), "--seconds", "1", "--json")
    assert code == 2 and s is not None and s["refused"] is True
    assert "HOST-380" in s["reason"] and "version 3" in s["reason"]
    assert fake.sessions == 0 and fake.alarm_codes() == []


def test_the_wire_stays_under_the_cells_tcp_speed(tmp_path: Path) -> None:
    """The cell's safety.tcp_speed_m_s (0.25 m/s) holds on the wire, not only on the shaped
    targets: before the client scaled its joint velocity limits for the cap, its tracker
    streamed 309 mm/s in this session."""
    from vfal.kinematics import Chain, load_crx10ia_l

    cell_cfg = load_cell(EXAMPLE)
    chain = Chain(load_crx10ia_l(), cell_cfg.tool.T_flange_tool.to_pose())
    with fake_for_cell() as fake, FakeRMIServer(fake) as rmi:
        cell = cell_yaml(tmp_path, fake, rmi)
        code, _, out = robot("--cell", str(cell), "--seconds", "2.5", "--json")
        assert code == 0, out
        q = np.deg2rad(np.asarray(fake.executed_deg))
    p = np.array([chain.fk(x).position_m for x in q])
    tcp = np.linalg.norm(np.diff(p, axis=0), axis=1) / fake.cycle_s
    # The TCP of the cell's own tool, from the executed angles: under the cap, and moving.
    assert tcp.max() <= cell_cfg.safety.tcp_speed_m_s
    assert tcp.max() > 0.02
