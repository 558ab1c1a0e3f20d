"""Gymnasium environments of the simulated cell (needs the ``gym`` extra: gymnasium).

Importing this package registers ``vfal/MovableHoleInsertion-v0``::

    import gymnasium as gym
    import vfal.envs

    env = gym.make("vfal/MovableHoleInsertion-v0", scenario="3d")

(or ``gym.make("vfal.envs:vfal/MovableHoleInsertion-v0", ...)``, which imports it). See
docs/gym.md for the spaces, the reward and the reference policies.
"""

from gymnasium.envs.registration import register, registry

from vfal.envs.insertion import (
    ACTION_SCALE,
    ENV_ID,
    MovableHoleInsertionEnv,
    RewardConfig,
    observed_wrench,
    pose_from12,
)
from vfal.envs.policies import ReferencePolicy, reference_policy

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="vfal.envs.insertion:MovableHoleInsertionEnv")

__all__ = [
    "ACTION_SCALE",
    "ENV_ID",
    "MovableHoleInsertionEnv",
    "ReferencePolicy",
    "RewardConfig",
    "observed_wrench",
    "pose_from12",
    "reference_policy",
]
