"""The Gymnasium environment: the API's contract, determinism, the action's frames, and that
the paper's methods as reference policies reach the outcomes of ``vfal run``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vfal.envs
from vfal.envs import ACTION_SCALE, ENV_ID, MovableHoleInsertionEnv, reference_policy
from vfal.runtime import run_trial
from vfal.scenario import builtin_names, load_scenario
from vfal.spatial import Pose
from vfal.spatial.pose import pose_error


@pytest.mark.parametrize("name", builtin_names())
def test_check_env_passes_on_every_builtin_scenario(name: str) -> None:
    env = gym.make(ENV_ID, scenario=name)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_make_through_the_module_path_registers_it() -> None:
    env = gym.make("vfal.envs:" + ENV_ID, scenario="fixed")
    assert isinstance(env.unwrapped, MovableHoleInsertionEnv)
    assert vfal.envs.ENV_ID in gym.registry


def _rollout(seed: int, n: int) -> list[np.ndarray]:
    env = MovableHoleInsertionEnv("3d")
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [np.concatenate([np.ravel(v) for v in obs.values()])]
    for _ in range(n):
        obs, *_ = env.step(0.05 * env.action_space.sample())
        out.append(np.concatenate([np.ravel(v) for v in obs.values()]))
    return out


def test_same_seed_same_episode_to_the_last_bit() -> None:
    a, b = _rollout(3, 60), _rollout(3, 60)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    c = _rollout(4, 60)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_observation_carries_no_truth_and_info_names_it() -> None:
    env = MovableHoleInsertionEnv("1d")
    obs, info = env.reset(seed=0)
    assert not any(k.startswith("truth") for k in obs)
    truth = {k for k in info if k.startswith("truth_")}
    assert {"truth_hole_pose", "truth_fins_outside", "truth_depth_m"} <= truth


def test_action_round_trip_and_frames() -> None:
    env = MovableHoleInsertionEnv("1d")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-1, 1, 12)
        T, tw = env.command_from_action(a)
        back = env.action_from_command(T, tw)
        # Roundoff of one composition and one log map on mm-scale increments.
        np.testing.assert_allclose(back, a, atol=1e-9)
    # A pure +z increment of the task frame moves the target along the hole's axis (+z in).
    a = np.zeros(12)
    a[2] = 1.0
    T0 = env._target
    T, _ = env.command_from_action(a)
    dp = T.position_m - T0.position_m
    np.testing.assert_allclose(dp, env.T_base_task.rotation[:, 2] * ACTION_SCALE[2], atol=1e-15)


def test_bad_actions_are_refused_or_clipped_never_commanded() -> None:
    env = MovableHoleInsertionEnv("fixed")
    env.reset(seed=0)
    before = env._target
    for bad in (np.full(12, np.nan), np.ones(11), np.array([np.inf] + [0.0] * 11)):
        with pytest.raises(ValueError, match="12 finite"):
            env.step(bad)
    assert env._target is before
    env.step(np.full(12, 50.0))  # clipped to the box: at most one ACTION_SCALE step
    err = pose_error(env._target, before)
    assert np.all(np.abs(env.T_base_task.rotation.T @ err[:3]) <= ACTION_SCALE[:3] + 1e-15)


def test_hold_periods_apply_the_action_for_k_periods() -> None:
    env = MovableHoleInsertionEnv("fixed", hold_periods=3)
    obs0, _ = env.reset(seed=0)
    a = np.zeros(12)
    a[2] = -0.1  # up, away from the hole
    obs1, *_ = env.step(a)
    assert obs1["time_s"][0] - obs0["time_s"][0] == pytest.approx(3 * env.period_s)
    T0 = Pose(obs0["target_pose"][:3], obs0["target_pose"][3:].reshape(3, 3))
    dz = (obs1["target_pose"][:3] - T0.position_m) @ env.T_base_task.rotation[:, 2]
    assert dz == pytest.approx(-0.3 * ACTION_SCALE[2], rel=1e-9)
    with pytest.raises(ValueError, match="hold_periods"):
        MovableHoleInsertionEnv("fixed", hold_periods=0)


def test_async_vector_env_runs_four_environments() -> None:
    envs = gym.vector.AsyncVectorEnv(
        [lambda s=s: gym.make(ENV_ID, scenario="1d") for s in range(4)]
    )
    try:
        obs, _ = envs.reset(seed=[0, 1, 2, 3])
        assert obs["tool_pose"].shape == (4, 12)
        for _ in range(5):
            obs, r, term, _, _ = envs.step(np.zeros((4, 12)))
        assert r.shape == (4,) and not term.any()
        # Seeded per sub-environment: different worlds, different wrench readings.
        assert len({tuple(w) for w in obs["wrench"]}) == 4
    finally:
        envs.close()


def _episode(method: str, scenario: str, seed: int) -> dict[str, object]:
    env = MovableHoleInsertionEnv(scenario)
    policy = reference_policy(method, env)
    obs, info = env.reset(seed=seed)
    policy.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            return info


@pytest.mark.parametrize("scenario", ["1d", "3d"])
@pytest.mark.parametrize("seed", range(10))
def test_vfal_reference_policy_reaches_vfal_runs_outcome(scenario: str, seed: int) -> None:
    run = run_trial(load_scenario(scenario), "vfal", seed)
    info = _episode("vfal", scenario, seed)
    assert info["success"] == run.success


@pytest.mark.parametrize("method", ["admittance", "vision"])
@pytest.mark.parametrize("scenario, seed", [("1d", 0), ("3d", 0), ("3d", 1)])
def test_baseline_reference_policies_reach_their_runs_outcome(
    method: str, scenario: str, seed: int
) -> None:
    run = run_trial(load_scenario(scenario), method, seed)
    info = _episode(method, scenario, seed)
    assert info["success"] == run.success
    if not run.success and run.failure_reason == "ejected":
        assert info["failure_reason"] == "ejected"
