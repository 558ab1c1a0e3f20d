"""Speed of the Gymnasium environment against the bare trial loop.

    python benchmarks/gym_env.py --json

Prints one JSON object:
* ``loop_periods_per_s``: control periods per wall second of the bare trial loop
  (:class:`vfal.runtime.ControlLoop` driving VFAL through the safety layer on the simulated
  cell, as ``run_trial`` does, the cell built once and reset per seed);
* ``env_policy_steps_per_s``: environment steps per second with the VFAL reference policy on
  the same seeds and as many periods (the same work plus the environment's observation,
  action and reward, and the policy's rebuilding of the controller's inputs);
* ``overhead_ratio``: wall time per period of the second over the first (the environment's
  cost; same run, interleaved);
* ``env_steps_per_s``: steps per second with a fixed action (no policy), one core;
* ``vector2_steps_per_s``: sub-environment steps per second of a 2-process
  ``AsyncVectorEnv`` with fixed actions (both cores);
* ``vector2_hold5_periods_per_s``: control periods per second of the same with
  ``hold_periods=5`` (five periods per step and inter-process round trip).

Machines here are shared and noisy: each figure is the best of ``--repeats`` rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np

from vfal.control import VFALController, method_config
from vfal.envs import ENV_ID, MovableHoleInsertionEnv, reference_policy
from vfal.runtime import ControlLoop
from vfal.runtime.trial import SIM_SAFETY, make_vision
from vfal.safety import SafetyLayer
from vfal.scenario import load_scenario
from vfal.sim.cell import SimCell


def episode_lengths(env: MovableHoleInsertionEnv, seeds: range) -> list[int]:
    """Periods of each seed's episode under the VFAL reference policy."""
    policy = reference_policy("vfal", env)
    out = []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        policy.reset()
        n = 0
        while True:
            obs, _, term, trunc, _ = env.step(policy(obs))
            n += 1
            if term or trunc:
                break
        out.append(n)
    return out


def bare(cell: SimCell, seeds: range, lengths: list[int]) -> float:
    """Periods per second of the runtime's own loop for the same seeds and period counts."""
    cfg = method_config("vfal")
    fins = cell.scenario.nut.fins
    cfg = cfg.model_copy(
        update={"fin_peaks": cfg.fin_peaks.model_copy(update={"expected_peaks": fins})}
    )
    periods = wall = 0.0
    for s, n in zip(seeds, lengths, strict=True):
        t0 = time.perf_counter()
        cell.reset(s)
        safety = SafetyLayer(cell.robot, SIM_SAFETY, wrench_source=cell.ft, clock=cell)
        assert safety.wrench_source is not None
        loop = ControlLoop(
            safety,
            safety.wrench_source,
            make_vision(cell, cell.scenario.vision.estimator),
            cell,
            VFALController(cfg),
            cell.robot.control_period_s,
        )
        for _ in range(n):
            loop.cycle()
        wall += time.perf_counter() - t0
        periods += n
    return periods / wall


def with_policy(env: MovableHoleInsertionEnv, seeds: range) -> float:
    policy = reference_policy("vfal", env)
    steps = wall = 0.0
    for s in seeds:
        t0 = time.perf_counter()
        obs, _ = env.reset(seed=s)
        policy.reset()
        while True:
            obs, _, term, trunc, _ = env.step(policy(obs))
            steps += 1
            if term or trunc:
                break
        wall += time.perf_counter() - t0
    return steps / wall


def fixed_action(env: MovableHoleInsertionEnv, n: int) -> float:
    env.reset(seed=0)
    a = np.zeros(12)
    a[2] = 0.02  # a slow push along the hole's axis
    t0 = time.perf_counter()
    for _ in range(n):
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t0)


def vector(scenario: str, n: int, workers: int = 2, hold: int = 1) -> float:
    """Control periods per second over all sub-environments (``hold`` periods per step)."""
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make(ENV_ID, scenario=scenario, hold_periods=hold) for _ in range(workers)]
    )
    try:
        envs.reset(seed=list(range(workers)))
        a = np.zeros((workers, 12))
        a[:, 2] = 0.02
        envs.step(a)  # warm the pipes
        t0 = time.perf_counter()
        for _ in range(n):
            envs.step(a)
        return workers * n * hold / (time.perf_counter() - t0)
    finally:
        envs.close()


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--scenario", default="1d")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-vector", action="store_true")
    args = ap.parse_args()
    seeds = range(args.seeds)
    env = MovableHoleInsertionEnv(args.scenario)
    cell = SimCell(load_scenario(args.scenario), 0)
    lengths = episode_lengths(env, seeds)
    best: dict[str, float] = {}
    for _ in range(args.repeats):
        b = bare(cell, seeds, lengths)
        p = with_policy(env, seeds)
        f = fixed_action(env, 1000)
        rates = (("loop_periods_per_s", b), ("env_policy_steps_per_s", p), ("env_steps_per_s", f))
        for k, v in rates:
            best[k] = max(best.get(k, 0.0), v)
        best["overhead_ratio"] = min(best.get("overhead_ratio", np.inf), b / p)
    if not args.no_vector:
        best["vector2_steps_per_s"] = max(vector(args.scenario, 500) for _ in range(args.repeats))
        best["vector2_hold5_periods_per_s"] = max(
            vector(args.scenario, 100, hold=5) for _ in range(args.repeats)
        )
    if args.json:
        print(json.dumps(best))
    else:
        for k, v in best.items():
            print(f"{k:<24} {v:.3f}")


if __name__ == "__main__":
    main()
