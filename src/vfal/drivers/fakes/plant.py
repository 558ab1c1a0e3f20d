"""A contact plant for the fakes: the wrench of a pushnut entering a hole at a fixed pose.

The fake controller executes every command exactly (a position-controlled arm), so contact
forces come from the compliance between the sensor and the nut, as in the simulator
(docs/sim.md, "gripper"): the nut hangs on a spring of stiffness ``k_ax`` along the hole's axis
and ``k_lat`` across it, and the sensor reads that spring's force. The plant finds where the
nut rests, quasi-statically, each time it is asked for a reading (once per status or Net F/T
record), from the tool centre point's pose (the undeflected nut tip) in the hole's frame:
depth ``d_tcp`` below the entry along the hole's +z and lateral offset ``e_tcp``.

* **Free**: above the entry (``d_tcp <= 0``) the nut follows the tool; no force.
* **Plate**: below the entry farther than ``capture_radius_m`` from the axis the nut's tip
  bears on the base plate, a stiff wall (``k_wall``) in series with the gripper:
  ``F = k_ax k_wall / (k_ax + k_wall) d_tcp`` against the insertion, no lateral force.
* **In the hole**: the tip landed within the chamfer (``|e_tcp| <= capture_radius_m``). The
  nut's axis sits where the gripper's pull balances the fins' centring stiffness
  ``k_fin`` (:class:`vfal.sim.pushnut.FinForce`), inside the bore's clearance:
  ``e_nut = clip(k_lat e_tcp / (k_lat + k_fin), r_clearance)``; its depth ``d`` where the
  gripper's push balances the fin model's force and the bore's Coulomb drag,

      k_ax (d_tcp - d) + F_fin(d, |e_nut|) = 0   (|.| <= drag: the nut sticks),

  found by damped Newton steps from the previous depth (each at most ``max_step_m``, so that
  no fin's phase is stepped over: a fin's peak gives way as a snap to the next equilibrium,
  as the real one does); the head seats on the plate at the nut's ``head_depth_m``. The
  reading is the spring's force, ``-k_ax (d_tcp - d)`` along the hole's +z and
  ``-k_lat (e_tcp - e_nut)`` across it, on the tool at its centre point (no torque about it;
  the sensor's moment arm comes from its mounting).
* **Ejected**: a lateral spring force above ``eject_lateral_force_n`` pops the nut out of the
  gripper (the simulator's ``ejected``); no force until a fresh nut is loaded.
* **Released**: a seated nut is left in the hole once the tool pulls back from it (the bowl
  lets go, as the paper's does); no force while the tool is above the seated nut, but pressed
  down onto it again (deeper than where it was released, before rising to the reload height)
  the tool bears on the seated nut, whose head is on the plate: the gripper's axial spring
  ``-k_ax (d_tcp - d)`` again, as while seated (a controller whose contact loop lifts the tool
  off the nut for a moment still finds it there).

A fresh nut (the fin model reset) is loaded when the tool rises ``reload_height_m`` above the
entry after a release or an ejection, so that a session can repeat the task. Counters:
:attr:`ContactPlant.insertions` (seated nuts), :attr:`ContactPlant.ejections`.

The hole does not move: the replayed recording it is taken from is of a still base (a moving
base's pose would need the replay's clock offset, which the session fixes in its own process).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vfal.drivers.camera.recording import read_recording
from vfal.drivers.ft.mounting import SensorMounting
from vfal.kinematics import load_crx10ia_l
from vfal.scenario import Scenario, load_scenario
from vfal.sim.mjcf import cell_geometry, draw_scenario_nut
from vfal.sim.pushnut import NutParams, Pushnut
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]

_MM = 1e-3
_NEWTON_TOL_N = 1e-3  # [N]: equilibrium within a millinewton (the sensor's noise is 0.15 N)
_MAX_NEWTON_STEPS = 400  # 400 x 0.05 mm = 20 mm: more than the nut's whole length of fins


class NutState(Enum):
    FREE = "free"
    PLATE = "plate"
    IN_HOLE = "in_hole"
    EJECTED = "ejected"
    RELEASED = "released"


@dataclass(frozen=True)
class PlantConfig:
    """The plant's figures (SI units); :func:`plant_config` fills them from a scenario.

    Attributes:
        T_base_hole: The hole's entry centre in the robot base frame, +z into the hole.
        axial_stiffness_n_m, lateral_stiffness_n_m: The gripper's springs [N/m].
        wall_stiffness_n_m: The base plate's stiffness [N/m] (a stiff wall: 1e6, fifty times
            the gripper's axial spring, so the gripper sets the contact stiffness).
        capture_radius_m: Largest lateral offset of the tip at the entry that the chamfer
            guides in: the hole's radius plus the chamfer [m].
        clearance_m: The bore's radial clearance around the nut's core [m].
        eject_lateral_force_n: Lateral spring force that pops the nut out [N].
        reload_height_m: Height above the entry at which a fresh nut is loaded [m] (5 mm: the
            VFAL controller's 30 mm lift from a seated nut, 20-22 mm deep, ends 8-10 mm above).
        max_step_m: Largest Newton step of the depth [m] (a fraction of a fin's cone).
    """

    T_base_hole: Pose
    axial_stiffness_n_m: float = 20000.0
    lateral_stiffness_n_m: float = 2000.0
    wall_stiffness_n_m: float = 1.0e6
    capture_radius_m: float = 4.3e-3
    clearance_m: float = 0.3e-3
    eject_lateral_force_n: float = 12.0
    reload_height_m: float = 0.005
    max_step_m: float = 5e-5

    def __post_init__(self) -> None:
        for name in (
            "axial_stiffness_n_m",
            "lateral_stiffness_n_m",
            "wall_stiffness_n_m",
            "capture_radius_m",
            "clearance_m",
            "eject_lateral_force_n",
            "reload_height_m",
            "max_step_m",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: {v} must be finite and > 0")


def plant_config(scenario: Scenario, T_base_hole: Pose) -> PlantConfig:
    """The gripper and hole figures of ``scenario`` (the simulator's), the hole at
    ``T_base_hole``."""
    g, h, n = scenario.gripper, scenario.hole, scenario.nut
    return PlantConfig(
        T_base_hole=T_base_hole,
        axial_stiffness_n_m=g.axial_stiffness_n_m,
        lateral_stiffness_n_m=g.lateral_stiffness_n_m,
        capture_radius_m=(n.core_radius_mm + h.radial_clearance_mm + h.chamfer_mm) * _MM,
        clearance_m=h.radial_clearance_mm * _MM,
        eject_lateral_force_n=g.eject_lateral_force_n,
    )


def scenario_nut(scenario: Scenario, seed: int) -> NutParams:
    """One nut of ``scenario``, drawn from ``seed`` as the simulator draws a trial's."""
    geo = cell_geometry(scenario, load_crx10ia_l())
    return draw_scenario_nut(scenario, geo, np.random.default_rng(seed))


class ContactPlant:
    """The module docstring's plant; thread-safe (the fakes' threads read it).

    Args:
        config: The figures and the hole.
        nut: The nut's fins (:func:`scenario_nut`).
        mounting: The cell's sensor mounting: readings are in the sensor's frame, as it
            reports them.
    """

    def __init__(self, config: PlantConfig, nut: NutParams, mounting: SensorMounting) -> None:
        self.config = config
        self.nut = Pushnut(nut)
        self.mounting = mounting
        self.state = NutState.FREE
        self.depth_m = 0.0
        """The nut tip's depth below the entry [m] (in the hole or on the plate)."""
        self.insertions = 0
        self.ejections = 0
        self._R_hole = config.T_base_hole.rotation
        self._t_hole = config.T_base_hole.position_m
        self._lock = threading.Lock()
        self._last_key: tuple[float, ...] | None = None
        self._last_f = np.zeros(3)

    @classmethod
    def from_recording(
        cls, recording: str | Path, mounting: SensorMounting, scenario: str = "fixed", seed: int = 1
    ) -> ContactPlant:
        """The hole where ``recording`` (of a still base) saw it; the nut and gripper of
        ``scenario``, drawn from ``seed``."""
        info = read_recording(recording)
        if info.T_base_hole is None:
            raise ValueError(
                f"{info.path}: the recording has no T_base_hole (record the still base: "
                "vfal record --scenario fixed)"
            )
        scn = load_scenario(scenario)
        return cls(plant_config(scn, info.T_base_hole), scenario_nut(scn, seed), mounting)

    def sensor_wrench(self, T_base_tool: Pose) -> FloatArray:
        """(6,) the sensor's reading [N, N m] with the tool at ``T_base_tool`` (updates the
        nut's state; the fake controller's ``wrench_model``)."""
        return self.mounting.to_sensor(self.tool_wrench(T_base_tool))

    def tool_wrench(self, T_base_tool: Pose) -> FloatArray:
        """(6,) wrench on the tool in the tool frame about its centre point [N, N m]."""
        R_hole = self._R_hole
        d_hole = R_hole.T @ (T_base_tool.position_m - self._t_hole)  # TCP in the hole frame
        with self._lock:
            # A sensor sampling faster than the arm's cycle sees the same pose several times:
            # the nut is where it was (the solve from there returns at once; this skips it).
            key = tuple(d_hole.tolist())
            if key != self._last_key:
                self._last_key, self._last_f = key, self._step(float(d_hole[2]), d_hole[:2])
            f_hole = self._last_f
        f_tool = T_base_tool.rotation.T @ (R_hole @ f_hole)
        return np.concatenate([f_tool, np.zeros(3)])

    # ----------------------------------------------------------------- the nut

    def _step(self, d_tcp: float, e_tcp: FloatArray) -> FloatArray:
        """Force on the tool in the hole frame (3,) [N]; advances the nut's state."""
        c = self.config
        zero = np.zeros(3)
        if self.state in (NutState.EJECTED, NutState.RELEASED):
            if d_tcp < -c.reload_height_m:
                self.nut.reset()
                self.state, self.depth_m = NutState.FREE, 0.0
            elif self.state is NutState.RELEASED and d_tcp > self.depth_m:
                # Pressing the released nut: seated, it goes no deeper.
                return np.array([0.0, 0.0, -c.axial_stiffness_n_m * (d_tcp - self.depth_m)])
            return zero
        e_norm = float(np.linalg.norm(e_tcp))
        if d_tcp <= 0.0 and self.state is not NutState.IN_HOLE:
            self.state, self.depth_m = NutState.FREE, 0.0
            return zero
        if self.state is not NutState.IN_HOLE:
            if e_norm > c.capture_radius_m:
                k = c.axial_stiffness_n_m * c.wall_stiffness_n_m
                k /= c.axial_stiffness_n_m + c.wall_stiffness_n_m
                self.state = NutState.PLATE
                self.depth_m = (
                    d_tcp * c.axial_stiffness_n_m / (c.axial_stiffness_n_m + c.wall_stiffness_n_m)
                )
                return np.array([0.0, 0.0, -k * d_tcp])
            self.state, self.depth_m = NutState.IN_HOLE, 0.0
        return self._in_hole(d_tcp, e_tcp, e_norm)

    def _in_hole(self, d_tcp: float, e_tcp: FloatArray, e_norm: float) -> FloatArray:
        c, nut = self.config, self.nut
        k_ax, k_lat = c.axial_stiffness_n_m, c.lateral_stiffness_n_m
        head = nut.p.head_depth_m
        d = self.depth_m
        if nut.seated(d) and d_tcp < d:
            # Seated, and the tool pulls back from it: the bowl lets go of the nut.
            self.state = NutState.RELEASED
            self.insertions += 1
            return np.zeros(3)
        e_nut = e_tcp
        ff = nut.evaluate(d, min(e_norm, c.clearance_m), 0.0)
        for _ in range(_MAX_NEWTON_STEPS):
            # The nut's axis: the gripper's pull against the fins' centring, in the bore.
            shrink = k_lat / (k_lat + ff.lateral_stiffness_n_m)
            e_nut = e_tcp * shrink
            n_nut = e_norm * shrink
            if n_nut > c.clearance_m:
                e_nut = e_tcp * (c.clearance_m / e_norm)
                n_nut = c.clearance_m
            load = k_lat * (e_norm - n_nut)
            ff = nut.evaluate(d, n_nut, load)
            net = k_ax * (d_tcp - d) + ff.force_n
            if d >= head and net >= 0.0:
                break  # seated: the head bears on the plate
            if abs(net) <= ff.drag_n + _NEWTON_TOL_N:
                break
            push = net - math.copysign(ff.drag_n, net)
            k = k_ax + max(0.0, -ff.stiffness_n_m)
            d = min(d + max(-c.max_step_m, min(c.max_step_m, push / k)), head)
            if d < 0.0:
                break  # pulled back out of the hole
        self.depth_m = d
        f_lat = -k_lat * (e_tcp - e_nut)
        if float(np.linalg.norm(f_lat)) > c.eject_lateral_force_n:
            self.state = NutState.EJECTED
            self.ejections += 1
            return np.zeros(3)
        if d < 0.0:
            self.nut.reset()
            self.state, self.depth_m = NutState.FREE, 0.0
            return np.zeros(3)
        return np.array([f_lat[0], f_lat[1], -k_ax * (d_tcp - d)])

    # ----------------------------------------------------------------- wiring

    @property
    def seated(self) -> bool:
        """A nut sits in the hole with its head on the plate (now, or released there)."""
        with self._lock:
            return self.state is NutState.RELEASED or (
                self.state is NutState.IN_HOLE and self.nut.seated(self.depth_m)
            )

    def fins_through(self) -> int:
        """Fins of the current nut past the plate."""
        with self._lock:
            return self.nut.p.n_fins - self.nut.fins_outside()
