"""The fakes' contact plant (vfal.drivers.fakes.plant): the fin model's peaks under a
position-controlled tool, the base plate's series stiffness, ejection, release and reload, and
a VFAL task closed round it (deterministic, no sockets)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vfal.control import TargetObservation, VFALController, method_config
from vfal.control.stages import Stage
from vfal.drivers.camera.recording import read_recording
from vfal.drivers.fakes.plant import ContactPlant, NutState, plant_config, scenario_nut
from vfal.drivers.ft.mounting import SensorMounting
from vfal.interfaces import ToolState
from vfal.safety import SafetyConfig, SafetyLayer
from vfal.scenario import load_scenario
from vfal.spatial import Pose, Wrench

RECORDING = Path(__file__).resolve().parents[2] / "examples" / "fixed_base_recording"
R_DOWN = np.diag([1.0, -1.0, -1.0])  # hole +z = tool +z = base -z
T_HOLE = Pose(np.array([0.6, 0.0, 0.1]), R_DOWN)
MOUNT = SensorMounting(Pose(np.array([0.0, 0.0, -0.075]), np.eye(3)))
DT = 0.008


def _plant(T_hole: Pose = T_HOLE) -> ContactPlant:
    scn = load_scenario("fixed")
    return ContactPlant(plant_config(scn, T_hole), scenario_nut(scn, 1), MOUNT)


def _at(lateral_m: float, depth_m: float) -> Pose:
    """The tool at ``depth_m`` below the entry, ``lateral_m`` off the axis along hole x."""
    return Pose(T_HOLE.position_m + R_DOWN @ np.array([lateral_m, 0.0, depth_m]), R_DOWN)


def _peaks(push_n: np.ndarray, prominence_n: float = 2.0) -> int:
    """Maxima that the force falls ``prominence_n`` below before it rises again."""
    count, top, rising = 0, 0.0, True
    for f in push_n:
        if rising:
            top = max(top, f)
            if f < top - prominence_n:
                count, rising, top = count + 1, False, f
        else:
            top = min(top, f)
            if f > top + prominence_n:
                rising, top = True, f
    return count


def test_a_straight_push_shows_one_peak_per_fin_then_seats() -> None:
    plant = _plant()
    push = []
    depth = -0.002
    while True:  # 5 mm/s, one reading per 8 ms cycle, 0.2 mm off the axis
        fz = plant.tool_wrench(_at(2e-4, depth))[2]
        push.append(-fz)
        if -fz >= 30.0:  # the VFAL controller's F_max: completion
            break
        depth += 5e-3 * DT
        assert depth < 0.04, "never seated"
    assert _peaks(np.array(push)) == plant.nut.p.n_fins == 8
    assert plant.seated and plant.fins_through() == 8
    # Seated, the head bears on the plate and the gripper's spring carries the push: depth of
    # the tool past the head's seat times 20 N/mm (0.5 N: the last step's 0.04 mm).
    over = depth - plant.nut.p.head_depth_m
    assert push[-1] == pytest.approx(plant.config.axial_stiffness_n_m * over, abs=0.5)
    # Pulled back past the seated nut, the bowl lets go: no force, one insertion; a fresh nut
    # 5 mm above the entry.
    assert np.all(plant.tool_wrench(_at(2e-4, plant.nut.p.head_depth_m - 1e-4)) == 0.0)
    assert plant.state is NutState.RELEASED and plant.insertions == 1
    # Pressed down again before rising away, the tool bears on the seated nut: the gripper's
    # spring against the head on the plate, 1 mm past the seat: 20 N/mm x 1 mm (1e-9 N: the
    # frames' rounding), still the same one insertion; lifted off it, no force again.
    seat = plant.depth_m
    w = plant.tool_wrench(_at(2e-4, seat + 1e-3))
    np.testing.assert_allclose(w[:3], [0, 0, -plant.config.axial_stiffness_n_m * 1e-3], atol=1e-9)
    assert plant.state is NutState.RELEASED and plant.insertions == 1
    assert np.all(plant.tool_wrench(_at(2e-4, seat - 1e-4)) == 0.0)
    plant.tool_wrench(_at(0.0, -0.006))
    assert plant.state is NutState.FREE and plant.fins_through() == 0


def test_off_the_hole_the_plate_is_a_stiff_wall_behind_the_gripper() -> None:
    plant = _plant()
    c = plant.config
    k_ax, k_wall = c.axial_stiffness_n_m, c.wall_stiffness_n_m
    k = k_ax * k_wall / (k_ax + k_wall)
    w = plant.tool_wrench(_at(c.capture_radius_m + 1e-3, 0.001))
    # Springs in series, pushed 1 mm: 19.6 N against the insertion (tool -z), nothing else
    # (1e-9 N: the rotations' float rounding).
    np.testing.assert_allclose(w, [0, 0, -k * 0.001, 0, 0, 0], atol=1e-9)
    assert plant.state is NutState.PLATE
    # The sensor reads it through its mounting (sign +1, 75 mm behind the tool centre point).
    np.testing.assert_allclose(MOUNT.to_tool(plant.sensor_wrench(_at(0.0053, 0.001))), w, atol=1e-9)


def test_a_large_lateral_pull_in_the_hole_ejects_the_nut() -> None:
    plant = _plant()
    plant.tool_wrench(_at(0.0, 0.001))  # the tip in the hole
    w = plant.tool_wrench(_at(0.008, 0.001))  # 8 mm sideways: 2 N/mm x 7.7 mm > 12 N
    assert plant.state is NutState.EJECTED and plant.ejections == 1
    assert np.all(w == 0.0)


def test_the_plant_takes_its_hole_from_a_still_base_recording(tmp_path: Path) -> None:
    info = read_recording(RECORDING)
    assert info.T_base_hole is not None
    plant = ContactPlant.from_recording(RECORDING, MOUNT)
    np.testing.assert_array_equal(plant.config.T_base_hole.position_m, info.T_base_hole.position_m)
    meta = (RECORDING / "recording.json").read_text()
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "recording.json").write_text(meta.replace('"T_base_hole"', '"_x"'))
    (tmp_path / "rec" / "frames.csv").write_text((RECORDING / "frames.csv").read_text())
    with pytest.raises(ValueError, match="has no T_base_hole"):
        ContactPlant.from_recording(tmp_path / "rec", MOUNT)


class _DelayedArm:
    """Executes each set-point ``delay`` cycles after it was sent (as the fake controller does
    with ``start_move`` commands buffered)."""

    control_period_s = DT

    def __init__(self, T0: Pose, delay: int) -> None:
        self.sent = [T0]
        self.t = 0.0
        self.delay = delay

    def command(self, T: Pose, twist: np.ndarray) -> None:
        self.sent.append(T)
        self.t += DT

    def tool_state(self) -> ToolState:
        return ToolState(self.t, self.sent[max(0, len(self.sent) - 1 - self.delay)], np.zeros(6))


def test_a_vfal_task_against_the_plant_seats_the_nut_with_every_fin_peak() -> None:
    plant = ContactPlant.from_recording(RECORDING, MOUNT)
    T_hole = plant.config.T_base_hole
    # Start 50 mm above the hole and 3.6 mm off its axis, behind the safety layer (shaping, as
    # in a robot session) and an arm 3 cycles behind (start_move 3 of the example cells).
    arm = _DelayedArm(T_hole @ Pose(np.array([0.003, -0.002, -0.05]), np.eye(3)), 3)
    layer = SafetyLayer(arm, SafetyConfig())
    ctrl = VFALController(method_config("vfal"))
    rng = np.random.default_rng(0)
    stage = Stage.WAIT_TARGET
    for k in range(round(30.0 / DT)):
        t = k * DT
        obs = []
        if k % 12 == 0:  # 10 Hz, 0.5 mm of lateral noise (the CAD estimator's median 1 mm)
            noise = np.array([*rng.normal(0.0, 5e-4, 2), 0.0])
            obs = [TargetObservation(t, t, Pose(T_hole.position_m + noise, T_hole.rotation))]
        state = arm.tool_state()
        w = MOUNT.to_tool(plant.sensor_wrench(state.T_base_tool))
        cmd = ctrl.step(t, state, Wrench(t, w), obs)
        layer.command(cmd.T_base_tool_target, cmd.twist_base_tool_terminal)
        stage = cmd.stage
        if stage in (Stage.DONE, Stage.FAILED):
            break
    assert stage is Stage.DONE
    assert ctrl.fins.peak_count == plant.nut.p.n_fins == 8  # one counted peak per fin
    assert plant.insertions == 1 and plant.ejections == 0  # seated, then released on the lift
