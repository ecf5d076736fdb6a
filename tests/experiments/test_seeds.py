"""The named random streams of an experiment seed: derived as documented, and distinct."""

import itertools

import jax
import numpy as np
import pytest

from experiments.seeds import STREAMS, stream_key, stream_keys, stream_seed

SEEDS = (0, 1, 4, 9)


def key_bits(key):
    return tuple(np.asarray(jax.random.key_data(key)).ravel().tolist())


@pytest.mark.parametrize("seed", SEEDS)
def test_each_stream_is_derived_as_documented(seed):
    root = jax.random.key(seed)
    assert stream_seed("occupants", seed) == seed  # train_occupants makes key(seed) itself
    assert stream_seed("without_shs", seed) == 1000 * seed + 3
    assert key_bits(stream_key("poshs", seed)) == key_bits(jax.random.fold_in(root, 1))
    assert key_bits(stream_key("network", seed)) == key_bits(jax.random.fold_in(root, 2))
    assert key_bits(stream_key("oracle_shs", seed)) == key_bits(jax.random.fold_in(root, 3))


def test_the_streams_of_many_seeds_are_all_distinct():
    drawn = {}
    for stream, seed in itertools.product(STREAMS, SEEDS):
        kind = stream_key if stream in ("poshs", "network", "oracle_shs") else stream_seed
        value = kind(stream, seed)
        # what the consumer turns the stream into: its key, or key(seed) of an integer seed
        key = value if kind is stream_key else jax.random.key(value)
        drawn[(stream, seed)] = key_bits(key)
    assert len(set(drawn.values())) == len(drawn)


def test_stacked_keys_are_the_keys_of_each_seed():
    stacked = stream_keys("poshs", SEEDS)
    assert stacked.shape == (len(SEEDS),)
    for index, seed in enumerate(SEEDS):
        assert key_bits(stacked[index]) == key_bits(stream_key("poshs", seed))


def test_a_stream_asked_for_the_wrong_kind_is_refused():
    with pytest.raises(
        ValueError, match=r"stream='occupants': allowed \['network', 'oracle_shs', 'poshs'\]"
    ):
        stream_key("occupants", 0)
    with pytest.raises(ValueError, match=r"stream='poshs'"):
        stream_seed("poshs", 0)
    with pytest.raises(ValueError, match=r"stream='policy'"):
        stream_key("policy", 0)
