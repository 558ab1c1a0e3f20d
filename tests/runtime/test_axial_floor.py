"""The solve's axial stiffness floor in the simulated cell: a measured phenomenon.

Under the cell's saturating limit stage, on the compliant 1D base, fin snap-throughs teach
LML a positive G_zz (the push falls as the nut goes deeper), the unfloored solve then holds
the depth, and the base pulls the stalled nut out of the gripper. With the floor the same
worlds insert (docs/control.md, "The axial stiffness floor").
"""

from __future__ import annotations

from typing import Any

import pytest

import vfal.runtime.trial as trial
from vfal.control import methods
from vfal.control.lml import CONTROL, LinearForceModel
from vfal.scenario import load_scenario

# The first four of the held-out seeds 1000-1019 that the unfloored solve lost there (seventh
# session's cell, the carriage starting upstream): 10 of the 20 failed, 6 ejected and 4 timed
# out with the insertion stalled; with the floor all 20 inserted.
SEEDS = (1000, 1002, 1003, 1007)


def _scenario() -> Any:
    """The built-in 1D scenario with the saturating limit stage (its default since 0.1.0; set
    here so the test keeps its cell whatever the default)."""
    s = load_scenario("1d")
    return s.model_copy(
        update={"controller": s.controller.model_copy(update={"limit_stage": "saturate"})}
    )


def _run(monkeypatch: pytest.MonkeyPatch, floor: float | None) -> tuple[list[Any], float]:
    """The four trials' results, and the largest G_zz the model learnt in any of them."""

    def config(name: str, *args: Any, **kwargs: Any) -> Any:
        cfg = methods.method_config(name, *args, **kwargs)
        ins = cfg.insertion.model_copy(update={"axial_stiffness_floor_n_per_mm": floor})
        return cfg.model_copy(update={"insertion": ins})

    g_zz_max = [-float("inf")]
    update = LinearForceModel.update_unchecked

    def watched(self: LinearForceModel, s: Any, y: Any) -> None:
        update(self, s, y)
        g_zz_max[0] = max(g_zz_max[0], float(self.G[2, CONTROL.start + 2]))  # force z, u_z

    with monkeypatch.context() as m:
        m.setattr(trial, "method_config", config)
        m.setattr(LinearForceModel, "update_unchecked", watched)
        scenario = _scenario()
        results = [trial.run_trial(scenario, "vfal", seed) for seed in SEEDS]
    return results, g_zz_max[0]


def test_axial_floor_keeps_a_snap_through_insertion_going(monkeypatch: pytest.MonkeyPatch) -> None:
    free, g_free = _run(monkeypatch, None)
    floored, g_floored = _run(monkeypatch, 0.1)
    # Without the floor: a stalled insertion ends ejected (the base pulls the nut out) or timed
    # out; at least three of these four, a one-seed margin for roundoff-level changes in the
    # cell that move a knife-edge trial.
    assert sum(r.failure_reason in ("ejected", "timeout") for r in free) >= 3
    # The mechanism: the learned axial gain turned positive (the prior's is -1 N/mm), in both
    # runs: the floor acts on the solve, not on what LML learns.
    assert g_free > 0.0 and g_floored > 0.0
    # With it: 20 of 20 on those seeds, so all four here.
    assert all(r.success for r in floored), [r.failure_reason for r in floored]
