"""The corridor below the hole's entry plane: a target that wanders off the hole's axis below
the entry is stopped before the backend sees it; one that stays inside is left alone."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from vfal.safety import SafetyConfig, SafetyLayer, SafetyState
from vfal.spatial import Pose

from .test_safety_layer import DT, T_DOWN, IdealBackend, positions

# The hole 30 mm below the start pose, +z into the hole along the tool's +z (base -z).
T_HOLE = Pose(np.array([0.6, 0.0, 0.37]), T_DOWN)
T_START = Pose(np.array([0.6, 0.0, 0.40]), T_DOWN)


def _lateral_and_depth(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n,) distance from the hole's axis and (n,) depth below its entry [m] of (n, 3) points."""
    d = p - T_HOLE.position_m
    z = T_HOLE.rotation[:, 2]
    depth = d @ z
    return np.linalg.norm(d - np.outer(depth, z), axis=1), depth


def _run(
    lateral_m: float, cfg: SafetyConfig, hole: Pose | None = T_HOLE
) -> tuple[SafetyLayer, IdealBackend]:
    """Descends 5 mm below the entry in 1 s, then moves ``lateral_m`` sideways in 1 s, then
    holds for 0.5 s (a controller's targets, each one cycle ahead)."""
    backend = IdealBackend(T_START)
    layer = SafetyLayer(backend, cfg, hole_estimate=lambda t: hole)
    n = round(1.0 / DT)
    below = T_HOLE.position_m + np.array([0.0, 0.0, -0.005])  # 5 mm into the hole (base -z)
    path = [T_START.position_m + (below - T_START.position_m) * (k + 1) / n for k in range(n)]
    path += [below + np.array([0.0, lateral_m * (k + 1) / n, 0.0]) for k in range(n)]
    path += [path[-1]] * (n // 2)
    for p in path:
        layer.command(Pose(p, T_DOWN), np.zeros(6))
    return layer, backend


@pytest.mark.parametrize("shape_motion", [True, False])
def test_a_20_mm_excursion_below_the_entry_is_stopped_before_the_backend(
    shape_motion: bool,
) -> None:
    cfg = SafetyConfig(shape_motion=shape_motion)
    layer, backend = _run(0.020, cfg)
    assert layer.state is SafetyState.STOPPED
    assert [e.kind for e in layer.events] == ["corridor_exit"]
    assert not layer.resume()  # a corridor exit ends the trial, as a force abort does
    lateral, depth = _lateral_and_depth(positions(backend))
    r = cfg.corridor_radius_mm * 1e-3
    # Nothing the backend was sent left the corridor below the entry: the trip is on the
    # target, and the set-point brakes from the last one forwarded, which was inside. Exactly,
    # not within a tolerance: the braking set-point moves by at most one cycle's travel
    # (20 mm/s x 8 ms = 0.16 mm) past a point that was <= r.
    assert np.all(lateral[depth > 0] <= r + 0.16e-3)
    # ... and it stopped there: the last 10 set-points are the same point (braked to rest).
    tail = positions(backend)[-10:]
    assert np.ptp(tail, axis=0).max() < 1e-9  # 1 nm: at rest, float noise only
    assert layer.at_rest


@pytest.mark.parametrize("shape_motion", [True, False])
def test_a_move_inside_the_corridor_is_not_stopped(shape_motion: bool) -> None:
    cfg = SafetyConfig(shape_motion=shape_motion)
    r = cfg.corridor_radius_mm * 1e-3
    layer, backend = _run(0.8 * r, cfg)
    assert layer.state is SafetyState.OK and layer.events == []
    # The targets' largest offset below the entry is the commanded 0.8 r (0.1 um: the path's
    # floating-point sums).
    assert layer.corridor_peak_m == pytest.approx(0.8 * r, abs=1e-7)
    lateral, _ = _lateral_and_depth(positions(backend))
    assert lateral[-1] == pytest.approx(0.8 * r, abs=1e-6)  # 1 um: the tracker settled on it


def test_above_the_entry_plane_any_lateral_offset_is_allowed() -> None:
    # The same 20 mm sideways move, but with the hole 10 mm lower, so 5 mm above its entry (the
    # approach): no corridor there.
    high = Pose(T_HOLE.position_m + np.array([0.0, 0.0, -0.010]), T_DOWN)
    layer, _backend = _run(0.020, SafetyConfig(), hole=high)
    assert layer.state is SafetyState.OK and layer.corridor_peak_m == 0.0


def test_without_an_estimate_there_is_no_corridor() -> None:
    layer, _backend = _run(0.020, SafetyConfig(), hole=None)  # tracking lost: the rule has no hole
    assert layer.state is SafetyState.OK and layer.events == []


def test_the_corridor_is_checked_against_the_hole_at_the_cycle_end() -> None:
    seen: list[float] = []

    def hole(t: float) -> Pose:
        seen.append(t)
        return T_HOLE

    backend = IdealBackend(T_START)
    layer = SafetyLayer(backend, SafetyConfig(), hole_estimate=hole)
    for _ in range(3):
        layer.command(T_START, np.zeros(6))
    # The backend's clock reads 0, DT, 2 DT before each command; the target is for one period
    # later (1e-12 s: float sums of 8 ms steps).
    np.testing.assert_allclose(seen, [DT, 2 * DT, 3 * DT], atol=1e-12)


def test_corridor_radius_is_validated() -> None:
    with pytest.raises(ValidationError, match=r"corridor_radius_mm"):
        SafetyConfig(corridor_radius_mm=0.0)
    with pytest.raises(
        ValidationError, match=r"60.0 is outside the allowed range \(0.0, 50.0\] mm"
    ):
        SafetyConfig(corridor_radius_mm=60.0)
