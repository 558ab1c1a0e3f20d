"""Cross-coupled PD tracker of the approaching stage (paper, "The approaching stage").

Given the target pose ``p_i`` and velocity ``v_i`` predicted by the target filter at the
execution time of the cycle, and the current robot pose ``p_(i-1)``:

    p_expected = p_i + K_vp v_i + K_pp (p_i - p_(i-1))
    v_expected = v_i + K_pv (p_i - p_(i-1))

applied to position [m, m/s] and, through the base-frame rotation error ``log(R_i R_(i-1)')``,
to orientation [rad, rad/s]. The pose target is then rate-limited against the previous command
(a position-controlled arm must not be asked to jump: at the start the target can be 0.5 m away)
and the terminal velocity is clamped to the same speed limits. ``K_vp`` leads the target by the
robot's own interpolation delay; ``K_pp`` and ``K_pv`` push through the lag of its position
loop, which the paper measured as a 1-2 cm mismatch without them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from vfal.control.config import TrackerConfig
from vfal.spatial.so3 import exp_so3, log_so3

FloatArray = NDArray[np.float64]


class PoseTarget(NamedTuple):
    """A commanded pose and terminal twist, base frame.

    Attributes:
        position_m: (3,) [m].
        rotation: (3, 3) R_base_tool.
        twist: (6,) [v m/s, w rad/s].
    """

    position_m: FloatArray
    rotation: FloatArray
    twist: FloatArray


def _clamp_norm(x: FloatArray, limit: float) -> FloatArray:
    n = math.sqrt(float(x @ x))
    return x * (limit / n) if n > limit else x


def rate_limited(
    goal_position_m: FloatArray,
    goal_rotation: FloatArray,
    prev_position_m: FloatArray,
    prev_rotation: FloatArray,
    max_step_m: float,
    max_step_rad: float,
) -> tuple[FloatArray, FloatArray]:
    """Moves from the previous command toward the goal by at most the given steps."""
    dp = _clamp_norm(goal_position_m - prev_position_m, max_step_m)
    dr = _clamp_norm(log_so3(goal_rotation @ prev_rotation.T), max_step_rad)
    return prev_position_m + dp, exp_so3(dr) @ prev_rotation


class ApproachTracker:
    """The cross-coupled PD tracker with rate limits (see the module docstring)."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config if config is not None else TrackerConfig()

    def command(
        self,
        target: PoseTarget,
        tool_position_m: FloatArray,
        tool_rotation: FloatArray,
        prev_command: PoseTarget,
        dt_s: float,
    ) -> PoseTarget:
        """One cycle of the tracker.

        Args:
            target: Target pose and twist at the execution time (base frame).
            tool_position_m, tool_rotation: The measured robot pose p_(i-1).
            prev_command: Last cycle's command (the rate limit's reference).
            dt_s: Control period [s].
        """
        c = self.config
        v, w = target.twist[:3], target.twist[3:]
        e_p = target.position_m - tool_position_m
        e_r = log_so3(target.rotation @ tool_rotation.T)
        p_exp = target.position_m + c.k_vp_s * v + c.k_pp * e_p
        R_exp = exp_so3(c.k_vp_s * w + c.k_pp * e_r) @ target.rotation
        position, rotation = rate_limited(
            p_exp,
            R_exp,
            prev_command.position_m,
            prev_command.rotation,
            c.max_speed_m_s * dt_s,
            c.max_ang_speed_rad_s * dt_s,
        )
        twist = np.concatenate(
            [
                _clamp_norm(v + c.k_pv_per_s * e_p, c.max_speed_m_s),
                _clamp_norm(w + c.k_pv_per_s * e_r, c.max_ang_speed_rad_s),
            ]
        )
        return PoseTarget(position, rotation, twist)
