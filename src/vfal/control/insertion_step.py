"""One force-insert decision of the contact stage, written as the paper writes it (Method,
"Force-based Model with Async Visual Referencing", eq. 1 and 2): the readable twin of
:meth:`vfal.control.controller.VFALController._force_insert`, which does the same arithmetic
hand-unrolled on Python floats for speed. tests/control/test_insertion_step.py drives the
controller through insertion cycles and holds the two equal.

Symbols (task frame N: the tool pose frozen at contact, +z the insertion direction; LML units,
:mod:`vfal.control.lml`: pose and control in [mm | deg], wrench in [N | N m], reaction
convention):

* ``p_hat`` (here ``p``): the tool pose in N, ``[R_N' (t_tool - t_N) (mm), log(R_N' R_tool)
  (deg)]``; ``F_hat`` (``F``): the measured wrench rotated from the tool frame into N;
* ``p_target``: the target filter's hole pose at execution time in N, its z replaced by the
  insertion progress ``p_z + (hole's z motion over the decision period) + v_insert T``;
* ``F_expected``: eq. 1; ``u``: eq. 2's control (:func:`vision_regularised.solve_control`),
  then the z-speed normalisation and step clamps (:func:`vision_regularised.shape_step`);
* the command ``N * pose(p + u)`` and its terminal twist: the reference velocity (the target's,
  paper; laterally the contact tracker's nut velocity once it is engaged, VFAL+) plus the
  insertion speed the z step asks for relative to it; beside it the velocity term of the
  control (``u`` over the decision time) and the lateral relief.

Frames and the rounding: rotations are composed with :mod:`vfal.spatial.so3` in the same order
as the fast path (quaternions where it holds quaternions), so every piece but the eq. 2 solve
is bit for bit the fast path's; the solve's two evaluations (closed form here, a cached or
reformulated one there) agree to roundoff.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from vfal.control.config import ControllerConfig
from vfal.control.lateral_relief import lateral_relief_velocity
from vfal.control.vision_regularised import expected_force, shape_step, solve_control
from vfal.spatial import Pose
from vfal.spatial.so3 import (
    Mat3,
    Quat,
    log3,
    mat_mul_tn,
    mat_t_vec,
    mat_to_quat,
    mat_vec,
    quat_exp,
    quat_log,
    quat_mul,
    quat_mul_conj,
)

FloatArray = NDArray[np.float64]

M_TO_MM = 1000.0
RAD_TO_DEG = 180.0 / math.pi
MM_TO_M = 1.0 / M_TO_MM
DEG_TO_RAD = 1.0 / RAD_TO_DEG


class InsertionParams(NamedTuple):
    """What one decision reads from the configuration (:func:`insertion_params`)."""

    delta_n: float
    """delta of eq. 1 [N]."""
    f_max_n: float
    """F_max of eq. 1 [N] (negative, reaction convention)."""
    solve_ridge: float
    """Added to the diagonal of eq. 2's normal equations [N^2/mm^2]."""
    axial_floor_n_per_mm: float | None
    """Floor of the solve's axial stiffness [N/mm] (``floored_model``), None: off."""
    decision_period_s: float
    """T, the time one decision acts for [s]: the control period, or the vision period for
    the methods that decide on vision."""
    insert_step_mm: float
    """v_insert T [mm], the z step of the normalisation."""
    max_lateral_mm: float
    """Norm bound of (u_x, u_y) [mm]."""
    max_rotation_deg: float
    """Norm bound of the rotation part of u [deg]; 0 freezes the orientation."""
    velocity_gain_per_s: float
    """Gain of the control's velocity term [1/s], scaled by dt / T."""
    lateral_relief: tuple[float, float] | None
    """(deadband [N], gain [m/s/N]) of the lateral relief, None: off."""
    surface_search: tuple[float, float] | None
    """(push [N], depth [mm]) of the surface search (:func:`surface_search_step`), None: off."""
    command_blend: float
    """b = min(1, T / contact_command_smoothing_s), the fraction of the way the command moves
    toward the decision per decision (:func:`blend_contact_command`); 0: no blending."""


def insertion_params(config: ControllerConfig) -> InsertionParams:
    """The decision's parameters from a controller configuration (units in
    :class:`InsertionParams`); ``VFALController`` reads its own from here."""
    ins, m, dt = config.insertion, config.method, config.control_period_s
    T = config.vision_period_s if m.decide_on_vision else dt
    relief = config.lateral_relief
    return InsertionParams(
        delta_n=ins.delta_n,
        f_max_n=ins.f_max_n,
        solve_ridge=ins.solve_ridge,
        axial_floor_n_per_mm=ins.axial_stiffness_floor_n_per_mm,
        decision_period_s=T,
        insert_step_mm=ins.insert_speed_m_s * T * M_TO_MM,
        # A bound on the lateral lead of the command over the measured pose, not a speed: it
        # does not scale with the decision period (docs/control.md, "Command shaping").
        max_lateral_mm=ins.max_step_lateral_m * M_TO_MM,
        max_rotation_deg=(
            ins.max_step_rotation_rad * (T / dt) * RAD_TO_DEG if ins.control_rotation else 0.0
        ),
        # A synchronous decision's velocity term acts for its whole decision period, not one
        # cycle: the gain is scaled by dt / T so that a decision moves the tool by the same
        # fraction of its u as one 8 ms decision of the asynchronous loop (docs/control.md,
        # "Command shaping"; 12 /s held for 50 ms oscillated).
        velocity_gain_per_s=config.contact_velocity_gain_per_s * (dt / T),
        lateral_relief=(relief.deadband_n, relief.gain_m_s_per_n) if m.lateral_relief else None,
        surface_search=(
            (config.surface_search.push_n, config.surface_search.depth_m * M_TO_MM)
            if m.surface_search
            else None
        ),
        command_blend=(
            min(1.0, T / config.contact_command_smoothing_s)
            if config.contact_command_smoothing_s > 0.0
            else 0.0
        ),
    )


class HoleEstimate(NamedTuple):
    """The target filter's hole at execution time, as the filter holds it
    (:meth:`vfal.control.target_filter.TargetFilter.predict_floats`)."""

    position_m: FloatArray
    """(3,) hole origin in the base frame [m]."""
    R_base_ref: FloatArray
    """(3, 3) the filter's reference rotation."""
    rotvec_ref_rad: FloatArray
    """(3,) r [rad]: R_base_hole = R_base_ref exp(r)."""


class InsertionDecision(NamedTuple):
    """One decision (:func:`insertion_decision`); vectors in N are (6,) [mm | deg] or
    [N | N m], base-frame twists (6,) [m/s | rad/s]."""

    p: FloatArray
    """p_hat, the tool pose in N."""
    F: FloatArray
    """F_hat, the measured wrench in N."""
    p_target: FloatArray
    """The regulariser's target in N."""
    F_expected: FloatArray
    """Eq. 1."""
    u: FloatArray
    """Eq. 2's control after the z-speed normalisation and the clamps."""
    position_m: FloatArray
    """(3,) the command N * pose(p + u), position in the base frame [m]."""
    quat_base_tool: Quat
    """The command's rotation R_base_tool as a unit quaternion (w, x, y, z)."""
    twist_terminal: FloatArray
    """The command's terminal twist (base frame), before the runtime's low-pass."""
    twist_feedback: FloatArray
    """The control's velocity term plus the lateral relief (base frame), added after the
    low-pass."""


def _mat3(R: FloatArray) -> Mat3:
    return tuple(R.ravel().tolist())


def tool_in_task_frame(
    T_base_N: Pose, T_base_tool: Pose, wrench_tool: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``(p, F)`` (6,) each: the tool pose in N [mm | deg], ``[R_N' (t_tool - t_N),
    log(R_N' R_tool)]``, and the wrench (6,) [N | N m] rotated from the tool frame into N."""
    R_N = _mat3(T_base_N.rotation)
    R_N_tool = mat_mul_tn(R_N, _mat3(T_base_tool.rotation))
    d_base_m = (T_base_tool.position_m - T_base_N.position_m).tolist()
    p = np.array([*mat_t_vec(R_N, *d_base_m), *log3(R_N_tool)])
    p[:3] *= M_TO_MM
    p[3:] *= RAD_TO_DEG
    f = wrench_tool.tolist()
    F = np.array([*mat_vec(R_N_tool, *f[:3]), *mat_vec(R_N_tool, *f[3:])])
    return p, F


def reference_in_task_frame(
    R_base_N: FloatArray, twist_base_ref: FloatArray, decision_period_s: float
) -> tuple[FloatArray, float]:
    """The reference twist (6,) [m/s | rad/s, base frame] in N [mm/s | deg/s], and its z
    motion over the decision period [mm]."""
    R_N = _mat3(R_base_N)
    v = twist_base_ref.tolist()
    v_lin, v_ang = mat_t_vec(R_N, *v[:3]), mat_t_vec(R_N, *v[3:])
    v_N = np.array([*v_lin, *v_ang])
    v_N[:3] *= M_TO_MM
    v_N[3:] *= RAD_TO_DEG
    return v_N, v_lin[2] * (decision_period_s * M_TO_MM)


def hole_in_task_frame(T_base_N: Pose, hole: HoleEstimate) -> FloatArray:
    """The hole pose in N (6,) [mm | deg]: ``[R_N' (t_hole - t_N), log(R_N' R_ref exp(r))]``."""
    R_N = _mat3(T_base_N.rotation)
    w, x, y, z = mat_to_quat(R_N)
    q_N_ref = quat_mul((w, -x, -y, -z), mat_to_quat(_mat3(hole.R_base_ref)))  # R_N' R_ref
    rotvec_N_hole = quat_log(quat_mul(q_N_ref, quat_exp(*hole.rotvec_ref_rad.tolist())))
    d_base_m = (hole.position_m - T_base_N.position_m).tolist()
    p_hole = np.array([*mat_t_vec(R_N, *d_base_m), *rotvec_N_hole])
    p_hole[:3] *= M_TO_MM
    p_hole[3:] *= RAD_TO_DEG
    return p_hole


def surface_search_step(
    tool_depth_mm: float,
    push_n: float,
    insert_step_mm: float,
    search: tuple[float, float] | None,
    budget_left: bool,
) -> tuple[float, bool]:
    """The surface search (beyond the paper; docs/control.md, VFAL+): ``(z step [mm], on the
    surface)``.

    While the tool is less than ``search[1]`` mm below the estimated entry plane
    (``tool_depth_mm``, along N's z) the tip cannot be in the bore with a fin bearing, so a push
    (-Fz) beyond ``search[0]`` N is the tip pressing on the panel beside the bore: the z step
    is reversed (back off at the insertion speed) and the regulariser's lateral pull toward the
    vision target slides it over. Elsewhere, with the search off (None) or its time spent
    (``budget_left`` False), the step is ``insert_step_mm``."""
    if search is None or not budget_left or tool_depth_mm >= search[1]:
        return insert_step_mm, False
    return (-insert_step_mm if push_n > search[0] else insert_step_mm), True


def insertion_target(
    p: FloatArray, p_hole: FloatArray | None, target_dz_mm: float, insert_step_mm: float
) -> FloatArray:
    """The regulariser's p_target (6,) [mm | deg]: the hole in N (the tool's own pose when
    tracking is lost or the method has no regulariser), its z the insertion progress
    ``p_z + target_dz + v_insert T`` (the tool is meant to go past the entry; z is normalised
    after the solve anyway)."""
    p_target = (p if p_hole is None else p_hole).copy()
    p_target[2] = p[2] + target_dz_mm + insert_step_mm
    return p_target


def command_in_base(T_base_N: Pose, p: FloatArray, u: FloatArray) -> tuple[FloatArray, Quat]:
    """The command N * pose(p + u): position (3,) [m] ``t_N + R_N (p + u)_xyz`` in the base
    frame, rotation ``R_N exp((p + u)_rot)`` as a unit quaternion."""
    p_cmd = p + u
    q = (p_cmd[:3] * MM_TO_M).tolist()
    position_m = T_base_N.position_m + np.array(mat_vec(_mat3(T_base_N.rotation), *q))
    r = (p_cmd[3:] * DEG_TO_RAD).tolist()
    return position_m, quat_mul(mat_to_quat(_mat3(T_base_N.rotation)), quat_exp(*r))


def tracked_reference(
    R_base_N: FloatArray,
    twist_base_ref: FloatArray,
    v_N_ref: FloatArray,
    nut_velocity_mm_s: tuple[float, float],
) -> FloatArray:
    """The reference twist (6,) [m/s | rad/s, base frame] with its lateral part in N replaced
    by the contact tracker's nut velocity (x, y) [mm/s] (:mod:`vfal.control.contact_tracker`):
    ``twist_ref + R_N (v_nut - v_N_ref,xy, 0) / 1000``, ``v_N_ref`` (6,) the reference in N
    (:func:`reference_in_task_frame`)."""
    vx, vy = nut_velocity_mm_s
    dv = ((vx - float(v_N_ref[0])) * MM_TO_M, (vy - float(v_N_ref[1])) * MM_TO_M)
    R = _mat3(R_base_N)
    twist = twist_base_ref.copy()
    twist[:3] += np.array(
        [R[0] * dv[0] + R[1] * dv[1], R[3] * dv[0] + R[4] * dv[1], R[6] * dv[0] + R[7] * dv[1]]
    )
    return twist


def terminal_twist(
    R_base_N: FloatArray,
    twist_base_ref: FloatArray,
    u: FloatArray,
    target_dz_mm: float,
    decision_period_s: float,
) -> FloatArray:
    """The command's terminal twist (6,) [m/s | rad/s, base frame]: the reference's (the
    target's velocity, paper), plus along N's z the insertion speed the z step asks for
    relative to the hole's own motion, ``(u_z - target_dz) / T``."""
    twist = twist_base_ref.copy()
    dz_rel_mm = float(u[2]) - target_dz_mm
    if dz_rel_mm != 0.0:
        twist[:3] += R_base_N[:, 2] * (dz_rel_mm / (decision_period_s * M_TO_MM))
    return twist


def feedback_twist(
    R_base_N: FloatArray,
    u: FloatArray,
    F: FloatArray,
    velocity_gain_per_s: float,
    lateral_relief: tuple[float, float] | None,
) -> FloatArray:
    """The twist (6,) [m/s | rad/s, base frame] added after the low-pass: the control's
    velocity term ``g R_N u`` (lateral position and all of the rotation; z has its own term in
    :func:`terminal_twist`), plus the lateral relief along N's x, y for the lateral force of
    ``F`` (:mod:`vfal.control.lateral_relief`)."""
    R_N = _mat3(R_base_N)
    fb = np.zeros(6)
    if velocity_gain_per_s > 0.0:
        ux, uy, _, *u_rot = u.tolist()
        fb[:3] = np.array(mat_vec(R_N, ux, uy, 0.0)) * (velocity_gain_per_s / M_TO_MM)
        fb[3:] = np.array(mat_vec(R_N, *u_rot)) * (velocity_gain_per_s / RAD_TO_DEG)
    if lateral_relief is not None:
        ax, ay = lateral_relief_velocity(float(F[0]), float(F[1]), *lateral_relief)
        if ax != 0.0 or ay != 0.0:
            fb[:3] = fb[:3] + R_base_N[:, 0] * ax + R_base_N[:, 1] * ay
    return fb


def insertion_decision(
    G: FloatArray,
    T_base_N: Pose,
    T_base_tool: Pose,
    wrench_tool: FloatArray,
    hole: HoleEstimate | None,
    twist_base_ref: FloatArray,
    lambda_reg: float,
    params: InsertionParams,
    search_budget_left: bool = True,
    nut_velocity_mm_s: tuple[float, float] | None = None,
) -> InsertionDecision:
    """One force-insert decision (module docstring), pure.

    Args:
        G: (6, 19) contact model, after this cycle's learning update.
        T_base_N: The task frame N (the tool pose at contact).
        T_base_tool: The measured tool pose.
        wrench_tool: (6,) measured wrench [N | N m] in the tool frame (reaction convention).
        hole: The filter's hole at execution time; None when tracking is lost or the method
            does not use it (the regulariser's target is then the tool's own pose).
        twist_base_ref: (6,) reference twist [m/s | rad/s, base frame]: the filter's
            predicted hole twist, or the one predicted before contact.
        lambda_reg: lambda of eq. 2 [N^2/mm^2].
        params: :func:`insertion_params`.
        search_budget_left: The surface search may still back off in this attempt.
        nut_velocity_mm_s: The engaged contact tracker's nut velocity in N (x, y) [mm/s],
            which replaces the reference's lateral velocity in the terminal twist
            (:func:`tracked_reference`); None: not engaged or off.
    """
    p, F = tool_in_task_frame(T_base_N, T_base_tool, wrench_tool)
    v_N_ref, target_dz_mm = reference_in_task_frame(
        T_base_N.rotation, twist_base_ref, params.decision_period_s
    )
    p_hole = None if hole is None else hole_in_task_frame(T_base_N, hole)
    insert_step_mm = params.insert_step_mm
    if p_hole is not None:
        insert_step_mm, _ = surface_search_step(
            float(p[2] - p_hole[2]),
            float(-F[2]),
            insert_step_mm,
            params.surface_search,
            search_budget_left,
        )
    p_target = insertion_target(p, p_hole, target_dz_mm, insert_step_mm)
    F_expected = expected_force(F, params.delta_n, params.f_max_n)
    u_star = solve_control(
        G, p, F, F_expected, p_target, lambda_reg, params.solve_ridge, params.axial_floor_n_per_mm
    )
    u = shape_step(
        u_star,
        target_dz_mm,
        insert_step_mm,
        params.max_lateral_mm,
        params.max_rotation_deg,
    )
    position_m, quat = command_in_base(T_base_N, p, u)
    R_N = T_base_N.rotation
    twist_ref = (
        twist_base_ref
        if nut_velocity_mm_s is None
        else tracked_reference(R_N, twist_base_ref, v_N_ref, nut_velocity_mm_s)
    )
    return InsertionDecision(
        p=p,
        F=F,
        p_target=p_target,
        F_expected=F_expected,
        u=u,
        position_m=position_m,
        quat_base_tool=quat,
        twist_terminal=terminal_twist(R_N, twist_ref, u, target_dz_mm, params.decision_period_s),
        twist_feedback=feedback_twist(R_N, u, F, params.velocity_gain_per_s, params.lateral_relief),
    )


def blend_contact_command(
    position_m: FloatArray,
    quat: Quat,
    last_position_m: FloatArray,
    last_twist: FloatArray,
    last_quat: Quat,
    blend: float,
    decision_period_s: float,
    z_base_N: FloatArray,
) -> tuple[FloatArray, Quat]:
    """The command moved from the previous one, advanced by its terminal twist ``last_twist``
    (6,) over T, a fraction ``blend`` (= min(1, T / contact_command_smoothing_s)) of the way
    toward the decision's ``(position_m, quat)``; along N's z (``z_base_N``, (3,)) exactly the
    decision's, so that the z normalisation holds per cycle (docs/control.md, "Command
    shaping"). The rotation goes the same fraction along the geodesic,
    ``exp(b log(R_cmd R_last')) R_last``."""
    r = last_position_m + last_twist[:3] * decision_period_s
    p_b = r + blend * (position_m - r)
    d = (position_m - p_b).tolist()
    zx, zy, zz = z_base_N.tolist()
    along = zx * d[0] + zy * d[1] + zz * d[2]
    ex, ey, ez = quat_log(quat_mul_conj(quat, last_quat))
    return p_b + z_base_N * along, quat_mul(quat_exp(blend * ex, blend * ey, blend * ez), last_quat)


def executed_offset(
    p: FloatArray, p_anchor: FloatArray, v_anchor_N: FloatArray, dt_s: float
) -> FloatArray:
    """The learning pair's u (6,) [mm | deg]: the offset the tool really made since the anchor,
    relative to the hole's own motion ``v_anchor_N`` (6,) [mm/s | deg/s] over ``dt_s`` [s]
    (the position controller executes only part of a commanded offset within a cycle)."""
    out: FloatArray = p - p_anchor - v_anchor_N * dt_s
    return out


def learning_state(p_anchor: FloatArray, F_anchor: FloatArray, u: FloatArray) -> FloatArray:
    """The LML state s (19,) ``[p_(i-1), F_(i-1), u_i, 1]`` the next measured wrench is paired
    with (:func:`vfal.control.lml.lml_update`)."""
    return np.concatenate((p_anchor, F_anchor, u, [1.0]))
