"""The safety layer around an ideal backend, and around the Stream Motion client."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from vfal.interfaces import RobotMotion, ToolState
from vfal.safety import SafetyConfig, SafetyLayer, SafetyState
from vfal.spatial import Pose, Wrench

DT = 0.008


class IdealBackend:
    """Tracks every set-point exactly (a test double for the simulator or the arm)."""

    def __init__(self, T0: Pose) -> None:
        self.T = T0
        self.t = 0.0
        self.commands: list[tuple[Pose, np.ndarray]] = []

    @property
    def control_period_s(self) -> float:
        return DT

    def command(self, T_base_tool_target: Pose, twist_base_tool_terminal: np.ndarray) -> None:
        self.commands.append((T_base_tool_target, np.asarray(twist_base_tool_terminal)))
        self.T = T_base_tool_target
        self.t += DT

    def tool_state(self) -> ToolState:
        return ToolState(self.t, self.T, np.zeros(6))


class ScriptedWrenches:
    """A wrench source that returns whatever the test queues; time from the backend."""

    def __init__(self, backend: IdealBackend) -> None:
        self.backend = backend
        self.next: list[np.ndarray] = []
        self.zeroed = 0

    @property
    def sample_rate_hz(self) -> float:
        return 250.0

    def read(self) -> list[Wrench]:
        out = [Wrench(self.backend.t, w) for w in self.next]
        self.next = []
        return out

    def zero(self) -> None:
        self.zeroed += 1


T_DOWN = np.diag([1.0, -1.0, -1.0])  # tool +z pointing down (insertion into a table)
T0 = Pose(np.array([0.6, 0.0, 0.4]), T_DOWN)


def positions(backend: IdealBackend) -> np.ndarray:
    return np.array([c[0].position_m for c in backend.commands])


def test_layer_is_a_robot_motion_and_hides_its_backend() -> None:
    backend = IdealBackend(T0)
    layer = SafetyLayer(backend, SafetyConfig())
    assert isinstance(layer, RobotMotion)
    public = {k: v for k, v in vars(layer).items() if not k.startswith("_SafetyLayer__")}
    assert all(v is not backend for v in public.values())
    assert all(getattr(layer, n, None) is not backend for n in dir(layer) if not n.startswith("_"))


@pytest.mark.parametrize("seed", range(4))
def test_wild_targets_stay_in_the_box_and_under_the_motion_limits(seed: int) -> None:
    cfg = SafetyConfig()
    backend = IdealBackend(T0)
    layer = SafetyLayer(backend, cfg)
    rng = np.random.default_rng(seed)
    for k in range(600):
        if k % 40 == 0:
            target = Pose.from_position_rotvec(rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3))
        layer.command(target, rng.uniform(-5, 5, 6))
    p = positions(backend)
    lo, hi = np.array(cfg.workspace.min_m), np.array(cfg.workspace.max_m)
    assert np.all(p >= lo - 1e-12) and np.all(p <= hi + 1e-12)  # 1e-12 m: float rounding
    v = np.diff(p, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    j = np.diff(a, axis=0) / DT
    tol = 1 + 1e-9  # float rounding of the differences only; the per-axis bound is exact
    assert np.linalg.norm(v, axis=1).max() <= cfg.tcp_speed_m_s * tol
    assert np.linalg.norm(a, axis=1).max() <= cfg.tcp_acceleration_m_s2 * tol
    assert np.linalg.norm(j, axis=1).max() <= cfg.tcp_jerk_m_s3 * tol
    assert layer.workspace_clamps > 0
    R = [c[0].rotation for c in backend.commands]
    w = [
        np.linalg.norm(Pose(np.zeros(3), R[i + 1] @ R[i].T).rotvec_rad()) / DT
        for i in range(len(R) - 1)
    ]
    assert max(w) <= cfg.angular_speed_rad_s * tol


def test_nan_target_is_never_forwarded_and_holds() -> None:
    backend = IdealBackend(T0)
    layer = SafetyLayer(backend, SafetyConfig())
    moving = Pose(T0.position_m + np.array([0.05, 0.0, 0.0]), T_DOWN)
    for _ in range(30):
        layer.command(moving, np.zeros(6))
    layer.command(Pose(np.array([np.nan, 0.0, 0.0]), T_DOWN), np.zeros(6))
    assert layer.state is SafetyState.HOLD
    for _ in range(200):
        layer.command(moving, np.zeros(6))  # ignored while holding
    assert all(c[0].is_finite() and np.all(np.isfinite(c[1])) for c in backend.commands)
    p = positions(backend)
    assert np.linalg.norm(p[-1] - p[-2]) < 1e-9  # at rest: decelerated and holding [m]
    assert p[-1][0] < T0.position_m[0] + 0.05 - 1e-3  # stopped short of the target
    assert layer.resume() and layer.state is SafetyState.OK


def test_force_over_limit_aborts_and_retreats_along_tool_minus_z() -> None:
    cfg = SafetyConfig()
    backend = IdealBackend(T0)
    source = ScriptedWrenches(backend)
    layer = SafetyLayer(backend, cfg, wrench_source=source)
    down = Pose(T0.position_m + np.array([0.0, 0.0, -0.01]), T_DOWN)  # insert: 1 cm along tool +z
    for _ in range(100):
        source.next = [np.zeros(6), np.zeros(6)]
        layer.command(down, np.zeros(6))
    p_abort = positions(backend)[-1]
    source.next = [np.array([0.0, 0.0, -80.0, 0.0, 0.0, 0.0])]  # 80 N > 60 N
    for _ in range(400):
        source.next = source.next or [np.zeros(6)]
        layer.command(down, np.zeros(6))
    assert [e.kind for e in layer.events][:1] == ["force_abort"]
    assert layer.state is SafetyState.STOPPED
    p = positions(backend)
    # Backed out 2 cm along the tool's -z, which is base +z here; 0.2 mm: the tracker's
    # braking overshoot at the abort instant plus the 0.1 mm done-threshold.
    np.testing.assert_allclose(p[-1] - p_abort, [0, 0, cfg.force.retreat_distance_m], atol=2e-4)
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / DT
    assert v[110:].max() <= cfg.force.retreat_speed_m_s * (1 + 1e-9)  # after the abort
    assert not layer.resume()  # an abort ends the trial


def test_stale_wrench_source_holds() -> None:
    backend = IdealBackend(T0)
    source = ScriptedWrenches(backend)
    layer = SafetyLayer(backend, SafetyConfig(), wrench_source=source)
    for _ in range(20):
        source.next = [np.zeros(6)]
        layer.command(T0, np.zeros(6))
    assert layer.state is SafetyState.OK
    for _ in range(10):  # 80 ms without samples > 50 ms
        layer.command(T0, np.zeros(6))
    assert layer.state is SafetyState.HOLD
    assert layer.events[-1].kind == "stale_wrench"


def test_controller_sees_the_checked_samples_and_can_zero() -> None:
    backend = IdealBackend(T0)
    source = ScriptedWrenches(backend)
    layer = SafetyLayer(backend, SafetyConfig(), wrench_source=source)
    view = layer.wrench_source
    assert view is not None and view.sample_rate_hz == 250.0
    source.next = [np.ones(6) * 0.1]
    layer.command(T0, np.zeros(6))  # drained by the layer ...
    got = view.read()  # ... and handed to the controller
    assert len(got) == 1 and np.allclose(got[0].wrench_tool, 0.1)
    view.zero()
    assert source.zeroed == 1


@pytest.mark.parametrize(
    ("data", "field", "value"),
    [
        ({"tcp_speed_m_s": 2.0}, "tcp_speed_m_s", "2.0"),
        ({"tcp_jerk_m_s3": -1.0}, "tcp_jerk_m_s3", "-1.0"),
        ({"force": {"max_force_n": 0.0}}, "max_force_n", "0.0"),
        ({"joint_speed_fraction": float("nan")}, "joint_speed_fraction", "nan"),
    ],
)
def test_bad_value_names_field_value_and_range(data: dict, field: str, value: str) -> None:
    with pytest.raises(ValidationError) as e:
        SafetyConfig.model_validate(data)
    text = str(e.value)
    assert field in text and value in text and "allowed range" in text


def test_inverted_box_is_refused() -> None:
    with pytest.raises(ValidationError, match=r"workspace y: min_m 0.5 must be finite and < max_m"):
        SafetyConfig.model_validate({"workspace": {"min_m": [0, 0.5, 0], "max_m": [1, 0.4, 1]}})


def test_config_is_frozen() -> None:
    cfg = SafetyConfig()
    with pytest.raises(ValidationError):
        cfg.tcp_speed_m_s = 0.5  # type: ignore[misc]
