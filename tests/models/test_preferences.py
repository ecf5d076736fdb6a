"""The preference model: validation, the shared likelihood, the Student-t predictive, and the
numpyro model's densities against independent references (scipy, hand-written sums)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats as stats
from jax.scipy.special import logsumexp
from numpyro.infer import MCMC, NUTS, Predictive, log_likelihood
from numpyro.infer.util import log_density

from models import (
    STD_FLOOR,
    NormalInverseGamma,
    OrderedNormal,
    PreferencePrior,
    episode_batch,
    episode_log_likelihood,
    nig_log_predictive,
    observation_log_likelihood,
    occupant_model,
    pointwise_log_likelihood,
    validated_preferences,
)

# float32 log densities of a few dozen observations: sums of O(10) terms, ~1e-6 relative error.
LOG_DENSITY_RTOL = 1e-5


@pytest.fixture
def preferences():
    mean = np.array(
        [[[26.0, 50.0], [24.0, 45.0], [22.0, 55.0]], [[25.0, 52.0], [23.0, 47.0], [21.0, 50.0]]]
    )
    std = np.array([[[1.0, 2.0], [0.8, 1.5], [1.2, 2.5]], [[0.9, 1.8], [1.0, 2.0], [0.7, 1.2]]])
    return validated_preferences(mean, std)


@pytest.fixture
def episodes(rng):
    activity = rng.integers(0, 3, (3, 12))
    temperature = rng.normal(24.0, 2.0, (3, 12))
    humidity = rng.normal(50.0, 3.0, (3, 12))
    mask = rng.random((3, 12)) > 0.25
    temperature[0, 1] = np.nan  # a missing reading at an otherwise valid step
    return episode_batch(activity, temperature, humidity, mask)


def reference_log_likelihood(preferences, episodes, occupant, n_activities=3):
    """sum over valid steps of scipy Normal log densities, temperature and humidity."""
    mean, std = np.asarray(preferences.mean), np.asarray(preferences.std)
    total = 0.0
    for e, s in zip(*np.nonzero(np.asarray(episodes.mask)), strict=True):
        k = int(episodes.activity[e, s]) if n_activities == 3 else 0
        for v, reading in enumerate((episodes.temperature[e, s], episodes.humidity[e, s])):
            total += stats.norm.logpdf(float(reading), mean[occupant, k, v], std[occupant, k, v])
    return total


def test_episode_batch_masks_nan_readings(episodes):
    assert not bool(episodes.mask[0, 1])
    assert episodes.activity.dtype == jnp.int32


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a, t, h, m: (a[:, :-1], t, h, m), "temperature shape"),
        (lambda a, t, h, m: (a, t, h[:, :-1], m), "humidity shape"),
        (lambda a, t, h, m: (a + 1, t, h, m), "activity=3"),
        (lambda a, t, h, m: (a - 1, t, h, m), "activity=-1"),
        (lambda a, t, h, m: (a.astype(float), t, h, m), "activity dtype"),
        (lambda a, t, h, m: (a[0], t[0], h[0], m[0]), "expected \\(n_episodes, n_steps\\)"),
    ],
)
def test_episode_batch_errors(rng, change, message):
    arrays = (
        np.tile(np.arange(3), (2, 2)),
        rng.normal(22, 1, (2, 6)),
        rng.normal(50, 1, (2, 6)),
        np.ones((2, 6), bool),
    )
    with pytest.raises(ValueError, match=message):
        episode_batch(*change(*arrays))


def test_episode_batch_ignores_activity_of_invalid_steps():
    batch = episode_batch([[0, 7]], [[22.0, 22.0]], [[50.0, 50.0]], [[True, False]])
    assert batch.mask.tolist() == [[True, False]]


@pytest.mark.parametrize(
    ("mean", "std", "message"),
    [
        (np.zeros((2, 3, 2)), np.zeros((2, 3, 2)), "std="),
        (np.zeros((2, 3, 2)), -np.ones((2, 3, 2)), "std="),
        (np.zeros((2, 3, 2)), np.ones((2, 1, 2)), "std shape"),
        (np.zeros((2, 3)), np.ones((2, 3)), "mean shape"),
        (np.full((2, 3, 2), np.nan), np.ones((2, 3, 2)), "mean="),
    ],
)
def test_validated_preferences_errors(mean, std, message):
    with pytest.raises(ValueError, match=message):
        validated_preferences(mean, std)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("std_floor", (-0.5, 1.0)),
        ("std_scale", (2.0, -5.0)),
        ("mean_scale", (5.0,)),
        ("mean_loc", (np.nan, 50.0)),
        ("nig_alpha", 1.0),
    ],
)
def test_prior_errors_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PreferencePrior(**{field: value})


def test_prior_defaults_respect_floor_limits():
    prior = PreferencePrior()
    assert prior.std_floor == STD_FLOOR
    assert prior.std_floor[0] <= 0.5 and prior.std_floor[1] <= 1.0  # SPEC: at most 0.5 degC, 1 %RH


def test_nig_prior_is_moment_matched():
    prior = PreferencePrior()
    nig = prior.nig()
    for v in range(2):
        floor, scale = prior.std_floor[v], prior.std_scale[v]
        # E[sigma^2] of sigma = floor + HalfNormal(scale), by scipy's numerical expectation
        expected_variance = stats.halfnorm(scale=scale).expect(lambda s: (floor + s) ** 2)  # noqa: B023
        inverse_gamma_mean = float(nig.beta[v]) / (float(nig.alpha[v]) - 1.0)
        # float32 parameters: relative error ~1e-7; scipy's quad ~1e-10
        assert inverse_gamma_mean == pytest.approx(expected_variance, rel=1e-6)
        # prior std of mu at sigma^2 = E[sigma^2] equals mean_scale
        assert np.sqrt(expected_variance / float(nig.kappa[v])) == pytest.approx(
            prior.mean_scale[v], rel=1e-6
        )


@pytest.mark.parametrize("jit", [False, True])
def test_likelihood_matches_scipy(preferences, episodes, jit):
    function = jax.jit(episode_log_likelihood) if jit else episode_log_likelihood
    per_episode = np.asarray(function(preferences, episodes))
    total = np.asarray(observation_log_likelihood(preferences, *episodes))
    for i in range(2):
        expected = reference_log_likelihood(preferences, episodes, i)
        assert per_episode[:, i].sum() == pytest.approx(expected, rel=LOG_DENSITY_RTOL)
        assert total[i] == pytest.approx(expected, rel=LOG_DENSITY_RTOL)


def test_pointwise_is_zero_where_masked(preferences, episodes):
    pointwise = np.asarray(pointwise_log_likelihood(preferences, *episodes))
    assert pointwise.shape == (3, 12, 2)
    assert np.all(pointwise[~np.asarray(episodes.mask)] == 0.0)
    assert np.all(np.isfinite(pointwise))


def test_4d_pools_all_activities(preferences, episodes):
    pooled = validated_preferences(preferences.mean[:, :1], preferences.std[:, :1])
    total = np.asarray(observation_log_likelihood(pooled, *episodes))
    for i in range(2):
        expected = reference_log_likelihood(pooled, episodes, i, n_activities=1)
        assert total[i] == pytest.approx(expected, rel=LOG_DENSITY_RTOL)


def test_student_t_predictive_matches_scipy():
    nig = NormalInverseGamma(
        loc=jnp.array([22.0, 50.0]),
        kappa=jnp.array([3.0, 0.5]),
        alpha=jnp.array([2.5, 7.0]),
        beta=jnp.array([4.0, 30.0]),
    )
    values = np.array([[20.0, 44.0], [22.5, 61.0]])
    result = np.asarray(nig_log_predictive(nig, jnp.asarray(values)))
    scale = np.sqrt(
        np.asarray(nig.beta)
        * (np.asarray(nig.kappa) + 1)
        / (np.asarray(nig.alpha) * np.asarray(nig.kappa))
    )
    expected = stats.t.logpdf(
        values, df=2 * np.asarray(nig.alpha), loc=np.asarray(nig.loc), scale=scale
    )
    np.testing.assert_allclose(result, expected, rtol=1e-5)  # float32 lgamma/log1p


@pytest.mark.parametrize("jit", [False, True])
def test_model_density_with_identity_conditioned(preferences, episodes, jit):
    """log_density with z fixed = sum of the shared likelihood + log pi (plug-in preferences)."""
    identity_probs = jnp.array([0.3, 0.7])
    z = jnp.array([0, 1, 1])

    def joint(z):
        kwargs = dict(preferences=preferences, identity_probs=identity_probs)
        return log_density(occupant_model, (episodes, 2), kwargs, {"z": z})[0]

    value = float((jax.jit(joint) if jit else joint)(z))
    per_episode = np.asarray(episode_log_likelihood(preferences, episodes))
    expected = sum(np.log(identity_probs[i]) + per_episode[e, i] for e, i in enumerate(z.tolist()))
    assert value == pytest.approx(float(expected), rel=LOG_DENSITY_RTOL)


def test_marginalized_model_factor(preferences, episodes):
    kwargs = dict(preferences=preferences, marginalize_identity=True)
    value, trace = log_density(occupant_model, (episodes, 2), kwargs, {})
    assert "z" not in trace
    per_episode = np.asarray(episode_log_likelihood(preferences, episodes))
    expected = logsumexp(jnp.log(0.5) + per_episode, axis=-1)
    factor = trace["episode_log_likelihood"]["fn"].log_factor
    np.testing.assert_allclose(np.asarray(factor), np.asarray(expected), rtol=LOG_DENSITY_RTOL)
    assert float(value) == pytest.approx(float(expected.sum()), rel=LOG_DENSITY_RTOL)


@pytest.mark.parametrize("order_occupants", [False, True])
def test_prior_predictive_sites(episodes, order_occupants):
    samples = Predictive(occupant_model, num_samples=50)(
        jax.random.key(0), episodes, 3, order_occupants=order_occupants, observed=False
    )
    for name in ("temperature_mean", "temperature_std", "humidity_mean", "humidity_std"):
        assert samples[name].shape == (50, 3, 3), name
    floor = PreferencePrior().std_floor
    assert float(samples["temperature_std"].min()) >= floor[0]
    assert float(samples["humidity_std"].min()) >= floor[1]
    assert samples["z"].shape == (50, 3)
    assert samples["temperature"].shape == (50, 3, 12)
    first = np.asarray(samples["temperature_mean"][:, :, 0])
    assert np.all(np.diff(first, axis=1) > 0) == order_occupants


def test_ordered_normal_density():
    distribution = OrderedNormal(22.0, 5.0, 3)
    value = jnp.array([18.0, 21.0, 30.0])
    expected = stats.norm.logpdf(np.asarray(value), 22.0, 5.0).sum() + np.log(6.0)  # 3! orders
    assert float(distribution.log_prob(value)) == pytest.approx(expected, rel=1e-6)
    draws = distribution.sample(jax.random.key(1), (200,))
    assert draws.shape == (200, 3) and bool(jnp.all(jnp.diff(draws, axis=-1) >= 0))


def test_4d_model_maps_activities_to_zero(preferences, episodes):
    pooled = validated_preferences(preferences.mean[:, :1], preferences.std[:, :1])
    z = jnp.array([1, 0, 1])
    kwargs = dict(preferences=pooled, n_activities=1)
    value = float(log_density(occupant_model, (episodes, 2), kwargs, {"z": z})[0])
    expected = np.log(0.5) * 3 + sum(
        np.asarray(episode_log_likelihood(pooled, episodes))[e, i] for e, i in enumerate([1, 0, 1])
    )
    assert value == pytest.approx(float(expected), rel=LOG_DENSITY_RTOL)


def test_marginalized_pointwise_log_likelihood_for_loo(episodes):
    """numpyro's log_likelihood gives one value per episode: the unit for LOO over episodes."""
    samples = Predictive(occupant_model, num_samples=4)(
        jax.random.key(2), episodes, 2, marginalize_identity=True
    )
    pointwise = log_likelihood(occupant_model, samples, episodes, 2, marginalize_identity=True)
    assert set(pointwise) == {"episode_log_likelihood"}
    assert pointwise["episode_log_likelihood"].shape == (4, 3)


@pytest.mark.slow
def test_nuts_recovers_ordered_preferences(rng):
    """NUTS on the marginalised, ordered model finds the activity-0 temperature means."""
    truth = validated_preferences(
        np.array([[[22.0, 50.0]], [[26.0, 45.0]]]), np.array([[[1.0, 2.0]], [[1.0, 2.0]]])
    )
    identity = rng.integers(0, 2, 20)
    mean, std = np.asarray(truth.mean)[identity, 0], np.asarray(truth.std)[identity, 0]
    readings = rng.normal(mean[:, None, :], std[:, None, :], (20, 15, 2))
    batch = episode_batch(
        np.zeros((20, 15), int), readings[..., 0], readings[..., 1], n_activities=1
    )
    mcmc = MCMC(NUTS(occupant_model), num_warmup=300, num_samples=300, progress_bar=False)
    mcmc.run(jax.random.key(3), batch, 2, 1, marginalize_identity=True, order_occupants=True)
    posterior = np.asarray(mcmc.get_samples()["temperature_mean"]).mean(0)[:, 0]
    # 150 observations per occupant with sd 1: posterior sd ~0.1 degC; 0.5 is ~5 sd
    np.testing.assert_allclose(posterior, [22.0, 26.0], atol=0.5)
