"""The per-cycle VFAL controller: one :meth:`VFALController.step` per 8 ms control cycle.

The runtime calls, once per cycle::

    cmd = controller.step(now_s, tool_state, wrench, new_observations)
    robot.command(cmd.T_base_tool_target, cmd.twist_base_tool_terminal)

with ``tool_state`` the robot's measured pose (:class:`vfal.interfaces.ToolState`), ``wrench`` the
sensor samples of the cycle averaged to 125 Hz (:func:`vfal.spatial.average_wrench`; None when
no finite sample arrived) and ``new_observations`` the target estimates that became available
since the previous call (any order, possibly stale or flagged lost).

Frames: ``T_base_tool`` is the tool centre point (the tip of the held nut), tool +z = insertion
direction; ``T_base_hole`` has its origin at the centre of the hole's entry, +z into the hole;
perfect alignment is ``T_base_tool == T_base_hole``.

Contact stage state (task frame N): at contact the measured tool pose is frozen as N. The LML
pose is ``p = [1000 R_N' (t_tool - t_N) (mm), deg(log(R_N' R_tool))]``, the rotation vector of the
tool relative to N in degrees; the wrench is rotated from the tool frame into N, and the control
``u`` (mm | deg) is an offset in N, so the command is ``N * pose(p + u)``. N's +z is the
insertion direction, so the prior G_u = -K0 is meaningful in it.

Faults: a non-finite tool pose/twist or a missing/non-finite wrench never becomes motion. The
cycle returns the last safe target pose with **zero terminal velocity** (the robot settles at a
pose it was already asked to reach; following a moving hole blind for even a few cycles would
be worse than a 0.08 mm lag per missed cycle), flags FAULT_POSE / FAULT_WRENCH, does not advance
the stage machine, and discards the learning pair that spans the fault. The first good cycle
continues where it left off and reports FAULT_CLEARED. Mis-shaped inputs raise ValueError.

Speed: the contact stage runs every 8 ms, and on this 6 x 19 problem each NumPy call costs more
than the arithmetic it does, so the cycle works on Python floats (3-vectors, rotations as nine
row-major entries, :mod:`vfal.spatial.so3`) and calls NumPy only for the 19-dimensional model
update, the solve and the output arrays; the held state between cycles (last command, task frame,
learning anchor, low-passed twist) is floats too. The output objects skip the frozen
dataclasses' per-field setattr and checks (:func:`vfal.spatial.pose.pose_from_arrays`,
:func:`_command`): the arrays are built here, in shape. benchmarks/control_step.py times it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from vfal.control.approach_tracker import ApproachTracker, PoseTarget, rate_limited
from vfal.control.config import ContactPolicy, ControllerConfig, TerminalVelocity
from vfal.control.contact_tracker import ContactTracker
from vfal.control.fin_peaks import FinEvent, FinPeakDetector
from vfal.control.insertion_step import (
    DEG_TO_RAD,
    M_TO_MM,
    MM_TO_M,
    RAD_TO_DEG,
    insertion_params,
    surface_search_step,
)
from vfal.control.lateral_relief import lateral_relief_velocity
from vfal.control.lml import LinearForceModel
from vfal.control.stages import Event, Stage, StageInputs, StageMachine, cycles_of
from vfal.control.target_filter import (
    ObservationOutcome,
    TargetFilter,
    TargetObservation,
    TargetPrediction,
)
from vfal.control.vision_regularised import (
    ControlSolver,
    adaptive_lambda,
    expected_force_z,
    shape_step_floats,
)
from vfal.interfaces import ToolState
from vfal.spatial import Pose, Wrench
from vfal.spatial.pose import pose_from_arrays
from vfal.spatial.so3 import (
    FLOAT64,
    Mat3,
    Quat,
    Vec3,
    exp3,
    log3,
    mat_mul,
    mat_t_vec,
    mat_to_quat,
    quat_exp,
    quat_log,
    quat_mul,
    quat_mul_conj,
    quat_to_mat,
)

FloatArray = NDArray[np.float64]

_ZERO6 = np.zeros(6)
_ZERO6.setflags(write=False)
_ZERO6_F = (0.0,) * 6
_Z = np.array([0.0, 0.0, 1.0])
_HELD_STAGES = (Stage.WAIT_TARGET, Stage.COMPLETE, Stage.DONE, Stage.FAILED)
_CONTACT_STAGES = (Stage.CONTACT, Stage.INSERT)
_NO_EVENTS: frozenset[Event] = frozenset()
_new_tuple = tuple.__new__
"""Builds a NamedTuple from a tuple of all its fields without its generated Python-level
``__new__`` (a frame per construction; four per cycle on the hot path)."""


class _Held(NamedTuple):
    """The last command, held between cycles as Python floats (base frame)."""

    position_m: Sequence[float]  # (3) [m]
    rotation: Mat3  # R_base_tool, row-major
    twist: Sequence[float]  # (6) [m/s, rad/s]
    quat: Quat | None = None  # the rotation as a quaternion, where the stage had it


def _pose_in_N(RN: Mat3, d_base_m: Vec3, rotvec_rad: Vec3) -> list[float]:
    """A pose in the task frame N, LML units [mm | deg]: ``R_N' d`` of a base-frame offset
    ``d`` from N's origin [m] and a rotation vector already in N [rad]."""
    n0, n1, n2, n3, n4, n5, n6, n7, n8 = RN
    ex, ey, ez = d_base_m
    rx, ry, rz = rotvec_rad
    return [
        (n0 * ex + n3 * ey + n6 * ez) * M_TO_MM,
        (n1 * ex + n4 * ey + n7 * ez) * M_TO_MM,
        (n2 * ex + n5 * ey + n8 * ez) * M_TO_MM,
        rx * RAD_TO_DEG,
        ry * RAD_TO_DEG,
        rz * RAD_TO_DEG,
    ]


def _floats(cmd: PoseTarget) -> _Held:
    return _Held(cmd.position_m.tolist(), tuple(cmd.rotation.ravel().tolist()), cmd.twist.tolist())


class StepInfo(NamedTuple):
    """Diagnostics of one step (cheap to build; for logs and the experiments).

    Attributes:
        lambda_reg: lambda used by this cycle's solve [N^2/mm^2] (nan if no solve).
        u: (6,) control of this cycle's solve after shaping [mm | deg], or None.
        fin_peaks: Fin peaks counted in the current attempt.
        retries: Failed attempts re-initialised so far.
        retreats: Retreats on lost tracking so far.
        tracking_age_s: Age of the newest accepted estimate [s].
        faulted: This cycle held because of bad input.
    """

    lambda_reg: float
    u: FloatArray | None
    fin_peaks: int
    retries: int
    retreats: int
    tracking_age_s: float
    faulted: bool


@dataclass(frozen=True, eq=False)
class ControlCommand:
    """What the runtime sends to :meth:`vfal.interfaces.RobotMotion.command` this cycle.

    Attributes:
        T_base_tool_target: Tool pose to reach at the end of the cycle (base frame).
        twist_base_tool_terminal: (6,) [v m/s, w rad/s] tool twist on reaching it (base frame).
        stage: Stage of this cycle.
        events: What happened this cycle (transitions, fin peaks, faults, dropped estimates).
        info: Diagnostics.
    """

    T_base_tool_target: Pose
    twist_base_tool_terminal: FloatArray
    stage: Stage
    events: frozenset[Event]
    info: StepInfo


def _command(
    T_base_tool_target: Pose,
    twist_base_tool_terminal: FloatArray,
    stage: Stage,
    events: frozenset[Event],
    info: StepInfo,
) -> ControlCommand:
    """``ControlCommand(...)`` for the step's output: what the frozen dataclass's ``__init__``
    does, without its five ``object.__setattr__`` calls (a microsecond per cycle)."""
    cmd = object.__new__(ControlCommand)
    fields = cmd.__dict__
    fields["T_base_tool_target"] = T_base_tool_target
    fields["twist_base_tool_terminal"] = twist_base_tool_terminal
    fields["stage"] = stage
    fields["events"] = events
    fields["info"] = info
    return cmd


class VFALController:
    """The VFAL controller family; the method is chosen by ``config.method``.

    Args:
        config: Controller configuration; :func:`vfal.control.methods.method_config` builds the
            named methods.
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config if config is not None else ControllerConfig()
        c = self.config
        self.filter = TargetFilter(c.target_filter)
        # The blocking pipelines' contact-stage view of the target: the same estimates, folded
        # in as they arrive (methods.py: sync_vfal, high_frequency_controller).
        self._contact_filter = (
            self.filter
            if c.method.contact_latency_compensation
            else TargetFilter(c.target_filter.model_copy(update={"compensate_latency": False}))
        )
        self.model = LinearForceModel(config=c.lml)
        self.solver = ControlSolver(self.model, c.insertion.axial_stiffness_floor_n_per_mm)
        self.fins = FinPeakDetector(c.fin_peaks)
        self.tracker = ApproachTracker(c.tracker)
        self.stages = StageMachine(
            c.control_period_s,
            c.tracker.align_dwell_s,
            c.recovery.reacquire_dwell_s,
            c.recovery.max_retries,
            c.recovery.insert_timeout_s,
        )
        m = c.method
        self._uses_vision_in_contact = m.contact_policy is ContactPolicy.VISION or (
            m.retreat_on_lost_in_contact
        )
        self._needs_prediction_in_contact = (
            m.contact_policy is ContactPolicy.VISION
            or c.insertion.lambda_reg > 0.0
            or m.adaptive_lambda
            or m.terminal_velocity is TerminalVelocity.FILTER
        )
        dt = c.control_period_s
        ins = c.insertion
        # The decision's parameters, derived with their reasons where the readable decision
        # reads them (vfal.control.insertion_step).
        dp = insertion_params(c)
        self._decision_period_s = dp.decision_period_s
        self._insert_step_mm = dp.insert_step_mm
        self._max_lat_mm = dp.max_lateral_mm
        self._max_rot_deg = dp.max_rotation_deg
        # Read every cycle (the configuration is frozen): plain attributes.
        self._force_at_vision_rate = m.force_at_vision_rate
        self._jam_recovery = m.jam_recovery
        self._vision_policy = m.contact_policy is ContactPolicy.VISION
        self._decide_on_vision = m.decide_on_vision
        self._learn_online = m.learn_online
        self._adaptive_lambda = m.adaptive_lambda
        self._lateral_relief = dp.lateral_relief
        self._search = dp.surface_search
        self._search_max_cycles = cycles_of(c.surface_search.max_s, dt)
        self._search_cycles = 0
        ct = c.contact_tracking
        # Beyond the paper: the held nut's lateral motion from the force, once engaged.
        self.contact_tracker = (
            ContactTracker(ct.accel_psd_mm2_s3, ct.measurement_std_mm, ct.initial_speed_std_mm_s)
            if m.contact_tracking
            else None
        )
        self._ct_k = ct.gripper_lateral_stiffness_n_per_mm
        self._ct_peaks = ct.min_fin_peaks
        self._contact_threshold_n = ins.contact_threshold_n
        self._f_max_n = dp.f_max_n
        self._delta_n = dp.delta_n
        self._lambda_reg = ins.lambda_reg
        self._solve_ridge = dp.solve_ridge
        self._execution_lead_s = c.execution_lead_s
        self._velocity_gain_per_s = dp.velocity_gain_per_s
        self._velocity_gain_lat = self._velocity_gain_per_s / M_TO_MM  # [1/s] per mm of u
        self._velocity_gain_rot = self._velocity_gain_per_s / RAD_TO_DEG  # [1/s] per deg of u
        self._decision_period_mm = self._decision_period_s * M_TO_MM  # [s mm/m]
        self._learn_u_accum = m.learn_online and not c.learn_executed_offset
        self._filter_velocity = m.terminal_velocity is TerminalVelocity.FILTER
        tau = c.terminal_velocity_smoothing_s
        self._twist_a = min(1.0, dt / tau) if tau > 0.0 else None  # None: no low-pass
        self._blend_b = dp.command_blend
        # The learning pair [s (19), wrench (6)] of the model update, filled in place each cycle
        # (the model reads it during the update and keeps nothing).
        self._pair = np.empty(25)
        self._pair_s, self._pair_y = self._pair[:19], self._pair[19:]
        self.reset()

    def reset(self) -> None:
        """A new task: forget the target, the model, the stage and the counters' state."""
        self.filter.reset()
        if self._contact_filter is not self.filter:
            self._contact_filter.reset()
        self.model.reset()
        self.fins.reset()
        self.stages.reset()
        self._last: _Held | None = None
        self._faulted = False
        self._aligned = False
        self._h_m = 0.0  # descent: height above entry; lift/retreat: progress
        self._motion_origin: Pose | None = None  # start pose of a lift / retreat
        self._hole_at_lift: Pose | None = None
        # Task frame N (set at contact): arrays for the logs, floats for the cycle.
        self._N_R = np.eye(3)
        self._N_t = np.zeros(3)
        self._N_Rf: Mat3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        self._N_tf: Sequence[float] = (0.0, 0.0, 0.0)
        self._v_pre: Sequence[float] = _ZERO6_F
        # Learning anchor (p, F, t, v), all in N: the state the next wrench is paired with.
        self._anchor: tuple[list[float], list[float], float, list[float]] | None = None
        self._u_accum: list[float] = [0.0] * 6
        self._held_wrench: list[float] | None = None
        self._twist_f: list[float] = [0.0] * 6  # low-passed terminal twist actually commanded
        self._twist_fb: Sequence[float] = _ZERO6_F  # contact: the control's velocity term
        self._v_ref_of: Sequence[float] | None = None  # cache of _reference_in_N
        self._v_ref_N: Mat3 | None = None
        self._v_ref_n: list[float] = [0.0] * 6
        self._v_ref_dz_mm = 0.0
        self._N_q: Quat = (1.0, 0.0, 0.0, 0.0)  # R_N as a quaternion
        self._A: Quat = self._N_q  # cache of _reference_in_N_rotation
        self._A_of: Mat3 | None = None
        self._A_N: Mat3 | None = None
        self._decision_twist: Sequence[float] = _ZERO6_F  # sync_vfal: the last decision's twist
        self._decision_fb: Sequence[float] = _ZERO6_F  # ... and its velocity term

    def hole_estimate(self, t_s: float) -> Pose | None:
        """The target filter's hole ``T_base_hole`` at ``t_s`` [s], unsmoothed; None before the
        first estimate and while tracking is lost (what the safety layer's corridor is checked
        against: :class:`vfal.safety.HoleEstimate`). Reads the filter without changing it."""
        f = self.filter
        if not f.initialised or f.tracking(t_s)[0]:
            return None
        position, rotvec, _ = f.predict_floats(t_s)
        R = mat_mul(f.reference_rotation, exp3(*rotvec))
        return Pose(np.array(position), np.array(R).reshape(3, 3))

    # -- the cycle ----------------------------------------------------------------------------

    def step(
        self,
        now_s: float,
        tool_state: ToolState,
        wrench: Wrench | None,
        new_observations: Sequence[TargetObservation] = (),
    ) -> ControlCommand:
        """One control cycle (see the module docstring).

        Raises:
            ValueError: on mis-shaped inputs (the boundary contract).
        """
        twist = tool_state.twist_base_tool
        if type(twist) is not np.ndarray or twist.dtype is not FLOAT64:
            twist = np.asarray(twist, dtype=np.float64)
        if twist.shape != (6,):
            raise ValueError(f"tool_state.twist_base_tool: expected shape (6,), got {twist.shape}")
        T_tool = tool_state.T_base_tool
        events: list[Event] = []
        new_vision = False
        for obs in new_observations:
            outcome = self.filter.add(obs, now_s)
            if self._contact_filter is not self.filter:
                self._contact_filter.add(obs, now_s)
            if outcome in (ObservationOutcome.REJECTED_OUTLIER, ObservationOutcome.INVALID):
                events.append(Event.OBSERVATION_REJECTED)
            elif outcome is ObservationOutcome.STALE:
                events.append(Event.OBSERVATION_STALE)
            elif outcome is not ObservationOutcome.LOST:
                new_vision = True

        # One cheap test on the whole cycle's input (a sum is finite iff every term is, barring
        # overflow, which is bad data too); the per-input tests run only when it fails. The
        # floats are the cycle's working copy of the input.
        tool_p = T_tool.position_m.tolist()
        tool_R = T_tool.rotation.ravel().tolist()
        F_tool = wrench.wrench_tool.tolist() if wrench is not None else None
        finite = F_tool is not None and math.isfinite(
            sum(tool_p) + sum(tool_R) + sum(twist.tolist()) + sum(F_tool)
        )
        if not finite:
            pose_ok = T_tool.is_finite() and bool(np.isfinite(twist).all())
            wrench_ok = wrench is not None and bool(np.isfinite(wrench.wrench_tool).all())
            if not (pose_ok and wrench_ok):
                return self._hold_on_fault(now_s, T_tool, pose_ok, wrench_ok, events)
        assert F_tool is not None
        if self._faulted:
            self._faulted = False
            events.append(Event.FAULT_CLEARED)
        if self._last is None:
            self._last = _Held(tool_p, tuple(tool_R), _ZERO6_F)

        if self._force_at_vision_rate:
            if new_vision or self._held_wrench is None:
                self._held_wrench = F_tool
            F_tool = self._held_wrench
        fresh_force = new_vision or not self._force_at_vision_rate

        lost, age_s = self.filter.tracking(now_s)
        stage = self.stages.stage
        in_contact = stage in _CONTACT_STAGES
        jam = False
        if in_contact and fresh_force:
            fin = self.fins.update(-F_tool[2])
            if fin is FinEvent.PEAK:
                events.append(Event.FIN_PEAK)
            jam = fin is FinEvent.JAM and self._jam_recovery
        fx, fy, fz = F_tool[0], F_tool[1], F_tool[2]
        inputs = _new_tuple(
            StageInputs,
            (  # all fields, in order
                not lost,  # tracking_ok
                self._aligned,  # aligned
                math.sqrt(fx * fx + fy * fy + fz * fz) > self._contact_threshold_n,  # contact
                fz <= self._f_max_n,  # complete
                jam,  # jam
                False if in_contact else self._motion_done(stage),  # motion_done (none in contact)
                self._uses_vision_in_contact,  # vision_in_contact
            ),
        )
        new_stage, transition_events = self.stages.step(inputs)
        events.extend(transition_events)
        if new_stage is not stage:
            self._enter(new_stage, now_s, T_tool)

        lambda_reg, u = math.nan, None
        last = self._last
        if new_stage in _HELD_STAGES:
            cmd = _Held(last.position_m, last.rotation, _ZERO6_F)
        elif new_stage in (Stage.APPROACH, Stage.DESCEND):
            cmd = _floats(self._approach(new_stage, now_s, T_tool))
        elif new_stage in _CONTACT_STAGES:
            if self._vision_policy:
                cmd = _floats(self._vision_insert(now_s, T_tool))
            elif self._decide_on_vision and not new_vision and new_stage is Stage.INSERT:
                # Blocked on the estimator: the robot goes on executing the last decision, its
                # pose carried along by that decision's terminal velocity, and that decision's
                # velocity term of the control stays in the terminal twist (its gain is scaled
                # to the decision period, see __init__; docs/control.md, methods). The
                # decision's reference velocity, not the last cycle's smoothed output: that
                # would feed the smoothing state back into the pose it carries.
                c_dt = self.config.control_period_s
                tw = self._decision_twist
                (px, py, pz), (vx, vy, vz, wx, wy, wz) = last.position_m, tw
                cmd = _Held(
                    (px + vx * c_dt, py + vy * c_dt, pz + vz * c_dt),
                    mat_mul(exp3(wx * c_dt, wy * c_dt, wz * c_dt), last.rotation),
                    tw,
                )
                self._twist_fb = self._decision_fb
            else:
                cmd, lambda_reg, u = self._force_insert(
                    now_s, tool_p, tool_R, F_tool, fresh_force, lost
                )
                self._decision_twist = cmd.twist
                self._decision_fb = self._twist_fb
        else:
            cmd = _floats(self._lift_or_retreat(new_stage, now_s))
        twist_out = self._smooth_twist(cmd.twist)
        if new_stage in _CONTACT_STAGES:
            t0, t1, t2, t3, t4, t5 = twist_out
            b0, b1, b2, b3, b4, b5 = self._twist_fb
            twist_out = [t0 + b0, t1 + b1, t2 + b2, t3 + b3, t4 + b4, t5 + b5]
        self._twist_fb = _ZERO6_F
        self._last = _new_tuple(_Held, (cmd.position_m, cmd.rotation, twist_out, cmd.quat))
        # One allocation for the output's position, rotation, twist and u (separate views).
        out = np.array([*cmd.position_m, *cmd.rotation, *twist_out, *(u or ())])
        return _command(
            pose_from_arrays(out[:3], out[3:12].reshape(3, 3)),
            out[12:18],
            new_stage,
            frozenset(events) if events else _NO_EVENTS,
            _new_tuple(
                StepInfo,
                (
                    lambda_reg,
                    None if u is None else out[18:],
                    self.fins.peak_count,
                    self.stages.retries,
                    self.stages.retreats,
                    age_s,
                    False,
                ),
            ),
        )

    def _smooth_twist(self, twist: Sequence[float]) -> list[float]:
        """First-order low-pass of the commanded terminal twist (docs/control.md, "Command
        shaping"): the cell's limit stage answers steps of the terminal velocity with
        millimetre reference excursions; a held zero twist stays zero."""
        a = self._twist_a
        if a is None:
            self._twist_f = list(twist)
        else:
            f0, f1, f2, f3, f4, f5 = self._twist_f
            t0, t1, t2, t3, t4, t5 = twist
            self._twist_f = [
                f0 + a * (t0 - f0),
                f1 + a * (t1 - f1),
                f2 + a * (t2 - f2),
                f3 + a * (t3 - f3),
                f4 + a * (t4 - f4),
                f5 + a * (t5 - f5),
            ]
        return self._twist_f

    def _last_target(self) -> PoseTarget:
        """The last command as arrays (the approach and lift stages work on arrays)."""
        last = self._last
        assert last is not None
        return PoseTarget(
            np.array(last.position_m), np.array(last.rotation).reshape(3, 3), np.array(last.twist)
        )

    # -- stages -------------------------------------------------------------------------------

    def _hold_on_fault(
        self, now_s: float, T_tool: Pose, pose_ok: bool, wrench_ok: bool, events: list[Event]
    ) -> ControlCommand:
        if not pose_ok:
            events.append(Event.FAULT_POSE)
        if not wrench_ok:
            events.append(Event.FAULT_WRENCH)
        self._faulted = True
        self._twist_f = [0.0] * 6
        self._anchor = None
        self._u_accum = [0.0] * 6
        if self._last is None:
            if not pose_ok:
                raise RuntimeError(
                    "VFALController.step: the first tool pose is not finite, no safe pose to hold"
                )
            self._last = _floats(PoseTarget(T_tool.position_m, T_tool.rotation, _ZERO6))
        else:
            self._last = _Held(self._last.position_m, self._last.rotation, _ZERO6_F)
        _, age_s = self.filter.tracking(now_s)
        return ControlCommand(
            Pose(np.array(self._last.position_m), np.array(self._last.rotation).reshape(3, 3)),
            _ZERO6.copy(),
            self.stages.stage,
            frozenset(events),
            StepInfo(
                math.nan,
                None,
                self.fins.peak_count,
                self.stages.retries,
                self.stages.retreats,
                age_s,
                True,
            ),
        )

    def _enter(self, stage: Stage, now_s: float, T_tool: Pose) -> None:
        c = self.config
        if stage is Stage.APPROACH:
            self._aligned = False
        elif stage is Stage.DESCEND:
            self._h_m = c.tracker.standoff_m
        elif stage is Stage.CONTACT:
            self._search_cycles = 0
            if self.contact_tracker is not None:
                self.contact_tracker.reset()
            self._N_R = T_tool.rotation.copy()
            self._N_t = T_tool.position_m.copy()
            self._N_Rf = tuple(self._N_R.ravel().tolist())
            self._N_q = mat_to_quat(self._N_Rf)
            self._N_tf = self._N_t.tolist()
            self.model.reset()
            self.fins.reset()
            self._anchor = None
            self._u_accum = [0.0] * 6
            self._held_wrench = None
            self._v_pre = (
                self.filter.predict_floats(now_s + c.execution_lead_s)[2]
                if self.filter.initialised
                else _ZERO6_F
            )
            self._h_m = -float(self._hole_frame_depth(now_s, T_tool))
        elif stage in (Stage.LIFT, Stage.RECOVERY_LIFT, Stage.RETREAT):
            last = self._last_target()
            self._motion_origin = Pose(last.position_m, last.rotation)
            self._h_m = 0.0
            self._hole_at_lift = None
            if stage is not Stage.RETREAT and self.filter.initialised:
                pred = self.filter.predict(now_s)
                self._hole_at_lift = Pose(pred.position_m, pred.rotation)

    def _hole_frame_depth(self, now_s: float, T_tool: Pose) -> float:
        """Depth of the tool tip below the hole entry along the hole's +z [m] (0 if unknown)."""
        if not self.filter.initialised:
            return 0.0
        pred = self.filter.predict(now_s)
        return float(pred.rotation[:, 2] @ (T_tool.position_m - pred.position_m))

    def _prediction(self, now_s: float) -> TargetPrediction:
        return self.filter.predict(now_s + self.config.execution_lead_s, smoothed=True)

    def _approach(self, stage: Stage, now_s: float, T_tool: Pose) -> PoseTarget:
        c = self.config.tracker
        dt = self.config.control_period_s
        pred = self._prediction(now_s)
        z_hole = pred.rotation[:, 2]
        twist = pred.twist
        if stage is Stage.APPROACH:
            h = c.standoff_m
        else:
            self._h_m = max(self._h_m - c.descend_speed_m_s * dt, -c.max_descent_below_entry_m)
            h = self._h_m
            twist = twist.copy()
            twist[:3] += z_hole * c.descend_speed_m_s
        goal = pred.position_m - h * z_hole
        target = PoseTarget(goal, pred.rotation, twist)
        if stage is Stage.APPROACH:
            err = T_tool.position_m - goal
            self._aligned = float(math.sqrt(err @ err)) < c.align_tolerance_m
        return self.tracker.command(
            target, T_tool.position_m, T_tool.rotation, self._last_target(), dt
        )

    def _vision_insert(self, now_s: float, T_tool: Pose) -> PoseTarget:
        """Vision-only insertion: keep tracking the hole and go deeper at the insertion speed."""
        dt = self.config.control_period_s
        v = self.config.insertion.insert_speed_m_s
        pred = self._prediction(now_s)
        z_hole = pred.rotation[:, 2]
        self._h_m -= v * dt
        twist = pred.twist.copy()
        twist[:3] += z_hole * v
        target = PoseTarget(pred.position_m - self._h_m * z_hole, pred.rotation, twist)
        return self.tracker.command(
            target, T_tool.position_m, T_tool.rotation, self._last_target(), dt
        )

    def _force_insert(
        self,
        now_s: float,
        tool_p: Sequence[float],
        tool_R: Sequence[float],
        F_tool: Sequence[float],
        fresh_force: bool,
        lost: bool,
    ) -> tuple[_Held, float, list[float]]:
        """One decision of eq. 2 in the task frame N (see the module docstring), on floats:
        ``tool_p`` (3) [m], ``tool_R`` (nine entries, row-major) and ``F_tool`` (6) [N, N m];
        ``lost``: tracking is lost.

        The products with N's rotation ``R_N`` (entries ``n0..n8``, row-major) and with the
        tool's rotation in N are written out (the arithmetic of :func:`mat_vec`,
        :func:`mat_t_vec` and :func:`mat_mul_tn`, term for term): a call per 3-vector costs
        more than its nine products.

        The readable twin: :func:`vfal.control.insertion_step.insertion_decision` (and its
        pieces, the blend and the learning pair), the same decision on arrays in the paper's
        symbols; tests/control/test_insertion_step.py holds the two equal on real insertion
        cycles. A change here is a change there."""
        n0, n1, n2, n3, n4, n5, n6, n7, n8 = self._N_Rf
        nx, ny, nz = self._N_tf
        # The tool in N: position R_N' (t - t_N), rotation R_rel = R_N' R_tool.
        b0, b1, b2, b3, b4, b5, b6, b7, b8 = tool_R
        r00 = n0 * b0 + n3 * b3 + n6 * b6
        r01 = n0 * b1 + n3 * b4 + n6 * b7
        r02 = n0 * b2 + n3 * b5 + n6 * b8
        r10 = n1 * b0 + n4 * b3 + n7 * b6
        r11 = n1 * b1 + n4 * b4 + n7 * b7
        r12 = n1 * b2 + n4 * b5 + n7 * b8
        r20 = n2 * b0 + n5 * b3 + n8 * b6
        r21 = n2 * b1 + n5 * b4 + n8 * b7
        r22 = n2 * b2 + n5 * b5 + n8 * b8
        RN = self._N_Rf
        p = _pose_in_N(
            RN,
            (tool_p[0] - nx, tool_p[1] - ny, tool_p[2] - nz),
            log3((r00, r01, r02, r10, r11, r12, r20, r21, r22)),
        )
        # Force and torque, tool -> N: R_rel F.
        f0, f1, f2, f3, f4, f5 = F_tool
        F = [
            r00 * f0 + r01 * f1 + r02 * f2,
            r10 * f0 + r11 * f1 + r12 * f2,
            r20 * f0 + r21 * f1 + r22 * f2,
            r00 * f3 + r01 * f4 + r02 * f5,
            r10 * f3 + r11 * f4 + r12 * f5,
            r20 * f3 + r21 * f4 + r22 * f5,
        ]

        # A lost track is never extrapolated: the force-only fallbacks (v_pre, p) take over.
        pred = None
        if self._needs_prediction_in_contact and not lost:
            pred = self._contact_filter.predict_smoothed(now_s + self._execution_lead_s)
        v_ref: Sequence[float]
        if self._filter_velocity and pred is not None:
            v_ref = pred[2]
        else:
            v_ref = self._v_pre

        if fresh_force:
            if self._learn_online and self._anchor is not None:
                p_a, F_a, t_a, v_a = self._anchor
                if self._learn_u_accum:
                    u_learn = self._u_accum
                else:
                    # The offset the tool really made relative to the hole's own motion
                    # (docs/control.md, "Command shaping"): the position controller executes
                    # only part of a commanded offset within a cycle.
                    dt = now_s - t_a
                    u_learn = [
                        p[0] - p_a[0] - v_a[0] * dt,
                        p[1] - p_a[1] - v_a[1] * dt,
                        p[2] - p_a[2] - v_a[2] * dt,
                        p[3] - p_a[3] - v_a[3] * dt,
                        p[4] - p_a[4] - v_a[4] * dt,
                        p[5] - p_a[5] - v_a[5] * dt,
                    ]
                self._pair[:] = [*p_a, *F_a, *u_learn, 1.0, *F]  # s (19), wrench (6)
                self.model.update_unchecked(self._pair_s, self._pair_y)
        v_n, target_dz_mm = self._reference_in_N(v_ref)
        if fresh_force:
            self._anchor = (p, F, now_s, v_n)
            self._u_accum = [0.0] * 6
        if pred is not None:
            (hx, hy, hz), r_hole, _ = pred
            # R_N' R_base_hole = (R_N' R_ref) exp(r), the first factor cached.
            p_t = _pose_in_N(
                RN,
                (hx - nx, hy - ny, hz - nz),
                quat_log(quat_mul(self._reference_in_N_rotation(), quat_exp(*r_hole))),
            )
        else:
            p_t = p.copy()
        insert_step_mm = self._insert_step_mm
        if self._search is not None and pred is not None:
            # Beyond the paper: the tip pressing on the panel beside the bore backs off to a
            # light touch, and the vision term slides it over (insertion_step's
            # surface_search_step). Force peaks while the tool is above the bore are its
            # touches, not fins: the detector starts again.
            insert_step_mm, on_surface = surface_search_step(
                p[2] - p_t[2],
                -F[2],
                insert_step_mm,
                self._search,
                self._search_cycles < self._search_max_cycles,
            )
            if on_surface:
                self.fins.reset()
                if insert_step_mm < 0.0:
                    self._search_cycles += 1
        ct = self.contact_tracker
        if ct is not None and fresh_force:
            # Beyond the paper: the nut at t_xy + F_xy / k (vfal.control.contact_tracker), its
            # velocity in place of the reference's lateral velocity once a fin is through
            # (counted after the surface search's reset: a touch beside the bore is no fin).
            k_ct = self._ct_k
            mx, my = p[0] + F[0] / k_ct, p[1] + F[1] / k_ct
            if ct.engaged:
                ct.update(now_s, mx, my)
            elif self.fins.peak_count >= self._ct_peaks:
                ct.start(now_s, mx, my, v_n[0], v_n[1])
        # Along z the regulariser's target is the insertion progress itself, not the entry
        # (the tool is meant to go past it); z is normalised after the solve anyway.
        p_t[2] = p[2] + target_dz_mm + insert_step_mm

        lambda_reg = self._lambda_reg
        if self._adaptive_lambda and pred is not None:
            hvx, hvy, hvz = pred[2][:3]
            t_exec = now_s + self._execution_lead_s
            lambda_reg = adaptive_lambda(
                self.config.adaptive_lambda,
                math.sqrt(hvx * hvx + hvy * hvy + hvz * hvz),
                sum(self.filter.position_variance(t_exec).tolist()) / 3.0,
                self.filter.health(now_s).nis_ema,
            )
        F_exp_z = expected_force_z(F[2], self._delta_n, self._f_max_n)
        u = self.solver.solve(p, F, F_exp_z, p_t, lambda_reg, self._solve_ridge)
        u = shape_step_floats(u, target_dz_mm, insert_step_mm, self._max_lat_mm, self._max_rot_deg)
        u0, u1, u2, u3, u4, u5 = u
        if self._learn_u_accum:
            a0, a1, a2, a3, a4, a5 = self._u_accum
            self._u_accum = [a0 + u0, a1 + u1, a2 + u2, a3 + u3, a4 + u4, a5 + u5]

        # The command N * pose(p + u): position t_N + R_N (p + u) / 1000.
        qx, qy, qz = (p[0] + u0) * MM_TO_M, (p[1] + u1) * MM_TO_M, (p[2] + u2) * MM_TO_M
        position: Sequence[float] = (
            nx + (n0 * qx + n1 * qy + n2 * qz),
            ny + (n3 * qx + n4 * qy + n5 * qz),
            nz + (n6 * qx + n7 * qy + n8 * qz),
        )
        q_rel = quat_exp(
            (p[3] + u3) * DEG_TO_RAD, (p[4] + u4) * DEG_TO_RAD, (p[5] + u5) * DEG_TO_RAD
        )
        T_dec = self._decision_period_s
        position, quat = self._blend_contact_command(position, quat_mul(self._N_q, q_rel), T_dec)
        # Terminal velocity: the target's (paper), plus the insertion speed the z step asks for
        # relative to it. A position controller with a response lag executes an offset from the
        # current pose only partly within one cycle; without the insertion speed in its velocity
        # reference it would creep (the z-speed normalisation would not hold).
        if self._velocity_gain_per_s > 0.0:
            k_lat, k_rot = self._velocity_gain_lat, self._velocity_gain_rot
            self._twist_fb = (  # R_N u, lateral part of the position and all of the rotation
                (n0 * u0 + n1 * u1) * k_lat,
                (n3 * u0 + n4 * u1) * k_lat,
                (n6 * u0 + n7 * u1) * k_lat,
                (n0 * u3 + n1 * u4 + n2 * u5) * k_rot,
                (n3 * u3 + n4 * u4 + n5 * u5) * k_rot,
                (n6 * u3 + n7 * u4 + n8 * u5) * k_rot,
            )
        if self._lateral_relief is not None:
            # Beyond the paper: move with the lateral contact force beyond the deadband
            # (vfal.control.lateral_relief), in N's x, y; unsmoothed, with the velocity term.
            ax, ay = lateral_relief_velocity(F[0], F[1], *self._lateral_relief)
            if ax != 0.0 or ay != 0.0:
                fb = self._twist_fb
                self._twist_fb = (
                    fb[0] + n0 * ax + n1 * ay,
                    fb[1] + n3 * ax + n4 * ay,
                    fb[2] + n6 * ax + n7 * ay,
                    *fb[3:],
                )
        twist: Sequence[float] = v_ref
        if ct is not None and ct.engaged:
            # The nut's lateral velocity in place of the reference's: v_ref + R_N (v_nut -
            # v_ref,N)_xy. (Through the twist's low-pass: unsmoothed, its noise through the
            # arm's velocity loop ejected most nuts, 10 of 100 on 2d_human_agile.)
            vx, vy = ct.velocity_mm_s
            dvx, dvy = (vx - v_n[0]) * MM_TO_M, (vy - v_n[1]) * MM_TO_M
            twist = (
                v_ref[0] + (n0 * dvx + n1 * dvy),
                v_ref[1] + (n3 * dvx + n4 * dvy),
                v_ref[2] + (n6 * dvx + n7 * dvy),
                *v_ref[3:],
            )
        dz_rel_mm = u2 - target_dz_mm
        if dz_rel_mm != 0.0:
            v_dz = dz_rel_mm / self._decision_period_mm  # N's z axis is R_N's third column
            twist = (twist[0] + n2 * v_dz, twist[1] + n5 * v_dz, twist[2] + n8 * v_dz, *twist[3:])
        return _new_tuple(_Held, (position, quat_to_mat(quat), twist, quat)), lambda_reg, u

    def _reference_in_N(self, v_ref: Sequence[float]) -> tuple[list[float], float]:
        """The reference twist in N [mm/s | deg/s] and its z step over the decision period
        [mm]. They change only when an estimate is folded in (or at contact), so they are
        cached on the identity of the twist and of N."""
        if v_ref is not self._v_ref_of or self._N_Rf is not self._v_ref_N:
            RN = self._N_Rf
            vx, vy, vz = mat_t_vec(RN, v_ref[0], v_ref[1], v_ref[2])
            wx, wy, wz = mat_t_vec(RN, v_ref[3], v_ref[4], v_ref[5])
            self._v_ref_n = [vx * M_TO_MM, vy * M_TO_MM, vz * M_TO_MM]
            self._v_ref_n += [wx * RAD_TO_DEG, wy * RAD_TO_DEG, wz * RAD_TO_DEG]
            # The z step's rate: N's z axis is RN's third column, so it is vz.
            self._v_ref_dz_mm = vz * (self._decision_period_s * M_TO_MM)
            self._v_ref_of, self._v_ref_N = v_ref, RN
        return self._v_ref_n, self._v_ref_dz_mm

    def _reference_in_N_rotation(self) -> Quat:
        """R_N' R_ref as a quaternion, the target filter's reference rotation in N (cached on
        the identity of both; they change only at contact and when the filter re-initialises)."""
        R_ref = self._contact_filter.reference_rotation  # the filter pred came from
        if R_ref is not self._A_of or self._N_Rf is not self._A_N:
            w, x, y, z = self._N_q
            self._A = quat_mul((w, -x, -y, -z), mat_to_quat(R_ref))
            self._A_of, self._A_N = R_ref, self._N_Rf
        return self._A

    def _blend_contact_command(
        self, position: Sequence[float], quat: Quat, T_dec: float
    ) -> tuple[Sequence[float], Quat]:
        """Moves the command laterally (and in rotation) from the previous one, advanced by its
        terminal velocity over the decision period, toward ``measured + u`` with the time
        constant ``contact_command_smoothing_s``; along N's z it is ``measured + u`` exactly
        (docs/control.md, "Command shaping"). Rotations as quaternions (``quat``: the command
        ``measured + u``)."""
        b, last = self._blend_b, self._last
        if b <= 0.0 or last is None:
            return position, quat
        (lx, ly, lz), lv = last.position_m, last.twist
        rx, ry, rz = lx + lv[0] * T_dec, ly + lv[1] * T_dec, lz + lv[2] * T_dec
        x, y, z = position
        px, py, pz = rx + b * (x - rx), ry + b * (y - ry), rz + b * (z - rz)
        # Along the insertion axis the command stays exact: the z normalisation holds per cycle.
        RN = self._N_Rf
        zx, zy, zz = RN[2], RN[5], RN[8]
        along = zx * (x - px) + zy * (y - py) + zz * (z - pz)
        pos = (px + zx * along, py + zy * along, pz + zz * along)
        # R = exp(b log(R_cmd R_last')) R_last: a fraction b of the way along the geodesic.
        q_last = last.quat if last.quat is not None else mat_to_quat(last.rotation)
        ex, ey, ez = quat_log(quat_mul_conj(quat, q_last))
        return pos, quat_mul(quat_exp(b * ex, b * ey, b * ez), q_last)

    def _motion_done(self, stage: Stage) -> bool:
        c = self.config
        if stage is Stage.DESCEND:
            return self._h_m <= -c.tracker.max_descent_below_entry_m
        if stage in (Stage.LIFT, Stage.RECOVERY_LIFT):
            return self._h_m >= c.insertion.lift_height_m
        if stage is Stage.RETREAT:
            return self._h_m >= c.recovery.retreat_height_m
        return False

    def _lift_or_retreat(self, stage: Stage, now_s: float) -> PoseTarget:
        """Rise along -z of the hole (lift) or of the tool (retreat) at the lift speed.

        A lift follows the hole laterally while it is tracked (the nut may still be in it); a
        retreat moves straight up in the base frame from where tracking was lost.
        """
        c = self.config
        dt = c.control_period_s
        speed = c.insertion.lift_speed_m_s
        height = (
            c.recovery.retreat_height_m if stage is Stage.RETREAT else c.insertion.lift_height_m
        )
        moving = self._h_m < height
        self._h_m = min(self._h_m + speed * dt, height)
        origin = self._motion_origin
        assert origin is not None
        last = self._last_target()
        hole0 = self._hole_at_lift
        health = self.filter.health(now_s)
        twist = np.zeros(6)
        if stage is not Stage.RETREAT and hole0 is not None and not health.lost:
            pred = self._prediction(now_s)
            hole_now = Pose(pred.position_m, pred.rotation)
            T_hole_tool = hole0.inverse() @ origin
            up = -self._h_m * _Z
            goal = hole_now @ Pose(T_hole_tool.position_m + up, T_hole_tool.rotation)
            twist[:] = pred.twist
            if moving:
                twist[:3] -= pred.rotation[:, 2] * speed
        else:
            axis = (
                origin.rotation[:, 2]
                if stage is Stage.RETREAT
                else (hole0.rotation[:, 2] if hole0 is not None else origin.rotation[:, 2])
            )
            goal = Pose(origin.position_m - self._h_m * axis, origin.rotation)
            if moving:
                twist[:3] = -axis * speed
        tr = c.tracker
        position, rotation = rate_limited(
            goal.position_m,
            goal.rotation,
            last.position_m,
            last.rotation,
            tr.max_speed_m_s * dt,
            tr.max_ang_speed_rad_s * dt,
        )
        return PoseTarget(position, rotation, twist)
