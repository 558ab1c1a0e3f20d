"""One trial: a method drives the simulated cell from its start pose until it completes,
fails, or runs out of time, on the simulated clock (deterministic, faster than real time).

Rates (paper: Experiment Setup): the F/T sensor samples at 250 Hz and its samples are averaged
per 8 ms control cycle (125 Hz); vision captures at 20 Hz and each estimate arrives after its
latency. The controller never blocks on vision: synchronous variants emulate blocking inside
the controller (they decide once per estimate), as the paper describes.

Metrics (shared/reference/method_notes.md, Metrics): ``approached`` is contact reached (the
approach stage succeeded); ``success`` is completion (Fz reached F_max) with at most one fin
outside the hole; ``wrench_mse`` is the mean over contact-stage cycles of ||m * F||^2 with
m = [1, 1, 0, 1, 1, 1]; ``force_mse`` (Fx^2 + Fy^2) and ``torque_mse`` (Tx^2 + Ty^2 + Tz^2)
add up to it. Units N^2 and (N m)^2. The wrench is the one the sensor reports, about its own
measurement origin (the tool plate), as the paper's F_observed: see :func:`wrench_metrics`.
``torque_mse_tcp`` is the torque about the tool centre point, which the controller works with.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from vfal.control import ControllerConfig, VFALController, method_config
from vfal.control.stages import Event, Stage
from vfal.perception.fast_estimator import FieldOfView
from vfal.runtime.frames import FrameSink, RenderingVision, TappedCamera
from vfal.runtime.loop import ControlLoop, Cycle
from vfal.runtime.vision import CadVision, TruthPlusNoiseVision, VisionSource
from vfal.safety import SafetyConfig, SafetyLayer, SafetyState
from vfal.scenario import Scenario

if TYPE_CHECKING:
    from vfal.sim.cell import SimCell

CONTACT_STAGES = (Stage.CONTACT, Stage.INSERT)
# The safety layer of simulated trials: the robot's rules (workspace, force, torque, NaN, stale
# sensor), with commands passed through unshaped, since the simulated industrial controller
# behind it enforces the arm's own velocity, acceleration, jerk and TCP speed limits (a second
# tracker in series would lag every command and drop the terminal velocity).
SIM_SAFETY = SafetyConfig(shape_motion=False, tcp_speed_m_s=0.75)


def wrench_metrics(
    wrenches_tcp: np.ndarray, sensor_to_tcp_m: float
) -> tuple[float, float, float, float]:
    """The paper's contact metrics over one trial's contact-stage cycles.

    Args:
        wrenches_tcp: (n, 6) wrenches [N, N m] in the tool frame, torque about the tool centre
            point (the project's convention, ``vfal/spatial/wrench.py``), n >= 1.
        sensor_to_tcp_m: distance [m] from the sensor's measurement origin up the tool axis to
            the tool centre point (the sensor's frame is the tool frame moved back along +z).

    Returns:
        ``(wrench_mse, force_mse, torque_mse, torque_mse_tcp)``: means over the cycles of
        ||m * F||^2 (m = [1, 1, 0, 1, 1, 1]), Fx^2 + Fy^2 and Tx^2 + Ty^2 + Tz^2, with the
        torque about the sensor's origin (wrench = force + torque), and the last with the
        torque about the tool centre point.

    The paper's metric is over "F_observed", the sensor's reading, and an F/T sensor reports
    the torque about its own origin, where a lateral contact force F at the tip adds a moment
    L |F|. (The paper's torque and force columns agree with that: their ratio is 0.12-0.14 on
    every method, a lever of 0.34-0.38 m.) Moving the moment point from the TCP back to the
    origin, by r = (0, 0, L) from the origin to the TCP: T_sensor = T_tcp + r x F =
    T_tcp + (-L Fy, L Fx, 0).
    """
    W = np.asarray(wrenches_tcp, dtype=np.float64)
    if W.ndim != 2 or W.shape[1] != 6 or W.shape[0] < 1:
        raise ValueError(f"wrenches_tcp: expected shape (n >= 1, 6), got {W.shape}")
    L = float(sensor_to_tcp_m)
    fx, fy = W[:, 0], W[:, 1]
    tx, ty, tz = W[:, 3], W[:, 4], W[:, 5]
    force = float(np.mean(fx * fx + fy * fy))
    t_tcp = float(np.mean(tx * tx + ty * ty + tz * tz))
    sx, sy = tx - L * fy, ty + L * fx
    torque = float(np.mean(sx * sx + sy * sy + tz * tz))
    return force + torque, force, torque, t_tcp


@dataclass
class TrialResult:
    """One results line (``vfal run --json`` prints it; ``results.jsonl`` holds one per trial).

    :meth:`to_json` writes the fields under their names but for ``lambda_reg``, the column
    ``lambda`` of the results schema (:mod:`vfal.experiments.results`)."""

    method: str
    scenario: str
    seed: int
    lambda_reg: float | None
    approached: bool
    inserted: bool
    success: bool
    wrench_mse: float | None
    force_mse: float | None
    torque_mse: float | None
    torque_mse_tcp: float | None
    duration_s: float
    failure_reason: str | None
    recoveries: int
    fins_outside: int
    fin_peaks: int
    contact_cycles: int
    wall_s: float
    events: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["lambda"] = d.pop("lambda_reg")  # the results column (vfal.experiments.results)
        return d


ESTIMATORS = ("fast", "cad")


class TrialObserver(Protocol):
    """What :func:`run_trial` calls while it runs (e.g. :class:`vfal.experiments.TrialRecorder`):
    ``on_cycle`` after every control cycle, ``on_event`` for each controller event and once at
    the end (name ``end``, detail the failure reason or ``success``)."""

    def on_cycle(self, cell: SimCell, cycle: Cycle) -> None: ...

    def on_event(self, time_s: float, name: str, detail: str = "") -> None: ...


def field_of_view(cell: SimCell) -> FieldOfView | None:
    """Where the cell's camera sees the hole, for the fast estimator (the scenario's
    ``vision.view_margin_fraction``; None where that is None)."""
    from vfal.sim.camera import intrinsics_from_fovy

    c, margin = cell.scenario.camera, cell.scenario.vision.view_margin_fraction
    if margin is None:
        return None
    intr = intrinsics_from_fovy(c.width_px, c.height_px, c.fovy_deg)
    return FieldOfView(cell.camera_pose(), intr, margin * c.height_px)


def make_vision(cell: SimCell, estimator: str, frames: TappedCamera | None = None) -> VisionSource:
    """The trial's vision source by name: ``fast`` (truth plus fitted noise and latency) or
    ``cad`` (the CAD estimator on rendered frames, with the simulator's camera pose), both with
    the scenario's calibration error (``vision.calibration_error_*``) and its other real-cell
    errors (:func:`vfal.runtime.vision.vision_error_model`; none by default).

    With ``frames`` (a tap on the cell's camera) every capture at the vision rate lands in the
    tap: the CAD estimator's own frames, or, for ``fast``, frames rendered for the purpose.
    """
    from vfal.perception.calibration import calibration_error_map, draw_calibration_error
    from vfal.runtime.vision import vision_error_model

    scn = cell.scenario
    v = scn.vision
    # The scenario's calibration error, drawn once per trial from its own stream; the CAD
    # pipeline believes the camera at T_base_camera @ dT, which maps every estimate by
    # T_base_camera @ dT @ T_base_camera^-1 (the fast estimator applies that map).
    k = v.per_trial_bias_scale
    dT = draw_calibration_error(
        cell.rng_calibration, k * v.calibration_error_mm, k * v.calibration_error_deg
    )
    # The other real-cell errors, on their own stream (none by default).
    errors = vision_error_model(v, cell.rng_vision_errors)
    if estimator == "fast":
        T_bias = None
        if dT is not None:
            T_bias = calibration_error_map(cell.camera_pose(), dT)
        fast = TruthPlusNoiseVision(
            scn,
            cell,
            cell.rng_vision,
            T_bias,
            field_of_view(cell),
            errors,
            cell.camera_pose(),
        )
        if frames is None:
            return fast
        return RenderingVision(fast, frames, scn.camera.rate_hz)
    if estimator == "cad":
        from vfal.perception import CadEstimatorConfig, CadPoseEstimator
        from vfal.runtime.sim_perception import sim_base_cad_model

        model = sim_base_cad_model(cell.model)
        cam = cell.camera()
        T_base_camera = cam.T_world_camera() if dT is None else cam.T_world_camera() @ dT
        return CadVision(
            cam if frames is None else frames,
            CadPoseEstimator(model, CadEstimatorConfig()),
            T_base_camera,
            model.T_object_hole,
            scn.camera.rate_hz,
            scn.vision.latency_s,
            errors,
        )
    raise ValueError(f"unknown estimator {estimator!r}: allowed values {list(ESTIMATORS)}")


def trial_controller_config(
    method: str, scenario: Scenario, lambda_reg: float | None = None
) -> ControllerConfig:
    """The method's controller configuration for a trial on ``scenario``: the controller's
    period is the scenario's arm controller period (one value, read from the scenario and
    validated with the rest), and the fin-peak monitor expects the nut's fin count (the user
    knows the fastener; the paper's recovery checks for "the expected peak")."""
    cfg = method_config(method, lambda_reg=lambda_reg)
    data = cfg.model_dump()
    data["control_period_s"] = scenario.controller.control_period_s
    data["fin_peaks"]["expected_peaks"] = scenario.nut.fins
    return type(cfg).model_validate(data)


def run_trial(
    scenario: Scenario,
    method: str,
    seed: int,
    *,
    lambda_reg: float | None = None,
    estimator: str | None = None,
    recorder: TrialObserver | None = None,
    frame_sinks: Sequence[FrameSink] = (),
) -> TrialResult:
    """Runs one trial. The seed fixes the base trajectory, the nut's draws and all noise, so
    every method sees the same world for the same seed (paired trials). ``estimator``
    overrides the scenario's ``vision.estimator``; ``recorder`` observes every cycle.

    ``frame_sinks`` (e.g. :class:`vfal.experiments.TrialVideo`) get the camera's frames at the
    vision rate (``camera.rate_hz``), each after the cycle it was captured in; the frames do
    not change the results (:mod:`vfal.runtime.frames`)."""
    from vfal.sim.cell import SimCell

    wall0 = time.perf_counter()
    cell = SimCell(scenario, seed)
    cfg = trial_controller_config(method, scenario, lambda_reg)
    controller = VFALController(cfg)
    tap = TappedCamera(cell.camera()) if frame_sinks else None
    vision = make_vision(cell, estimator or scenario.vision.estimator, tap)
    # The safety layer stands between the controller and the simulated arm, as on the robot:
    # the controller only ever sees the layer and the layer's wrench source.
    # No hole estimate, so no corridor below the entry (a hardware session's check): in the
    # simulator its figures are measured instead (docs/hardware.md, "The corridor"), since
    # failing trials wander past any radius that successful ones stay within before they fail
    # another way, and a stop there would change their recorded failure reasons.
    safety = SafetyLayer(cell.robot, SIM_SAFETY, wrench_source=cell.ft, clock=cell)
    assert safety.wrench_source is not None
    loop = ControlLoop(
        safety, safety.wrench_source, vision, cell, controller, cell.robot.control_period_s
    )
    t_end = scenario.trial.max_duration_s
    sq = []
    events: dict[str, int] = {}
    approached = False
    completed_outside: int | None = None
    info = None
    reason: str | None = None
    while True:
        if cell.now_s() >= t_end - 1e-9:
            reason = "timeout"
            break
        c = loop.cycle()
        cmd, w = c.command, c.wrench
        if recorder is not None:
            recorder.on_cycle(cell, c)
            for e in cmd.events:
                recorder.on_event(c.time_s, e.value)
        if tap is not None:
            for frame in tap.take():
                for sink in frame_sinks:
                    sink.on_frame(frame, c)
        stage, info = cmd.stage, cmd.info
        for e in cmd.events:
            events[e.value] = events.get(e.value, 0) + 1
        if Event.CONTACT in cmd.events:
            approached = True
        if Event.COMPLETE in cmd.events and completed_outside is None:
            completed_outside = cell.truth().fins_outside
        if stage in CONTACT_STAGES and w is not None:
            sq.append(w.wrench_tool)
        if stage in (Stage.DONE, Stage.FAILED):
            if stage is Stage.FAILED:
                reason = (
                    "retries_exhausted" if Event.RETRIES_EXHAUSTED.value in events else "failed"
                )
            break
        if cell.unstable:
            reason = "sim_unstable"
            break
        if safety.state is SafetyState.STOPPED:
            reason = "safety_stopped"
            break
        if cell.ejected:
            reason = "ejected"
            break
    truth = cell.truth()
    inserted = completed_outside is not None and completed_outside <= 1
    if completed_outside is not None and not inserted and reason is None:
        reason = "fins_outside"
    if reason is None and not inserted:
        reason = "incomplete"
    if reason == "timeout" and completed_outside is not None:
        reason = None if inserted else "fins_outside"
    wm = fm = tm = tm_tcp = None
    if sq:
        wm, fm, tm, tm_tcp = wrench_metrics(np.asarray(sq), cell.geometry.nut_offset_m)
    if not approached and reason in (None, "incomplete", "timeout"):
        reason = "approach_" + (reason or "failed")
    if recorder is not None:
        recorder.on_event(cell.now_s(), "end", "success" if inserted else str(reason))
    return TrialResult(
        method=method,
        scenario=scenario.name,
        seed=seed,
        lambda_reg=cfg.insertion.lambda_reg,
        approached=approached,
        inserted=inserted,
        success=inserted,
        wrench_mse=wm,
        force_mse=fm,
        torque_mse=tm,
        torque_mse_tcp=tm_tcp,
        duration_s=cell.now_s(),
        failure_reason=None if inserted else reason,
        recoveries=(info.retries + info.retreats) if info else 0,
        fins_outside=truth.fins_outside if completed_outside is None else completed_outside,
        fin_peaks=info.fin_peaks if info else 0,
        contact_cycles=len(sq),
        wall_s=time.perf_counter() - wall0,
        events=events,
    )
