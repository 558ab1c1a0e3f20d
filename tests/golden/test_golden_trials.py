"""Golden trials: a handful of fixed trials whose outcome, failure reason, wrench MSE and
duration are stored (golden_trials.json), so that any change to the world, from the code or
from an engine release, fails here first instead of surprising a table.

Regenerate after an intended change of the world (and say why in the commit):

    VFAL_WRITE_GOLDEN=1 .venv/bin/python -m pytest tests/golden -p no:xdist
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from vfal.runtime import run_trial
from vfal.scenario import load_scenario

GOLDEN = Path(__file__).with_name("golden_trials.json")
TRIALS = [
    (method, scenario, seed)
    for scenario in ("1d", "3d")
    for method in ("vfal", "admittance", "vision")
    for seed in (0, 1)
]
# Relative tolerance on the wrench MSE: a trial is a deterministic function of its seed, and
# MuJoCo 4.1.0 and 4.2.0 give it to the last bit; 1e-6 leaves room only for a last-bit change of
# a BLAS kernel on another CPU, while any change to the model moves a trial's MSE by far more
# (the bore drag's move from an actuator to a friction constraint changed it by percents).
RTOL_MSE = 1e-6


def _trial(method: str, scenario: str, seed: int) -> dict[str, object]:
    r = run_trial(load_scenario(scenario), method, seed).to_json()
    return {k: r[k] for k in ("success", "failure_reason", "wrench_mse", "duration_s")}


@pytest.mark.skipif(not os.environ.get("VFAL_WRITE_GOLDEN"), reason="only to regenerate")
def test_write_golden() -> None:
    out = {f"{m}/{s}/{seed}": _trial(m, s, seed) for m, s, seed in TRIALS}
    GOLDEN.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


@pytest.mark.parametrize("method, scenario, seed", TRIALS)
def test_trial_matches_its_golden_record(method: str, scenario: str, seed: int) -> None:
    want = json.loads(GOLDEN.read_text())[f"{method}/{scenario}/{seed}"]
    got = _trial(method, scenario, seed)
    assert got["success"] == want["success"]
    assert got["failure_reason"] == want["failure_reason"]
    assert got["duration_s"] == pytest.approx(want["duration_s"], abs=1e-9)  # whole periods
    if want["wrench_mse"] is None:
        assert got["wrench_mse"] is None
    else:
        assert got["wrench_mse"] == pytest.approx(want["wrench_mse"], rel=RTOL_MSE)
