"""The corridor below the hole's entry in a session against the fake controller: a controller
that swings 20 mm sideways below the entry is stopped before any such command reaches the
wire; one that stays inside the corridor runs to its time limit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vfal.control import ControlCommand
from vfal.control.controller import StepInfo
from vfal.control.stages import Stage
from vfal.drivers.cell import load_cell
from vfal.drivers.fakes.rmi import FakeRMIServer
from vfal.interfaces import ToolState
from vfal.runtime.robot_session import RobotSession
from vfal.spatial import Pose, Wrench

from .test_realtime import cell_yaml, fake_for_cell, wait_until

pytestmark = pytest.mark.realtime

DESCEND_S = 1.0  # to 5 mm below the entry
SWING_S = 1.0  # then sideways


class SidewaysBelowTheEntry:
    """Descends from its first pose to 5 mm below a hole 10 mm beneath it, then moves
    ``lateral_m`` sideways; the hole is its estimate (``hole_estimate``), as the VFAL
    controller's target filter would give it."""

    def __init__(self, lateral_m: float) -> None:
        self.lateral_m = lateral_m
        self.T_hole: Pose | None = None
        self._t0 = 0.0

    def hole_estimate(self, t_s: float) -> Pose | None:
        return self.T_hole

    def step(
        self, now_s: float, tool_state: ToolState, wrench: Wrench | None, new_observations: list
    ) -> ControlCommand:
        T = tool_state.T_base_tool
        if self.T_hole is None:
            self._t0 = now_s
            self._start = T
            self.T_hole = T @ Pose(np.array([0.0, 0.0, 0.010]), np.eye(3))  # +z into the hole
        s = now_s - self._t0
        depth = 0.015 * min(1.0, s / DESCEND_S)  # along the tool's +z, from the start
        side = self.lateral_m * min(1.0, max(0.0, s - DESCEND_S) / SWING_S)
        target = self._start @ Pose(np.array([side, 0.0, depth]), np.eye(3))
        info = StepInfo(float("nan"), None, 0, 0, 0, 0.0, False)
        return ControlCommand(target, np.zeros(6), Stage.INSERT, frozenset(), info)


def _lateral_below(T_hole: Pose, p_base: np.ndarray) -> np.ndarray:
    """Distance [m] from the hole's axis of each (n, 3) point below its entry (others: 0)."""
    d = p_base - T_hole.position_m
    z = T_hole.rotation[:, 2]
    depth = d @ z
    lateral = np.linalg.norm(d - np.outer(depth, z), axis=1)
    return np.where(depth > 0, lateral, 0.0)


def _session(tmp_path: Path, lateral_m: float) -> tuple[dict, np.ndarray, SidewaysBelowTheEntry]:
    script = SidewaysBelowTheEntry(lateral_m)
    with fake_for_cell() as fake, FakeRMIServer(fake) as rmi:
        cell = load_cell(cell_yaml(tmp_path, fake, rmi))
        s = RobotSession(cell, controller=script, stop_at_task_end=False).run(3.5)
        assert wait_until(lambda: fake.stop_received)
        executed = [fake.chain.fk(np.deg2rad(q)).position_m for q in fake.executed_deg]
    assert fake.alarms == []
    return s.to_json(), np.array(executed), script


def test_a_20_mm_swing_below_the_entry_never_reaches_the_wire(tmp_path: Path) -> None:
    s, executed, script = _session(tmp_path, 0.020)
    assert s["stop_reason"] == "corridor_exit", s["stop_detail"]
    assert [e["kind"] for e in s["safety_events"]][:1] == ["corridor_exit"]
    assert s["watchdog"]["rest_s"] is not None  # braked to rest before the stop packet
    assert script.T_hole is not None
    r = load_cell(tmp_path / "cell.yaml").safety.corridor_radius_mm * 1e-3
    # Every pose the arm executed stayed inside the corridor: the layer stopped on the target,
    # and braking from the last forwarded set-point (inside, moving sideways at the swing's
    # 20 mm/s) adds its stopping distance at 2 m/s^2 and 50 m/s^3: under 1 mm.
    assert _lateral_below(script.T_hole, executed).max() < r + 1e-3


def test_a_move_inside_the_corridor_runs_to_its_time_limit(tmp_path: Path) -> None:
    s, executed, script = _session(tmp_path, 0.004)
    assert s["stop_reason"] == "time_limit", s["stop_detail"]
    assert s["safety_events"] == [] or all(e["kind"] != "corridor_exit" for e in s["safety_events"])
    assert script.T_hole is not None
    # It got there: 4 mm off the axis below the entry (0.1 mm: the joint-space tracking of a
    # target at rest, and the f32 angles of the wire).
    assert _lateral_below(script.T_hole, executed)[-1] == pytest.approx(0.004, abs=1e-4)
    assert s["corridor_peak_mm"] == pytest.approx(4.0, abs=1e-6)  # the targets' own peak
