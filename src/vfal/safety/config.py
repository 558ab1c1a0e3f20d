"""Frozen, validated configuration of the safety layer.

Every bound is a field with its unit in the name; a bad value fails at load with the field, the
value and the allowed range (``tcp_speed_m_s = 2.0: outside (0, 0.75]``). Defaults are
conservative figures for insertion work on a collaborative CRX, not the arm's maxima.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import GetCoreSchemaHandler, model_validator
from pydantic_core import core_schema

from vfal.config import StrictModel


@dataclass(frozen=True)
class _InRange:
    """The validator :func:`in_range` returns (pydantic reads ``__get_pydantic_core_schema__``)."""

    lo: float
    hi: float
    unit: str
    lo_open: bool

    def check(self, x: float) -> float:
        ok = math.isfinite(x) and (x > self.lo if self.lo_open else x >= self.lo) and x <= self.hi
        if not ok:
            left = "(" if self.lo_open else "["
            allowed = f"{left}{self.lo}, {self.hi}] {self.unit}"
            raise ValueError(f"{x} is outside the allowed range {allowed}")
        return x

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        # A float whose inf and NaN reach the check, which refuses them naming the range like
        # any other value outside it (the config's own "finite number" error names no range).
        return core_schema.no_info_after_validator_function(
            self.check, core_schema.float_schema(allow_inf_nan=True)
        )


def in_range(lo: float, hi: float, unit: str, *, lo_open: bool = True) -> _InRange:
    """A validator: ``lo < x <= hi`` (or ``lo <= x`` with ``lo_open=False``), finite."""
    return _InRange(lo, hi, unit, lo_open)


Vec3 = tuple[float, float, float]


class WorkspaceBox(StrictModel):
    """Axis-aligned box in the robot base frame that the TCP target never leaves.

    Attributes:
        min_m: Lower corner (x, y, z) [m].
        max_m: Upper corner (x, y, z) [m]; every component > the lower one.
    """

    min_m: Vec3 = (0.2, -0.6, 0.05)
    max_m: Vec3 = (1.1, 0.6, 1.2)

    @model_validator(mode="after")
    def _ordered(self) -> WorkspaceBox:
        for i, axis in enumerate("xyz"):
            lo, hi = self.min_m[i], self.max_m[i]
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(
                    f"workspace {axis}: min_m {lo} must be finite and < max_m {hi} [m]"
                )
        return self


class ForceLimits(StrictModel):
    """Contact limits; exceeding one aborts the insertion and retreats along the tool's -z.

    Attributes:
        max_force_n: Largest |F| of any wrench sample [N].
        max_torque_nm: Largest |T| about the TCP [N m].
        max_wrench_age_s: Newest wrench older than this -> hold (stale sensor) [s].
        retreat_distance_m: How far to back out along the tool's -z after an abort [m].
        retreat_speed_m_s: TCP speed of the retreat [m/s].
    """

    max_force_n: Annotated[float, in_range(0.0, 500.0, "N")] = 60.0
    max_torque_nm: Annotated[float, in_range(0.0, 50.0, "N m")] = 5.0
    max_wrench_age_s: Annotated[float, in_range(0.0, 1.0, "s")] = 0.05
    retreat_distance_m: Annotated[float, in_range(0.0, 0.2, "m")] = 0.02
    retreat_speed_m_s: Annotated[float, in_range(0.0, 0.1, "m/s")] = 0.02


class SafetyConfig(StrictModel):
    """Limits enforced on every command, whatever the backend.

    Attributes:
        workspace: TCP target box in the base frame.
        tcp_speed_m_s: Largest TCP speed [m/s] (the CRX's own cap is 0.75, SYST-323).
        tcp_acceleration_m_s2: Largest TCP acceleration [m/s^2].
        tcp_jerk_m_s3: Largest TCP jerk [m/s^3].
        angular_speed_rad_s, angular_acceleration_rad_s2, angular_jerk_rad_s3: The same for
            the tool's rotation [rad/s, rad/s^2, rad/s^3].
        joint_speed_fraction: Fraction of each joint's rated speed (crx10ia_l.yaml) the
            commanded motion may need (checked when the layer is given a chain) (0, 1].
        force: Contact limits.
        corridor_radius_mm: Lateral corridor below the hole's entry plane [mm]: while the
            commanded tool point is below the plane of the current hole estimate (its depth
            along the hole's +z is > 0), its distance from the hole's axis must stay within
            this; beyond it the layer stops (checked when the layer is given a hole estimate).
            Default 10 mm: the nut still seats 3.1 mm off the axis on the compliant 1D base
            (docs/sim.md, ``max_lateral_error_seated_mm``; 1.4 mm on the 3D base), and the
            corridor leaves 7 mm beyond that for the estimate's error and the command's lead
            over the arm: in the simulator's successful trials the target came at most 7.1 mm
            off the estimated axis below the entry (docs/hardware.md, "The corridor").
        shape_motion: True: the layer's own jerk-limited tracker shapes every command (for
            backends that stream set-points as given). False: commands pass through unchanged
            (workspace-clamped, terminal speed capped at the TCP speed limit) for backends that
            enforce the arm's motion limits themselves, such as the simulator's industrial
            controller; the tracker then only shapes holds, brakes and retreats. The NaN,
            force, torque and stale-sensor rules apply either way.
    """

    workspace: WorkspaceBox = WorkspaceBox()
    tcp_speed_m_s: Annotated[float, in_range(0.0, 0.75, "m/s")] = 0.25
    tcp_acceleration_m_s2: Annotated[float, in_range(0.0, 10.0, "m/s^2")] = 2.0
    tcp_jerk_m_s3: Annotated[float, in_range(0.0, 1000.0, "m/s^3")] = 50.0
    angular_speed_rad_s: Annotated[float, in_range(0.0, 3.0, "rad/s")] = 1.0
    angular_acceleration_rad_s2: Annotated[float, in_range(0.0, 50.0, "rad/s^2")] = 10.0
    angular_jerk_rad_s3: Annotated[float, in_range(0.0, 5000.0, "rad/s^3")] = 250.0
    joint_speed_fraction: Annotated[float, in_range(0.0, 1.0, "")] = 0.5
    force: ForceLimits = ForceLimits()
    corridor_radius_mm: Annotated[float, in_range(0.0, 50.0, "mm")] = 10.0
    shape_motion: bool = True
