"""The simulated insertion cell: MuJoCo physics behind the project's interfaces.

:class:`SimCell` owns the model and the data. It is the runtime's :class:`~vfal.interfaces.Clock`
(``sleep_until`` advances the physics), and hands out the arm
(:class:`~vfal.sim.robot.SimRobot`, a :class:`~vfal.interfaces.RobotMotion`), the wrist sensor
(:class:`~vfal.sim.ft_sensor.SimWrenchSensor`, a :class:`~vfal.interfaces.WrenchSource`) and the
camera (:class:`~vfal.sim.camera.SimCamera`). Ground truth that only a simulator knows (the
hole's pose and velocity, fins outside, seating, ejection, penetration:
:class:`~vfal.sim.truth.TrialTruth`) is on the cell itself, for probes and metrics, never for
controllers. The cell composes them: it steps the physics, moves the occluder, and wires the
fin model (:mod:`vfal.sim.pushnut`) into MuJoCo's actuators each control period.

Rates: MuJoCo steps at ``physics.timestep_s`` (1 ms). Once per control period (8 ms) the cell
applies the latest command, advances the controller's reference and the base's setpoint (both
then interpolated natively by integrator actuators) and re-linearises the fin model, which
MuJoCo applies at every step (affine actuators between the nut tip and the hole); the F/T
sensor is sampled at its own rate (250 Hz, twice per period). No Python runs per physics step.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from vfal.kinematics import load_crx10ia_l, solve_ik
from vfal.scenario import Scenario
from vfal.sim.base_motion import BaseDrive
from vfal.sim.ft_sensor import SimWrenchSensor
from vfal.sim.kinematics import MujocoKinematics, kinematics_model
from vfal.sim.mjcf import MM, OCCLUDER_PARKED_M, build_mjcf, draw_scenario_nut
from vfal.sim.position_controller import ReferenceFilter
from vfal.sim.pushnut import FinForce, Pushnut
from vfal.sim.robot import SimRobot
from vfal.sim.stability import check_step
from vfal.sim.textures import tag_texture_png
from vfal.sim.truth import TipInHole, TrialTruth, tip_in_hole_floats
from vfal.spatial import Pose

if TYPE_CHECKING:
    from vfal.sim.camera import SimCamera

FloatArray = NDArray[np.float64]
GRAVITY_M_S2 = 9.81
# Seed for the home IK: elbow up, wrist down over the base (found by a seed sweep; any
# converged solution of this branch works).
HOME_SEED_RAD = np.array([0.0, 0.3, -0.5, 0.0, -1.2, 0.0])
FIN_AXES_IN_HOLE = np.array([2, 0, 1])  # the fin actuators' axes (z, x, y) among the hole's


def _as_slice(index: NDArray[np.int_]) -> slice | NDArray[np.int_]:
    """``index`` as a slice where its entries are consecutive (the same elements)."""
    i = index.tolist()
    if i and i == list(range(i[0], i[0] + len(i))):
        return slice(i[0], i[0] + len(i))
    return index


class SimCell:
    """The cell of one scenario. ``reset(seed)`` starts a trial; the same seed gives the same
    trajectory.

    Args:
        scenario: The cell's description.
        seed: Trial seed (defaults to the scenario's).
    """

    def __init__(self, scenario: Scenario, seed: int | None = None):
        check_step(scenario)
        self.scenario = scenario
        self.arm = load_crx10ia_l()
        xml, self.geometry = build_mjcf(scenario, self.arm)
        assets = {"tag36h11_0.png": tag_texture_png()}
        self.model = mujoco.MjModel.from_xml_string(xml, assets)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._ids(m)
        ph = scenario.physics
        self.dt_s = ph.timestep_s
        self.inner_s = scenario.controller.control_period_s
        self.n_samples = round(self.inner_s * scenario.sensor.rate_hz)
        self.n_substeps = round(self.inner_s / self.n_samples / ph.timestep_s)
        self.kin = MujocoKinematics(kinematics_model(xml, assets, m), "tcp", self.arm)
        ctrl = scenario.controller
        scale = ctrl.velocity_scale
        self.reference = ReferenceFilter(
            self.kin,
            ctrl.response_time_s,
            self.arm.velocity_rad_s * scale,
            self.arm.acceleration_rad_s2 * scale,
            self.arm.jerk_rad_s3 * scale,
            self.arm.tcp_speed_cap_m_s,
            HOME_SEED_RAD,
            ctrl.control_period_s,
            limit_stage=ctrl.limit_stage,
        )
        self.robot = SimRobot(self)
        self.ft = SimWrenchSensor(self)
        self._camera: SimCamera | None = None
        self.reset(scenario.seed if seed is None else seed)

    # -- construction helpers -------------------------------------------------------------
    def _ids(self, m: mujoco.MjModel) -> None:
        def aid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name))

        def sid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name))

        names = [j.name for j in self.arm.joints]
        self.a_servo_p = np.array([aid(f"servo_p_{n}") for n in names])
        self.a_servo_v = np.array([aid(f"servo_v_{n}") for n in names])
        self.a_fin = np.array([aid("fin_z"), aid("fin_x"), aid("fin_y")])
        n_base = len(self.geometry.base_joint_axes)
        self.a_base_p = np.array([aid(f"base_drive_p_{i}") for i in range(n_base)], dtype=int)
        self.a_base_v = np.array([aid(f"base_drive_v_{i}") for i in range(n_base)], dtype=int)
        self.s_tcp, self.s_ft, self.s_tip, self.s_hole = (
            sid(n) for n in ("tcp", "ft_site", "nut_tip", "hole")
        )
        self.grip_qadr = np.array(
            [
                m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"grip_{a}")]
                for a in ("x", "y", "z", "rx", "ry", "rz")
            ]
        )
        self.base_qadr = np.array(
            [
                m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"base_{i}")]
                for i in range(n_base)
            ],
            dtype=int,
        )
        self.base_dofadr = np.array(
            [
                m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"base_{i}")]
                for i in range(n_base)
            ],
            dtype=int,
        )
        self.base_axes = np.array(self.geometry.base_joint_axes, float).reshape(n_base, 3)
        self.t_drag = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, "fin_drag"))
        self.b_nut = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "nut"))
        self.b_base = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base"))
        self.b_mount = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "tool_mount"))
        b_occ = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "occluder"))
        self._occluder_mocap = int(m.body_mocapid[b_occ]) if b_occ >= 0 else -1
        self._set_servo_gains(m)
        self._nut_offset_m = float(self.geometry.nut_offset_m)
        self._has_occlusions = bool(self.scenario.occlusions)
        self._payload_mass_kg = float(m.body_subtreemass[self.b_mount])
        # sensor.payload_compensation "rest": the sensor's raw samples keep the payload's
        # weight (SimWrenchSensor._sample adds _payload_tool_list back); the zeroing at rest
        # (_settle) is then the only compensation.
        self._payload_from_rest = self.scenario.sensor.payload_compensation == "rest"
        self._payload_tool_list = [0.0] * 6
        self._act_servo = self._act_index(self.a_servo_p)
        # Servo actuators are declared first and in joint order (see _views).
        assert list(self.a_servo_p) == list(range(6)) and list(self.a_servo_v) == list(range(6, 12))
        self._act_base = self._act_index(self.a_base_p)
        gx = int(self.grip_qadr[0])
        self._grip_xy = slice(gx, gx + 2)  # grip_x and grip_y are consecutive joints
        # The fins cannot touch the panel while the tip is above this depth [m].
        self._fin_reach_m = (
            float(self.geometry.fin_offsets_m[0] - self.scenario.nut.fin_cone_length_mm * MM) - 1e-3
        )
        self._fins_idle = False
        self._views()

    def _views(self) -> None:
        """Views into MjModel / MjData of what the per-period code reads and writes.

        Each ``data.site_xpos``-style access builds a new NumPy view (a few hundred ns), and
        the control period makes some thirty of them; these views stay valid (MuJoCo never
        reallocates a model's or a data's arrays) and show the live values.
        """
        m, d = self.model, self.data
        self._x_tip, self._x_hole, self._x_ft = (
            d.site_xpos[i] for i in (self.s_tip, self.s_hole, self.s_ft)
        )
        self._R_tip, self._R_hole, self._R_ft = (
            d.site_xmat[i] for i in (self.s_tip, self.s_hole, self.s_ft)
        )
        self._R_ft3, self._R_hole3 = self._R_ft.reshape(3, 3), self._R_hole.reshape(3, 3)
        self._com_mount = d.subtree_com[self.b_mount]
        self._ft_raw = d.sensordata[0:6]
        self._qvel = d.qvel
        # The base's joint velocities (consecutive dofs: a view, not a copy per read).
        self._qvel_base = d.qvel[_as_slice(self.base_dofadr)]
        assert self.base_dofadr.size == 0 or np.shares_memory(self._qvel_base, d.qvel)
        self._base_axes_T = self.base_axes.T
        self._grip_xy_q = d.qpos[self._grip_xy]
        a0 = int(self.a_fin[0])
        # fin_z, fin_x, fin_y are declared together, in this order.
        assert list(self.a_fin) == [a0, a0 + 1, a0 + 2]
        # (b0, b1) of each fin actuator's affine bias; b2, the velocity term, stays 0: the
        # bore drag is the fin_drag tendon's friction constraint.
        self._fin_bias = m.actuator_biasprm[a0 : a0 + 3, :2]
        self._drag_level_n = m.tendon_frictionloss[self.t_drag : self.t_drag + 1]
        self._fin_force_n = d.actuator_force[a0 : a0 + 3]
        # The integrator states of the servo's and the base drive's position actuators:
        # consecutive entries, so views (basic indexing) that show the live values.
        self._act_servo_q = d.act[_as_slice(self._act_servo)]
        self._act_base_q = d.act[_as_slice(self._act_base)]
        assert np.shares_memory(self._act_servo_q, d.act)
        assert self._act_base.size == 0 or np.shares_memory(self._act_base_q, d.act)
        self._has_base = bool(self.a_base_p.size)
        # Both actuators of a joint take the same velocity command each period. The servo's
        # are 0-5 (position) and 6-11 (velocity): a view that writes the pair with one
        # assignment. Each base axis's are declared as a (position, velocity) pair, from
        # ctrl[b0] on: written as two consecutive entries.
        self._ctrl_servo = d.ctrl[0:12].reshape(2, 6)
        n_base = int(self.a_base_p.size)
        b0 = int(self.a_base_p[0]) if n_base else 0
        assert self.a_base_p.tolist() == list(range(b0, b0 + 2 * n_base, 2))
        assert self.a_base_v.tolist() == list(range(b0 + 1, b0 + 2 * n_base, 2))
        self._ctrl, self._ctrl_base_first = d.ctrl, b0
        self._lateral_k_n_m = float(self.scenario.gripper.lateral_stiffness_n_m)
        self._eject_n = float(self.scenario.gripper.eject_lateral_force_n)

    def _set_servo_gains(self, m: mujoco.MjModel) -> None:
        """PD gains per joint from the joint-space inertia at home: kp = w^2 M_ii, kv = 2 w M_ii."""
        d = mujoco.MjData(m)
        d.qpos[:6] = HOME_SEED_RAD
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        w = self.scenario.controller.servo_bandwidth_rad_s
        Mii = np.diag(M)[:6]
        kp = w * w * Mii
        kv = 2.0 * w * Mii
        for i in range(6):
            ap, av = self.a_servo_p[i], self.a_servo_v[i]
            m.actuator_gainprm[ap, 0] = kp[i]
            m.actuator_biasprm[ap, :3] = (0.0, -kp[i], 0.0)
            m.actuator_gainprm[av, 0] = kv[i]
            m.actuator_biasprm[av, :3] = (0.0, 0.0, -kv[i])

    # -- trial -----------------------------------------------------------------------------
    def reset(self, seed: int) -> None:
        """Starts a trial: draws the nut, sensor bias and base motion from ``seed`` and puts
        the nut tip ``trial.approach_height_mm`` above the hole, aligned: the true hole at
        t = 0 or its nominal pose (``trial.start_pose``)."""
        scn = self.scenario
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        self.rng_sensor = np.random.default_rng(rng.integers(2**63))
        rng_nut = np.random.default_rng(rng.integers(2**63))
        rng_base = np.random.default_rng(rng.integers(2**63))
        self.rng_vision = np.random.default_rng(rng.integers(2**63))
        # Drawn last: the streams above are those of every earlier version for the same seed.
        self.rng_calibration = np.random.default_rng(rng.integers(2**63))
        # The real-cell vision errors (vfal.perception.vision_errors), after it for the same
        # reason: a scenario without them draws what it drew before.
        self.rng_vision_errors = np.random.default_rng(rng.integers(2**63))
        self.pushnut = Pushnut(draw_scenario_nut(scn, self.geometry, rng_nut))
        self.drive = BaseDrive(scn.base, len(self.a_base_p), rng_base)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if scn.trial.start_pose == "above_nominal_hole":
            # The base's joints are at zero after the reset: the hole is at its nominal pose.
            mujoco.mj_kinematics(m, d)
            T_hole_start = self.hole_pose()
        d.qpos[self.base_qadr] = self.drive.start_m
        d.act[self._act_index(self.a_base_p)] = self.drive.start_m
        mujoco.mj_kinematics(m, d)
        if scn.trial.start_pose == "above_true_hole":
            T_hole_start = self.hole_pose()
        T_start = T_hole_start @ Pose(
            np.array([0.0, 0.0, -scn.trial.approach_height_mm * MM]), np.eye(3)
        )
        res = solve_ik(self.kin, T_start, HOME_SEED_RAD, max_iterations=200)
        if not res.converged:
            raise RuntimeError(
                f"start pose unreachable for scenario '{scn.name}' "
                f"(IK error {res.position_error_m} m)"
            )
        d.qpos[:6] = res.q
        d.act[self._act_index(self.a_servo_p)] = res.q
        self.reference.reset(res.q)
        self.robot._reset(T_start)
        mujoco.mj_forward(m, d)
        self._steps = 0
        self.physics_wall_s = 0.0  # wall time spent inside mj_step (benchmarks/sim_speed.py)
        self.ejected = False
        self.jammed = False
        self.max_penetration_m = 0.0
        self._fin = FinForce(0.0, 0.0, 0.0, 0.0, False)
        self._fins_idle = False
        self.ft._reset()
        self._payload_terms()
        self._settle()

    def _act_index(self, actuators: NDArray[np.int_]) -> NDArray[np.int_]:
        return np.asarray(self.model.actuator_actadr[actuators], dtype=int)

    def _settle(self) -> None:
        """Lets the held nut come to rest on its spring, then zeros the sensor (as done on a
        real cell before each insertion) and restarts the clock at 0."""
        for _ in range(round(0.2 / self.inner_s)):
            self._tick()
        self.ft.zero()
        self.ft._pending.clear()
        self._steps = 0

    # -- clock -----------------------------------------------------------------------------
    @property
    def unstable(self) -> bool:
        """MuJoCo met a non-finite or huge acceleration (it then resets its state): whatever
        followed is not physics, and a trial must stop with reason 'sim_unstable'."""
        return bool(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0)

    @property
    def time_s(self) -> float:
        """Simulated time [s], counted in whole physics steps (no drift from summing floats)."""
        return self._steps * self.dt_s

    def now_s(self) -> float:
        return self._steps * self.dt_s  # time_s

    def sleep_until(self, t_s: float) -> None:
        """Advances the physics to ``t_s`` in inner periods."""
        if not math.isfinite(t_s):
            raise ValueError(f"sleep_until: t_s must be finite, got {t_s}")
        # (time_s written out: the property's call costs more than its product, every period)
        half, dt = 0.5 * self.inner_s, self.dt_s
        while self._steps * dt + half <= t_s:
            self._tick()

    # -- the inner update ------------------------------------------------------------------
    def occluded(self, t_s: float | None = None) -> bool:
        """Whether a scenario occlusion event is active at ``t_s`` (default: now)."""
        t = self.time_s if t_s is None else t_s
        return any(e.start_s <= t < e.start_s + e.duration_s for e in self.scenario.occlusions)

    def _move_occluder(self) -> None:
        """During an occlusion event the occluder sits a third of the way from the camera to
        the base, on the line of sight; otherwise it is parked out of view."""
        if self._occluder_mocap < 0 or not self._has_occlusions:
            return
        d = self.data
        if self.occluded():
            cam = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "rgbd")
            c, b = d.cam_xpos[cam], d.xpos[self.b_base]
            d.mocap_pos[self._occluder_mocap] = c + (b - c) / 3.0
        else:
            d.mocap_pos[self._occluder_mocap] = OCCLUDER_PARKED_M

    def _tick(self) -> None:
        m, d = self.model, self.data
        h = self.inner_s
        if self._has_occlusions:
            self._move_occluder()
        # Base drive: the velocity that carries the integrated setpoint to the generator's.
        if self._has_base:
            # Both actuators of each axis (position, velocity: consecutive ctrl entries) take
            # the same velocity; on Python floats, (sp - q) / h element by element, the same
            # IEEE operations as the array expression at a fraction of its cost on 1-3 axes.
            sp = self.drive.advance(h)
            ctrl, i = self._ctrl, self._ctrl_base_first
            for s, q in zip(sp.tolist(), self._act_base_q.tolist(), strict=True):
                ctrl[i] = ctrl[i + 1] = (s - q) / h
                i += 2
        # Servo reference: integrate the filter, then command the velocity that carries the
        # integrator state exactly to the new reference by the end of this period.
        self.robot._apply_pending()
        self.reference.advance(h)
        self._ctrl_servo[:] = (self.reference.q - self._act_servo_q) / h
        # Fin model, linearised about the present state.
        self._update_fins()
        if not self._fins_idle:
            self._fin_axes_in_site()
        self._payload_terms()
        clock, step, nstep = time.perf_counter, mujoco.mj_step, self.n_substeps
        sample = self.ft._sample
        for _ in range(self.n_samples):
            t0 = clock()
            step(m, d, nstep=nstep)
            self.physics_wall_s += clock() - t0
            self._steps += nstep
            if d.ncon:
                # (d.contact holds the ncon active contacts; min over Python floats: a
                # fraction of the cost of NumPy's reduction on a dozen values, the same value.)
                pen = -min(d.contact.dist.tolist())
                if pen > self.max_penetration_m:
                    self.max_penetration_m = pen
            sample()
        self._check_ejection()

    def _tip_from_hole(self) -> tuple[list[float], float, float, float]:
        """R_h row-major and the tip's position relative to the hole's origin (world frame), as
        Python floats."""
        # (x_tip - x_hole on Python floats: the same subtractions, for half the cost of the
        # NumPy operation on 3-vectors, every period.)
        t0, t1, t2 = self._x_tip.tolist()
        h0, h1, h2 = self._x_hole.tolist()
        return self._R_hole.tolist(), t0 - h0, t1 - h1, t2 - h2

    def _tip_in_hole(self) -> TipInHole:
        """Where the nut tip is in the hole frame, and where its axis crosses the panel's top
        plane (the offset the fins see)."""
        return TipInHole(*tip_in_hole_floats(self._tip_from_hole(), self._R_tip.tolist()))

    def _update_fins(self) -> None:
        tip = self._tip_from_hole()
        r, x, y, z = tip
        depth = r[2] * x + r[5] * y + r[8] * z  # along the hole's z axis: r[2], r[5], r[8]
        # (any() of the 8 flags as Python bools: a fraction of ndarray.any's cost.)
        if depth < self._fin_reach_m and not any(self.pushnut.state.through.tolist()):
            # Fast path: no fin can touch the panel; the fin actuators apply nothing.
            if not self._fins_idle:
                self._fin_bias[:] = 0.0
                self._drag_level_n[0] = 0.0
                self._fin = FinForce(0.0, 0.0, 0.0, 0.0, False)
                self.jammed = False
                self._fins_idle = True
            return
        self._fins_idle = False
        p0, p1, depth, c0, c1 = tip_in_hole_floats(tip, self._R_tip.tolist())
        offset = math.hypot(c0, c1)
        fin = self.pushnut.evaluate(depth, offset, self.lateral_spring_force_n())
        self._fin = fin
        self.jammed = fin.jammed
        k_lat = fin.lateral_stiffness_n_m
        # Rows fin_z, fin_x, fin_y of force = b0 + b1 * length, exact at the present state.
        # Centring acts about the axis crossing; expressed about the tip's offset. Written
        # entry by entry (six item writes cost half of one write of a nested list, which
        # NumPy parses first).
        b = self._fin_bias
        b[0, 0], b[0, 1] = fin.force_n - fin.stiffness_n_m * depth, fin.stiffness_n_m
        b[1, 0], b[1, 1] = -k_lat * (c0 - p0), -k_lat
        b[2, 0], b[2, 1] = -k_lat * (c1 - p1), -k_lat
        self._drag_level_n[0] = fin.drag_n

    def lateral_spring_force_n(self) -> float:
        """Lateral force of the compliant gripper on the nut [N]."""
        x, y = self._grip_xy_q.tolist()
        return self._lateral_k_n_m * math.hypot(x, y)

    def _check_ejection(self) -> None:
        if not self.ejected and self.lateral_spring_force_n() > self._eject_n:
            self.ejected = True

    # -- ground truth ----------------------------------------------------------------------
    def hole_pose(self) -> Pose:
        """True pose of the hole frame in the robot base (= world) frame."""
        d = self.data
        return Pose(d.site_xpos[self.s_hole].copy(), d.site_xmat[self.s_hole].reshape(3, 3).copy())

    def base_velocity(self) -> FloatArray:
        """True linear velocity of the base [m/s] (world frame)."""
        if not self._has_base:
            return np.zeros(3)
        out: FloatArray = self._base_axes_T @ self._qvel_base
        return out

    def truth(self) -> TrialTruth:
        tip = self._tip_in_hole()
        depth = tip.depth_m
        return TrialTruth(
            depth_m=depth,
            offset_m=math.hypot(tip.cross_x_m, tip.cross_y_m),
            fins_outside=self.pushnut.fins_outside(),
            seated=self.pushnut.seated(depth),
            jammed=self.jammed,
            ejected=self.ejected,
            disengagements=self.pushnut.disengagements,
            max_penetration_m=self.max_penetration_m,
        )

    def _payload_terms(self) -> None:
        """Stores the payload's weight in the sensor site frame as a wrench about the site,
        negated (true_wrench_tool subtracts it from every sample).

        Refreshed once per control period: within 8 ms the tool turns by well under a
        milliradian, which moves this by a few millinewtons, far below the sensor's noise.
        """
        r = self._R_ft.tolist()  # R_ft row-major; Python floats for 3-vectors
        # Gravity (0, 0, -g) seen in the site frame is -g times R_ft's third row.
        mg = -self._payload_mass_kg * GRAVITY_M_S2
        wx, wy, wz = mg * r[6], mg * r[7], mg * r[8]
        m0, m1, m2 = self._com_mount.tolist()  # com_mount - x_ft on Python floats, as above
        f0, f1, f2 = self._x_ft.tolist()
        c0, c1, c2 = m0 - f0, m1 - f1, m2 - f2
        cx = c0 * r[0] + c1 * r[3] + c2 * r[6]  # com in the site frame: R_ft^T c
        cy = c0 * r[1] + c1 * r[4] + c2 * r[7]
        cz = c0 * r[2] + c1 * r[5] + c2 * r[8]
        self._neg_payload_list = [
            -wx,
            -wy,
            -wz,
            -(cy * wz - cz * wy),
            -(cz * wx - cx * wz),
            -(cx * wy - cy * wx),
        ]
        if self._payload_from_rest:
            # The weight as an uncompensated sensor reads it, in the tool frame: the negation
            # of the term above, its torque moved to the TCP as in _true_wrench_floats.
            p0, p1, p2, p3, p4, p5 = (-v for v in self._neg_payload_list)
            L = self._nut_offset_m
            self._payload_tool_list = [p0, p1, p2, p3 + L * p1, p4 - L * p0, p5]

    def _fin_axes_in_site(self) -> None:
        """Fin actuator axes (hole z, x, y) in the sensor site frame, for the fin-force
        correction of the sensor; refreshed once per period while the fins act."""
        # (take: the same columns as R_h[:, [2, 0, 1]], without converting the index list.)
        # (ndarray.dot: the same BLAS gemm call as matmul's, at a fraction of its dispatch
        # cost; see tests/sim/test_position_controller.py.)
        self._R_site_fin = self._R_ft3.T.dot(self._R_hole3.take(FIN_AXES_IN_HOLE, axis=1))
        self._R_site_fin_rows = self._R_site_fin.ravel().tolist()

    def true_wrench_tool(self) -> FloatArray:
        """The wrench of the environment on the tool at this instant, in the project's
        convention (vfal.spatial.wrench), before sensor bias, noise and delay.

        MuJoCo's force/torque sensors at the sensor site report the wrench the parent (the
        flange side) exerts on the child subtree (sensor tool plate, bowl, nut), in the site
        frame (checked with a known external force in tests/sim/test_ft_sensor.py). In static
        equilibrium F_parent + F_env + m g = 0, so F_env = -F_parent - m g: the reading with the
        payload's weight removed (payload compensation, as the FS-15iA's payload setting does).
        Inertial forces of the payload stay in, as on a real sensor.
        """
        return np.array(self._true_wrench_floats())

    def _true_wrench_floats(self) -> list[float]:
        """:meth:`true_wrench_tool` as six Python floats (the same IEEE operations, element by
        element, as the NumPy expressions in the comments; a dozen NumPy calls on 3- and
        6-vectors would cost more than the sums, twice per control period)."""
        # w = -payload - sensordata, element by element
        p0, p1, p2, p3, p4, p5 = self._neg_payload_list
        s0, s1, s2, s3, s4, s5 = self._ft_raw.tolist()
        w0, w1, w2, w3, w4, w5 = p0 - s0, p1 - s1, p2 - s2, p3 - s3, p4 - s4, p5 - s5
        # The fin model's force acts between nut and base through actuator transmissions,
        # which MuJoCo applies as joint torques: motion is exactly that of an external force
        # at the nut tip, but MuJoCo's sensor (from the tree's body forces) does not see it.
        # Add it as the external force it is (checked in tests/sim/test_ft_sensor.py). The bore
        # drag, the fin_drag tendon's friction constraint, needs no such term: MuJoCo counts
        # constraint forces among the body forces its sensor sums (tested there too).
        if not self._fins_idle:
            a0, a1, a2 = self._fin_force_n.tolist()
            m = self._R_site_fin_rows
            fx = m[0] * a0 + m[1] * a1 + m[2] * a2
            fy = m[3] * a0 + m[4] * a1 + m[5] * a2
            fz = m[6] * a0 + m[7] * a1 + m[8] * a2
            r = self._R_ft.tolist()
            t0, t1, t2 = self._x_tip.tolist()  # x_tip - x_ft on Python floats, as above
            f0, f1, f2 = self._x_ft.tolist()
            dx, dy, dz = t0 - f0, t1 - f1, t2 - f2
            rx = r[0] * dx + r[3] * dy + r[6] * dz  # r_tip = R_ft^T (p_tip - p_ft)
            ry = r[1] * dx + r[4] * dy + r[7] * dz
            rz = r[2] * dx + r[5] * dy + r[8] * dz
            w0 += fx
            w1 += fy
            w2 += fz
            w3 += ry * fz - rz * fy
            w4 += rz * fx - rx * fz
            w5 += rx * fy - ry * fx
        # The tool frame is the site frame moved L = nut_offset_m along +z; the torque about
        # the tool centre point is tau + r x F with r = (0, 0, -L) from the TCP to the site.
        L = self._nut_offset_m
        w3 += L * w1
        w4 -= L * w0
        return [w0, w1, w2, w3, w4, w5]

    def camera_pose(self) -> Pose:
        """True pose of the RGB-D camera's optical frame (x right, y down, z forward) in the
        world (= robot base) frame, without a renderer."""
        from vfal.sim.camera import R_MJCAM_OPTICAL

        cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "rgbd")
        d = self.data
        return Pose(d.cam_xpos[cid].copy(), d.cam_xmat[cid].reshape(3, 3) @ R_MJCAM_OPTICAL)

    def camera(self) -> SimCamera:
        """The RGB-D camera (created on first use; rendering needs MUJOCO_GL=egl headless)."""
        if self._camera is None:
            from vfal.sim.camera import SimCamera

            self._camera = SimCamera(self)
        return self._camera
