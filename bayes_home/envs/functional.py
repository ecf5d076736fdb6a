"""The home as a functional JAX environment for reinforcement-learning agents (gymnax style).

The agent is the smart home system (SHS). ``reset(key, params) -> (observation, state)`` and
``step(key, state, action, params) -> (observation, state, reward, done, info)`` are pure, so an
agent jits, scans and vmaps them (PureJaxRL's way): ``jax.vmap`` over keys and states runs many
homes, ``jax.vmap`` over ``params`` many households. ``step`` resets a finished home in the same
step (the observation and state it returns are then the next episode's); ``step_env`` is the step
without that reset, as the Gymnasium environments call it.

What the agent observes is what an SHS may (SPEC §4): the activity, the TH grid indices and what
the occupant did last (``OBSERVATION_FIELDS``); never who is home. Its actions are the SHS's five
(``SHS_ACTIONS``: incT, decT, incH, decH, none). Its reward is one of ``REWARDS``: the paper's
imitation reward (0 when it pressed what the occupant pressed, or ``none`` when the occupant did
not set TH, else −1; the home's ``StepRecord.shs_reward``) or the occupant's own reward.
Who is home is drawn uniformly from the household at every reset and reported only in ``info``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import NamedTuple

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.config import ACTIVITY_LENGTH, N_ACTIVITIES, HomeConfig, TrainingConfig
from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS, HomeParams, HomeState, make_home
from bayes_home.occupants import TrainedOccupants

__all__ = [
    "NO_OCCUPANT_ACTION_YET",
    "OBSERVATION_FIELDS",
    "RESET_INFO_NAMES",
    "REWARDS",
    "EnvParams",
    "EnvState",
    "FunctionalEnv",
    "make_functional_env",
    "observation_space",
]

OBSERVATION_FIELDS = ("activity", "temperature_index", "humidity_index", "last_occupant_action")
# ``last_occupant_action`` indexes OCCUPANT_ACTIONS; at an episode's start the occupant has done
# nothing yet, which is this extra value.
NO_OCCUPANT_ACTION_YET = len(OCCUPANT_ACTIONS)
REWARDS = ("imitation", "occupant")  # the SHS's imitation reward (SPEC §4) or the occupant's
# The info of a reset; a step's info has these and the occupant's action and both rewards.
RESET_INFO_NAMES = ("occupant", "clothing", "temperature", "humidity")


class EnvParams(NamedTuple):
    """The household: its frozen occupants (schedules, comfort tables, Q-tables)."""

    home: HomeParams


class EnvState(NamedTuple):
    """One home during an episode: the home's state and the occupant's last primitive."""

    home: HomeState
    last_occupant_action: jax.Array  # int32, index into OCCUPANT_ACTIONS or NO_OCCUPANT_ACTION_YET


class FunctionalEnv(NamedTuple):
    """The environment's pure functions and what an agent needs to size itself."""

    # (key, params) -> (observation (4,) int32, state): the occupant drawn uniformly
    reset: Callable[..., tuple[jax.Array, EnvState]]
    # (key, params, occupant) -> (observation, state) with ``occupant`` (an index) home
    reset_occupant: Callable[..., tuple[jax.Array, EnvState]]
    # (key, state, action, params) -> (observation, state, reward, done, info), reset when done
    step: Callable[..., tuple]
    # (key, state, action, params) -> (observation, state, reward, terminated, truncated, info)
    step_env: Callable[..., tuple]
    reset_info: Callable[[EnvState], dict]  # (state after a reset) -> the reset's info
    default_params: EnvParams
    action_space: Callable[..., gymnasium.spaces.Discrete]  # (params=None) -> Discrete(5)
    observation_space: Callable[..., gymnasium.spaces.MultiDiscrete]  # (params=None) -> space


def observation_space(home: HomeConfig) -> gymnasium.spaces.MultiDiscrete:
    """The observation's space: activity, T index, H index, the occupant's last action."""
    grid = home.grid
    sizes = [N_ACTIVITIES, grid.n_temperatures, grid.n_humidities, NO_OCCUPANT_ACTION_YET + 1]
    return gymnasium.spaces.MultiDiscrete(sizes, dtype=np.int32)


def _observation(state: EnvState) -> jax.Array:
    home = state.home
    fields = (home.activity, home.temperature_index, home.humidity_index)
    return jnp.stack([*fields, state.last_occupant_action]).astype(jnp.int32)


def _reset_info(home: HomeConfig, state: EnvState) -> dict[str, jax.Array]:
    """At an episode's start: who is home and dressed how (ground truth, for scoring only: never
    part of the observation), and the TH in °C and %RH."""
    grid, home_state = home.grid, state.home
    values = (
        home_state.occupant,
        home_state.clothing,
        jnp.asarray(grid.temperatures, jnp.float32)[home_state.temperature_index],
        jnp.asarray(grid.humidities, jnp.float32)[home_state.humidity_index],
    )
    return dict(zip(RESET_INFO_NAMES, values, strict=True))


class _EnvFunctions(NamedTuple):
    """``FunctionalEnv``'s functions, built once per configuration (``_env_functions``)."""

    reset: Callable[..., tuple[jax.Array, EnvState]]
    reset_occupant: Callable[..., tuple[jax.Array, EnvState]]
    step: Callable[..., tuple]
    step_env: Callable[..., tuple]
    reset_info: Callable[[EnvState], dict]


@functools.cache
def _env_functions(
    home_config: HomeConfig, training: TrainingConfig, n_occupants: int, reward: str
) -> _EnvFunctions:
    """The environment's pure functions for a configuration: the same function objects for
    every household of that configuration (its occupants are ``params``), so code that jits
    them (the Gymnasium environments) compiles once per configuration, not per environment."""
    home = make_home(home_config, training)

    def reset_occupant(key, params: EnvParams, occupant):
        _, home_state = home.reset(key, params.home, occupant)
        state = EnvState(home_state, jnp.int32(NO_OCCUPANT_ACTION_YET))
        return _observation(state), state

    def reset(key, params: EnvParams):
        key_who, key_home = jax.random.split(key)
        return reset_occupant(key_home, params, jax.random.randint(key_who, (), 0, n_occupants))

    def step_env(key, state: EnvState, action, params: EnvParams):
        _, home_state, _, done, record = home.step(key, state.home, action, params.home)
        terminated = jnp.all(home_state.progress >= ACTIVITY_LENGTH)
        next_state = EnvState(home_state, record.occupant_action)
        info = {  # ground truth for scoring, and the TH the occupant acted at (°C, %RH)
            "occupant": record.occupant,
            "clothing": record.clothing,
            "temperature": record.temperature,
            "humidity": record.humidity,
            "occupant_action": record.occupant_action,
            "occupant_reward": record.reward,
            "imitation_reward": record.shs_reward,
        }
        chosen = record.shs_reward if reward == "imitation" else record.reward
        return _observation(next_state), next_state, chosen, terminated, done & ~terminated, info

    def step(key, state: EnvState, action, params: EnvParams):
        key_step, key_reset = jax.random.split(key)
        observation, state, chosen, terminated, truncated, info = step_env(
            key_step, state, action, params
        )
        done = terminated | truncated
        reset_observation, reset_state = reset(key_reset, params)
        info |= {"terminated": terminated, "truncated": truncated, "final_observation": observation}
        state = jax.tree.map(lambda new, old: jnp.where(done, new, old), reset_state, state)
        return jnp.where(done, reset_observation, observation), state, chosen, done, info

    return _EnvFunctions(
        reset, reset_occupant, step, step_env, functools.partial(_reset_info, home_config)
    )


def make_functional_env(
    occupants: TrainedOccupants, reward: str = "imitation", shadow: bool = False
) -> FunctionalEnv:
    """The functional environment of a household of frozen occupants, rewarded by ``reward``
    (one of ``REWARDS``). With ``shadow`` the agent's actions are scored, not applied (SPEC §4:
    how the paper's SHSs train). ``default_params`` holds these occupants; params of another
    household trained with the same configuration fit too."""
    if reward not in REWARDS:
        raise ValueError(f"reward = {reward!r} is not allowed: one of {list(REWARDS)}")
    if not isinstance(shadow, bool):
        raise ValueError(f"shadow = {shadow!r} is not allowed: True or False")
    config = occupants.config
    home_config = dataclasses.replace(config.home, shs_applied=not shadow)
    functions = _env_functions(home_config, config.training, len(config.occupants), reward)
    return FunctionalEnv(
        **functions._asdict(),
        default_params=EnvParams(occupants.params()),
        action_space=lambda params=None: gymnasium.spaces.Discrete(len(SHS_ACTIONS)),
        observation_space=lambda params=None: observation_space(home_config),
    )
