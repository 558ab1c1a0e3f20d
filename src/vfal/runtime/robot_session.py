"""One session on a robot cell (``vfal robot --cell cell.yaml``): connect, run one insertion
task with the VFAL controller in the real-time loop, stop cleanly, summarise.

Steps; every refusal raises :class:`SessionRefused` naming the problem, before any motion::

    1. cell checks     a `vision` section (the target), a force source other than `none`;
                       a camera source's mesh, recording or device opened, an external
                       estimator's first clock exchange done (SessionRefused if not), so
                       that a bad file is refused before the program is launched
    2. RMI             FRC_Connect, FRC_Initialize, FRC_Call STREAM_MOTN  (controller.use_rmi)
    3. Stream Motion   capability (protocol version 3, period), start_move, 18 threshold queries
                       (the limits), force-sensor config; start packet, first status checked
    4. settle, zero    hold the start pose for zero_window + 5 cycles, zero the F/T sensor
    5. task            RealtimeLoop(ControlLoop(SafetyLayer, its wrench view, VisionWorker,
                       MonotonicClock, VFALController(task_config(cell)))) until the task
                       ends (DONE / FAILED; with ``repeat`` the controller is reset and the
                       task starts again), the time limit, a replay's last frame, or the
                       watchdog; then brake to rest; the safety layer's corridor is checked
                       against the controller's ``hole_estimate``
    6. stop            client.stop() (brake, is_last_command, stop packet), close; RMI
                       FRC_Disconnect (kept open while streaming: closing it may end STREAM_MOTN)

``dry_run``: 1 (the file only), then every address the session would use, each check bounded
by ``runtime.check_timeout_s`` (:mod:`vfal.runtime.preflight`): RMI FRC_Connect +
FRC_GetStatus + FRC_Disconnect, Stream Motion capability and threshold queries, the Net F/T's
calibration and RDT stream, the camera's recording or device, one clock exchange with an
external estimator; no program launch, no start packet, no command.

Only the cell file's addresses are used (the drivers' sockets are connected to them).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vfal.control import ControllerConfig, VFALController, method_config
from vfal.control.stages import Stage
from vfal.drivers.cell import CellConfig, ExternalVisionSection, SyntheticTargetSection
from vfal.drivers.estimator import EstimatorLink
from vfal.drivers.fanuc.rmi import RMIClient, RMIError
from vfal.drivers.fanuc.stream_motion import packets as pk
from vfal.drivers.fanuc.stream_motion.client import (
    StreamMotionClient,
    StreamMotionError,
)
from vfal.drivers.ft import NetFTError, NetFTSensor, NoSampleError, StreamMotionWrenchSource
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.kinematics import Chain, load_crx10ia_l
from vfal.runtime.camera_vision import CameraSetupError, EstimatorProcess
from vfal.runtime.external_vision import ExternalVision
from vfal.runtime.jitter import TimedController
from vfal.runtime.layout import IdleCollector, apply_scheduling, restore_scheduling
from vfal.runtime.loop import Controller, ControlLoop, Cycle
from vfal.runtime.preflight import (
    Check,
    CheckFailed,
    address,
    camera_checks,
    estimator_checks,
    ft_checks,
    run_check,
)
from vfal.runtime.realtime import RealtimeLoop
from vfal.runtime.stream_process import ChildLayout, StreamMotionProcess
from vfal.runtime.vision_worker import SyntheticHoleCamera, TargetEstimator, VisionWorker
from vfal.runtime.watchdog import FAULT_REASONS, StopReason, WatchdogConfig
from vfal.safety import SafetyLayer, SafetyState

STAGE_ORDER = (
    Stage.WAIT_TARGET,
    Stage.APPROACH,
    Stage.DESCEND,
    Stage.CONTACT,
    Stage.INSERT,
    Stage.COMPLETE,
    Stage.LIFT,
    Stage.DONE,
)
"""The task's stages in the order a successful insertion passes them; ``stage_reached`` is the
furthest of these a session saw (recovery stages are listed in ``stages`` only)."""

SETTLE_EXTRA_CYCLES = 5
"""Cycles held beyond the zeroing window before zeroing (the first statuses may carry none)."""

GIL_SWITCH_INTERVAL_S = 0.0005
"""The session's threads share one interpreter; the default 5 ms GIL slice is most of a cycle."""


Streaming = StreamMotionClient | StreamMotionProcess
"""The Stream Motion client in the session's process, or in its own (``runtime.streaming``)."""


class SessionRefused(RuntimeError):
    """The session cannot start: bad cell, unreachable address, wrong version, no force data."""


@dataclass
class SessionSummary:
    """What ``vfal robot --json`` prints (fields documented in docs/hardware.md)."""

    cell: str
    dry_run: bool
    controller: str
    control_period_s: float | None = None
    start_move: int | None = None
    limits: dict[str, Any] | None = None
    rmi_status: dict[str, Any] | None = None
    stage_reached: str | None = None
    stages: list[str] = field(default_factory=list)
    inserted: bool = False
    fin_peaks: int | None = None
    tasks: list[dict[str, Any]] = field(default_factory=list)
    stop_reason: str | None = None
    stop_detail: str | None = None
    watchdog: dict[str, Any] | None = None
    duration_s: float = 0.0
    cycles: int = 0
    missed_deadlines: int = 0
    jitter_p50_ms: float = 0.0
    jitter_p99_ms: float = 0.0
    jitter_max_ms: float = 0.0
    jitter_histogram: dict[str, Any] | None = None
    controller_step_p50_ms: float | None = None
    controller_step_p99_ms: float | None = None
    controller_step_max_ms: float | None = None
    packets_sent: int = 0
    packets_received: int = 0
    sequence_gaps: int = 0
    command_timeouts: int = 0
    ik_failures: int = 0
    alarms: list[str] = field(default_factory=list)
    safety_events: list[dict[str, Any]] = field(default_factory=list)
    corridor_peak_mm: float | None = None
    vision: dict[str, Any] | None = None
    target_filter: dict[str, int] | None = None
    ft_bias_sensor: list[float] | None = None
    checks: list[dict[str, Any]] = field(default_factory=list)
    layout: dict[str, Any] | None = None

    @property
    def faulted(self) -> bool:
        return self.stop_reason is not None and StopReason(self.stop_reason) in FAULT_REASONS

    def to_json(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items()}


def _limits_json(client: Streaming) -> dict[str, Any]:
    assert client.limits is not None and client.capability is not None
    j = client.limits.joints
    return {
        "joint_velocity_deg_s": np.round(np.rad2deg(j.velocity), 3).tolist(),
        "joint_acceleration_deg_s2": np.round(np.rad2deg(j.acceleration), 3).tolist(),
        "joint_jerk_deg_s3": np.round(np.rad2deg(j.jerk), 3).tolist(),
        "tcp_speed_mm_s": client.limits.tcp_speed_m_s * 1000.0,
        "limit_margin": client.config.limit_margin,
        "protocol_version": client.protocol_version,
        "available_version": client.capability.available_version,
        "sampling_rate_ms": client.control_period_s * 1000.0,
    }


def _check_cell(cell: CellConfig, dry_run: bool) -> None:
    if dry_run:
        return
    if cell.vision is None:
        raise SessionRefused(
            f"cell {cell.name!r} has no `vision` section: the task needs a target (on the fake "
            "cell, `vision: {source: synthetic, T_base_hole: ...}`; see examples/cell_fake.yaml)"
        )
    if cell.ft.source == "none":
        raise SessionRefused(
            f"cell {cell.name!r}: ft.source is `none`; the VFAL controller needs a wrist F/T "
            "sensor (`stream_motion` or `netft`)"
        )


def task_config(cell: CellConfig) -> ControllerConfig:
    """The configuration of the cell's ``task.method`` with its ``task`` settings (the insert
    time-out and the retries) in its recovery section."""
    cfg = method_config(cell.task.method)
    recovery = cfg.recovery.model_copy(
        update={
            "insert_timeout_s": cell.task.insert_timeout_s,
            "max_retries": cell.task.max_retries,
        }
    )
    return cfg.model_copy(update={"recovery": recovery})


class RobotSession:
    """One session on ``cell`` (see the module docstring).

    Args:
        cell: The validated cell file.
        controller: The task's controller (default: ``VFALController(task_config(cell))``:
            the cell's ``task.method``, ``vfal`` unless set, with its insert time-out and
            retries).
        watchdog: Watchdog thresholds (default: the cell file's ``runtime`` section).
        stop_at_task_end: End when the controller reaches DONE or FAILED (benchmarks that
            keep a controller busy pass False and rely on ``seconds``).
        repeat: At DONE or FAILED, reset the controller (it needs a ``reset()``) and start the
            task again from where the arm is (lift, re-approach, insert), until ``seconds``
            (``vfal robot --duration-s``); ``summary.tasks`` lists each task.
        log: Progress lines (stderr in the CLI).
    """

    def __init__(
        self,
        cell: CellConfig,
        *,
        controller: Controller | None = None,
        watchdog: WatchdogConfig | None = None,
        stop_at_task_end: bool = True,
        repeat: bool = False,
        log: Callable[[str], None] = lambda _: None,
    ) -> None:
        self.cell = cell
        self.controller = TimedController(
            controller if controller is not None else VFALController(task_config(cell))
        )
        rt = cell.runtime
        self.watchdog = (
            watchdog
            if watchdog is not None
            else WatchdogConfig(rt.max_late_s, rt.max_state_age_s, rt.brake_timeout_s)
        )
        self.stop_at_task_end = stop_at_task_end
        self.repeat = repeat
        if repeat and not callable(getattr(self.controller.inner, "reset", None)):
            raise ValueError("repeat: the controller has no reset() to start a task again")
        self.log = log
        self.clock = MonotonicClock()
        self.chain = Chain(load_crx10ia_l(), cell.tool.T_flange_tool.to_pose())
        c = cell.controller
        self.summary = SessionSummary(cell.name, False, f"{c.host}:{c.port}")
        self.realtime: RealtimeLoop | None = None
        self.layer: SafetyLayer | None = None
        self._stages: list[Stage] = []
        self._source: StreamMotionWrenchSource | NetFTSensor | None = None
        self._estimator: TargetEstimator | None = None
        self._external: ExternalVision | None = None
        self._camera_summary: dict[str, Any] = {}
        self._collector: IdleCollector | None = None

    # ----------------------------------------------------------------- entry points

    def dry_run(self) -> SessionSummary:
        """Checks every address the session would use (:mod:`vfal.runtime.preflight`), each
        within ``runtime.check_timeout_s``, and reads the limits; sends no motion. Raises
        :class:`SessionRefused` listing every failed check (``summary.checks`` has them all)."""
        s = self.summary
        s.dry_run = True
        timeout_s = self.cell.runtime.check_timeout_s
        ctrl = self.cell.controller
        checks: list[Check] = []
        if ctrl.use_rmi:
            checks.append(
                run_check("robot RMI", address(ctrl.host, ctrl.rmi_port, "tcp"), self._check_rmi)
            )
        checks.append(
            run_check(
                "robot Stream Motion",
                address(ctrl.host, ctrl.port, "udp"),
                self._check_stream_motion,
            )
        )
        checks += ft_checks(self.cell, self.clock, timeout_s)
        checks += camera_checks(self.cell)
        checks += estimator_checks(self.cell, self.clock, timeout_s)
        s.checks = [c.to_json() for c in checks]
        for c in checks:
            self.log(c.line())
        failed = [c for c in checks if not c.ok]
        if failed:
            raise SessionRefused("; ".join(c.line() for c in failed))
        return s

    def _check_rmi(self) -> str:
        ctrl = self.cell.controller
        cfg = ctrl.rmi().model_copy(update={"timeout_s": self.cell.runtime.check_timeout_s})
        rmi = RMIClient(cfg)
        try:
            rmi.connect()
            self.summary.rmi_status = rmi.status()
        except RMIError as e:
            raise CheckFailed(str(e)) from e
        finally:
            rmi.close()
        return f"FRC_GetStatus {self.summary.rmi_status}"

    def _check_stream_motion(self) -> str:
        # The query's tries share the check's time, as the Net F/T's start requests do.
        retries = self.cell.controller.stream_motion(request_force=False).query_retries
        client = self._client(reply_timeout_s=self.cell.runtime.check_timeout_s / retries)
        try:
            try:
                client.connect()
            except StreamMotionError as e:
                raise CheckFailed(str(e)) from e
            self._read_limits(client)
        finally:
            client.close()
            self.summary.packets_sent = client.stats.packets_sent
            self.summary.packets_received = client.stats.packets_received
        assert self.summary.limits is not None
        return f"protocol version {self.summary.limits['protocol_version']}, limits read"

    def run(self, seconds: float) -> SessionSummary:
        """One task of at most ``seconds`` on the real clock; see the module docstring."""
        if not (math.isfinite(seconds) and seconds > 0):
            raise ValueError(f"seconds: {seconds} must be > 0")
        _check_cell(self.cell, dry_run=False)
        v = self.cell.vision
        if isinstance(v, ExternalVisionSection):
            self._external = self._external_vision(v)
        else:
            self._estimator = self._target_estimator()
        old_switch = sys.getswitchinterval()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        rt = self.cell.runtime
        # Before any thread starts, so that every thread of the session inherits it.
        sched = apply_scheduling(
            rt.priority,
            fifo_priority=rt.fifo_priority,
            nice=rt.nice,
            cpus=rt.cpus,
            log=lambda m: self.log(f"layout: {m}"),
        )
        self.summary.layout = {
            "gc": rt.gc,
            "priority": rt.priority,
            "streaming": rt.streaming,
            "applied": sched.applied,
            "notes": sched.notes,
        }
        # The one full collection (and the freeze) before anything streams: from here on the
        # collector runs only in the control cycle's idle time.
        self._collector = IdleCollector(self.clock).start() if rt.gc == "idle" else None
        rmi: RMIClient | None = None
        client = self._client(streaming=rt.streaming)
        netft: NetFTSensor | None = None
        vision: VisionWorker | ExternalVision | None = None
        try:
            rmi = self._launch_program()
            try:
                self._connect(client)
                self._start(client)
            except SessionRefused:
                if rmi is not None:
                    self._abort_program(rmi)
                raise
            source, netft = self._wrench_source(client)
            self._source = source
            vision = self._vision()
            self._task(client, source, vision, seconds)
        finally:
            client.stop()
            client.close()
            if netft is not None:
                netft.close()
            if vision is not None:
                vision.stop()
            if self._external is not None:
                self._external.stop()  # also when refused before the task (closing is idempotent)
            if rmi is not None:
                rmi.close()
            self._close_camera()
            sys.setswitchinterval(old_switch)
            restore_scheduling(sched)
            if self._collector is not None:
                self._collector.stop()
                self.summary.layout |= {
                    "gc_idle_collections": self._collector.collections,
                    "gc_skipped_no_slack": self._collector.skipped_no_slack,
                }
            self._finish(client, vision)
        return self.summary

    # ----------------------------------------------------------------- steps

    def _client(self, reply_timeout_s: float | None = None, streaming: str = "thread") -> Streaming:
        """The session's client (``streaming``: ``thread`` in this process, ``process`` in a
        child with the cell's scheduling and collector); the dry run's is in this process."""
        cfg = self.cell.controller.stream_motion(
            request_force=self.cell.ft.source == "stream_motion"
        )
        # The wire's TCP speed stays under the cell's safety limit too, not only the
        # controller's 750 mm/s: the tracker converging on a shaped target can outrun it.
        update: dict[str, Any] = {"tcp_speed_cap_m_s": self.cell.safety.tcp_speed_m_s}
        if reply_timeout_s is not None:
            update["reply_timeout_s"] = reply_timeout_s
        cfg = cfg.model_copy(update=update)
        if streaming == "thread":
            return StreamMotionClient(cfg, self.chain, self.clock)
        rt = self.cell.runtime
        layout = ChildLayout(
            priority=rt.priority,
            fifo_priority=rt.fifo_priority,
            nice=rt.nice,
            cpus=rt.cpus,
            gc=rt.gc,
            switch_interval_s=GIL_SWITCH_INTERVAL_S,
        )
        return StreamMotionProcess(cfg, self.chain, self.clock, layout)

    def _launch_program(self) -> RMIClient | None:
        ctrl = self.cell.controller
        if not ctrl.use_rmi:
            return None
        rmi = RMIClient(ctrl.rmi())
        try:
            rmi.connect()
            rmi.initialize()
            rmi.call_program()
        except RMIError as e:
            rmi.close()
            raise SessionRefused(f"RMI: {e}") from e
        self.log(f"RMI: STREAM_MOTN launched on {ctrl.host}:{ctrl.rmi_port}")
        return rmi

    @staticmethod
    def _abort_program(rmi: RMIClient) -> None:
        try:
            rmi.abort()
        except RMIError:
            pass  # best effort: the program waits at IBGN and moves nothing

    def _connect(self, client: Streaming) -> None:
        try:
            client.connect()
        except StreamMotionError as e:
            raise SessionRefused(f"Stream Motion: {e}") from e
        if isinstance(client, StreamMotionProcess) and self.summary.layout is not None:
            self.summary.layout["streaming_notes"] = client.child_notes
        self._read_limits(client)

    def _read_limits(self, client: Streaming) -> None:
        s = self.summary
        s.control_period_s = client.control_period_s
        assert client.capability is not None
        s.start_move = client.capability.start_move
        s.limits = _limits_json(client)
        self.log(f"Stream Motion at {s.controller}: version {pk.PROTOCOL_VERSION}, limits read")

    def _start(self, client: Streaming) -> None:
        inner = self.controller.inner
        if not isinstance(inner, VFALController):
            pass
        elif abs((ctrl_period := inner.config.control_period_s) - client.control_period_s) > 1e-9:
            raise SessionRefused(
                f"the controller reports a {client.control_period_s * 1e3:g} ms cycle; the VFAL "
                f"controller is configured for {ctrl_period * 1e3:g} ms"
            )
        try:
            client.start()
        except StreamMotionError as e:
            raise SessionRefused(f"Stream Motion: {e}") from e

    def _wrench_source(
        self, client: Streaming
    ) -> tuple[StreamMotionWrenchSource | NetFTSensor, NetFTSensor | None]:
        ft = self.cell.ft
        if ft.source == "stream_motion":
            return StreamMotionWrenchSource(client, ft.mounting(), ft.zero_window), None
        sensor = NetFTSensor(ft.netft(), ft.mounting(), self.clock, ft.zero_window)
        try:
            sensor.start()
        except NetFTError as e:
            raise SessionRefused(f"Net F/T: {e}") from e
        return sensor, sensor

    def _target_estimator(self) -> TargetEstimator:
        """The vision worker's step for the cell's source; a camera source's mesh, recording
        and device are opened here, before anything moves."""
        v = self.cell.vision
        assert v is not None and not isinstance(v, ExternalVisionSection)
        if isinstance(v, SyntheticTargetSection):
            return SyntheticHoleCamera(
                v.T_base_hole.to_pose(),
                np.array(v.motion_amplitude_m),
                v.motion_period_s,
                v.latency_s,
                v.position_noise_m,
                math.radians(v.rotation_noise_deg),
                v.seed,
            )
        try:
            est = EstimatorProcess(v, self.clock.origin_s)
        except CameraSetupError as e:
            raise SessionRefused(str(e)) from e
        self.log(f"vision: {v.source} through the CAD estimator on {v.model.mesh}")
        return est

    def _external_vision(self, v: ExternalVisionSection) -> ExternalVision:
        """The external estimator's receiver, started and through its first clock exchange."""
        link = EstimatorLink(v, self.clock)
        try:
            link.start()
        except OSError as e:
            raise SessionRefused(f"external estimator at {v.host}:{v.port}: {e}") from e
        if not link.wait_synced(v.sync_timeout_s):
            link.close()
            raise SessionRefused(
                f"external estimator at {v.host}:{v.port}: no PONG within {v.sync_timeout_s:g} s "
                "(is the estimator running? examples/external_estimator_server.py is one)"
            )
        self.log(
            f"vision: external estimator at {v.host}:{v.port}, clock offset "
            f"{link.sync.offset_s:+.6f} s +- {link.sync.uncertainty_s * 1e3:.3f} ms"
        )
        return ExternalVision(link, v.T_base_camera.to_pose(), v.T_object_hole.to_pose())

    def _vision(self) -> VisionWorker | ExternalVision:
        v = self.cell.vision
        assert v is not None
        if self._external is not None:
            return self._external
        assert self._estimator is not None and not isinstance(v, ExternalVisionSection)
        return VisionWorker(self._estimator, self.clock, v.rate_hz).start()

    def _close_camera(self) -> None:
        if isinstance(self._estimator, EstimatorProcess):
            self._camera_summary = self._estimator.summary()
            self._estimator.close()

    def _settle_and_zero(self, layer: SafetyLayer) -> None:
        """Holds the start pose while the sensor fills its zeroing window, then zeroes it."""
        wrenches = layer.wrench_source
        assert wrenches is not None
        T_start = layer.tool_state().T_base_tool
        dt = layer.control_period_s
        t = self.clock.now_s()
        for _ in range(self.cell.ft.zero_window + SETTLE_EXTRA_CYCLES):
            layer.command(T_start, np.zeros(6))
            t += dt
            self.clock.sleep_until(t)
        try:
            wrenches.zero()
        except NoSampleError as e:
            raise SessionRefused(
                f"no force data from ft.source {self.cell.ft.source!r}: {e} (Stream Motion: is "
                "the sensor configured for status type 204? the fake needs --force)"
            ) from e
        wrenches.read()  # samples from before the zero carry no bias: drop them
        if layer.state is SafetyState.HOLD:
            layer.resume()  # a stale-sensor hold while the first samples arrived, at rest
        if layer.state is not SafetyState.OK:
            raise SessionRefused(f"safety layer {layer.state.value} before the task started")

    def _task(
        self,
        client: Streaming,
        source: StreamMotionWrenchSource | NetFTSensor,
        vision: VisionWorker | ExternalVision,
        seconds: float,
    ) -> None:
        layer = SafetyLayer(
            client,
            self.cell.safety,
            wrench_source=source,
            chain=self.chain,
            q_seed_rad=client.joint_positions_rad(),
            clock=self.clock,
            hole_estimate=getattr(self.controller.inner, "hole_estimate", None),
        )
        self.layer = layer
        self._settle_and_zero(layer)
        wrenches = layer.wrench_source
        assert wrenches is not None
        collector = self._collector
        loop = ControlLoop(
            layer,
            wrenches,
            vision,
            self.clock,
            self.controller,
            layer.control_period_s,
            idle=collector.idle if collector is not None else None,
        )
        self.realtime = RealtimeLoop(
            loop,
            layer,
            self.watchdog,
            backend_fault=lambda: client.fault,
            on_cycle=self._on_cycle,
            max_duration_s=seconds,
        )
        self.log(f"task started ({seconds:g} s at most)")
        self.realtime.run()

    def _on_cycle(self, c: Cycle) -> StopReason | None:
        stage = c.command.stage
        tasks = self.summary.tasks
        if not tasks:
            tasks.append({"start_s": c.time_s, "end": None, "end_s": None, "fin_peaks": None})
        if not self._stages or self._stages[-1] is not stage:
            self._stages.append(stage)
            self.log(f"{c.time_s:8.3f} s  stage {stage.value}")
            if stage is Stage.COMPLETE:
                tasks[-1]["fin_peaks"] = c.command.info.fin_peaks
                inner = self.controller.inner
                if isinstance(inner, VFALController):
                    tasks[-1]["fin_peak_forces_n"] = [round(f, 2) for f in inner.fins.peaks_n]
        est = self._estimator
        if isinstance(est, EstimatorProcess) and est.ended:
            return StopReason.VISION_ENDED
        if not self.stop_at_task_end or stage not in (Stage.DONE, Stage.FAILED):
            return None
        tasks[-1] |= {"end": "completed" if stage is Stage.DONE else "failed", "end_s": c.time_s}
        if self.repeat:
            self.controller.inner.reset()  # type: ignore[attr-defined]
            tasks.append({"start_s": c.time_s, "end": None, "end_s": None, "fin_peaks": None})
            self.log(f"{c.time_s:8.3f} s  task {len(tasks)}")
            return None
        return StopReason.COMPLETED if stage is Stage.DONE else StopReason.TASK_FAILED

    def _finish(self, client: Streaming, vision: VisionWorker | ExternalVision | None) -> None:
        s = self.summary
        st = client.stats
        if isinstance(client, StreamMotionProcess) and s.layout is not None:
            s.layout["streaming_hops"] = client.hops
        s.packets_sent, s.packets_received = st.packets_sent, st.packets_received
        s.sequence_gaps, s.command_timeouts = st.sequence_gaps, st.command_timeouts
        s.ik_failures = st.ik_failures
        s.alarms = list(st.faults)
        s.stages = [x.value for x in self._stages]
        reached = [x for x in self._stages if x in STAGE_ORDER]
        if reached:
            s.stage_reached = max(reached, key=STAGE_ORDER.index).value
        s.inserted = Stage.COMPLETE in self._stages
        peaks = [t["fin_peaks"] for t in s.tasks if t["fin_peaks"] is not None]
        s.fin_peaks = peaks[-1] if peaks else None
        rt = self.realtime
        if rt is not None:
            s.cycles = rt.jitter.count
            s.missed_deadlines = rt.missed_deadlines
            j = rt.jitter.summary()
            s.jitter_p50_ms, s.jitter_p99_ms = j["jitter_p50_ms"], j["jitter_p99_ms"]
            s.jitter_max_ms, s.jitter_histogram = j["jitter_max_ms"], j["jitter_histogram"]
            if rt.started_s is not None and rt.ended_s is not None:
                s.duration_s = rt.ended_s - rt.started_s
            if rt.trip is not None:
                s.stop_reason, s.stop_detail = rt.trip.reason.value, rt.trip.detail
                s.watchdog = rt.trip.to_json()
            cs = self.controller.summary()
            s.controller_step_p50_ms = cs["controller_step_p50_ms"]
            s.controller_step_p99_ms = cs["controller_step_p99_ms"]
            s.controller_step_max_ms = cs["controller_step_max_ms"]
        if self.layer is not None:
            s.safety_events = [
                {"time_s": e.time_s, "kind": e.kind, "detail": e.detail} for e in self.layer.events
            ]
            s.corridor_peak_mm = self.layer.corridor_peak_m * 1e3
        if self._source is not None:
            s.ft_bias_sensor = [float(x) for x in self._source.bias_sensor]
        if vision is not None:
            s.vision = {
                "source": self.cell.vision.source if self.cell.vision else None,
                "captures": vision.captures,
                "delivered": vision.delivered,
                "errors": vision.errors,
                "last_error": vision.last_error,
            }
            s.vision |= self._camera_summary
            if isinstance(vision, ExternalVision):
                s.vision |= vision.summary()
        inner = self.controller.inner
        if isinstance(inner, VFALController):
            f = inner.filter
            s.target_filter = {
                "accepted": f.n_accepted,
                "rejected": f.n_rejected,
                "stale": f.n_stale,
                "out_of_order": f.n_out_of_order,
                "lost": f.n_lost,
            }
