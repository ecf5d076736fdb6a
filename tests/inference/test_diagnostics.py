"""NUTS diagnostics: recovery of known preferences, identity posterior, LOO of 12d against 4d.

``make test`` fits the 12d model once with a small chain (the summary's layout, the identity
posterior, the log-likelihood group against numpyro's); recovery, convergence and the LOO
comparisons need the diagnose defaults (2 chains x 500 draws, four fits): marked ``slow``."""

import functools
import inspect

import jax
import numpy as np
import pytest
from numpyro.infer import NUTS, log_likelihood
from scipy.special import softmax
from scipy.stats import norm

from inference.diagnostic_plots import replicate_observations
from inference.diagnostics import (
    IDENTITY_VARIABLE,
    PREFERENCE_VARIABLES,
    NutsConfig,
    compare_representations,
    fit_nuts,
    identity_log_posterior,
    initial_preferences,
    occupant_log_likelihoods,
    preference_summary,
    to_datatree,
)
from models import PreferencePrior, Preferences, episode_batch, occupant_model

N_EPISODES, STEPS_PER_ACTIVITY = 20, 40  # two occupants x 10 episodes, ~40 readings an activity
LABELS = np.arange(N_EPISODES) % 2
# Occupant 0 prefers the cooler activity-0 temperature: the model's ordering puts it first.
ACTIVITY_MEAN = np.array(
    [
        [[24.5, 50.0], [23.0, 50.0], [21.5, 50.0]],
        [[26.0, 50.0], [24.0, 50.0], [22.0, 50.0]],
    ]
)
FLAT_MEAN = np.array([[[23.0, 50.0]] * 3, [[24.5, 50.0]] * 3])  # activities share a preference
TRUE_STD = np.broadcast_to(np.array([0.7, 1.2]), ACTIVITY_MEAN.shape)
# Leaving out a whole episode moves the posterior a lot: PSIS warns (k > 0.7) for the 12d model.
pytestmark = pytest.mark.filterwarnings("ignore:Estimated shape parameter of Pareto")
FIT = NutsConfig()  # the defaults of `bayes-home diagnose`: 2 chains x 500 draws, 500 warm-up
SMALL_FIT = NutsConfig(num_chains=1, num_draws=100, num_warmup=100)


def _template(n_episodes: int = N_EPISODES) -> object:
    activity = np.repeat(np.arange(3), STEPS_PER_ACTIVITY)[None].repeat(n_episodes, 0)
    return episode_batch(activity, np.zeros(activity.shape), np.zeros(activity.shape))


def _simulate(seed: int, mean: np.ndarray, labels=LABELS):
    preferences = Preferences(mean=mean, std=TRUE_STD)
    return replicate_observations(jax.random.key(seed), preferences, labels, _template(len(labels)))


def _fit(seed: int, episodes, n_activities: int, config: NutsConfig = FIT):
    mcmc = fit_nuts(jax.random.key(seed), episodes, 2, n_activities, config)
    return mcmc, to_datatree(mcmc, episodes, range(N_EPISODES), n_activities)


@pytest.fixture(scope="session")
def activity_data():
    return _simulate(0, ACTIVITY_MEAN)


@pytest.fixture(scope="session")
def activity_fits(activity_data):
    """(mcmc, tree) of the 12d and of the 4d model on activity-specific data."""
    return {"12d": _fit(1, activity_data, 3), "4d": _fit(2, activity_data, 1)}


@pytest.fixture(scope="session")
def small_fit(activity_data):
    """(mcmc, tree) of the 12d model on activity-specific data, one chain of 100 draws."""
    return _fit(1, activity_data, 3, SMALL_FIT)


@pytest.fixture(scope="session")
def flat_fits():
    """Trees of both models on data whose activities share one preference."""
    episodes = _simulate(3, FLAT_MEAN)
    return {"12d": _fit(4, episodes, 3)[1], "4d": _fit(5, episodes, 1)[1]}


def test_replicated_readings_follow_the_preferences():
    labels = np.arange(200) % 2
    episodes = _simulate(7, ACTIVITY_MEAN, labels)
    readings = np.stack([episodes.temperature, episodes.humidity], -1)
    activity = np.asarray(episodes.activity)
    for occupant in range(2):
        for k in range(3):
            values = readings[labels == occupant][activity[labels == occupant] == k]
            n = values.shape[0]  # 2000 readings: 5 standard errors of a mean / sd bound the error
            error_mean = np.abs(values.mean(0) - ACTIVITY_MEAN[occupant, k])
            error_std = np.abs(values.std(0) - TRUE_STD[occupant, k])
            assert np.all(error_mean <= 5 * TRUE_STD[occupant, k] / np.sqrt(n))
            assert np.all(error_std <= 5 * TRUE_STD[occupant, k] / np.sqrt(2 * n))


def test_initial_preferences_split_episodes_by_temperature():
    # Four one-activity episodes at 20, 30, 21, 29 degC: groups {20, 21} and {29, 30}.
    temperature = np.array([[20.0, 20.0], [30.0, 30.0], [21.0, 21.0], [29.0, 29.0]])
    episodes = episode_batch(np.zeros((4, 2), int), temperature, np.full((4, 2), 50.0))
    prior = PreferencePrior()
    start = initial_preferences(episodes, 2, 1, prior)
    np.testing.assert_allclose(np.asarray(start.mean)[:, 0, 0], [20.5, 29.5])
    # sd 0.5 degC is below 1.1 x the 0.5 floor; humidity sd 0 is raised to 1.1 x its 1.0 floor.
    np.testing.assert_allclose(np.asarray(start.std)[:, 0], [[0.55, 1.1], [0.55, 1.1]])
    # An activity no episode did starts at the prior's location.
    three = initial_preferences(episodes, 2, 3, prior)
    np.testing.assert_allclose(np.asarray(three.mean)[:, 2], [prior.mean_loc] * 2)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("num_chains", 0, "num_chains=0"),
        ("num_draws", 2.5, "num_draws=2.5"),
        ("chain_method", "parallel", "chain_method='parallel'"),
        ("target_accept_prob", 1.0, "target_accept_prob=1.0"),
        ("max_tree_depth", 0, "max_tree_depth=0"),
    ],
)
def test_nuts_config_rejects_bad_fields(field, value, message):
    with pytest.raises(ValueError, match=message):
        NutsConfig(**{field: value})


def test_the_default_tree_depth_is_numpyros():
    assert (
        NutsConfig().max_tree_depth == inspect.signature(NUTS).parameters["max_tree_depth"].default
    )


def test_the_tree_depth_caps_each_draws_leapfrog_steps(activity_data):
    """A depth-d tree takes at most 2**d − 1 leapfrog steps: one at depth 1 (at numpyro's
    default depth the same short fit's last draw took 5, measured)."""
    capped = NutsConfig(num_chains=1, num_draws=5, num_warmup=5, max_tree_depth=1)
    mcmc = fit_nuts(jax.random.key(1), activity_data, 2, 3, capped)
    assert int(mcmc.last_state.num_steps) == 1


def test_fit_needs_an_episode_per_occupant():
    with pytest.raises(ValueError, match="1 episode.*n_occupants=2"):
        fit_nuts(jax.random.key(0), _template(1), 2, 3, FIT)


def test_identity_posterior_matches_brute_force(activity_data):
    draw = Preferences(mean=ACTIVITY_MEAN + 0.3, std=TRUE_STD * 1.5)  # any point will do
    got = np.exp(np.asarray(identity_log_posterior(occupant_log_likelihoods(draw, activity_data))))
    readings = np.stack([activity_data.temperature, activity_data.humidity], -1)
    activity = np.asarray(activity_data.activity)
    for e in range(N_EPISODES):
        log_density = norm.logpdf(
            readings[e][None],
            np.asarray(draw.mean)[:, activity[e]],
            np.asarray(draw.std)[:, activity[e]],
        )
        # float32 sums of 240 log densities (~ -300): 1e-5 relative, probabilities near 0 or 1
        np.testing.assert_allclose(got[e], softmax(log_density.sum((1, 2))), atol=1e-4)


def test_summary_lists_every_preference_in_order(small_fit):
    summary = preference_summary(small_fit[1])
    assert list(summary.index[:6]) == [
        f"temperature_mean[{i}, {k}]" for i in (0, 1) for k in range(3)
    ]
    assert [name.split("[")[0] for name in summary.index[::6]] == list(PREFERENCE_VARIABLES)
    assert len(summary) == 4 * 6  # four variables x 2 occupants x 3 activities


@pytest.mark.slow
def test_parameters_are_recovered_and_chains_converge(activity_fits):
    _, tree = activity_fits["12d"]
    summary = preference_summary(tree)
    assert summary["r_hat"].max() <= 1.01
    truth = np.concatenate(
        [
            ACTIVITY_MEAN[..., 0].ravel(),
            TRUE_STD[..., 0].ravel(),
            ACTIVITY_MEAN[..., 1].ravel(),
            TRUE_STD[..., 1].ravel(),
        ]
    )
    covered = (summary["hdi94_lb"] <= truth) & (truth <= summary["hdi94_ub"])
    # 24 intervals of 94%: P(5 or more misses) ~ 1.5%; 4 posterior sds would be a gross miss.
    assert covered.sum() >= 20
    assert np.all(np.abs(summary["mean"] - truth) <= 4 * summary["sd"])


def test_identity_posterior_identifies_the_episodes(small_fit):
    _, tree = small_fit
    identity = tree["posterior"][IDENTITY_VARIABLE].mean(("chain", "draw")).values
    assert identity.shape == (N_EPISODES, 2)
    np.testing.assert_array_equal(identity.argmax(1), LABELS)
    assert identity.max(1).min() > 0.99  # 240 readings ~2 sd apart leave no doubt


def test_log_likelihood_group_is_the_models_factor(small_fit, activity_data):
    mcmc, tree = small_fit
    model = functools.partial(
        occupant_model,
        n_occupants=2,
        n_activities=3,
        marginalize_identity=True,
        order_occupants=True,
    )
    reference = log_likelihood(model, mcmc.get_samples(), activity_data)["episode_log_likelihood"]
    ours = tree["log_likelihood"]["episode_log_likelihood"].values.reshape(reference.shape)
    # same float32 sums in another order: ~1e-5 relative on values of about -450
    np.testing.assert_allclose(ours, np.asarray(reference), rtol=1e-5)


@pytest.mark.slow
def test_loo_prefers_12d_on_activity_specific_data(activity_fits):
    table = compare_representations({name: fit[1] for name, fit in activity_fits.items()})
    assert table.index[0] == "12d"
    assert table.loc["4d", "elpd_diff"] < -4 * table.loc["4d", "dse"]


@pytest.mark.slow
def test_loo_does_not_prefer_12d_on_activity_free_data(flat_fits):
    table = compare_representations(flat_fits)
    # The 12d model only adds parameters: it must not come out ahead beyond its noise.
    elpd_gain = table.loc["12d", "elpd"] - table.loc["4d", "elpd"]
    assert elpd_gain < 2 * max(table.loc["12d", "dse"], table.loc["4d", "dse"])
    assert table.index[0] == "4d"
