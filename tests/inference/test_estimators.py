"""Running moments, the NIG update and evidence, the moving average and the offline fit."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats as stats

from inference import (
    fit_preferences,
    init_moments,
    moments_from_observations,
    moments_to_preferences,
    moving_average_update,
    nig_from_preferences,
    nig_log_marginal_likelihood,
    nig_update,
    nig_update_from_data,
    update_moments,
)
from models import NormalInverseGamma, Preferences, episode_batch, nig_log_predictive
from tests.inference.conftest import sample_episode

PRIOR = NormalInverseGamma(
    loc=jnp.array(22.0), kappa=jnp.array(0.5), alpha=jnp.array(2.0), beta=jnp.array(3.0)
)


@pytest.mark.parametrize("jit", [False, True])
def test_welford_matches_numpy(rng, jit):
    n = 200
    activity = rng.integers(0, 3, n)
    # an offset of 100 degC (10x the data's scale) stresses float32 cancellation in the sd
    temperature = 100.0 + rng.normal(0.0, 0.7, n)
    humidity = rng.normal(50.0, 3.0, n)
    valid = rng.random(n) > 0.3
    humidity[5] = np.nan
    function = (
        jax.jit(moments_from_observations, static_argnums=4) if jit else moments_from_observations
    )
    moments = function(activity, temperature, humidity, valid, 3)
    preferences = moments_to_preferences(moments, std_floor=(1e-3, 1e-3))
    used = valid & np.isfinite(humidity)
    for k in range(3):
        rows = used & (activity == k)
        assert int(moments.count[k]) == rows.sum()
        for v, data in enumerate((temperature, humidity)):
            # float32: ulp(100) = 8e-6, accumulated over ~50 running-mean updates; the sd to 1e-4
            assert float(preferences.mean[k, v]) == pytest.approx(data[rows].mean(), abs=1e-4)
            assert float(preferences.std[k, v]) == pytest.approx(data[rows].std(ddof=0), rel=1e-4)


def test_moments_floor_and_empty_activity():
    state = init_moments(3)
    for temperature in (22.0, 22.0, 22.0):
        state = update_moments(state, 1, temperature, 50.0, True)
    preferences = moments_to_preferences(state, std_floor=(0.5, 1.0))
    np.testing.assert_array_equal(np.asarray(state.count), [0, 3, 0])
    np.testing.assert_allclose(np.asarray(preferences.std[1]), [0.5, 1.0])  # sd 0 -> the floor
    np.testing.assert_allclose(np.asarray(preferences.mean[1]), [22.0, 50.0])
    np.testing.assert_allclose(np.asarray(preferences.std[0]), [0.5, 1.0])  # no data -> floor


def test_4d_moments_pool_activities():
    state = moments_from_observations(
        np.array([0, 1, 2]), np.array([20.0, 22.0, 24.0]), np.full(3, 50.0), np.ones(3, bool), 1
    )
    assert int(state.count[0]) == 3
    assert float(state.mean[0, 0]) == pytest.approx(22.0)


def reference_nig_update(prior, data):
    """Closed form NIG posterior in float64 (Murphy 2007, eqs. 85-89)."""
    loc0, kappa0, alpha0, beta0 = (float(p) for p in prior)
    n, mean = len(data), np.mean(data)
    kappa = kappa0 + n
    loc = (kappa0 * loc0 + n * mean) / kappa
    alpha = alpha0 + n / 2
    beta = beta0 + 0.5 * np.sum((data - mean) ** 2) + kappa0 * n * (mean - loc0) ** 2 / (2 * kappa)
    return loc, kappa, alpha, beta


def test_nig_update_closed_form_and_sequential(rng):
    data = rng.normal(23.0, 1.5, 15)
    batch = nig_update_from_data(PRIOR, jnp.asarray(data))
    np.testing.assert_allclose(
        [float(p) for p in batch], reference_nig_update(PRIOR, data), rtol=1e-5
    )  # float32
    sequential = PRIOR
    for x in data:
        sequential = nig_update(sequential, 1, jnp.asarray(x), 0.0)
    np.testing.assert_allclose([float(p) for p in sequential], [float(p) for p in batch], rtol=1e-5)


def test_nig_update_masks_and_empty(rng):
    data = rng.normal(23.0, 1.5, 10)
    mask = np.arange(10) < 6
    masked = nig_update_from_data(PRIOR, jnp.asarray(np.where(mask, data, 99.0)), jnp.asarray(mask))
    np.testing.assert_allclose(
        [float(p) for p in masked], reference_nig_update(PRIOR, data[:6]), rtol=1e-5
    )
    empty = nig_update(PRIOR, 0, 0.0, 0.0)
    np.testing.assert_allclose([float(p) for p in empty], [float(p) for p in PRIOR])


def test_marginal_likelihood_is_product_of_scipy_predictives(rng):
    data = rng.normal(21.0, 2.0, 12)
    loc, kappa, alpha, beta = (float(p) for p in PRIOR)
    expected = 0.0
    for i, x in enumerate(data):
        loc, kappa, alpha, beta = (
            reference_nig_update(PRIOR, data[:i]) if i else (loc, kappa, alpha, beta)
        )
        scale = np.sqrt(beta * (kappa + 1) / (alpha * kappa))
        expected += stats.t.logpdf(x, df=2 * alpha, loc=loc, scale=scale)
    count = len(data)
    result = nig_log_marginal_likelihood(
        PRIOR, count, jnp.asarray(data.mean()), jnp.asarray(((data - data.mean()) ** 2).sum())
    )
    assert float(result) == pytest.approx(expected, rel=1e-5)  # float32 lgamma of ~10
    assert float(nig_log_marginal_likelihood(PRIOR, 0, 0.0, 0.0)) == 0.0
    # the one-step evidence is the predictive density
    single = nig_log_marginal_likelihood(PRIOR, 1, jnp.asarray(data[0]), 0.0)
    assert float(single) == pytest.approx(float(nig_log_predictive(PRIOR, data[0])), rel=1e-5)


def test_nig_from_preferences_is_update_with_summary_data():
    data = np.array([21.0, 22.0, 23.0, 26.0])
    preferences = Preferences(mean=jnp.asarray([data.mean()]), std=jnp.asarray([data.std()]))
    from_summary = nig_from_preferences(preferences, PRIOR, pseudo_count=4.0)
    np.testing.assert_allclose(
        [float(p[0]) for p in from_summary], reference_nig_update(PRIOR, data), rtol=1e-5
    )


def test_moving_average_skips_unobserved_activities():
    stored = Preferences(mean=jnp.array([[20.0, 40.0], [22.0, 50.0]]), std=jnp.ones((2, 2)))
    episode = Preferences(mean=jnp.array([[24.0, 60.0], [0.0, 0.0]]), std=jnp.full((2, 2), 3.0))
    updated = moving_average_update(stored, episode, jnp.array([5, 0]))
    np.testing.assert_allclose(np.asarray(updated.mean), [[22.0, 50.0], [22.0, 50.0]])
    np.testing.assert_allclose(np.asarray(updated.std), [[2.0, 2.0], [1.0, 1.0]])
    weighted = moving_average_update(stored, episode, jnp.array([5, 1]), weight=0.25)
    np.testing.assert_allclose(np.asarray(weighted.mean[0]), [23.0, 55.0])  # 0.75 ep + 0.25 st


def test_fit_preferences_matches_pooled_numpy(rng, pool_12d):
    episodes = [sample_episode(rng, pool_12d, occupant=i % 2, n_steps=30) for i in range(6)]
    labels = np.array([i % 2 for i in range(6)])
    batch = episode_batch(*(np.stack([e[j] for e in episodes]) for j in range(4)))
    fitted = fit_preferences(batch, labels, n_occupants=2, std_floor=(1e-3, 1e-3))
    assert fitted.mean.shape == (2, 3, 2)
    activity, mask = np.asarray(batch.activity), np.asarray(batch.mask)
    for i in range(2):
        for k in range(3):
            rows = mask & (labels[:, None] == i) & (activity == k)
            for v, data in enumerate((batch.temperature, batch.humidity)):
                values = np.asarray(data)[rows]
                # float32 sums of ~30 values
                assert float(fitted.mean[i, k, v]) == pytest.approx(values.mean(), rel=1e-5)
                assert float(fitted.std[i, k, v]) == pytest.approx(values.std(), rel=1e-4)


def test_fit_preferences_errors(pool_12d, rng):
    episode = sample_episode(rng, pool_12d, occupant=0, n_steps=30)
    batch = episode_batch(*(np.stack([a, a]) for a in episode))
    with pytest.raises(ValueError, match="labels"):
        fit_preferences(batch, np.array([0, 2]), n_occupants=2)
    with pytest.raises(ValueError, match="labels shape"):
        fit_preferences(batch, np.array([0]), n_occupants=2)
    with pytest.raises(ValueError, match="occupant 1, activity 0"):
        fit_preferences(batch, np.array([0, 0]), n_occupants=2)
