"""The home as a Gymnasium environment: ``gymnasium.make("bayes_home/SmartHome-v0", ...)``.

One environment is one home; the agent is its smart home system. It runs the jitted functional
environment (``bayes_home.envs.functional``) one step per call. Seeding: ``reset(seed=s)`` seeds
the environment's NumPy generator, which gives the JAX key of the episode; every later step and
every ``reset()`` without a seed splits that key, so a seeded reset fixes everything after it.
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium
import jax
import numpy as np

from bayes_home.envs.functional import EnvState, make_functional_env
from bayes_home.envs.host import host_layout, pack
from bayes_home.envs.household import build_household

__all__ = ["SmartHomeEnv", "key_from_generator"]


def key_from_generator(generator: np.random.Generator) -> jax.Array:
    """A JAX key drawn from a seeded NumPy generator (how a Gymnasium seed becomes a JAX key)."""
    return jax.random.key(int(generator.integers(0, 2**31 - 1)))


@functools.cache
def _compiled_calls(reset, reset_occupant, step_env, reset_info):
    """The jitted ``start(key, params, occupant=None) -> (key, observation, state, info)`` and
    ``step(key, state, action, params) -> (key, state, packed outcome)`` of an environment's
    functions: one pair per configuration (``make_functional_env`` gives the same functions), so
    a second environment of a configuration compiles nothing."""

    def start(key, params, occupant=None):
        key, key_reset = jax.random.split(key)
        if occupant is None:  # one drawn uniformly
            observation, state = reset(key_reset, params)
        else:
            observation, state = reset_occupant(key_reset, params, occupant)
        return key, observation, state, reset_info(state)

    def step(key, state, action, params):
        key, key_step = jax.random.split(key)
        observation, state, reward, terminated, truncated, info = step_env(
            key_step, state, action, params
        )
        return key, state, pack(observation, reward, terminated, truncated, info)

    return jax.jit(start), jax.jit(step)


class SmartHomeEnv(gymnasium.Env):
    """A home with one occupant of a household at a time; the agent is its SHS.

    Observation ``MultiDiscrete([3, nT, nH, 7])``: activity, T grid index, H grid index, what the
    occupant did last (``OCCUPANT_ACTIONS`` index, 6 at the episode's start); never who is home.
    Action ``Discrete(5)``: incT, decT, incH, decH, none, applied before the occupant acts, or
    with ``shadow=True`` scored and not applied (how the paper's SHSs train).
    Reward ``reward="imitation"`` (the paper's SHS reward: 0 when the agent pressed what the
    occupant pressed, else −1) or ``"occupant"`` (the occupant's own reward). ``info`` holds the
    true occupant index and clothing level (for scoring), both rewards and the TH in °C / %RH.
    An episode terminates when the occupant has done all three activities and is truncated by
    the home's timer (140 steps). ``reset(options={"occupant": i})`` puts occupant ``i`` (index
    or name) at home; otherwise one is drawn uniformly at every reset.

    The household: the keyword arguments of ``bayes_home.envs.household.build_household``
    (``occupants``, ``band``, ``clothing_spread``, ``training_episodes``, ``occupant_seed``,
    ``occupants_file``, or ``trained`` occupants as they are).
    """

    metadata = {"render_modes": []}

    def __init__(self, reward: str = "imitation", shadow: bool = False, **household):
        self.household = build_household(**household)
        self.reward_kind = reward
        self.functional = make_functional_env(self.household, reward, shadow)
        self.params = self.functional.default_params
        self.action_space = self.functional.action_space()
        self.observation_space = self.functional.observation_space()
        self.occupant_names = self.household.names
        functional = self.functional
        self._start, self._step = _compiled_calls(
            functional.reset, functional.reset_occupant, functional.step_env, functional.reset_info
        )
        self._layout = host_layout(functional)
        self._key: jax.Array | None = None
        self._state: EnvState | None = None

    def _occupant_index(self, occupant) -> int:
        if isinstance(occupant, str) and occupant in self.occupant_names:
            return self.occupant_names.index(occupant)
        index = isinstance(occupant, int | np.integer) and not isinstance(occupant, bool)
        if index and 0 <= occupant < len(self.occupant_names):
            return int(occupant)
        raise ValueError(
            f"options['occupant'] = {occupant!r} is not allowed: an occupant of the household, "
            f"by name {list(self.occupant_names)} or index 0 … {len(self.occupant_names) - 1}"
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None or self._key is None:
            self._key = key_from_generator(self.np_random)
        options = {} if options is None else options
        unknown = sorted(set(options) - {"occupant"})
        if unknown:
            raise ValueError(f"options: unknown key(s) {unknown}; allowed: ['occupant']")
        who = () if "occupant" not in options else (self._occupant_index(options["occupant"]),)
        self._key, observation, self._state, info = self._start(self._key, self.params, *who)
        info = {name: value.item() for name, value in jax.device_get(info).items()}
        return np.array(observation), info

    def step(self, action):
        if self._state is None:
            raise RuntimeError("step() before reset(): call reset() to start an episode")
        if not self.action_space.contains(action):
            raise ValueError(
                f"action = {action!r} is not allowed: 0 … 4 (incT, decT, incH, decH, none)"
            )
        self._key, self._state, packed = self._step(
            self._key, self._state, int(action), self.params
        )  # a Python int whatever the caller's integer type: one compilation
        observation, reward, terminated, truncated, info = self._layout.unpack(np.asarray(packed))
        info = {name: value.item() for name, value in info.items()}
        return observation, float(reward), bool(terminated), bool(truncated), info
