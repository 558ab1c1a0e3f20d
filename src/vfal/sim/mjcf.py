"""Writes the MJCF of the insertion cell from a scenario and the arm's description.

The arm is written from ``vfal/data/crx10ia_l.yaml`` (FANUC's own kinematics, masses and
inertias); links are primitive geoms for looks only (the arm does not collide). The tool is the
FS-15iA sensor, the compliant TPU bowl (a 6-DoF spring-damper) and the nut. The hole is a thin
panel on the base: a polygonal bore made of boxes, a 45-degree entry chamfer, and a flat top on
which the nut's head seats. Units: metres, kilograms, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vfal.kinematics.chain import ArmSpec
from vfal.scenario import Scenario
from vfal.sim.pushnut import NutParams, draw_nut_params
from vfal.spatial import Pose
from vfal.spatial.so3 import mat_to_quat, quat_exp, quat_mul

MM = 1e-3
# Collision filtering (MuJoCo collides a pair if contype1 & conaffinity2 or contype2 &
# conaffinity1). Panel geoms carry a type bit and no affinity, nut geoms an affinity mask and
# no type: so only nut-panel pairs are ever tested, and each nut part only against the panel
# parts it can reach. The core, held in the bore within the clearance, can only touch the bore
# (the chamfer widens above it and the outer ring starts 1 mm beyond the chamfer): sparing
# it the 48 other boxes around it halves the narrowphase work while it is in the hole.
_BORE = 'contype="1" conaffinity="0"'
_CHAMFER = 'contype="2" conaffinity="0"'
_PLATE = 'contype="4" conaffinity="0"'
_NUT_CORE = 'contype="0" conaffinity="1"'
_NUT_TIP = 'contype="0" conaffinity="7"'  # the lead-in meets the plate, chamfer and bore
_NUT_FEET = 'contype="0" conaffinity="4"'  # the head seats on the plate
_VISUAL = 'contype="0" conaffinity="0"'
SENSOR_LENGTH_M = 0.045  # FS-15iA body height, flange to tool plate (datasheet class figure)
TOOL_MOUNT_MASS_KG = 0.35  # sensor tool plate + rigid part of the printed bowl
TAG_SIZE_M = 0.05  # AprilTag black square edge [m]
# Reflected rotor inertia per joint, main axes and wrist [kg m^2]: a servo motor rotor of order
# 1e-4 kg m^2 seen through a ~100:1 strain-wave gear is ~1 kg m^2 at the joint. It dominates the
# wrist's own link inertia and so sets the servo's stiffness (kp = w^2 M_ii).
ARMATURE_KGM2 = (2.0, 0.5)
# Rotational inertia of the TPU bowl's moving part about the nut [kg m^2] (~20 g of elastomer
# at ~5 cm from the axis); keeps the nut's tilt mode near 30 Hz.
GRIP_HINGE_ARMATURE_KGM2 = 5e-5
# The fins' bore drag is a friction constraint on a spatial tendon from the nut tip to an anchor
# this far down the hole's axis: the tendon's length changes with the tip's depth one to one and
# with a lateral offset e only by e^2 / (2 L) (0.005 um at e = 3 mm), so its friction is the
# axial Coulomb drag. MuJoCo's constraint solver resolves it at every step, however large its
# level is against the nut's 30 g, where the same drag as a smoothed, velocity-dependent actuator
# force (1-2 N over 1 mm/s: 1000-2000 N s/m, 33-67 times the 30 N s/m an explicit 1 ms step
# takes on 30 g) is stable only if the integrator takes its derivative implicitly, which MuJoCo
# does for an actuator between two kinematic trees in 4.1.0 and not in 4.2.0 (docs/sim.md).
FIN_DRAG_ANCHOR_M = 1.0
# Visual group of the drag's tendon and anchor: MuJoCo draws groups 0-2 by default, and the
# tendon would cross the camera's view of the panel (in colour and in depth).
HIDDEN_GROUP = 3


def _f(v: NDArray[np.float64] | tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{x:.9g}" for x in v)


def _quat(R: NDArray[np.float64]) -> str:
    return _f(mat_to_quat(R.ravel().tolist()))


@dataclass(frozen=True)
class CellGeometry:
    """Derived geometry the simulator needs at run time (all in metres)."""

    T_flange_tool: Pose  # nominal nut tip in the URDF flange frame
    tool_mount_offset_m: float  # flange -> sensor tool plate along the tool axis
    nut_offset_m: float  # tool plate -> undeflected nut tip along the tool axis
    hole_radius_m: float
    head_depth_m: float  # depth of the tip below the panel top when the head seats
    fin_offsets_m: NDArray[np.float64]  # (n_fins,) widest point of each fin above the tip
    base_joint_axes: tuple[tuple[float, float, float], ...]


def cell_geometry(scn: Scenario, arm: ArmSpec) -> CellGeometry:
    nut, hole = scn.nut, scn.hole
    fin_offsets: NDArray[np.float64] = np.asarray(
        (nut.tip_length_mm + nut.fin_cone_length_mm + nut.fin_pitch_mm * np.arange(nut.fins)) * MM,
        dtype=np.float64,
    )
    head_depth = float(fin_offsets[-1] + hole.panel_thickness_mm * MM + 0.8 * nut.fin_pitch_mm * MM)
    length = scn.gripper.length_m
    T_flange_tool = arm.T_flange_toolplate @ Pose(np.array([0.0, 0.0, length]), np.eye(3))
    axes: tuple[tuple[float, float, float], ...]
    kind = scn.base.kind
    if kind == "fixed":
        axes = ()
    elif kind == "cable_1d":
        a = np.asarray(scn.base.cable.axis_world, float)
        a = a / np.linalg.norm(a)
        axes = ((float(a[0]), float(a[1]), float(a[2])),)
    elif kind == "motor_3d":
        axes = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    else:
        axes = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    return CellGeometry(
        T_flange_tool=T_flange_tool,
        tool_mount_offset_m=SENSOR_LENGTH_M,
        nut_offset_m=length - SENSOR_LENGTH_M,
        hole_radius_m=(nut.core_radius_mm + hole.radial_clearance_mm) * MM,
        head_depth_m=head_depth,
        fin_offsets_m=fin_offsets,
        base_joint_axes=axes,
    )


def draw_scenario_nut(scn: Scenario, geo: CellGeometry, rng: np.random.Generator) -> NutParams:
    """One nut of the scenario for the fin model: its per-trial figures (peak, friction, fold
    margin, retention) drawn from ``rng`` within the scenario's ranges, its geometry from
    ``geo``. The simulated cell and the fakes' contact plant draw their nuts with it."""
    nut, hole = scn.nut, scn.hole
    return draw_nut_params(
        rng,
        fin_offsets_m=geo.fin_offsets_m,
        cone_length_m=nut.fin_cone_length_mm * MM,
        core_radius_m=nut.core_radius_mm * MM,
        fin_radius_m=nut.fin_radius_mm * MM,
        hole_radius_m=geo.hole_radius_m,
        panel_thickness_m=hole.panel_thickness_mm * MM,
        peak_force_n=(nut.fin_peak_force_n.low, nut.fin_peak_force_n.high),
        friction_force_n=(nut.fin_friction_force_n.low, nut.fin_friction_force_n.high),
        fold_margin_m=(nut.fin_fold_margin_mm.low * MM, nut.fin_fold_margin_mm.high * MM),
        retention_force_n=(nut.retention_force_n.low, nut.retention_force_n.high),
        jam_stiffness_n_m=nut.jam_stiffness_n_mm / MM,
        lateral_release_force_n=nut.lateral_release_force_n,
        head_depth_m=geo.head_depth_m,
    )


def _arm_xml(arm: ArmSpec, tool_xml: str) -> str:
    """Nested bodies J1..J6 with the tool inside J6_link's flange."""
    link_len = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    for i, j in enumerate(arm.joints[1:], start=0):
        link_len[i] = float(np.linalg.norm(j.origin_m))
    base = arm.links[0]
    out = [
        '<body name="base_link" pos="0 0 0">',
        f'<inertial pos="{_f(base.com_m)}" mass="{base.mass_kg}" fullinertia="{_f(base.inertia_kgm2)}"/>',
        f'<geom type="cylinder" size="0.09 0.1225" pos="0 0 0.1225" rgba="0.92 0.92 0.92 1" {_VISUAL}/>',
    ]
    closers = ["</body>"]
    for i, (j, link) in enumerate(zip(arm.joints, arm.links[1:], strict=True)):
        nxt = arm.joints[i + 1].origin_m if i + 1 < arm.n else arm.flange_offset_m
        geom = ""
        if np.linalg.norm(nxt) > 1e-6:
            geom = (
                f'<geom type="capsule" fromto="0 0 0 {_f(nxt)}" size="0.055" '
                f'rgba="0.92 0.92 0.92 1" {_VISUAL}/>'
            )
        color_joint = '<geom type="sphere" size="0.07" rgba="0.2 0.6 0.3 1" ' + _VISUAL + "/>"
        armature = ARMATURE_KGM2[0] if i < 3 else ARMATURE_KGM2[1]
        out.append(
            f'<body name="{link.name}" pos="{_f(j.origin_m)}" gravcomp="1">'
            f'<inertial pos="{_f(link.com_m)}" mass="{link.mass_kg}" fullinertia="{_f(link.inertia_kgm2)}"/>'
            f'<joint name="{j.name}" type="hinge" axis="{_f(j.axis)}" '
            f'range="{j.lower_rad:.9g} {j.upper_rad:.9g}" armature="{armature:.6g}" damping="1"/>'
            f"{geom}{color_joint}"
        )
        closers.append("</body>")
    out.append(tool_xml)
    out.extend(closers)
    return "\n".join(out)


HELD_PART_RADIUS_M = 0.01  # the held part's mass sits ~1 cm from its axes (30 g nut and bowl)


def held_inertia_kgm2(held_mass_kg: float) -> float:
    """The held part's own rotational inertia about its centre of mass, m r^2 [kg m^2]
    (the tilt joints add GRIP_HINGE_ARMATURE_KGM2 of the bowl's elastomer on top)."""
    return held_mass_kg * HELD_PART_RADIUS_M**2


def _tool_xml(scn: Scenario, arm: ArmSpec, geo: CellGeometry) -> str:
    g, nut = scn.gripper, scn.nut
    R = arm.T_flange_toolplate.rotation
    flange = arm.flange_offset_m
    m = g.held_mass_kg
    zeta = g.damping_ratio
    # Spring-damper per axis: c = 2 zeta sqrt(k m); rotational inertia of the held part ~ m r^2.
    # The held part's own rotational inertia is tiny (30 g at ~1 cm); the bowl's elastomer
    # that turns with it adds more. Together they set the tilt mode's frequency, which must stay
    # well below 1 / timestep for the 1 ms step to be stable under contact.
    inertia_rot = held_inertia_kgm2(m)  # the held part's own, about its centre of mass
    c_lat = 2 * zeta * math.sqrt(g.lateral_stiffness_n_m * m)
    c_ax = 2 * zeta * math.sqrt(g.axial_stiffness_n_m * m)
    c_rot = (
        2
        * zeta
        * math.sqrt(g.rotational_stiffness_nm_rad * (inertia_rot + GRIP_HINGE_ARMATURE_KGM2))
    )
    core_r = nut.core_radius_mm * MM
    tip_len = nut.tip_length_mm * MM
    head_z = -geo.head_depth_m  # head underside above the tip (negative tool z)
    hh = nut.head_half_size_mm * MM
    fin_r = nut.fin_radius_mm * MM
    fins = "".join(
        f'<geom type="cylinder" size="{fin_r:.6g} {0.25 * MM:.6g}" pos="0 0 {-z:.6g}" '
        f'rgba="0.95 0.95 0.9 1" {_VISUAL}/>'
        for z in geo.fin_offsets_m
    )
    # The conical lead-in collides as a row of spheres inscribed in the cone (sphere-box tests
    # are the cheapest narrowphase; a convex mesh costs a GJK run per nearby panel box per
    # step). Consecutive spheres overlap, so the envelope's scallops are under 0.05 mm.
    tip_r = nut.tip_radius_mm * MM
    n_sph = 6
    tip_spheres = ""
    for k in range(n_sph):
        # Sphere k touches the cone's flank; its centre slides up the axis as its radius grows.
        frac = k / (n_sph - 1)
        r_k = tip_r + (core_r - tip_r) * frac
        z_k = r_k if k == 0 else min(tip_len * frac + 0.2 * r_k, tip_len)
        tip_spheres += f'<geom name="nut_tip_{k}" type="sphere" size="{r_k:.6g}" pos="0 0 {-z_k:.6g}" {_NUT_TIP}/>'
    # The AprilTag faces tool-mount +y, which is world -y (towards the default camera) at the
    # start pose, beside the sensor body: high enough that it stays clear of the camera's view
    # of the base during an insertion, square to the camera for calibration poses, and on a
    # bracket outside the radius of the last link (0.055 m), which would otherwise hide it.
    tag_y, tag_z = 0.065, -SENSOR_LENGTH_M / 2

    # The head seats on four small spheres on its underside: sphere-box contacts are exact and
    # few, where a flat box on the panel's many boxes gives hundreds of contacts and spurious
    # edge penetration.
    foot_r = 0.5 * MM
    foot_at = 0.9 * hh  # on the full-thickness panel, clear of the chamfer
    head_feet = "".join(
        f'<geom name="nut_head_{k}" type="sphere" size="{foot_r:.6g}" '
        f'pos="{foot_at * math.cos(a):.6g} {foot_at * math.sin(a):.6g} {head_z - foot_r:.6g}" {_NUT_FEET}/>'
        for k, a in enumerate((math.pi / 4, 3 * math.pi / 4, 5 * math.pi / 4, 7 * math.pi / 4))
    )
    return f"""
<body name="tool_mount" pos="{_f(flange + R @ np.array([0, 0, geo.tool_mount_offset_m]))}" quat="{_quat(R)}" gravcomp="1">
  <inertial pos="0 0 0.02" mass="{TOOL_MOUNT_MASS_KG}" diaginertia="4e-4 4e-4 3e-4"/>
  <site name="ft_site" pos="0 0 0" size="0.005"/>
  <site name="tcp" pos="0 0 {geo.nut_offset_m:.9g}" size="0.001"/>
  <geom type="cylinder" size="0.04 {SENSOR_LENGTH_M / 2:.6g}" pos="0 0 {-SENSOR_LENGTH_M / 2:.6g}" rgba="0.85 0.8 0.1 1" {_VISUAL}/>
  <geom type="cylinder" size="0.025 0.03" pos="0 0 0.03" rgba="0.15 0.15 0.15 1" {_VISUAL}/>
  <geom type="box" size="{TAG_SIZE_M * 0.7:.6g} 0.003 {TAG_SIZE_M * 0.7:.6g}" pos="0 {tag_y} {tag_z:.6g}" rgba="1 1 1 1" {_VISUAL}/>
  <geom name="tag" type="box" size="{TAG_SIZE_M * 0.5:.6g} 0.0005 {TAG_SIZE_M * 0.5:.6g}" pos="0 {tag_y + 0.0033} {tag_z:.6g}" quat="0 0 0 1" material="tag36h11_0" {_VISUAL}/>
  <site name="tag_center" pos="0 {tag_y + 0.0038} {tag_z:.6g}" size="0.002"/>
  <body name="nut" pos="0 0 {geo.nut_offset_m:.9g}">
    <inertial pos="0 0 {-0.008:.6g}" mass="{m:.6g}" diaginertia="{inertia_rot:.6g} {inertia_rot:.6g} {inertia_rot:.6g}"/>
    <joint name="grip_x" type="slide" axis="1 0 0" stiffness="{g.lateral_stiffness_n_m:.9g}" damping="{c_lat:.6g}"/>
    <joint name="grip_y" type="slide" axis="0 1 0" stiffness="{g.lateral_stiffness_n_m:.9g}" damping="{c_lat:.6g}"/>
    <joint name="grip_z" type="slide" axis="0 0 1" stiffness="{g.axial_stiffness_n_m:.9g}" damping="{c_ax:.6g}"/>
    <joint name="grip_rx" type="hinge" axis="1 0 0" stiffness="{g.rotational_stiffness_nm_rad:.9g}" damping="{c_rot:.6g}" armature="{GRIP_HINGE_ARMATURE_KGM2}"/>
    <joint name="grip_ry" type="hinge" axis="0 1 0" stiffness="{g.rotational_stiffness_nm_rad:.9g}" damping="{c_rot:.6g}" armature="{GRIP_HINGE_ARMATURE_KGM2}"/>
    <joint name="grip_rz" type="hinge" axis="0 0 1" stiffness="{g.rotational_stiffness_nm_rad:.9g}" damping="{c_rot:.6g}" armature="{GRIP_HINGE_ARMATURE_KGM2}"/>
    <site name="nut_tip" pos="0 0 0" size="0.001"/>
    <geom type="mesh" mesh="nut_tip_cone" {_VISUAL} rgba="0.95 0.95 0.9 1"/>
    {tip_spheres}
    <geom name="nut_core" type="capsule" fromto="0 0 {-tip_len:.6g} 0 0 {head_z - 0.5 * MM:.6g}" size="{core_r:.6g}" {_NUT_CORE} rgba="0.95 0.95 0.9 1"/>
    <geom name="nut_head" type="box" size="{hh:.6g} {hh:.6g} {0.75 * MM:.6g}" pos="0 0 {head_z - 0.75 * MM:.6g}" {_VISUAL} rgba="0.9 0.9 0.85 1"/>
    {head_feet}
    {fins}
    <geom type="cylinder" size="0.012 0.01" pos="0 0 {head_z - 0.012:.6g}" rgba="0.3 0.3 0.35 1" {_VISUAL}/>
  </body>
</body>"""


def _cone_mesh(tip_r: float, base_r: float, length: float, n: int = 16) -> str:
    """Vertices of a truncated cone along tool +z, narrow end (the tip) at z = 0."""
    verts = []
    for z, r in ((0.0, tip_r), (-length, base_r)):
        for k in range(n):
            a = 2 * math.pi * k / n
            verts += [r * math.cos(a), r * math.sin(a), z]
    return _f(verts)


def _panel_xml(scn: Scenario, geo: CellGeometry) -> str:
    """The panel around the hole, in the hole-entry frame of the base body (z up, top at 0)."""
    hole = scn.hole
    n = hole.ring_segments
    r_h = geo.hole_radius_m
    t = hole.panel_thickness_mm * MM
    c = min(hole.chamfer_mm * MM, 0.9 * t)
    # Three rings of boxes whose inner faces form an n-gon of inradius r_h (the bore), a
    # 45-degree chamfer, and the full-thickness panel around them. The two inner rings are
    # narrow so that only they lie near the nut: each geom near the nut costs a narrowphase
    # test per physics step.
    w_in = 0.002  # radial width of the bore ring and thickness of the chamfer boxes [m]
    r_out = r_h + c + 0.5 * w_in  # inner radius of the outer ring [m]
    w_out = 0.016
    parts = []
    for k in range(n):
        a = 2 * math.pi * k / n
        ca, sa = math.cos(a), math.sin(a)
        quat = f"{math.cos(a / 2):.9g} 0 0 {math.sin(a / 2):.9g}"
        # Bore below the chamfer: inner face at r_h, z in [-t, -c].
        rc = r_h + w_in / 2
        half_tan = (r_h + w_in) * math.tan(math.pi / n)
        parts.append(
            f'<geom type="box" size="{w_in / 2:.6g} {half_tan:.6g} {(t - c) / 2:.6g}" '
            f'pos="{rc * ca:.9g} {rc * sa:.9g} {-(t + c) / 2:.9g}" quat="{quat}" {_BORE} material="panel"/>'
        )
        # Outer ring at full thickness, from r_out outwards.
        ro = r_out + w_out / 2
        half_tan_o = (r_out + w_out) * math.tan(math.pi / n)
        parts.append(
            f'<geom type="box" size="{w_out / 2:.6g} {half_tan_o:.6g} {t / 2:.6g}" '
            f'pos="{ro * ca:.9g} {ro * sa:.9g} {-t / 2:.9g}" quat="{quat}" {_PLATE} material="panel"/>'
        )
        if c > 0:
            # Chamfer: a box whose inner face runs from (r_h, -c) to (r_h + c, 0), extending
            # w_in into the material along (1, -1)/sqrt(2), where it meets the outer ring.
            d = w_in
            L = c * math.sqrt(2)
            fr, fz = r_h + c / 2, -c / 2
            cr, cz = fr + d / 2 / math.sqrt(2), fz - d / 2 / math.sqrt(2)
            # About z by a, then about y by -pi/4 (box x axis along the face normal).
            q = quat_mul(quat_exp(0.0, 0.0, a), quat_exp(0.0, -math.pi / 4, 0.0))
            half_tan_c = (r_h + c + w_in) * math.tan(math.pi / n)
            parts.append(
                f'<geom type="box" size="{d / 2:.6g} {half_tan_c:.6g} {L / 2:.6g}" '
                f'pos="{cr * ca:.9g} {cr * sa:.9g} {cz:.9g}" quat="{_f(q)}" {_CHAMFER} material="panel"/>'
            )
    s = 0.012  # half size of the square cut the outer ring fills [m]; it reaches > s*sqrt2
    size = 0.06
    for sx, sy, hx, hy in (
        ((size + s) / 2, 0.0, (size - s) / 2, size),
        (-(size + s) / 2, 0.0, (size - s) / 2, size),
        (0.0, (size + s) / 2, s, (size - s) / 2),
        (0.0, -(size + s) / 2, s, (size - s) / 2),
    ):
        parts.append(
            f'<geom type="box" size="{hx:.6g} {hy:.6g} {t / 2:.6g}" pos="{sx:.6g} {sy:.6g} {-t / 2:.6g}" '
            f'{_PLATE} material="panel"/>'
        )
    # The carrier under the panel (looks and depth only): four walls leave room for the nut.
    for sx, sy, hx, hy in (
        (0.05, 0.0, 0.01, 0.06),
        (-0.05, 0.0, 0.01, 0.06),
        (0.0, 0.05, 0.04, 0.01),
        (0.0, -0.05, 0.04, 0.01),
    ):
        parts.append(
            f'<geom type="box" size="{hx} {hy} 0.03" pos="{sx} {sy} {-t - 0.03:.6g}" material="carrier" {_VISUAL}/>'
        )
    return "\n".join(parts)


def _base_xml(scn: Scenario, geo: CellGeometry) -> tuple[str, str]:
    """The base body (with its joints) and its drive actuators."""
    b = scn.base
    p = np.asarray(b.hole_position_m, float)
    joints, actuators = [], []
    mass = 1.0
    # Each drive is a spring-damper to a setpoint that MuJoCo integrates from a velocity
    # command (integrator dynamics), so the setpoint moves smoothly between updates:
    # force = kp (setpoint - q) + kv (setpoint_velocity - qd).
    kp = kv = 0.0
    if b.kind == "cable_1d":
        cc = b.cable
        mass = cc.carriage_mass_kg
        kp, kv = cc.cable_stiffness_n_m, cc.cable_damping_n_s_m
        friction = (
            f'frictionloss="{cc.track_friction_n:.6g}" damping="{cc.track_viscous_n_s_m:.6g}"'
        )
    elif b.kind in ("motor_3d", "human_2d"):
        cfg = b.motor if b.kind == "motor_3d" else b.human
        mass = cfg.carriage_mass_kg
        kp = cfg.stiffness_n_m
        kv = 2 * 0.7 * math.sqrt(kp * mass)  # drive tuned to damping ratio 0.7
        friction = 'damping="1"'
    for i, ax in enumerate(geo.base_joint_axes):
        joints.append(f'<joint name="base_{i}" type="slide" axis="{_f(ax)}" {friction}/>')
        actuators.append(
            f'<general name="base_drive_p_{i}" joint="base_{i}" dyntype="integrator" '
            f'gainprm="{kp:.9g}" biastype="affine" biasprm="0 {-kp:.9g} 0" ctrlrange="-1 1" '
            f'actlimited="true" actrange="-1 1"/>'
            f'<general name="base_drive_v_{i}" joint="base_{i}" gainprm="{kv:.9g}" '
            f'biastype="affine" biasprm="0 0 {-kv:.9g}" ctrlrange="-1 1"/>'
        )
    body = f"""
<body name="base" pos="{_f(p)}" gravcomp="1">
  <inertial pos="0 0 -0.03" mass="{mass:.6g}" diaginertia="0.005 0.005 0.005"/>
  {"".join(joints)}
  <site name="hole" pos="0 0 0" quat="0 1 0 0" size="0.002"/>
  <site name="fin_drag_anchor" pos="0 0 {-FIN_DRAG_ANCHOR_M:.9g}" size="0.001" group="{HIDDEN_GROUP}"/>
  {_panel_xml(scn, geo)}
</body>"""
    return body, "\n".join(actuators)


OCCLUDER_HALF_SIZE_M = 0.08  # covers the base (radius ~0.09 m) from a third of the way out
OCCLUDER_PARKED_M = (0.0, 0.0, -5.0)  # below the table, out of every view


def _occluder_xml(scn: Scenario) -> str:
    """A visual-only box the cell moves between camera and base during occlusion events (a
    mocap body; only present when the scenario has events)."""
    if not scn.occlusions:
        return ""
    h = OCCLUDER_HALF_SIZE_M
    return (
        f'<body name="occluder" mocap="true" pos="{_f(OCCLUDER_PARKED_M)}">'
        f'<geom type="box" size="{h} {h} {h}" rgba="0.35 0.35 0.38 1" {_VISUAL}/></body>'
    )


def _camera_xml(scn: Scenario) -> str:
    cam = scn.camera
    pos = np.asarray(cam.position_m, float)
    fwd = np.asarray(cam.look_at_m, float) - pos
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return f'<camera name="rgbd" pos="{_f(pos)}" xyaxes="{_f(right)} {_f(up)}" fovy="{cam.fovy_deg:.6g}"/>'


def build_mjcf(scn: Scenario, arm: ArmSpec) -> tuple[str, CellGeometry]:
    """The cell's MJCF text and its derived geometry."""
    geo = cell_geometry(scn, arm)
    nut = scn.nut
    base_body, base_act = _base_xml(scn, geo)
    tool = _tool_xml(scn, arm, geo)
    arm_xml = _arm_xml(arm, tool)
    # Joint servo: a PD with velocity feedforward. The position part integrates the velocity
    # reference natively (integrator dynamics), so the reference is interpolated between the
    # simulator's updates; gains are set by the cell from the arm's inertia.
    kp_act = []
    for j in arm.joints:
        kp_act.append(
            f'<general name="servo_p_{j.name}" joint="{j.name}" dyntype="integrator" '
            f'gainprm="1" biastype="affine" biasprm="0 -1 0" actlimited="true" '
            f'actrange="{j.lower_rad:.9g} {j.upper_rad:.9g}" ctrlrange="-10 10" '
            f'forcerange="{-j.effort_nm:.6g} {j.effort_nm:.6g}"/>'
        )
    for j in arm.joints:
        kp_act.append(
            f'<general name="servo_v_{j.name}" joint="{j.name}" gainprm="1" biastype="affine" '
            f'biasprm="0 0 -1" ctrlrange="-10 10" '
            f'forcerange="{-j.effort_nm:.6g} {j.effort_nm:.6g}"/>'
        )
    fin_act = "".join(
        f'<general name="fin_{ax}" site="nut_tip" refsite="hole" gear="{gear}" '
        f'biastype="affine" biasprm="0 0 0" gainprm="0"/>'
        for ax, gear in (("z", "0 0 1 0 0 0"), ("x", "1 0 0 0 0 0"), ("y", "0 1 0 0 0 0"))
    )
    friction = scn.physics.contact_friction
    xml = f"""<mujoco model="vfal_cell_{scn.name}">
<compiler angle="radian" autolimits="true"/>
<option timestep="{scn.physics.timestep_s:.9g}" integrator="implicitfast" cone="elliptic" impratio="10"/>
<size memory="20M"/>
<visual><global offwidth="1280" offheight="960"/><quality shadowsize="0"/></visual>
<default>
  <geom solref="0.002 1" solimp="0.99 0.999 0.0001 0.5 2" friction="{friction:.6g} 0.005 0.0001" condim="3"/>
</default>
<asset>
  <texture name="tag36h11_0" type="2d" file="tag36h11_0.png"/>
  <material name="tag36h11_0" texture="tag36h11_0" rgba="1 1 1 1"/>
  <material name="panel" rgba="0.25 0.45 0.3 1"/>
  <material name="carrier" rgba="0.55 0.35 0.2 1"/>
  <texture name="grid" type="2d" builtin="checker" rgb1="0.45 0.45 0.45" rgb2="0.5 0.5 0.5" width="256" height="256"/>
  <material name="table" texture="grid" texrepeat="8 8"/>
  <mesh name="nut_tip_cone" vertex="{_cone_mesh(nut.tip_radius_mm * MM, nut.core_radius_mm * MM, nut.tip_length_mm * MM)}"/>
</asset>
<worldbody>
  <light pos="0.6 -0.4 1.5" dir="0 0.3 -1" diffuse="0.8 0.8 0.8"/>
  <light pos="0.2 0.4 1.2" dir="0.3 -0.3 -1" diffuse="0.4 0.4 0.4"/>
  <geom name="table" type="plane" size="1.2 1.2 0.01" pos="0 0 -0.002" material="table" {_VISUAL}/>
  {_camera_xml(scn)}
  {arm_xml}
  {base_body}
  {_occluder_xml(scn)}
</worldbody>
<actuator>
  {"".join(kp_act)}
  {fin_act}
  {base_act}
</actuator>
<tendon>
  <spatial name="fin_drag" group="{HIDDEN_GROUP}" frictionloss="0" solreffriction="0.002 1" solimpfriction="0.99 0.999 0.0001 0.5 2">
    <site site="nut_tip"/><site site="fin_drag_anchor"/>
  </spatial>
</tendon>
<sensor>
  <force name="ft_force" site="ft_site"/>
  <torque name="ft_torque" site="ft_site"/>
</sensor>
</mujoco>"""
    return xml, geo
