"""The random streams of an experiment seed, each named, each derived in one place.

Every cell of every experiment draws its randomness from the experiment's integer seeds
(``first_seed … first_seed + seeds − 1``). One seed feeds five independent streams:

==============  ==================================  ============================================
stream          derived as                          consumed by
==============  ==================================  ============================================
``occupants``   ``seed`` (an int)                   ``train_occupants(seed, …)``, which splits
                                                    ``jax.random.key(seed)`` into one key per
                                                    occupant
``poshs``       ``fold_in(key(seed), 1)``           ``run_poshs(key, …)``
``network``     ``fold_in(key(seed), 2)``           ``run_neural_shs(key, …)``
``oracle_shs``  ``fold_in(key(seed), 3)``           ``run_oracle_shs(key, …)``
``without_shs`` ``1000 · seed + 3`` (an int)        ``simulate(trained, episodes, seed)``
==============  ==================================  ============================================

These are the derivations the experiments have used since their first results, kept so that
results do not change. The occupants of a seed are shared by every cell (and every experiment)
that runs that seed; the controllers' streams differ from them and from each other.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp

__all__ = ["STREAMS", "stream_key", "stream_keys", "stream_seed"]

_KEY_SALTS = {"poshs": 1, "network": 2, "oracle_shs": 3}  # stream → n of fold_in(key(seed), n)
_INTEGER_SALTS = {"occupants": None, "without_shs": 3}  # stream → m of 1000 · seed + m
STREAMS = ("occupants", "poshs", "network", "oracle_shs", "without_shs")
_SEED_SCALE = 1000  # the without-SHS rollouts' integer seed: 1000 · seed + 3


def _check(stream: str, kinds: dict) -> None:
    if stream not in kinds:
        raise ValueError(f"stream={stream!r}: allowed {sorted(kinds)} here (all: {STREAMS})")


def stream_seed(stream: str, seed: int) -> int:
    """The integer seed of an integer stream (``occupants``, ``without_shs``) of ``seed``."""
    _check(stream, _INTEGER_SALTS)
    salt = _INTEGER_SALTS[stream]
    return seed if salt is None else _SEED_SCALE * seed + salt


def stream_key(stream: str, seed: int) -> jax.Array:
    """The PRNG key of a key stream (``poshs``, ``network``, ``oracle_shs``) of ``seed``."""
    _check(stream, _KEY_SALTS)
    return jax.random.fold_in(jax.random.key(seed), _KEY_SALTS[stream])


def stream_keys(stream: str, seeds: Sequence[int]) -> jax.Array:
    """The keys of ``stream`` for many seeds, stacked (leading axis: seed) for ``vmap``."""
    return jnp.stack([stream_key(stream, seed) for seed in seeds])
