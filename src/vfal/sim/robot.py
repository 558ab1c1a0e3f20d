"""The simulated arm: the cell's :class:`~vfal.interfaces.RobotMotion`.

A command is held until the cell's next control period, which hands it to the position
controller's reference filter (:mod:`vfal.sim.position_controller`); the tool state is read
from the physics.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from vfal.interfaces import ToolState
from vfal.spatial import Pose
from vfal.spatial.pose import all_finite
from vfal.spatial.so3 import FLOAT64

if TYPE_CHECKING:
    from vfal.sim.cell import SimCell

FloatArray = NDArray[np.float64]


class SimRobot:
    """The simulated arm as a :class:`~vfal.interfaces.RobotMotion`."""

    def __init__(self, cell: SimCell):
        self._cell = cell
        self._pending: tuple[Pose, FloatArray] | None = None
        self.rejected_commands = 0

    @property
    def control_period_s(self) -> float:
        return self._cell.scenario.controller.control_period_s

    def _reset(self, T: Pose) -> None:
        self._pending = None
        self.rejected_commands = 0
        self.last_target = T

    def command(self, T_base_tool_target: Pose, twist_base_tool_terminal: FloatArray) -> None:
        tw = twist_base_tool_terminal
        if not (type(tw) is np.ndarray and tw.dtype is FLOAT64 and tw.shape == (6,)):
            tw = np.asarray(twist_base_tool_terminal, dtype=np.float64).reshape(-1)
        if tw.shape != (6,):
            raise ValueError(
                "twist_base_tool_terminal: expected shape (6,), "
                f"got {np.shape(twist_base_tool_terminal)}"
            )
        if not T_base_tool_target.is_finite() or not all_finite(tw):
            raise ValueError("command: non-finite target pose or twist refused")
        self._pending = (T_base_tool_target, tw)

    def _apply_pending(self) -> None:
        if self._pending is None:
            return
        T, tw = self._pending
        self._pending = None
        if self._cell.reference.set_target(T, tw):
            self.last_target = T
        else:
            self.rejected_commands += 1

    def tool_state(self) -> ToolState:
        c = self._cell
        d = c.data
        T = Pose(d.site_xpos[c.s_tcp].copy(), d.site_xmat[c.s_tcp].reshape(3, 3).copy())
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(c.model, d, mujoco.mjtObj.mjOBJ_SITE, c.s_tcp, vel, 0)
        return ToolState(c.time_s, T, np.concatenate([vel[3:], vel[:3]]))

    def joint_positions(self) -> FloatArray:
        out: FloatArray = self._cell.data.qpos[:6].copy()
        return out
