"""The oracle against closed forms: NumPy moments for its preferences, scipy for its posterior."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats
from scipy.special import logsumexp, softmax

from experiments.oracle import oracle_identify, oracle_preferences
from inference.filter import FilterConfig
from models import EpisodeBatch, Preferences

N_EPISODES, N_STEPS = 24, 30
TRUE_MEAN = np.array([[[26.0, 50.0], [24.0, 50.0], [22.0, 50.0]], [[25.0, 50.0]] * 3])
TRUE_STD = np.broadcast_to([0.9, 0.3], (2, 3, 2))  # degC, %RH


@pytest.fixture
def labelled_episodes(rng):
    """Episodes of two synthetic occupants with Gaussian TH, a quarter of steps invalid."""
    occupants = np.arange(N_EPISODES) % 2
    activity = rng.integers(0, 3, (N_EPISODES, N_STEPS))
    mean = TRUE_MEAN[occupants[:, None], activity]
    readings = rng.normal(mean, TRUE_STD[occupants[:, None], activity])
    episodes = EpisodeBatch(
        activity=jnp.asarray(activity, jnp.int32),
        temperature=jnp.asarray(readings[..., 0], jnp.float32),
        humidity=jnp.asarray(readings[..., 1], jnp.float32),
        mask=jnp.asarray(rng.random((N_EPISODES, N_STEPS)) < 0.75),
    )
    return episodes, occupants


def _numpy_moments(episodes, occupants, floor):
    """Reference per-occupant, per-activity mean and population sd (floored) of valid steps."""
    readings = np.stack([np.asarray(episodes.temperature), np.asarray(episodes.humidity)], -1)
    mean, std = np.zeros((2, 3, 2)), np.zeros((2, 3, 2))
    for occupant in range(2):
        for activity in range(3):
            chosen = (
                np.asarray(episodes.mask)
                & (np.asarray(episodes.activity) == activity)
                & (occupants[:, None] == occupant)
            )
            mean[occupant, activity] = readings[chosen].mean(0)
            std[occupant, activity] = np.maximum(readings[chosen].std(0), floor)
    return mean, std


def test_preferences_are_the_floored_moments_of_each_occupants_episodes(labelled_episodes):
    episodes, occupants = labelled_episodes
    floor = (0.5, 1.0)
    preferences = oracle_preferences(episodes, occupants, 2, config=FilterConfig(std_floor=floor))
    mean, std = _numpy_moments(episodes, occupants, floor)
    # float32 one-pass moments against float64 two-pass ones: agreement to ~1e-5 relative.
    np.testing.assert_allclose(preferences.mean, mean, rtol=1e-5)
    np.testing.assert_allclose(preferences.std, std, rtol=1e-4)
    # The synthetic humidity sd (0.3 %RH, sample sd well under 1) is raised to its floor.
    np.testing.assert_allclose(preferences.std[..., 1], 1.0)


def test_four_d_preferences_pool_the_activities(labelled_episodes):
    episodes, occupants = labelled_episodes
    preferences = oracle_preferences(episodes, occupants, 2, n_activities=1)
    valid = np.asarray(episodes.mask) & (occupants[:, None] == 0)
    expected = np.asarray(episodes.temperature)[valid].mean()
    assert preferences.mean.shape == (2, 1, 2)
    assert float(preferences.mean[0, 0, 0]) == pytest.approx(expected, rel=1e-5)  # float32 sums


def test_identification_is_the_argmax_of_the_exact_gaussian_posterior(labelled_episodes):
    episodes, _ = labelled_episodes
    preferences = Preferences(mean=jnp.asarray(TRUE_MEAN), std=jnp.asarray(TRUE_STD))
    floor = FilterConfig().floor
    identified, beliefs = oracle_identify(preferences, episodes)
    readings = np.stack([np.asarray(episodes.temperature), np.asarray(episodes.humidity)], -1)
    std = np.maximum(TRUE_STD, floor)  # the filter floors the std it is given
    activity, mask = np.asarray(episodes.activity), np.asarray(episodes.mask)
    log_evidence = np.stack(
        [
            np.where(
                mask,
                stats.norm.logpdf(readings, TRUE_MEAN[i][activity], std[i][activity]).sum(-1),
                0.0,
            ).sum(-1)
            for i in range(2)
        ],
        -1,
    )
    np.testing.assert_array_equal(identified, log_evidence.argmax(1))
    # float32 filter against a float64 sum of ~20 log densities: 1e-4 absolute on probabilities.
    np.testing.assert_allclose(beliefs[:, -1], softmax(log_evidence, axis=1), atol=1e-4)
    assert beliefs.shape == (N_EPISODES, N_STEPS, 2)


def test_the_oracle_ignores_a_conjugate_filter_setting(labelled_episodes):
    episodes, occupants = labelled_episodes
    preferences = oracle_preferences(episodes, occupants, 2)
    plugin, _ = oracle_identify(preferences, episodes)
    conjugate, _ = oracle_identify(preferences, episodes, FilterConfig(likelihood="conjugate"))
    np.testing.assert_array_equal(plugin, conjugate)
    # Well separated synthetic occupants: the oracle gets (nearly) every episode right.
    assert np.mean(plugin == occupants) >= 0.9


def test_an_unseen_occupant_or_activity_gets_the_prior(labelled_episodes):
    episodes, occupants = labelled_episodes
    config = FilterConfig()
    never_in_activity_2 = episodes._replace(mask=episodes.mask & (episodes.activity != 2))
    preferences = oracle_preferences(never_in_activity_2, occupants, 3, config=config)
    prior_mean, prior_spread = config.prior.mean_loc, config.prior.mean_scale
    np.testing.assert_allclose(preferences.mean[2], np.broadcast_to(prior_mean, (3, 2)))
    np.testing.assert_allclose(preferences.std[:2, 2], np.broadcast_to(prior_spread, (2, 2)))
    seen = oracle_preferences(episodes, occupants, 2, config=config)
    np.testing.assert_allclose(preferences.mean[:2, :2], seen.mean[:, :2], rtol=1e-6)


def test_with_outfits_an_occupants_posterior_sums_over_its_levels(labelled_episodes):
    # Four rows = two occupants × two outfits (row i·2 + c); the brute-force reference is the
    # mixture evidence log Σ_c ½ Π_t N(x_t | μ_ic, σ_ic) per occupant, normalised.
    episodes, _ = labelled_episodes
    mean = np.concatenate([TRUE_MEAN, TRUE_MEAN + [1.0, 0.0]])[[0, 2, 1, 3]]
    std = np.broadcast_to(TRUE_STD[:1], (4, 3, 2))
    preferences = Preferences(mean=jnp.asarray(mean), std=jnp.asarray(std))
    identified, beliefs = oracle_identify(preferences, episodes, levels_per_occupant=2)
    readings = np.stack([np.asarray(episodes.temperature), np.asarray(episodes.humidity)], -1)
    activity, mask = np.asarray(episodes.activity), np.asarray(episodes.mask)
    floored = np.maximum(std, FilterConfig().floor)
    per_row = np.stack(
        [
            np.where(
                mask, _log_density(readings, mean[r][activity], floored[r][activity]), 0.0
            ).sum(-1)
            for r in range(4)
        ],
        -1,
    )
    log_evidence = logsumexp(per_row.reshape(N_EPISODES, 2, 2), axis=-1) + np.log(0.5)
    np.testing.assert_array_equal(identified, log_evidence.argmax(1))
    # float32 filter against float64 sums of ~20 log densities: 1e-4 absolute on probabilities.
    np.testing.assert_allclose(beliefs[:, -1], softmax(log_evidence, axis=1), atol=1e-4)
    assert beliefs.shape == (N_EPISODES, N_STEPS, 2)
    np.testing.assert_allclose(beliefs.sum(-1), 1.0, atol=1e-5)  # float32 probabilities


def _log_density(readings, mean, std):
    """Sum over T and H of the Gaussian log densities, per step."""
    return stats.norm.logpdf(readings, mean, std).sum(-1)
