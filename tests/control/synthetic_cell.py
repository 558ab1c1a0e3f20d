"""A tiny synthetic cell for closed-loop controller tests (not the simulator).

A perfect position-controlled robot (the tool reaches each commanded pose), a hole moving at a
constant velocity, a nut with fins, and a camera with latency, all in the project conventions:
wrench = reaction on the tool in the tool frame (+z insertion, Fz < 0 pushing in), hole frame
+z into the hole, alignment = T_base_tool == T_base_hole.

Force model, in the hole frame with d = R_hole' (t_tool - t_hole) (depth d_z, offset d_xy):
* d_z <= 0: no contact;
* |d_xy| > capture radius on entry: the nut sits on the surface, Fz = -k_surface d_z (a jam);
* otherwise (engaged, latched until it leaves the hole) the chamfer centres the nut
  (F_xy = -k_lateral d_xy) and each fin in turn resists with a ramp to its peak over one
  pitch and snaps back; after the last fin the nut is seated and Fz rises with k_seat.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vfal.control import ControlCommand, Stage, TargetObservation, VFALController
from vfal.interfaces import ToolState
from vfal.spatial import Pose, Wrench
from vfal.spatial.so3 import exp_so3

R_DOWN = exp_so3(np.array([math.pi, 0.0, 0.0]))


@dataclass
class SyntheticCell:
    hole_p0_m: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.0, 0.1]))
    hole_velocity_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tool_offset_m: np.ndarray = field(default_factory=lambda: np.array([0.02, -0.03, 0.08]))
    dt_s: float = 0.008
    vision_period_s: float = 0.05
    vision_latency_s: float = 0.075
    vision_noise_m: float = 0.0
    vision_bias_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vision_lost: tuple[tuple[float, float], ...] = ()  # capture-time intervals flagged lost
    vision_dropped: tuple[tuple[float, float], ...] = ()  # capture-time intervals not delivered
    fin_peaks_n: tuple[float, ...] = (6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0)
    fin_pitch_m: float = 1.5e-3
    capture_radius_m: float = 2.5e-3
    k_lateral_n_m: float = 2000.0
    k_surface_n_m: float = 20000.0
    k_seat_n_m: float = 30000.0
    seed: int = 0

    def __post_init__(self) -> None:
        self.t_s = 0.0
        self.rng = np.random.default_rng(self.seed)
        self.tool = Pose(self.hole_p0_m + self.tool_offset_m, R_DOWN)
        self._next_capture = 0.0
        self._pending: list[TargetObservation] = []
        self.max_depth_m = -math.inf
        self._engaged = False

    def hole(self, t_s: float) -> Pose:
        return Pose(self.hole_p0_m + self.hole_velocity_m_s * t_s, R_DOWN)

    def tool_state(self) -> ToolState:
        return ToolState(self.t_s, self.tool, np.zeros(6))

    def offset_in_hole(self) -> np.ndarray:
        h = self.hole(self.t_s)
        return h.rotation.T @ (self.tool.position_m - h.position_m)

    def wrench(self) -> Wrench:
        d = self.offset_in_hole()
        F_hole = np.zeros(3)
        depth = float(d[2])
        self.max_depth_m = max(self.max_depth_m, depth)
        if depth <= 0.0:
            self._engaged = False
        elif not self._engaged and math.hypot(d[0], d[1]) <= self.capture_radius_m:
            self._engaged = True  # entered the hole: its walls keep it in from now on
        if depth > 0.0:
            if not self._engaged:
                F_hole[2] = -self.k_surface_n_m * depth
            else:
                F_hole[:2] = -self.k_lateral_n_m * d[:2]
                n = len(self.fin_peaks_n)
                k = int(depth // self.fin_pitch_m)
                if k < n:
                    frac = depth / self.fin_pitch_m - k
                    F_hole[2] = -(1.0 + (self.fin_peaks_n[k] - 1.0) * frac)
                else:
                    F_hole[2] = -(1.0 + self.k_seat_n_m * (depth - n * self.fin_pitch_m))
        R = self.tool.rotation.T @ self.hole(self.t_s).rotation
        return Wrench(self.t_s, np.concatenate([R @ F_hole, np.zeros(3)]))

    def observations(self) -> list[TargetObservation]:
        while self._next_capture <= self.t_s:
            t = self._next_capture
            self._next_capture += self.vision_period_s
            if any(a <= t < b for a, b in self.vision_dropped):
                continue
            lost = any(a <= t < b for a, b in self.vision_lost)
            h = self.hole(t)
            p = (
                h.position_m
                + self.vision_bias_m
                + self.rng.normal(scale=self.vision_noise_m, size=3)
            )
            self._pending.append(
                TargetObservation(t, t + self.vision_latency_s, Pose(p, h.rotation), lost)
            )
        ready = [o for o in self._pending if o.available_time_s <= self.t_s]
        self._pending = [o for o in self._pending if o.available_time_s > self.t_s]
        return ready

    def apply(self, T_base_tool_target: Pose) -> None:
        self.tool = T_base_tool_target
        self.t_s += self.dt_s


@dataclass
class Record:
    """One cycle of a closed-loop run."""

    cmd: ControlCommand
    n_observations: int
    offset_in_hole_m: np.ndarray


def run_closed_loop(
    controller: VFALController,
    cell: SyntheticCell,
    max_cycles: int = 3000,
    hook: Callable[[int, SyntheticCell, ToolState, Wrench | None], tuple[ToolState, Wrench | None]]
    | None = None,
) -> list[Record]:
    """Steps controller and cell until DONE or FAILED; ``hook`` may corrupt a cycle's inputs."""
    records: list[Record] = []
    for k in range(max_cycles):
        state, wrench = cell.tool_state(), cell.wrench()
        if hook is not None:
            state, wrench = hook(k, cell, state, wrench)
        obs = cell.observations()
        cmd = controller.step(cell.t_s, state, wrench, obs)
        records.append(Record(cmd, len(obs), cell.offset_in_hole()))
        cell.apply(cmd.T_base_tool_target)
        if cmd.stage in (Stage.DONE, Stage.FAILED):
            break
    return records


def stage_sequence(records: list[Record]) -> list[Stage]:
    out: list[Stage] = []
    for r in records:
        if not out or out[-1] is not r.cmd.stage:
            out.append(r.cmd.stage)
    return out
