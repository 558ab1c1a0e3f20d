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
from vfal.control.fin_peaks import FinEvent, FinPeakDetector
from vfal.control.lml import LinearForceModel
from vfal.control.so3 import exp_so3, log_so3
from vfal.control.stages import Event, Stage, StageInputs, StageMachine
from vfal.control.target_filter import (
    ObservationOutcome,
    TargetFilter,
    TargetObservation,
    TargetPrediction,
    TrackingHealth,
)
from vfal.control.vision_regularised import (
    adaptive_lambda,
    expected_force,
    shape_step,
    solve_control,
)
from vfal.interfaces import ToolState
from vfal.spatial import Pose, Wrench

FloatArray = NDArray[np.float64]

_M_TO_MM = 1000.0
_RAD_TO_DEG = 180.0 / math.pi
_ZERO6 = np.zeros(6)
_ZERO6.setflags(write=False)
_Z = np.array([0.0, 0.0, 1.0])
_ONE = np.ones(1)
_HELD_STAGES = (Stage.WAIT_TARGET, Stage.COMPLETE, Stage.DONE, Stage.FAILED)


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
        self.fins = FinPeakDetector(c.fin_peaks)
        self.tracker = ApproachTracker(c.tracker)
        self.stages = StageMachine(
            c.control_period_s,
            c.tracker.align_dwell_s,
            c.recovery.reacquire_dwell_s,
            c.recovery.max_retries,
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
        self._decision_period_s = c.vision_period_s if m.decide_on_vision else dt
        scale = self._decision_period_s / dt
        self._insert_step_mm = ins.insert_speed_m_s * self._decision_period_s * _M_TO_MM
        # A bound on the lateral lead of the command over the measured pose, not a speed: it
        # does not scale with the decision period (docs/control.md, "Command shaping").
        self._max_lat_mm = ins.max_step_lateral_m * _M_TO_MM
        self._max_rot_deg = (
            ins.max_step_rotation_rad * scale * _RAD_TO_DEG if ins.control_rotation else 0.0
        )
        self.reset()

    def reset(self) -> None:
        """A new task: forget the target, the model, the stage and the counters' state."""
        self.filter.reset()
        if self._contact_filter is not self.filter:
            self._contact_filter.reset()
        self.model.reset()
        self.fins.reset()
        self.stages.reset()
        self._last: PoseTarget | None = None
        self._faulted = False
        self._aligned = False
        self._h_m = 0.0  # descent: height above entry; lift/retreat: progress
        self._motion_origin: Pose | None = None  # start pose of a lift / retreat
        self._hole_at_lift: Pose | None = None
        self._N_R = np.eye(3)
        self._N_t = np.zeros(3)
        self._N_RT = np.eye(3)
        self._v_pre = _ZERO6
        self._anchor: tuple[FloatArray, FloatArray, float, FloatArray] | None = None  # (p, F, t, v)
        self._u_accum = np.zeros(6)
        self._held_wrench: FloatArray | None = None
        self._twist_f = np.zeros(6)  # low-passed terminal twist actually commanded
        self._twist_fb = _ZERO6  # contact stage: the control's velocity term, not low-passed
        self._decision_twist = _ZERO6  # sync_vfal: the last decision's terminal twist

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
        twist = np.asarray(tool_state.twist_base_tool, dtype=np.float64)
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
        # overflow, which is bad data too); the per-input tests run only when it fails.
        finite = wrench is not None and math.isfinite(
            sum(T_tool.position_m.tolist())
            + sum(T_tool.rotation.ravel().tolist())
            + sum(twist.tolist())
            + sum(wrench.wrench_tool.tolist())
        )
        if not finite:
            pose_ok = T_tool.is_finite() and bool(np.isfinite(twist).all())
            wrench_ok = wrench is not None and bool(np.isfinite(wrench.wrench_tool).all())
            if not (pose_ok and wrench_ok):
                return self._hold_on_fault(now_s, T_tool, pose_ok, wrench_ok, events)
        assert wrench is not None
        if self._faulted:
            self._faulted = False
            events.append(Event.FAULT_CLEARED)
        if self._last is None:
            self._last = PoseTarget(T_tool.position_m, T_tool.rotation, _ZERO6)

        F_tool = wrench.wrench_tool
        m = self.config.method
        if m.force_at_vision_rate:
            if new_vision or self._held_wrench is None:
                self._held_wrench = F_tool
            F_tool = self._held_wrench
        fresh_force = new_vision or not m.force_at_vision_rate

        health = self.filter.health(now_s)
        stage = self.stages.stage
        jam = False
        if stage in (Stage.CONTACT, Stage.INSERT) and fresh_force:
            fin = self.fins.update(-float(F_tool[2].item()))
            if fin is FinEvent.PEAK:
                events.append(Event.FIN_PEAK)
            jam = fin is FinEvent.JAM and m.jam_recovery
        ins = self.config.insertion
        fx, fy, fz = F_tool[:3].tolist()
        inputs = StageInputs(
            tracking_ok=not health.lost,
            aligned=self._aligned,
            contact=math.sqrt(fx * fx + fy * fy + fz * fz) > ins.contact_threshold_n,
            complete=fz <= ins.f_max_n,
            jam=jam,
            motion_done=self._motion_done(stage),
            vision_in_contact=self._uses_vision_in_contact,
        )
        new_stage, transition_events = self.stages.step(inputs)
        events.extend(transition_events)
        if new_stage is not stage:
            self._enter(new_stage, now_s, T_tool)

        lam, u = math.nan, None
        c_dt = self.config.control_period_s
        if new_stage in _HELD_STAGES:
            cmd = PoseTarget(self._last.position_m, self._last.rotation, _ZERO6)
        elif new_stage in (Stage.APPROACH, Stage.DESCEND):
            cmd = self._approach(new_stage, now_s, T_tool)
        elif new_stage in (Stage.CONTACT, Stage.INSERT):
            if m.contact_policy is ContactPolicy.VISION:
                cmd = self._vision_insert(now_s, T_tool)
            elif m.decide_on_vision and not new_vision and new_stage is Stage.INSERT:
                # Blocked on the estimator: the robot goes on executing the last decision, its
                # pose carried along by that decision's terminal velocity (docs/control.md,
                # methods). The decision's velocity, not the last cycle's output: that carries
                # the one-cycle feedback term and the smoothing state, which held for a whole
                # decision period would integrate into a lateral drive of their own.
                last = self._last
                tw = self._decision_twist
                cmd = PoseTarget(
                    last.position_m + tw[:3] * c_dt,
                    exp_so3(tw[3:] * c_dt) @ last.rotation,
                    tw,
                )
            else:
                cmd, lam, u = self._force_insert(now_s, T_tool, F_tool, fresh_force, health)
                self._decision_twist = cmd.twist
        else:
            cmd = self._lift_or_retreat(new_stage, now_s)
        twist_out = self._smooth_twist(cmd.twist)
        if new_stage in (Stage.CONTACT, Stage.INSERT):
            twist_out = twist_out + self._twist_fb
        self._twist_fb = _ZERO6
        cmd = PoseTarget(cmd.position_m, cmd.rotation, twist_out)
        self._last = cmd
        return ControlCommand(
            Pose(cmd.position_m, cmd.rotation),
            cmd.twist.copy(),  # the caller's own: the smoothed twist is held state
            new_stage,
            frozenset(events),
            StepInfo(
                lam,
                u,
                self.fins.peak_count,
                self.stages.retries,
                self.stages.retreats,
                health.age_s,
                False,
            ),
        )

    def _smooth_twist(self, twist: FloatArray) -> FloatArray:
        """First-order low-pass of the commanded terminal twist (docs/control.md, "Command
        shaping"): the cell's limit stage answers steps of the terminal velocity with
        millimetre reference excursions; a held zero twist stays zero."""
        tau = self.config.terminal_velocity_smoothing_s
        if tau <= 0.0:
            self._twist_f = np.array(twist, dtype=np.float64)
        else:
            a = min(1.0, self.config.control_period_s / tau)
            self._twist_f = self._twist_f + a * (twist - self._twist_f)
        return self._twist_f

    # -- stages -------------------------------------------------------------------------------

    def _hold_on_fault(
        self, now_s: float, T_tool: Pose, pose_ok: bool, wrench_ok: bool, events: list[Event]
    ) -> ControlCommand:
        if not pose_ok:
            events.append(Event.FAULT_POSE)
        if not wrench_ok:
            events.append(Event.FAULT_WRENCH)
        self._faulted = True
        self._twist_f = np.zeros(6)
        self._anchor = None
        self._u_accum = np.zeros(6)
        if self._last is None:
            if not pose_ok:
                raise RuntimeError(
                    "VFALController.step: the first tool pose is not finite, no safe pose to hold"
                )
            self._last = PoseTarget(T_tool.position_m, T_tool.rotation, _ZERO6)
        else:
            self._last = PoseTarget(self._last.position_m, self._last.rotation, _ZERO6)
        health = self.filter.health(now_s)
        return ControlCommand(
            Pose(self._last.position_m, self._last.rotation),
            _ZERO6.copy(),
            self.stages.stage,
            frozenset(events),
            StepInfo(
                math.nan,
                None,
                self.fins.peak_count,
                self.stages.retries,
                self.stages.retreats,
                health.age_s,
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
            self._N_R = T_tool.rotation.copy()
            self._N_t = T_tool.position_m.copy()
            self._N_RT = np.ascontiguousarray(self._N_R.T)
            self.model.reset()
            self.fins.reset()
            self._anchor = None
            self._u_accum = np.zeros(6)
            self._held_wrench = None
            self._v_pre = (
                self.filter.predict(now_s + c.execution_lead_s).twist
                if self.filter.initialised
                else _ZERO6
            )
            self._h_m = -float(self._hole_frame_depth(now_s, T_tool))
        elif stage in (Stage.LIFT, Stage.RECOVERY_LIFT, Stage.RETREAT):
            assert self._last is not None
            self._motion_origin = Pose(self._last.position_m, self._last.rotation)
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
        return self.filter.predict(now_s + self.config.execution_lead_s)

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
        assert self._last is not None
        return self.tracker.command(target, T_tool.position_m, T_tool.rotation, self._last, dt)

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
        assert self._last is not None
        return self.tracker.command(target, T_tool.position_m, T_tool.rotation, self._last, dt)

    def _force_insert(
        self,
        now_s: float,
        T_tool: Pose,
        F_tool: FloatArray,
        fresh_force: bool,
        health: TrackingHealth,
    ) -> tuple[PoseTarget, float, FloatArray]:
        """One decision of eq. 2 in the task frame N (see the module docstring)."""
        c = self.config
        m, ins = c.method, c.insertion
        RN, NT, tN = self._N_R, self._N_RT, self._N_t
        R_rel = NT.dot(T_tool.rotation)
        p = np.concatenate(
            (NT.dot(T_tool.position_m - tN) * _M_TO_MM, log_so3(R_rel) * _RAD_TO_DEG)
        )
        F = F_tool.reshape(2, 3).dot(R_rel.T).reshape(6)  # force and torque, tool -> N

        T_dec = self._decision_period_s
        # A lost track is never extrapolated: the force-only fallbacks (v_pre, p) take over.
        pred = None
        if self._needs_prediction_in_contact and not health.lost:
            pred = self._contact_filter.predict(now_s + c.execution_lead_s)
        if m.terminal_velocity is TerminalVelocity.FILTER and pred is not None:
            v_ref = pred.twist
        else:
            v_ref = self._v_pre

        if fresh_force:
            if m.learn_online and self._anchor is not None:
                p_a, F_a, t_a, v_a = self._anchor
                if c.learn_executed_offset:
                    # The offset the tool really made relative to the hole's own motion
                    # (docs/control.md, "Command shaping"): the position controller executes
                    # only part of a commanded offset within a cycle.
                    u_learn = p - p_a - v_a * (now_s - t_a)
                else:
                    u_learn = self._u_accum
                self.model.update_unchecked(np.concatenate([p_a, F_a, u_learn, _ONE]), F)
            v_n = np.concatenate((NT.dot(v_ref[:3]) * _M_TO_MM, NT.dot(v_ref[3:]) * _RAD_TO_DEG))
            self._anchor = (p, F, now_s, v_n)
            self._u_accum = np.zeros(6)
        target_dz_mm = float(RN[:, 2].dot(v_ref[:3])) * (T_dec * _M_TO_MM)
        if pred is not None:
            p_t = np.concatenate(
                (
                    NT.dot(pred.position_m - tN) * _M_TO_MM,
                    log_so3(NT.dot(pred.rotation)) * _RAD_TO_DEG,
                )
            )
        else:
            p_t = p.copy()
        # Along z the regulariser's target is the insertion progress itself, not the entry
        # (the tool is meant to go past it); z is normalised after the solve anyway.
        p_t[2] = p[2] + target_dz_mm + self._insert_step_mm

        lam = ins.lambda_reg
        if m.adaptive_lambda and pred is not None:
            v = pred.twist[:3]
            t_exec = now_s + c.execution_lead_s
            lam = adaptive_lambda(
                c.adaptive_lambda,
                math.sqrt(float(v.dot(v))),
                float(self.filter.position_variance(t_exec).mean()),
                health.nis_ema,
            )
        F_exp = expected_force(F, ins.delta_n, ins.f_max_n)
        u = solve_control(self.model.G, p, F, F_exp, p_t, lam, ins.solve_ridge)
        u = shape_step(u, target_dz_mm, self._insert_step_mm, self._max_lat_mm, self._max_rot_deg)
        self._u_accum += u

        p_new = p + u
        position = tN + RN.dot(p_new[:3] * (1.0 / _M_TO_MM))
        rotation = RN.dot(exp_so3(p_new[3:] * (1.0 / _RAD_TO_DEG)))
        position, rotation = self._blend_contact_command(position, rotation, T_dec)
        # Terminal velocity: the target's (paper), plus the insertion speed the z step asks for
        # relative to it. A position controller with a response lag executes an offset from the
        # current pose only partly within one cycle; without the insertion speed in its velocity
        # reference it would creep (the z-speed normalisation would not hold).
        k_u = c.contact_velocity_gain_per_s
        if k_u > 0.0:
            fb = np.zeros(6)
            fb[:3] = RN[:, :2].dot(u[:2]) * (k_u / _M_TO_MM)
            fb[3:] = RN.dot(u[3:]) * (k_u / _RAD_TO_DEG)
            self._twist_fb = fb
        twist = v_ref
        dz_rel_mm = float(u[2]) - target_dz_mm
        if dz_rel_mm != 0.0:
            twist = v_ref.copy()
            twist[:3] += RN[:, 2] * (dz_rel_mm / (T_dec * _M_TO_MM))
        return PoseTarget(position, rotation, twist), lam, u

    def _blend_contact_command(
        self, position: FloatArray, rotation: FloatArray, T_dec: float
    ) -> tuple[FloatArray, FloatArray]:
        """Moves the command laterally (and in rotation) from the previous one, advanced by its
        terminal velocity over the decision period, toward ``measured + u`` with the time
        constant ``contact_command_smoothing_s``; along N's z it is ``measured + u`` exactly
        (docs/control.md, "Command shaping")."""
        tau = self.config.contact_command_smoothing_s
        last = self._last
        if tau <= 0.0 or last is None:
            return position, rotation
        b = min(1.0, T_dec / tau)
        r_prev = last.position_m + last.twist[:3] * T_dec
        pos = r_prev + b * (position - r_prev)
        # Along the insertion axis the command stays exact: the z normalisation holds per cycle.
        z = self._N_R[:, 2]
        pos = pos + z * float(z.dot(position - pos))
        rot = exp_so3(b * log_so3(rotation @ last.rotation.T)) @ last.rotation
        return pos, rot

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
        assert origin is not None and self._last is not None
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
            self._last.position_m,
            self._last.rotation,
            tr.max_speed_m_s * dt,
            tr.max_ang_speed_rad_s * dt,
        )
        return PoseTarget(position, rotation, twist)
