"""Shared fixtures: a fake controller on 127.0.0.1 and a client for it."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from vfal.drivers.fanuc.stream_motion.limits import StreamLimits
from vfal.kinematics import Chain, load_crx10ia_l
from vfal.spatial import Pose


@pytest.fixture(scope="session")
def chain() -> Chain:
    return Chain(load_crx10ia_l(), Pose.identity())


def wire_motion_ratios(executed_deg: list[np.ndarray], dt_s: float) -> dict[str, float]:
    """Largest |v|, |a|, |j| of the executed joint commands over the YAML limits, and the
    largest TCP speed over the cap, all recomputed here from the raw angles."""
    spec = load_crx10ia_l()
    lim = StreamLimits.from_arm_spec(spec)
    q = np.deg2rad(np.asarray(executed_deg))
    v = np.diff(q, axis=0) / dt_s
    a = np.diff(v, axis=0) / dt_s
    j = np.diff(a, axis=0) / dt_s
    ch = Chain(spec, Pose.identity())
    p = np.array([ch.fk(x).position_m for x in q])
    tcp = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt_s
    return {
        "velocity": float(np.max(np.abs(v) / lim.joints.velocity, initial=0.0)),
        "acceleration": float(np.max(np.abs(a) / lim.joints.acceleration, initial=0.0)),
        "jerk": float(np.max(np.abs(j) / lim.joints.jerk, initial=0.0)),
        "tcp": float(np.max(tcp / lim.tcp_speed_m_s, initial=0.0)),
    }


WireRatios = Callable[[list[np.ndarray], float], dict[str, float]]


@pytest.fixture(scope="session")
def wire_ratios() -> WireRatios:
    return wire_motion_ratios
