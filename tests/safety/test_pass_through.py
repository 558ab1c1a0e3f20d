"""The layer's pass-through mode (shape_motion=False), for backends that enforce the arm's
motion limits themselves, such as the simulator's industrial controller."""

from __future__ import annotations

import numpy as np

from vfal.safety import SafetyConfig, SafetyLayer, SafetyState
from vfal.spatial import Pose

from .test_safety_layer import T0, T_DOWN, IdealBackend, ScriptedWrenches

CFG = SafetyConfig(shape_motion=False)


def test_commands_inside_the_box_pass_unchanged() -> None:
    backend = IdealBackend(T0)
    layer = SafetyLayer(backend, CFG)
    rng = np.random.default_rng(0)
    for _ in range(50):
        T = Pose(T0.position_m + rng.uniform(-0.01, 0.01, 3), T_DOWN)
        twist = np.r_[rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.1, 0.1, 3)]
        layer.command(T, twist)
        sent_T, sent_twist = backend.commands[-1]
        # Exactly what the controller asked for: no tracker, no lag, its terminal velocity.
        assert np.array_equal(sent_T.position_m, T.position_m)
        assert np.array_equal(sent_T.rotation, T.rotation)
        assert np.allclose(sent_twist, twist, rtol=0, atol=1e-15)


def test_the_box_and_the_speed_cap_still_hold() -> None:
    backend = IdealBackend(T0)
    layer = SafetyLayer(backend, CFG)
    hi = np.array(CFG.workspace.max_m)
    outside = Pose(np.array([hi[0] + 0.2, 0.0, 0.4]), T_DOWN)
    layer.command(outside, np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0]))
    T, twist = backend.commands[-1]
    assert T.position_m[0] == hi[0] and twist[0] == 0.0  # clamped axis: no velocity out
    assert layer.workspace_clamps == 1
    layer.command(T0, np.array([0.0, 2.0, 0.0, 0.0, 0.0, 0.0]))
    assert np.linalg.norm(backend.commands[-1][1][:3]) <= CFG.tcp_speed_m_s + 1e-12


def test_nan_still_holds_and_brakes_from_the_passed_state() -> None:
    backend = IdealBackend(T0)
    layer = SafetyLayer(backend, CFG)
    v = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    for k in range(20):
        layer.command(Pose(T0.position_m + v[:3] * 0.008 * k, T_DOWN), v)
    layer.command(Pose(np.array([np.nan, 0.0, 0.0]), T_DOWN), v)
    assert layer.state is SafetyState.HOLD
    for _ in range(200):
        layer.command(T0, v)
    p = np.array([c[0].position_m for c in backend.commands])
    assert all(np.all(np.isfinite(c[1])) for c in backend.commands)
    # Braked from 50 mm/s under the layer's deceleration limit, then at rest.
    assert np.linalg.norm(p[-1] - p[-2]) < 1e-9


def test_force_rule_applies_in_pass_through() -> None:
    backend = IdealBackend(T0)
    source = ScriptedWrenches(backend)
    layer = SafetyLayer(backend, CFG, wrench_source=source)
    source.next = [np.array([0.0, 0.0, -(CFG.force.max_force_n + 1.0), 0, 0, 0])]
    layer.command(T0, np.zeros(6))
    assert layer.state is SafetyState.RETREAT
