"""``vfal/MovableHoleInsertion-v0``: the simulated cell as a Gymnasium environment.

One step is one 8 ms control period of the runtime (or ``hold_periods`` of them): the action
becomes the arm's command through the same safety layer every method goes through, the cell
advances, and the observation is what a controller sees on a real cell at the next period's
start, exactly as :class:`vfal.runtime.ControlLoop` feeds a controller. Ground truth is only in
``info``, under keys that start with ``truth_``.

Frames: observations are in the robot base frame (the controller's), the tool pose and the
vision estimate as a position [m] and a row-major rotation matrix; actions are in the *task
frame*, the hole's nominal pose (``base.hole_position_m`` and the hole's orientation, +z into
the hole), which a cell operator knows.

Action: 12 numbers in [-1, 1], scaled by :data:`ACTION_SCALE`: a pose increment of the
commanded tool target [dx, dy, dz (m), rotation vector (rad)] composed onto the previous
commanded target (position added, rotation applied in the world frame), and the terminal
twist [v (m/s), w (rad/s)] the arm's controller follows it with. Out-of-range actions are
clipped; a non-finite one is refused (it never becomes a command).

Reward per period: ``-wrench_weight * (|F|^2 + |tau|^2)`` of the averaged wrench while in
contact (the paper's wrench measure; N and N m), ``-time_weight``, and at the end
``+success_reward`` or ``-failure_penalty``. Termination from the world: completion (the
averaged Fz reaches ``f_max_n``, the paper's F_max: success when at most one fin is outside,
else ``fins_outside``), ``ejected``, ``sim_unstable``, ``safety_stopped``. Truncation at the
scenario's ``trial.max_duration_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from vfal.control import TargetObservation
from vfal.control.config import InsertionConfig
from vfal.interfaces import ToolState
from vfal.safety import SafetyLayer, SafetyState
from vfal.scenario import Scenario, load_scenario
from vfal.spatial import Pose, Wrench, average_wrench
from vfal.spatial.pose import pose_from_arrays
from vfal.spatial.so3 import exp3, rotation_log

FloatArray = NDArray[np.float64]
ENV_ID = "vfal/MovableHoleInsertion-v0"
ACTION_SCALE = np.array([3e-3] * 3 + [1e-2] * 3 + [0.25] * 3 + [1.0] * 3)
"""Per-axis bounds of one action, what +-1 means: 3 mm and 0.01 rad of target increment per
period (375 mm/s and 1.25 rad/s, under the arm's 750 mm/s TCP cap), 0.25 m/s and 1 rad/s of
terminal twist. The paper's methods stay inside them (their largest per-period steps in the
built-in scenarios: 2 mm, 0.004 rad, 93 mm/s, 0.04 rad/s)."""
NO_ESTIMATE_AGE_S = 1e9  # vision_age_s before the first estimate [s]


@dataclass(frozen=True)
class RewardConfig:
    """The reward's weights and the world's two thresholds (see the module docstring).

    ``f_max_n`` (completion) and ``contact_threshold_n`` (the stage flag) default to the
    paper's methods' own values (:class:`vfal.control.config.InsertionConfig`), so an episode
    completes where a method's trial does.
    """

    wrench_weight: float = 1e-3  # [1/N^2]: a 10 N contact costs 0.1 per period
    time_weight: float = 1e-3  # per period: 1.25 over a 10 s episode
    success_reward: float = 1.0
    failure_penalty: float = 1.0
    f_max_n: float = InsertionConfig().f_max_n
    contact_threshold_n: float = InsertionConfig().contact_threshold_n


def _pose12(T: Pose) -> FloatArray:
    return np.concatenate([T.position_m, T.rotation.ravel()])


def pose_from12(x: FloatArray) -> Pose:
    """The :class:`Pose` of an observation's 12 numbers (position, row-major rotation)."""
    return pose_from_arrays(
        np.array(x[:3], dtype=np.float64), np.array(x[3:], dtype=np.float64).reshape(3, 3)
    )


def _box(n: int, low: float, high: float) -> spaces.Box:
    return spaces.Box(low=low, high=high, shape=(n,), dtype=np.float64)


def _pose_box() -> spaces.Box:
    """Position [m] within 10 m of the base, then the nine entries of a rotation matrix."""
    lo = np.array([-10.0] * 3 + [-1.0] * 9)
    return spaces.Box(low=lo, high=-lo, dtype=np.float64)


TIME_BOUND_S = 1e4  # observation bound on times [s] (a trial lasts seconds)
WRENCH_BOUND = 1e4  # [N, N m]; the sensor saturates long before
TWIST_BOUND = 100.0  # [m/s, rad/s]


class MovableHoleInsertionEnv(gym.Env[dict[str, Any], FloatArray]):
    """Insertion of a pushnut into a hole on a moving base (see the module docstring).

    Args:
        scenario: A built-in scenario name, a scenario file, or a :class:`Scenario`.
        hold_periods: Control periods each action is applied for (the increment again in each).
        estimator: Vision estimator, ``fast`` or ``cad`` (default: the scenario's).
        reward: The reward's weights.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium's convention

    def __init__(
        self,
        scenario: str | Path | Scenario = "1d",
        *,
        hold_periods: int = 1,
        estimator: str | None = None,
        reward: RewardConfig | None = None,
    ) -> None:
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        if hold_periods < 1:
            raise ValueError(f"hold_periods must be >= 1, got {hold_periods}")
        self.hold_periods = int(hold_periods)
        self.estimator = estimator or self.scenario.vision.estimator
        self.reward_config = reward or RewardConfig()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(12,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {
                "time_s": _box(1, 0.0, TIME_BOUND_S),
                "wrench": _box(6, -WRENCH_BOUND, WRENCH_BOUND),
                "wrench_valid": spaces.Discrete(2),
                "wrench_time_s": _box(1, -TIME_BOUND_S, TIME_BOUND_S),
                "tool_pose": _pose_box(),
                "tool_twist": _box(6, -TWIST_BOUND, TWIST_BOUND),
                "target_pose": _pose_box(),
                "vision_pose": _pose_box(),
                "vision_capture_time_s": _box(1, -TIME_BOUND_S, TIME_BOUND_S),
                "vision_available_time_s": _box(1, -TIME_BOUND_S, TIME_BOUND_S),
                "vision_age_s": _box(1, 0.0, NO_ESTIMATE_AGE_S),
                "vision_lost": spaces.Discrete(2),
                "vision_new": spaces.Discrete(2),
                "stage": spaces.Discrete(2),
            }
        )
        self._cell: Any = None
        self.period_s = self.scenario.controller.control_period_s

    # -- frames ---------------------------------------------------------------------------
    @property
    def T_base_task(self) -> Pose:
        """The task frame: the hole's nominal pose in the robot base frame."""
        return self._T_task

    def command_from_action(self, action: FloatArray) -> tuple[Pose, FloatArray]:
        """The (target pose, terminal twist) in the base frame an action commands now."""
        a = np.clip(action, -1.0, 1.0) * ACTION_SCALE
        R = self._T_task.rotation
        prev = self._target
        p = prev.position_m + R @ a[:3]
        w0, w1, w2 = (R @ a[3:6]).tolist()
        Rn = np.array(exp3(w0, w1, w2)).reshape(3, 3) @ prev.rotation
        twist = np.concatenate([R @ a[6:9], R @ a[9:12]])
        return pose_from_arrays(p, Rn), twist

    def action_from_command(self, T_target: Pose, twist: FloatArray) -> FloatArray:
        """The action that commands ``T_target`` and ``twist`` (base frame) from the present
        commanded target: the inverse of :meth:`command_from_action` within its bounds."""
        Rt = self._T_task.rotation.T
        prev = self._target
        a = np.concatenate(
            [
                Rt @ (T_target.position_m - prev.position_m),
                Rt @ rotation_log(T_target.rotation @ prev.rotation.T),
                Rt @ np.asarray(twist[:3], dtype=np.float64),
                Rt @ np.asarray(twist[3:], dtype=np.float64),
            ]
        )
        out: FloatArray = a / ACTION_SCALE
        return out

    # -- Gymnasium API --------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """A new trial. ``seed`` is the trial's seed (the same world as ``vfal run --seed``);
        without one, the next trial seed is drawn from the environment's generator."""
        super().reset(seed=seed)
        from vfal.runtime.trial import SIM_SAFETY, make_vision
        from vfal.sim.cell import SimCell

        trial_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31))
        if self._cell is None:
            self._cell = SimCell(self.scenario, trial_seed)
        else:
            self._cell.reset(trial_seed)
        cell = self._cell
        self.trial_seed = trial_seed
        self._vision = make_vision(cell, self.estimator)
        self._safety = SafetyLayer(cell.robot, SIM_SAFETY, wrench_source=cell.ft, clock=cell)
        assert self._safety.wrench_source is not None
        self._wrench_source = self._safety.wrench_source
        self._T_task = pose_from_arrays(
            np.asarray(self.scenario.base.hole_position_m, dtype=np.float64),
            cell.hole_pose().rotation,
        )
        self._target = cell.robot.last_target
        self._next_s = cell.now_s()
        self._latest: TargetObservation | None = None
        self._contact = False
        self._done_reason: str | None = None
        self._completed_outside: int | None = None
        obs = self._observe()
        return obs, self._info()

    def step(self, action: FloatArray) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (12,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 12 finite numbers, got {action!r}")
        if self._cell is None:
            raise RuntimeError("call reset() before step()")
        cfg = self.reward_config
        reward = 0.0
        terminated = truncated = False
        obs: dict[str, Any] = {}
        for _ in range(self.hold_periods):
            T, twist = self.command_from_action(a)
            self._safety.command(T, twist)
            self._target = T
            self._next_s += self.period_s
            self._cell.sleep_until(self._next_s)
            obs = self._observe()
            reward -= cfg.time_weight
            if self._contact and self._wrench is not None:
                w = self._wrench.wrench_tool
                reward -= cfg.wrench_weight * float(w @ w)
            terminated = self._check_end()
            if terminated:
                reward += cfg.success_reward if self._done_reason is None else -cfg.failure_penalty
                break
            if self._cell.now_s() >= self.scenario.trial.max_duration_s - 1e-9:
                truncated = True
                self._done_reason = "timeout"
                break
        return obs, reward, terminated, truncated, self._info()

    # -- internals ------------------------------------------------------------------------
    def _observe(self) -> dict[str, Any]:
        cell = self._cell
        now = cell.now_s()
        self._wrench = average_wrench(self._wrench_source.read())
        new = self._vision.poll(now)
        if new:
            self._latest = new[-1]
        ts: ToolState = self._safety.tool_state()
        w = self._wrench
        if (
            w is not None
            and not self._contact
            and float(np.linalg.norm(w.wrench_tool[:3])) > self.reward_config.contact_threshold_n
        ):
            self._contact = True
        est = self._latest
        zeros12 = np.zeros(12)
        return {
            "time_s": np.array([now]),
            "wrench": np.array(w.wrench_tool) if w is not None else np.zeros(6),
            "wrench_valid": int(w is not None),
            "wrench_time_s": np.array([w.time_s if w is not None else now]),
            "tool_pose": _pose12(ts.T_base_tool),
            "tool_twist": np.array(ts.twist_base_tool, dtype=np.float64),
            "target_pose": _pose12(self._target),
            # A lost estimate carries no pose (NaN): zeros, as before the first.
            "vision_pose": _pose12(est.T_base_hole) if est and not est.lost else zeros12,
            "vision_capture_time_s": np.array([est.capture_time_s if est else 0.0]),
            "vision_available_time_s": np.array([est.available_time_s if est else 0.0]),
            "vision_age_s": np.array(
                [max(0.0, now - est.capture_time_s) if est else NO_ESTIMATE_AGE_S]
            ),
            "vision_lost": int(est is None or est.lost),
            "vision_new": int(bool(new)),
            "stage": int(self._contact),
        }

    def _check_end(self) -> bool:
        cell = self._cell
        if cell.unstable:
            self._done_reason = "sim_unstable"
            return True
        if self._safety.state is SafetyState.STOPPED:
            self._done_reason = "safety_stopped"
            return True
        if cell.ejected:
            self._done_reason = "ejected"
            return True
        w = self._wrench
        if self._contact and w is not None and w.wrench_tool[2] <= self.reward_config.f_max_n:
            outside = cell.truth().fins_outside
            self._completed_outside = outside
            self._done_reason = None if outside <= 1 else "fins_outside"
            return True
        return False

    def _info(self) -> dict[str, Any]:
        cell = self._cell
        truth = cell.truth()
        ended = self._completed_outside is not None or self._done_reason is not None
        return {
            "trial_seed": self.trial_seed,
            "success": self._completed_outside is not None and self._done_reason is None,
            "failure_reason": self._done_reason if ended else None,
            "truth_hole_pose": _pose12(cell.hole_pose()),
            "truth_depth_m": truth.depth_m,
            "truth_offset_m": truth.offset_m,
            "truth_fins_outside": truth.fins_outside,
            "truth_seated": truth.seated,
            "truth_jammed": truth.jammed,
        }

    def close(self) -> None:
        self._cell = None


def observed_wrench(obs: dict[str, Any]) -> Wrench | None:
    """The observation's averaged wrench as a :class:`Wrench` (None when not valid)."""
    if not int(obs["wrench_valid"]):
        return None
    return Wrench(float(obs["wrench_time_s"][0]), np.array(obs["wrench"], dtype=np.float64))
