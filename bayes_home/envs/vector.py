"""Many homes as one Gymnasium vector environment, backed by the jitted, vmapped functional home.

``gymnasium.make_vec("bayes_home/SmartHome-v0", num_envs=N, ...)`` builds it (or construct
``SmartHomeVectorEnv`` directly). Each step is one compiled call for all N homes. Autoreset
follows Gymnasium ≥ 1.0 (``metadata["autoreset_mode"]``): ``NEXT_STEP`` (the default: the step
after a home's episode ends resets it, ignoring its action, with reward 0) or ``SAME_STEP``
(a home is reset in the step that ends its episode; ``info["final_obs"]`` and
``info["final_info"]`` hold that step's observation and info). Home i seeded with ``seed + i``
behaves exactly as a ``SmartHomeEnv`` reset with that seed (and without one after each episode).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any, NamedTuple

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from bayes_home.envs.functional import (
    RESET_INFO_NAMES,
    EnvState,
    make_functional_env,
)
from bayes_home.envs.gym_env import key_from_generator
from bayes_home.envs.host import host_layout, pack
from bayes_home.envs.household import build_household

__all__ = ["AUTORESET_MODES", "SmartHomeVectorEnv", "VectorStep"]

AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def _select(flag, when_true, when_false):
    """Per home: ``when_true`` where ``flag``, else ``when_false`` (pytrees of one structure)."""
    return jax.tree.map(lambda a, b: jnp.where(flag, a, b), when_true, when_false)


class VectorStep(NamedTuple):
    """One home's step in the vector environment."""

    key: jax.Array  # the home's key after the step
    state: EnvState
    needs_reset: jax.Array  # bool, NEXT_STEP: the episode ended, the next step resets the home
    reset: jax.Array  # bool, the home was reset in this step
    observation: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    info: dict  # the step's info or, for a home just reset, the reset's
    final: tuple  # the (observation, info) of the step itself, before any reset (SAME_STEP)


def _make_step(reset_env, step_env, reset_info_of, mode: AutoresetMode):
    """One home's step with autoreset ``mode`` from the functional environment's ``reset``,
    ``step_env`` and ``reset_info``: ``(key, state, needs_reset, action, params) ->
    VectorStep``."""

    def step(key, state, needs_reset, action, params):
        key, key_step = jax.random.split(key)
        observation, stepped, reward, terminated, truncated, info = step_env(
            key_step, state, action, params
        )
        if mode == AutoresetMode.NEXT_STEP:  # a home that ended last step resets instead
            reset = needs_reset
            key_reset = key_step
        else:  # SAME_STEP: a home that ends now resets now, with the key its next reset() takes
            reset = terminated | truncated
            key_after, key_reset = jax.random.split(key)
            key = jnp.where(reset, key_after, key)
        reset_observation, reset_state = reset_env(key_reset, params)
        reset_info = reset_info_of(reset_state)
        final = (observation, info)
        info = {
            name: jnp.where(reset, reset_info.get(name, 0), value) for name, value in info.items()
        }
        state = _select(reset, reset_state, stepped)
        observation = jnp.where(reset, reset_observation, observation)
        if mode == AutoresetMode.NEXT_STEP:
            reward = jnp.where(reset, 0.0, reward)
            terminated, truncated = terminated & ~reset, truncated & ~reset
            needs_reset = terminated | truncated
        return VectorStep(
            key, state, needs_reset, reset, observation, reward, terminated, truncated, info, final
        )

    return step


@functools.cache
def _compiled_calls(reset, step_env, reset_info, mode: AutoresetMode):
    """The jitted ``reset_all(keys, params) -> (keys, states, observations, infos)`` and
    ``step_all(keys, states, needs_reset, actions, params) -> (keys, states, needs_reset, rows)``
    of an environment's functions and autoreset mode: one pair per configuration
    (``make_functional_env`` gives the same functions), so another vector environment of it
    compiles nothing."""

    def reset_all(keys, params):
        def reset_one(key):
            key, key_reset = jax.random.split(key)
            observation, state = reset(key_reset, params)
            return key, state, observation, reset_info(state)

        return jax.vmap(reset_one)(keys)

    step_each = jax.vmap(_make_step(reset, step_env, reset_info, mode), (0, 0, 0, 0, None))

    def step_all(keys, states, needs_reset, actions, params):
        """(keys, states, needs_reset, rows): per home the packed step, the packed final step
        (``bayes_home.envs.host``) and whether it was reset, fetched in one transfer."""
        out = step_each(keys, states, needs_reset, actions, params)
        final = pack(*out.final[:1], out.reward, out.terminated, out.truncated, out.final[1])
        now = pack(out.observation, out.reward, out.terminated, out.truncated, out.info)
        rows = jnp.concatenate([now, final, out.reset[:, None].astype(jnp.float32)], -1)
        return out.key, out.state, out.needs_reset, rows

    return jax.jit(reset_all), jax.jit(step_all)


class SmartHomeVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` homes of one household, stepped together; the agent is every home's SHS.

    Spaces, rewards, ``shadow``, info and the household's keyword arguments (``build_household``)
    are those of ``SmartHomeEnv``, batched: observations ``(num_envs, 4)`` int32, actions
    ``(num_envs,)`` in 0 … 4.
    """

    def __init__(
        self,
        num_envs: int = 1,
        reward: str = "imitation",
        shadow: bool = False,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **household,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} is not allowed: a whole number ≥ 1")
        allowed = {mode.value: mode for mode in AUTORESET_MODES} | {m: m for m in AUTORESET_MODES}
        if autoreset_mode not in allowed:
            raise ValueError(
                f"autoreset_mode = {autoreset_mode!r} is not allowed: one of "
                f"{[mode.value for mode in AUTORESET_MODES]} (AutoresetMode.NEXT_STEP, SAME_STEP)"
            )
        self.household = build_household(**household)
        self.num_envs = int(num_envs)
        self.autoreset_mode = allowed[autoreset_mode]
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": []}
        self.functional = make_functional_env(self.household, reward, shadow)
        self.params = self.functional.default_params
        self.occupant_names = self.household.names
        self.single_action_space = self.functional.action_space()
        self.single_observation_space = self.functional.observation_space()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        functional = self.functional
        self._reset_all, self._step_all = _compiled_calls(
            functional.reset, functional.step_env, functional.reset_info, self.autoreset_mode
        )
        self._layout = host_layout(functional)
        self._keys = self._states = self._needs_reset = None

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        """Reset every home; ``seed`` an int (home i gets ``seed + i``) or one seed per home."""
        if options:
            raise ValueError(f"options = {options!r} is not allowed: none (every home resets)")
        if seed is None:
            seeds = None
        elif isinstance(seed, int | np.integer):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"seed = {seed!r} is not allowed: one seed per home ({self.num_envs})"
                )
        if seeds is not None:
            super().reset(seed=seeds[0])
            generators = [np.random.default_rng(np.random.SeedSequence(s)) for s in seeds]
            self._keys = jnp.stack([key_from_generator(g) for g in generators])
        elif self._keys is None:
            self._keys = jnp.stack(
                [key_from_generator(self.np_random) for _ in range(self.num_envs)]
            )
        self._keys, self._states, observations, info = self._reset_all(self._keys, self.params)
        self._needs_reset = jnp.zeros(self.num_envs, bool)
        everyone = np.ones(self.num_envs, bool)
        return np.array(observations), self._host_info(jax.device_get(info), everyone, everyone)

    def step(self, actions):
        if self._states is None:
            raise RuntimeError("step() before reset(): call reset() to start the episodes")
        actions = np.asarray(actions)
        if not self.action_space.contains(actions.astype(self.action_space.dtype, copy=False)) or (
            actions.shape != (self.num_envs,) or not np.issubdtype(actions.dtype, np.integer)
        ):
            raise ValueError(
                f"actions = {actions!r} is not allowed: {self.num_envs} whole numbers in 0 … 4 "
                "(incT, decT, incH, decH, none), one per home"
            )
        self._keys, self._states, self._needs_reset, rows = self._step_all(
            self._keys, self._states, self._needs_reset, actions, self.params
        )
        rows, width = np.asarray(rows), self._layout.width
        observations, rewards, terminated, truncated, info = self._layout.unpack(rows[:, :width])
        reset = rows[:, -1].astype(bool)
        everyone = np.ones(self.num_envs, bool)
        info = self._host_info(info, everyone, ~reset)
        ended = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            final_observations, *_, final_info = self._layout.unpack(rows[:, width : 2 * width])
            final = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended):
                final[i] = final_observations[i]
            info |= {"final_obs": final, "_final_obs": ended.copy()}
            info |= {"final_info": self._host_info(final_info, ended, ended), "_final_info": ended}
        return observations, rewards, terminated, truncated, info

    def _host_info(self, info: dict, reset_names_for, step_names_for) -> dict[str, Any]:
        """Gymnasium's vector info: per name an array over homes and ``_name``, the homes that
        have it: ``reset_names_for`` for the names of a reset's info (``RESET_INFO_NAMES``),
        ``step_names_for`` for the others; a name no home has is left out."""
        host = {}
        for name, values in info.items():
            has = (reset_names_for if name in RESET_INFO_NAMES else step_names_for).copy()
            if has.any():
                host[name] = np.where(has, values, 0).astype(values.dtype)
                host[f"_{name}"] = has
        return host
