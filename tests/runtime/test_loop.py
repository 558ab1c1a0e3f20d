"""The control loop's schedule: fixed deadlines, missed ones counted and skipped."""

import numpy as np

from vfal.control import TargetObservation
from vfal.interfaces import ToolState
from vfal.runtime import ControlLoop
from vfal.spatial import Pose, Wrench


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0
        self.extra = 0.0  # how long the next cycle's work takes

    def now_s(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        self.t = max(self.t + self.extra, t_s)
        self.extra = 0.0


class Robot:
    control_period_s = 0.008

    def __init__(self) -> None:
        self.sent: list[Pose] = []

    def command(self, T: Pose, twist: np.ndarray) -> None:
        self.sent.append(T)

    def tool_state(self) -> ToolState:
        return ToolState(0.0, Pose.identity(), np.zeros(6))


class Sensor:
    sample_rate_hz = 250.0

    def read(self) -> list[Wrench]:
        return [Wrench(0.0, np.ones(6)), Wrench(0.004, 3 * np.ones(6))]

    def zero(self) -> None:
        pass


class NoVision:
    def poll(self, now_s: float) -> list[TargetObservation]:
        return []


class Echo:
    def __init__(self) -> None:
        self.wrenches: list[Wrench | None] = []

    def step(self, now_s, tool_state, wrench, new_observations):  # type: ignore[no-untyped-def]
        from vfal.control import ControlCommand, StepInfo
        from vfal.control.stages import Stage

        self.wrenches.append(wrench)
        info = StepInfo(0.0, None, 0, 0, 0, 0.0, False)
        return ControlCommand(
            tool_state.T_base_tool, np.zeros(6), Stage.APPROACH, frozenset(), info
        )


def test_deadlines_averaging_and_missed_cycles() -> None:
    clock, robot, ctl = FakeClock(), Robot(), Echo()
    loop = ControlLoop(robot, Sensor(), NoVision(), clock, ctl, 0.008)
    starts = []
    for k in range(10):
        if k == 4:
            clock.extra = 0.030  # this cycle overruns by ~3.75 periods
        starts.append(loop.cycle().time_s)
    assert len(robot.sent) == 10
    # The two 250 Hz samples of each cycle are averaged (the paper's 125 Hz force).
    assert all(w is not None and np.allclose(w.wrench_tool, 2.0) for w in ctl.wrenches)
    # On schedule before the overrun: k * 8 ms.
    assert np.allclose(starts[:5], np.arange(5) * 0.008)
    # The overrun makes the next cycle late: counted once; the deadlines it missed are skipped
    # (no burst of back-to-back cycles) and the loop returns to its 8 ms grid.
    assert loop.missed_deadlines == 1
    grid = np.array(starts[6:]) / 0.008
    assert np.allclose(grid, np.round(grid), atol=1e-9)
    assert np.all(np.diff(starts[6:]) > 0.008 - 1e-12)
