"""One trial end to end in the simulated cell, and the vision source's timing."""

import numpy as np
import pytest

from vfal.runtime import TruthPlusNoiseVision, run_trial
from vfal.scenario import load_scenario, scenario_from_dict
from vfal.spatial import Pose


def test_vfal_inserts_into_the_fixed_base_and_metrics_add_up() -> None:
    r = run_trial(load_scenario("fixed"), "vfal", seed=0)
    assert r.approached and r.success and r.failure_reason is None
    assert r.fins_outside <= 1
    assert r.wrench_mse is not None and r.force_mse is not None and r.torque_mse is not None
    # The paper's columns: force + torque = full wrench (same cycles, same mask).
    assert r.wrench_mse == pytest.approx(r.force_mse + r.torque_mse, rel=1e-12)
    line = r.to_json()
    for key in ("method", "scenario", "seed", "lambda", "approached", "inserted", "success"):
        assert key in line


def test_same_seed_same_result() -> None:
    a = run_trial(load_scenario("fixed"), "admittance", seed=3).to_json()
    b = run_trial(load_scenario("fixed"), "admittance", seed=3).to_json()
    a.pop("wall_s")
    b.pop("wall_s")
    assert a == b


class StillHole:
    def __init__(self) -> None:
        self.t = 0.0

    def hole_pose(self) -> Pose:
        return Pose(np.array([0.6, 0.0, 0.1]), np.diag([1.0, -1.0, -1.0]))


def test_vision_rate_latency_noise_and_occlusion() -> None:
    scn = scenario_from_dict(
        {
            "name": "v",
            "vision": {"latency_s": 0.08, "position_noise_mm": 1.0, "dropout_probability": 0.0},
            "occlusions": [{"start_s": 1.0, "duration_s": 0.5}],
        }
    )
    src = TruthPlusNoiseVision(scn, StillHole(), np.random.default_rng(0))
    got = []
    for k in range(round(2.0 / 0.008)):
        now = k * 0.008
        for o in src.poll(now):
            # Delivered at (capture + latency), rounded up to the next 8 ms control cycle.
            assert now - o.available_time_s < 0.008 + 1e-9
            assert o.available_time_s == pytest.approx(o.capture_time_s + 0.08)
            got.append(o)
    caps = np.array([o.capture_time_s for o in got])
    # 20 Hz captured at the first 8 ms cycle at or after each 50 ms tick.
    assert np.all(np.diff(caps) > 0.04) and np.all(np.diff(caps) < 0.06)
    lost = [o for o in got if o.lost]
    assert lost and all(1.0 <= o.capture_time_s < 1.5 for o in lost)
    err = np.array([o.T_base_hole.position_m - [0.6, 0.0, 0.1] for o in got if not o.lost])
    # 1 mm per-axis std, ~30 samples: the sample std within 40% of it.
    assert 0.6e-3 < err.std() < 1.4e-3


def test_unknown_estimator_is_refused_before_running() -> None:
    with pytest.raises(ValueError, match="unknown estimator 'magic'"):
        run_trial(load_scenario("fixed"), "vfal", seed=0, estimator="magic")


@pytest.mark.slow
@pytest.mark.render
def test_vfal_inserts_with_the_cad_estimator_in_the_loop() -> None:
    r = run_trial(load_scenario("fixed"), "vfal", seed=0, estimator="cad")
    assert r.success
