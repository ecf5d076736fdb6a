"""The home as a reinforcement-learning environment; the agent is the smart home system.

- ``bayes_home.envs.functional``: the pure JAX API (``reset(key, params)``, ``step(key, state,
  action, params)``, gymnax style) for agents that never leave jit;
- ``bayes_home.envs.gym_env``: ``SmartHomeEnv``, a Gymnasium environment (one home);
- ``bayes_home.envs.vector``: ``SmartHomeVectorEnv``, many homes in one jitted, vmapped call;
- ``bayes_home.envs.household``: the household's occupants, trained once and frozen;
- ``bayes_home.envs.host``: a step's outcome fetched to NumPy in one transfer;
- ``bayes_home.envs.throughput``: steps per second of each, for ``bayes-home bench``.

Importing this package registers ``ENV_ID`` (``bayes_home/SmartHome-v0``) with Gymnasium:
``gymnasium.make(ENV_ID, occupants=("a", "b"), band=0.25, clothing_spread=0.1,
reward="imitation")`` and ``gymnasium.make_vec(ENV_ID, num_envs=64, ...)``. Without the import,
``gymnasium.make("bayes_home.envs:bayes_home/SmartHome-v0")`` imports it first.
"""

import gymnasium

from bayes_home.envs.functional import (
    NO_OCCUPANT_ACTION_YET,
    OBSERVATION_FIELDS,
    RESET_INFO_NAMES,
    REWARDS,
    EnvParams,
    EnvState,
    FunctionalEnv,
    make_functional_env,
)
from bayes_home.envs.gym_env import SmartHomeEnv
from bayes_home.envs.household import build_household, household, household_config
from bayes_home.envs.throughput import environment_throughput
from bayes_home.envs.vector import AUTORESET_MODES, SmartHomeVectorEnv

__all__ = [
    "AUTORESET_MODES",
    "ENV_ID",
    "NO_OCCUPANT_ACTION_YET",
    "OBSERVATION_FIELDS",
    "RESET_INFO_NAMES",
    "REWARDS",
    "EnvParams",
    "EnvState",
    "FunctionalEnv",
    "SmartHomeEnv",
    "SmartHomeVectorEnv",
    "build_household",
    "environment_throughput",
    "household",
    "household_config",
    "make_functional_env",
]

ENV_ID = "bayes_home/SmartHome-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="bayes_home.envs.gym_env:SmartHomeEnv",
        vector_entry_point="bayes_home.envs.vector:SmartHomeVectorEnv",
    )
