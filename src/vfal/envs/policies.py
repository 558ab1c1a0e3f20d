"""The paper's methods as policies over the environment's observations.

``reference_policy(name, env)`` wraps the method's controller (the same
:class:`vfal.control.VFALController` and configuration ``vfal run --method NAME`` uses): each
call rebuilds from the observation exactly what :class:`vfal.runtime.ControlLoop` would have
handed the controller (the averaged wrench, the measured tool state, the estimates that arrived
this period), steps the controller, and returns the action that commands what it decided. On
the same seeds it reaches the outcomes of ``vfal run`` (tests/envs/test_reference_policies.py);
its trajectories differ from the run's only by the rounding of the action's increments.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfal.control import TargetObservation, VFALController, method_problem
from vfal.envs.insertion import MovableHoleInsertionEnv, observed_wrench, pose_from12
from vfal.interfaces import ToolState

FloatArray = NDArray[np.float64]


class ReferencePolicy:
    """One of the project's methods as a policy (see the module docstring).

    Args:
        method: A method name (``vfal.control.method_names()``, or a variant of one:
            ``vfal.control.methods``).
        env: The environment it acts in (its task frame scales the actions).
        lambda_reg: Override of the method's lambda (as ``vfal run --lambda``).
    """

    def __init__(self, method: str, env: Any, *, lambda_reg: float | None = None) -> None:
        if (problem := method_problem(method)) is not None:
            raise ValueError(problem)
        inner = env.unwrapped
        if not isinstance(inner, MovableHoleInsertionEnv):
            raise TypeError(f"a reference policy acts in {MovableHoleInsertionEnv.__name__}")
        if inner.hold_periods != 1:
            raise ValueError("reference policies decide every period: use hold_periods=1")
        self.method = method
        self.env = inner
        from vfal.runtime.trial import trial_controller_config

        # The same configuration as `vfal run` (the scenario's period, the nut's fin count).
        self._cfg = trial_controller_config(method, inner.scenario, lambda_reg)
        self.reset()

    def reset(self) -> None:
        """A fresh controller, for a new episode."""
        self.controller = VFALController(self._cfg)
        self._last_capture: float | None = None

    def __call__(self, obs: dict[str, Any]) -> FloatArray:
        now = float(obs["time_s"][0])
        tool = ToolState(now, pose_from12(obs["tool_pose"]), np.array(obs["tool_twist"]))
        new: list[TargetObservation] = []
        if int(obs["vision_new"]):
            new.append(
                TargetObservation(
                    capture_time_s=float(obs["vision_capture_time_s"][0]),
                    available_time_s=float(obs["vision_available_time_s"][0]),
                    T_base_hole=pose_from12(obs["vision_pose"]),
                    lost=bool(int(obs["vision_lost"])),
                )
            )
        cmd = self.controller.step(now, tool, observed_wrench(obs), new)
        return self.env.action_from_command(cmd.T_base_tool_target, cmd.twist_base_tool_terminal)


def reference_policy(name: str, env: Any, **kwargs: Any) -> ReferencePolicy:
    """The method ``name`` (e.g. ``vfal``, ``admittance``, ``vision``) as a policy in ``env``."""
    return ReferencePolicy(name, env, **kwargs)
