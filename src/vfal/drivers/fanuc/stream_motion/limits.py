"""The streaming limits read from the controller's threshold tables, in SI units."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from vfal.drivers.fanuc.stream_motion.packets import ThresholdResponse, ThresholdType
from vfal.kinematics import ArmSpec
from vfal.safety.jerk_limiter import AxisLimits


@dataclass(frozen=True)
class StreamLimits:
    """Hard limits the controller alarms on.

    Attributes:
        joints: Per-joint velocity [rad/s], acceleration [rad/s^2], jerk [rad/s^3]
            (MOTN-609/610/611).
        tcp_speed_m_s: TCP speed cap [m/s] (SYST-323 on a collaborative CRX).
    """

    joints: AxisLimits
    tcp_speed_m_s: float

    @staticmethod
    def from_thresholds(
        tables: Mapping[tuple[int, int], ThresholdResponse], n_joints: int
    ) -> StreamLimits:
        """From the replies keyed by (axis_number 1.., threshold_type); degrees -> radians.

        Each limit is the smallest positive entry of its table (:meth:`ThresholdResponse.limit`);
        the TCP cap is the smallest positive ``max_cartesian_speed`` of all replies.
        """
        per_type = []
        for ttype in (ThresholdType.VELOCITY, ThresholdType.ACCELERATION, ThresholdType.JERK):
            per_type.append(
                np.deg2rad([tables[(axis, ttype)].limit() for axis in range(1, n_joints + 1)])
            )
        caps = [t.max_cartesian_speed for t in tables.values() if t.max_cartesian_speed > 0]
        if not caps:
            raise ValueError("no threshold reply carries a positive max_cartesian_speed")
        return StreamLimits(AxisLimits(*per_type), min(caps) / 1000.0)

    @staticmethod
    def from_arm_spec(spec: ArmSpec) -> StreamLimits:
        """The published CRX-10iA/L tables (crx10ia_l.yaml), for the fake controller."""
        return StreamLimits(
            AxisLimits(spec.velocity_rad_s, spec.acceleration_rad_s2, spec.jerk_rad_s3),
            spec.tcp_speed_cap_m_s,
        )
