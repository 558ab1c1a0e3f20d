"""Speed of the Gymnasium environment against the bare trial loop.

    python benchmarks/gym_env.py --json

Prints one JSON object:
* ``trial_periods_per_s``: control periods per wall second of ``run_trial`` (VFAL, the bare
  loop: cell, safety layer, vision source and controller, no environment);
* ``env_policy_steps_per_s``: environment steps per second with the VFAL reference policy on
  the same seeds (the same work plus the environment's observation, action and reward);
* ``overhead_ratio``: wall time per period of the second over the first (the environment's
  cost, same run, interleaved);
* ``env_steps_per_s``: steps per second with a fixed action (no policy), one core;
* ``vector2_steps_per_s``: sub-environment steps per second of a 2-process
  ``AsyncVectorEnv`` with fixed actions (both cores).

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

from vfal.envs import ENV_ID, MovableHoleInsertionEnv, reference_policy
from vfal.runtime import run_trial
from vfal.scenario import load_scenario


def bare(scenario: str, seeds: range) -> float:
    scn = load_scenario(scenario)
    periods = wall = 0.0
    for s in seeds:
        t0 = time.perf_counter()
        r = run_trial(scn, "vfal", s)
        wall += time.perf_counter() - t0
        periods += round(r.duration_s / scn.controller.control_period_s)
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


def vector(scenario: str, n: int, workers: int = 2) -> float:
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make(ENV_ID, scenario=scenario) for _ in range(workers)]
    )
    try:
        envs.reset(seed=list(range(workers)))
        a = np.zeros((workers, 12))
        a[:, 2] = 0.02
        envs.step(a)  # warm the pipes
        t0 = time.perf_counter()
        for _ in range(n):
            envs.step(a)
        return workers * n / (time.perf_counter() - t0)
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
    best: dict[str, float] = {}
    for _ in range(args.repeats):
        b = bare(args.scenario, seeds)
        p = with_policy(env, seeds)
        f = fixed_action(env, 1000)
        for k, v in (
            ("trial_periods_per_s", b),
            ("env_policy_steps_per_s", p),
            ("env_steps_per_s", f),
        ):
            best[k] = max(best.get(k, 0.0), v)
        ratio = b / p
        best["overhead_ratio"] = min(best.get("overhead_ratio", np.inf), ratio)
    if not args.no_vector:
        best["vector2_steps_per_s"] = max(vector(args.scenario, 500) for _ in range(args.repeats))
    if args.json:
        print(json.dumps(best))
    else:
        for k, v in best.items():
            print(f"{k:<24} {v:.3f}")


if __name__ == "__main__":
    main()
