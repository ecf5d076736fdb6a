"""A step's outcome brought to NumPy in one transfer, for the Gymnasium environments.

Fetching a step's observation, reward, flags and info from the device one array at a time costs
a transfer each, more than the compiled step itself for one home; packed into one float32 row
(every value is a small integer or already float32, so exact), they come in one. ``pack`` runs
inside jit (any leading batch axes); ``HostLayout.unpack`` splits the fetched rows again.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.envs.functional import FunctionalEnv

__all__ = ["HostLayout", "host_layout", "pack"]

_HEAD = 3  # reward, terminated, truncated, after the observation


def pack(observation, reward, terminated, truncated, info: dict) -> jax.Array:
    """(…, 4 + 3 + len(info)) float32: observation, reward, terminated, truncated, and the info
    values by name in sorted order (as JAX orders a dict's leaves)."""
    columns = [reward, terminated, truncated, *(info[name] for name in sorted(info))]
    scalars = jnp.stack([jnp.asarray(c, jnp.float32) for c in columns], -1)
    return jnp.concatenate([jnp.asarray(observation, jnp.float32), scalars], -1)


class HostLayout(NamedTuple):
    """Where each value sits in a packed row, and which info values are integers."""

    observation_size: int
    info_names: tuple[str, ...]
    info_integer: tuple[bool, ...]

    @property
    def width(self) -> int:
        return self.observation_size + _HEAD + len(self.info_names)

    def unpack(self, rows: np.ndarray):
        """``(observation int32, reward float32, terminated, truncated, info)`` of fetched rows
        (any leading axes); info maps each name to int32 or float32 values."""
        n = self.observation_size
        info = {
            name: rows[..., n + _HEAD + i].astype(np.int32 if integer else np.float32)
            for i, (name, integer) in enumerate(
                zip(self.info_names, self.info_integer, strict=True)
            )
        }
        flags = rows[..., n + 1 : n + 3].astype(bool)
        terminated, truncated = np.moveaxis(flags, -1, 0)
        return (
            rows[..., :n].astype(np.int32),
            rows[..., n].astype(np.float32),
            terminated,
            truncated,
            info,
        )


def host_layout(env: FunctionalEnv) -> HostLayout:
    """The packed layout of ``env.step_env``'s outcome (shapes only: nothing is run)."""

    def one_step(params):
        key = jax.random.key(0)
        _, state = env.reset(key, params)
        return env.step_env(key, state, 0, params)

    observation, _, _, _, _, info = jax.eval_shape(one_step, env.default_params)
    names = sorted(info)
    integer = tuple(jnp.issubdtype(info[name].dtype, jnp.integer) for name in names)
    return HostLayout(observation.shape[-1], tuple(names), integer)
