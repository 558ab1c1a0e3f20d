"""Sensor frame -> the project's wrench convention (``vfal.spatial.wrench``), stated once.

A sensor reports ``[F_s, T_s]`` in its own frame ``s`` with the torque about its own origin.
With the sensor mounted at ``T_tool_sensor`` (origin ``p`` and axes ``R`` of ``s`` in the tool
frame) and ``sign`` = +1 when the sensor reports the load applied to its tool side (ATI's
convention: the environment's push on the tool), the wrench on the tool, in the tool frame,
about the tool centre point is

    F_tool = sign * R F_s,
    T_tool = sign * R T_s + p x F_tool,

(``p`` runs from the TCP to the sensor origin, so moving the reference point from the sensor to
the TCP adds ``p x F``; see :func:`vfal.spatial.wrench.shift_wrench_reference`). Use
``sign = -1`` for a sensor that reports the tool's push on the environment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfal.spatial import Pose
from vfal.spatial.wrench import shift_wrench_reference

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SensorMounting:
    """Where the sensor sits and what sign it reports.

    Attributes:
        T_tool_sensor: Sensor frame in the tool frame.
        sign: +1 (reports the environment's push on the tool) or -1 (the reaction).
    """

    T_tool_sensor: Pose
    sign: float = 1.0

    def __post_init__(self) -> None:
        if self.sign not in (1.0, -1.0):
            raise ValueError(f"sign: {self.sign} must be +1 or -1")

    def to_tool(self, wrench_sensor: ArrayLike) -> FloatArray:
        """(6,) sensor-frame wrench about the sensor origin -> tool-frame wrench about the TCP."""
        w = self.sign * np.asarray(wrench_sensor, dtype=np.float64).reshape(6)
        R = self.T_tool_sensor.rotation
        rotated = np.concatenate([R @ w[:3], R @ w[3:]])
        return shift_wrench_reference(rotated, self.T_tool_sensor.position_m)

    def to_sensor(self, wrench_tool: ArrayLike) -> FloatArray:
        """The inverse of :meth:`to_tool`: (6,) tool-frame wrench about the TCP -> what the
        sensor reports, ``F_s = sign R' F_tool``, ``T_s = sign R' (T_tool - p x F_tool)`` (a
        fake sensor's reading of a modelled contact)."""
        w = shift_wrench_reference(wrench_tool, -self.T_tool_sensor.position_m)
        R = self.T_tool_sensor.rotation
        return self.sign * np.concatenate([R.T @ w[:3], R.T @ w[3:]])
