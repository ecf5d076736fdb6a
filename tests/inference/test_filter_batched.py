"""The belief filter vmapped over 10,000 homes, checked home by home against unbatched calls."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from inference import FilterConfig, filter_episode, filter_params, init_belief

N_HOMES = 10_000
N_STEPS = 6  # a short episode: the check is the batching, not the filter's arithmetic
# The same float32 operations compiled batched and unbatched: XLA may fuse them differently. A
# log-belief is a difference of log-densities summed over the steps, of order 10-100 (float32 ulp
# up to 8e-6): a dozen of their ulps. Another home's readings move it by ≥ 0.01.
LOG_BELIEF_RTOL, LOG_BELIEF_ATOL = 1e-6, 1e-4


def _homes(rng, n_occupants: int):
    """Every home its own episode and prior; slot 2 of every third home is excluded (−inf)."""
    log_prior = np.log(rng.dirichlet(np.ones(n_occupants), N_HOMES))
    log_prior[::3, 2] = -np.inf
    return (
        log_prior.astype(np.float32),
        rng.integers(0, 3, (N_HOMES, N_STEPS)).astype(np.int32),
        rng.normal(24.0, 2.0, (N_HOMES, N_STEPS)).astype(np.float32),
        rng.normal(50.0, 4.0, (N_HOMES, N_STEPS)).astype(np.float32),
        rng.random((N_HOMES, N_STEPS)) > 0.2,
    )


def _three_occupants(pool_12d):
    """The shared two-occupant pool and a third entry between them."""
    mean = np.concatenate([pool_12d.mean, np.asarray(pool_12d.mean).mean(0, keepdims=True)])
    std = np.concatenate([pool_12d.std, np.asarray(pool_12d.std).mean(0, keepdims=True)])
    return type(pool_12d)(jnp.asarray(mean), jnp.asarray(std))


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
def test_ten_thousand_homes_vmapped_equal_one_home_at_a_time(pool_12d, rng, likelihood):
    config = FilterConfig(likelihood=likelihood)
    params = filter_params(_three_occupants(pool_12d), config)
    log_prior, activity, temperature, humidity, valid = _homes(rng, 3)

    def one_home(log_prior, activity, temperature, humidity, valid):
        state = init_belief(log_prior, 3)
        final, beliefs = filter_episode(
            params, activity, temperature, humidity, valid, config, state=state
        )
        return final.log_belief, beliefs

    batched_log, batched = jax.jit(jax.vmap(one_home))(
        log_prior, activity, temperature, humidity, valid
    )
    batched_log, batched = np.asarray(batched_log), np.asarray(batched)
    # One home at a time: lax.map runs the unbatched filter in a compiled loop over the homes.
    looped_log, _ = jax.jit(lambda homes: jax.lax.map(lambda home: one_home(*home), homes))(
        (log_prior, activity, temperature, humidity, valid)
    )
    np.testing.assert_allclose(
        batched_log, np.asarray(looped_log), rtol=LOG_BELIEF_RTOL, atol=LOG_BELIEF_ATOL
    )
    # The belief is a distribution in every home after every step, and an excluded slot stays 0.
    np.testing.assert_allclose(batched.sum(-1), 1.0, atol=1e-5)  # float32 rounding of 3 terms
    assert np.all(batched >= 0.0)
    np.testing.assert_array_equal(batched[::3, :, 2], 0.0)
    assert np.all(batched[1::3, -1, 2] > 0.0)  # where it was allowed, the third slot has mass
    # Homes differ: the check above compared 10,000 different beliefs, not one copied.
    assert np.unique(np.round(batched_log, 3), axis=0).shape[0] > N_HOMES // 4
