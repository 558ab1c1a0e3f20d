"""How close the cell's stiffest explicitly integrated modes come to the step's stability limit.

MuJoCo's ``implicitfast`` integrator takes velocity derivatives of joint damping (and of
actuators within one kinematic tree) implicitly, but every position-dependent force (joint
springs, the fin model's affine actuators) explicitly: for such a spring of stiffness ``k`` on a
mass ``m`` the step is semi-implicit Euler, stable only while ``omega dt < 2`` with
``omega = sqrt(k / m)``, and a mode near that edge rings or diverges on any small change of the
engine's arithmetic. Constraints (contacts, the fins' bore drag, the carriage's track friction)
are solved, not integrated, and have no such limit.

:func:`stiff_modes` bounds ``omega dt`` per mode from the scenario and the fin model's constants
(a worst case: every fin that can act at once at its largest stiffness); :func:`check_step`
refuses a scenario whose stiffest mode passes :data:`MAX_OMEGA_DT`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vfal.scenario import Scenario
from vfal.sim.mjcf import GRIP_HINGE_ARMATURE_KGM2, MM, held_inertia_kgm2
from vfal.sim.pushnut import K_BACK_N_M

MAX_OMEGA_DT = 1.8
"""The largest ``omega dt`` a scenario may reach: 10% inside the explicit limit of 2."""


@dataclass(frozen=True)
class StiffMode:
    """One explicitly integrated mode: what it is, its stiffness and mass, and its margin."""

    name: str
    stiffness: float  # [N/m] or [N m/rad]
    inertia: float  # [kg] or [kg m^2]
    timestep_s: float
    fields: str  # the scenario fields that set it

    @property
    def omega_dt(self) -> float:
        return math.sqrt(self.stiffness / self.inertia) * self.timestep_s

    @property
    def period_steps(self) -> float:
        """The mode's natural period in physics steps (2 pi / (omega dt))."""
        return 2.0 * math.pi / self.omega_dt


def _fins_at_once(span_mm: float, pitch_mm: float) -> int:
    """How many fins can lie in a window ``span_mm`` long at once, fins ``pitch_mm`` apart."""
    # (1e-9 keeps an exact multiple, e.g. a 2 mm window at a 2 mm pitch, from rounding up.)
    return max(1, math.ceil(span_mm / pitch_mm - 1e-9))


def stiff_modes(scn: Scenario) -> list[StiffMode]:
    """The nut's explicitly integrated modes on the 30 g held mass, worst case first."""
    g, nut, hole = scn.gripper, scn.nut, scn.hole
    dt = scn.physics.timestep_s
    m = g.held_mass_kg
    r_h_mm = nut.core_radius_mm + hole.radial_clearance_mm
    dmax_m = (nut.fin_radius_mm - r_h_mm) * MM
    slope = (nut.fin_radius_mm - nut.core_radius_mm) / nut.fin_cone_length_mm
    f_pk = nut.fin_peak_force_n.high
    # A fin acts from its cone reaching the edge to its widest point leaving the panel.
    active = _fins_at_once(nut.fin_cone_length_mm + hole.panel_thickness_mm, nut.fin_pitch_mm)
    # Axial, per fin: the cone's dF/dd at the widest point (2 F_pk slope / dmax), a jammed
    # fin's k_jam, or a through-fin's back face pulled against the panel's lower edge.
    k_fin_axial = max(2.0 * f_pk * slope / dmax_m, nut.jam_stiffness_n_mm / MM, K_BACK_N_M)
    # Lateral, per fin: the centring stiffness F_pk / dmax at full compression.
    k_fin_lateral = f_pk / dmax_m
    inertia_rot = held_inertia_kgm2(m) + GRIP_HINGE_ARMATURE_KGM2  # the tilt joints' inertia
    modes = [
        StiffMode(
            "axial: gripper spring + fins",
            g.axial_stiffness_n_m + active * k_fin_axial,
            m,
            dt,
            "gripper.axial_stiffness_n_m, gripper.held_mass_kg, nut.fin_peak_force_n, "
            "nut.jam_stiffness_n_mm, nut.fin_pitch_mm, physics.timestep_s",
        ),
        StiffMode(
            "lateral: gripper spring + fin centring",
            g.lateral_stiffness_n_m + active * k_fin_lateral,
            m,
            dt,
            "gripper.lateral_stiffness_n_m, gripper.held_mass_kg, nut.fin_peak_force_n, "
            "nut.fin_radius_mm, hole.radial_clearance_mm, physics.timestep_s",
        ),
        StiffMode(
            "tilt: gripper rotational spring",
            g.rotational_stiffness_nm_rad,
            inertia_rot,
            dt,
            "gripper.rotational_stiffness_nm_rad, gripper.held_mass_kg, physics.timestep_s",
        ),
    ]
    return sorted(modes, key=lambda mo: -mo.omega_dt)


def check_step(scn: Scenario) -> None:
    """Raises ValueError when the scenario's stiffest explicit mode passes MAX_OMEGA_DT."""
    worst = stiff_modes(scn)[0]
    if worst.omega_dt > MAX_OMEGA_DT:
        raise ValueError(
            f"scenario '{scn.name}': the {worst.name} mode (stiffness {worst.stiffness:.4g}, "
            f"inertia {worst.inertia:.3g}) reaches omega*dt = {worst.omega_dt:.3f} at "
            f"physics.timestep_s = {scn.physics.timestep_s}; the explicit step is stable only "
            f"below 2 and the cell allows at most {MAX_OMEGA_DT}: lower the stiffness or the "
            f"timestep, or raise the mass ({worst.fields})"
        )
