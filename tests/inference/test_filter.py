"""The online belief filter against numpyro's enumeration of z and brute-force Bayes (scipy)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats as stats
from hypothesis import given, settings
from hypothesis import strategies as st
from numpyro.infer.util import log_density
from scipy.special import logsumexp as np_logsumexp

from inference import (
    FilterConfig,
    belief_probabilities,
    episode_log_evidence,
    filter_episode,
    filter_params,
    init_belief,
    update_belief,
)
from models import (
    STD_FLOOR,
    Preferences,
    ReadingGrid,
    episode_batch,
    occupant_model,
    validated_preferences,
)
from tests.inference.conftest import sample_episode, student_t_predictive_then_update

N_STEPS = 24  # one fixed episode length so that every jitted function compiles once
# Beliefs are probabilities from float32 log-likelihood sums of ~50 terms: ~1e-6 absolute error.
BELIEF_ATOL = 1e-5
PROPERTY_SETTINGS = settings(max_examples=20, derandomize=True, deadline=None)


@pytest.fixture(scope="module")
def run_filter():
    """Jitted filter_episode for each likelihood (compiled once per config)."""
    return jax.jit(filter_episode, static_argnums=5)


def enumerated_posterior(preferences, episode, identity_probs):
    """Posterior of z for one episode from numpyro's log_density with z set to each value."""
    batch = episode_batch(*(np.asarray(a)[None] for a in episode))
    kwargs = dict(preferences=preferences, identity_probs=identity_probs)
    n_occupants = preferences.mean.shape[0]
    joint = [
        float(log_density(occupant_model, (batch, n_occupants), kwargs, {"z": jnp.array([i])})[0])
        for i in range(n_occupants)
    ]
    return np.exp(np.asarray(joint) - np_logsumexp(joint))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("n_activities", [3, 1])
def test_plugin_filter_equals_numpyro_enumeration(pool_12d, run_filter, seed, n_activities):
    rng = np.random.default_rng(seed)
    pool = validated_preferences(pool_12d.mean[:, :n_activities], pool_12d.std[:, :n_activities])
    episode = sample_episode(rng, pool, occupant=seed % 2, n_steps=N_STEPS)
    identity_probs = jnp.array([0.4, 0.6])
    config = FilterConfig()
    state = init_belief(jnp.log(identity_probs), n_activities)
    final, beliefs = run_filter(filter_params(pool, config), *episode, config, state)
    expected = enumerated_posterior(pool, episode, identity_probs)
    np.testing.assert_allclose(np.asarray(belief_probabilities(final)), expected, atol=BELIEF_ATOL)
    np.testing.assert_allclose(np.asarray(beliefs[-1]), expected, atol=BELIEF_ATOL)


def brute_force_plugin(pool, episode, floor):
    """Posterior of z under a uniform prior: products of scipy Normal densities (float64)."""
    log_joint = brute_force_plugin_log_evidence(pool, episode, floor)
    return np.exp(log_joint - np_logsumexp(log_joint))


def brute_force_plugin_log_evidence(pool, episode, floor):
    """Each occupant's log-likelihood of the episode: sums of scipy Normal log densities."""
    activity, temperature, humidity, valid = episode
    mean = np.asarray(pool.mean)
    std = np.maximum(np.asarray(pool.std), floor)
    log_joint = np.zeros(mean.shape[0])
    for k, t, h, ok in zip(activity, temperature, humidity, valid, strict=True):
        if ok:
            log_joint += stats.norm.logpdf(t, mean[:, k, 0], std[:, k, 0])
            log_joint += stats.norm.logpdf(h, mean[:, k, 1], std[:, k, 1])
    return log_joint


def brute_force_conjugate(pool, episode, config):
    """Posterior of z with preferences integrated out: sequential scipy Student-t predictives."""
    log_joint = brute_force_conjugate_log_evidence(pool, episode, config)
    return np.exp(log_joint - np_logsumexp(log_joint))


def brute_force_conjugate_log_evidence(pool, episode, config):
    """Each occupant's log marginal likelihood of the episode: the sum of its sequential scipy
    Student-t predictives.

    Written independently of the library: the NIG update is done one observation at a time.
    """
    activity, temperature, humidity, valid = episode
    prior = config.prior.nig()
    n_occupants, n_activities, _ = pool.mean.shape
    count = config.pseudo_count
    mean = np.asarray(pool.mean, dtype=float)
    std = np.maximum(np.asarray(pool.std, dtype=float), config.floor)
    loc0, kappa0, alpha0, beta0 = (np.asarray(part, dtype=float) for part in prior)
    # the pool entry as `count` observations with that mean and population sd
    kappa = kappa0 + count + np.zeros_like(mean)
    loc = (kappa0 * loc0 + count * mean) / kappa
    alpha = alpha0 + count / 2 + np.zeros_like(mean)
    beta = beta0 + count * std**2 / 2 + kappa0 * count * (mean - loc0) ** 2 / (2 * kappa)
    log_joint = np.zeros(n_occupants)
    for k, t, h, ok in zip(activity, temperature, humidity, valid, strict=True):
        if not ok:
            continue
        for v, x in enumerate((t, h)):
            cell = (slice(None), k, v)  # every occupant's NIG at once
            law = student_t_predictive_then_update((loc, kappa, alpha, beta), cell, x)
            log_joint += law.logpdf(x)
    return log_joint


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
@pytest.mark.parametrize("jit", [False, True])
def test_filter_equals_brute_force(pool_12d, run_filter, likelihood, jit):
    rng = np.random.default_rng(7)
    # a std below the floor checks that the floor is applied
    pool = validated_preferences(pool_12d.mean, pool_12d.std.at[0, 0, 0].set(0.2))
    episode = sample_episode(rng, pool, occupant=1, n_steps=N_STEPS)
    config = FilterConfig(likelihood=likelihood, pseudo_count=6.0)
    function = run_filter if jit else filter_episode
    final, _ = function(filter_params(pool, config), *episode, config)
    if likelihood == "plugin":
        expected = brute_force_plugin(pool, episode, config.floor)
    else:
        expected = brute_force_conjugate(pool, episode, config)
    np.testing.assert_allclose(np.asarray(belief_probabilities(final)), expected, atol=BELIEF_ATOL)


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
def test_evidence_matches_final_belief(pool_12d, run_filter, likelihood):
    """The closed-form episode evidence, normalised, is the filter's sequential posterior."""
    episode = sample_episode(np.random.default_rng(3), pool_12d, occupant=0, n_steps=N_STEPS)
    config = FilterConfig(likelihood=likelihood)
    params = filter_params(pool_12d, config)
    final, _ = run_filter(params, *episode, config)
    evidence = episode_log_evidence(params, *episode, config)
    np.testing.assert_allclose(
        np.asarray(jax.nn.softmax(evidence)),
        np.asarray(belief_probabilities(final)),
        atol=BELIEF_ATOL,
    )


episode_strategy = st.tuples(
    st.lists(st.integers(0, 2), min_size=N_STEPS, max_size=N_STEPS),
    st.lists(st.floats(15.0, 29.0), min_size=N_STEPS, max_size=N_STEPS),
    st.lists(st.floats(30.0, 70.0), min_size=N_STEPS, max_size=N_STEPS),
    st.lists(st.booleans(), min_size=N_STEPS, max_size=N_STEPS),
)


def as_arrays(episode):
    activity, temperature, humidity, valid = episode
    return (
        np.asarray(activity, np.int32),
        np.asarray(temperature, np.float32),
        np.asarray(humidity, np.float32),
        np.asarray(valid, bool),
    )


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
@PROPERTY_SETTINGS
@given(episode=episode_strategy, order=st.permutations(range(N_STEPS)))
def test_belief_is_a_distribution_independent_of_order(
    pool_12d, run_filter, likelihood, episode, order
):
    config = FilterConfig(likelihood=likelihood)
    params = filter_params(pool_12d, config)
    arrays = as_arrays(episode)
    _, beliefs = run_filter(params, *arrays, config)
    beliefs = np.asarray(beliefs)
    assert np.all(beliefs >= 0)
    np.testing.assert_allclose(beliefs.sum(-1), 1.0, atol=1e-5)  # float32 normalisation
    permuted = tuple(a[np.asarray(order)] for a in arrays)
    _, permuted_beliefs = run_filter(params, *permuted, config)
    # products of the same factors in another order: float32 rounding only
    np.testing.assert_allclose(np.asarray(permuted_beliefs[-1]), beliefs[-1], atol=1e-4)


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
@PROPERTY_SETTINGS
@given(episode=episode_strategy, spoil=st.lists(st.booleans(), min_size=N_STEPS, max_size=N_STEPS))
def test_masked_and_nan_observations_change_nothing(
    pool_12d, run_filter, likelihood, episode, spoil
):
    """Invalid steps, and valid steps reading NaN, leave the belief and moments as they were."""
    config = FilterConfig(likelihood=likelihood)
    params = filter_params(pool_12d, config)
    activity, temperature, humidity, valid = as_arrays(episode)
    spoil = np.asarray(spoil)
    reference, _ = run_filter(params, activity, temperature, humidity, valid & ~spoil, config)
    # the same episode where spoiled valid steps read NaN and spoiled invalid steps read garbage
    nan_temperature = np.where(spoil & valid, np.nan, temperature).astype(np.float32)
    garbage_humidity = np.where(spoil & ~valid, 1e6, humidity).astype(np.float32)
    spoiled, _ = run_filter(params, activity, nan_temperature, garbage_humidity, valid, config)
    for got, want in zip(jax.tree.leaves(spoiled), jax.tree.leaves(reference), strict=True):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))


def test_single_invalid_step_is_identity(pool_12d):
    config = FilterConfig()
    params = filter_params(pool_12d, config)
    state = update_belief(init_belief(2), params, 0, 25.0, 50.0, True, config)
    for temperature, valid in ((24.0, False), (np.nan, True)):
        after = update_belief(state, params, 1, temperature, 50.0, valid, config)
        for got, want in zip(jax.tree.leaves(after), jax.tree.leaves(state), strict=True):
            np.testing.assert_array_equal(np.asarray(got), np.asarray(want))


def test_init_belief_prior_is_the_default_float_whatever_its_dtype(pool_12d, run_filter):
    """A float16 log prior gives a float32 belief (the filter's carry), which filter_episode
    accepts and which keeps the prior's odds (to float16 rounding)."""
    log_prior = np.log(np.array([0.25, 0.75], np.float16))
    state = init_belief(log_prior)
    assert state.log_belief.dtype == jnp.float32
    # float16 logs of 0.25 and 0.75: 3 decimal digits
    np.testing.assert_allclose(np.asarray(belief_probabilities(state)), [0.25, 0.75], atol=1e-3)
    episode = sample_episode(np.random.default_rng(23), pool_12d, occupant=0, n_steps=N_STEPS)
    config = FilterConfig()
    final, _ = run_filter(filter_params(pool_12d, config), *episode, config, state)
    assert final.log_belief.dtype == jnp.float32
    # Bayes' rule with this prior: float32 evidences (BELIEF_ATOL) and float16 prior rounding
    log_joint = np.log([0.25, 0.75]) + brute_force_plugin_log_evidence(
        pool_12d, episode, config.floor
    )
    np.testing.assert_allclose(
        np.asarray(belief_probabilities(final)),
        np.exp(log_joint - np_logsumexp(log_joint)),
        atol=1e-3,
    )


def test_init_belief_prior_and_excluded_slots():
    state = init_belief(jnp.log(jnp.array([2.0, 6.0, 0.0])))
    np.testing.assert_allclose(
        np.asarray(belief_probabilities(state)), [0.25, 0.75, 0.0], atol=1e-7
    )
    uniform = init_belief(4, n_activities=1)
    np.testing.assert_allclose(np.asarray(belief_probabilities(uniform)), 0.25, atol=1e-7)
    assert uniform.moments.count.shape == (1,)


def test_excluded_slot_stays_excluded(pool_12d):
    params = filter_params(pool_12d)
    state = init_belief(jnp.array([0.0, -jnp.inf]))
    state = update_belief(state, params, 0, 25.0, 52.0, True)
    np.testing.assert_array_equal(np.asarray(belief_probabilities(state)), [1.0, 0.0])


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
def test_vmap_over_ten_thousand_homes(pool_12d, likelihood):
    n_homes = 10_000
    config = FilterConfig(likelihood=likelihood)
    params = filter_params(pool_12d, config)
    states = jax.vmap(lambda _: init_belief(2))(jnp.arange(n_homes))
    key_temperature, key_humidity = jax.random.split(jax.random.key(0))
    step = jax.jit(jax.vmap(update_belief, in_axes=(0, None, 0, 0, 0, 0, None)), static_argnums=6)
    states = step(
        states,
        params,
        jnp.arange(n_homes) % 3,
        24.0 + jax.random.normal(key_temperature, (n_homes,)),
        50.0 + jax.random.normal(key_humidity, (n_homes,)),
        jnp.ones(n_homes, bool),
        config,
    )
    assert states.log_belief.shape == (n_homes, 2)
    assert states.moments.mean.shape == (n_homes, 3, 2)
    assert bool(jnp.all(jnp.isfinite(states.log_belief)))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("likelihood", "student"),
        ("std_floor", (0.5, 0.0)),
        ("pseudo_count", -1.0),
        ("std_floor", (1.0,)),
    ],
)
def test_filter_config_errors(field, value):
    with pytest.raises(ValueError, match=field):
        FilterConfig(**{field: value})


# --- readings on the home's grid (1 °C from 15 to 29, 5 %RH from 30 to 70) -------------------
HOME_GRID = ReadingGrid(low=(15.0, 30.0), high=(29.0, 70.0), step=(1.0, 5.0))


def grid_episode(seed, pool, occupant):
    """A synthetic episode rounded to HOME_GRID and clipped to its ends, as the home reads TH."""
    activity, temperature, humidity, valid = sample_episode(
        np.random.default_rng(seed), pool, occupant=occupant, n_steps=N_STEPS
    )
    temperature = np.clip(np.round(temperature), 15.0, 29.0).astype(np.float32)
    humidity = np.clip(5.0 * np.round(humidity / 5.0), 30.0, 70.0).astype(np.float32)
    return activity, temperature, humidity, valid


def cell_probability(distribution, value, low, high, step):
    """scipy: the probability of the grid point's cell, ends censored (the model's definition)."""
    lower = -np.inf if value - step / 2 <= low else value - step / 2
    upper = np.inf if value + step / 2 >= high else value + step / 2
    return distribution.cdf(upper) - distribution.cdf(lower)


@pytest.mark.parametrize("n_activities", [3, 1])
def test_grid_filter_equals_numpyro_enumeration(pool_12d, run_filter, n_activities):
    """The plug-in filter on a grid against numpyro's enumeration of z in the grid model."""
    pool = validated_preferences(pool_12d.mean[:, :n_activities], pool_12d.std[:, :n_activities])
    episode = grid_episode(5, pool, occupant=1)
    identity_probs = jnp.array([0.3, 0.7])
    config = FilterConfig(grid=HOME_GRID)
    state = init_belief(jnp.log(identity_probs), n_activities)
    final, _ = run_filter(filter_params(pool, config), *episode, config, state)
    batch = episode_batch(*(np.asarray(a)[None] for a in episode))
    kwargs = dict(preferences=pool, identity_probs=identity_probs, grid=HOME_GRID)
    joint = [
        float(log_density(occupant_model, (batch, 2), kwargs, {"z": jnp.array([i])})[0])
        for i in range(2)
    ]
    expected = np.exp(np.asarray(joint) - np_logsumexp(joint))
    np.testing.assert_allclose(np.asarray(belief_probabilities(final)), expected, atol=BELIEF_ATOL)


def brute_force_grid(pool, episode, config):
    """Posterior of z from scipy cell probabilities: Normal cells (plug-in) or sequential
    Student-t cells of the NIG updated with each reading as an exact value (conjugate)."""
    log_joint = brute_force_grid_log_evidence(pool, episode, config)
    return np.exp(log_joint - np_logsumexp(log_joint))


def brute_force_grid_log_evidence(pool, episode, config):
    """Each occupant's log probability of the episode's grid readings (as brute_force_grid)."""
    activity, temperature, humidity, valid = episode
    mean = np.asarray(pool.mean, dtype=float)
    std = np.maximum(np.asarray(pool.std, dtype=float), config.floor)
    nig = [np.asarray(p, float) for p in config.prior.nig()]
    point_mass = np.maximum(std, 1e-9)  # scipy's normal needs a scale > 0: the sigma -> 0 limit
    count = config.pseudo_count
    kappa = nig[1] + count + np.zeros_like(mean)
    loc = (nig[1] * nig[0] + count * mean) / kappa
    alpha = nig[2] + count / 2 + np.zeros_like(mean)
    beta = nig[3] + count * std**2 / 2 + nig[1] * count * (mean - nig[0]) ** 2 / (2 * kappa)
    grid = config.grid
    log_joint = np.zeros(mean.shape[0])
    for k, t, h, ok in zip(activity, temperature, humidity, valid, strict=True):
        if not ok:
            continue
        for v, x in enumerate((t, h)):
            limits = (grid.low[v], grid.high[v], grid.step[v])
            for i in range(mean.shape[0]):
                if config.likelihood == "plugin":
                    law = stats.norm(mean[i, k, v], point_mass[i, k, v])
                else:
                    law = student_t_predictive_then_update((loc, kappa, alpha, beta), (i, k, v), x)
                log_joint[i] += np.log(cell_probability(law, float(x), *limits))
    return log_joint


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
def test_grid_filter_and_evidence_equal_brute_force(pool_12d, run_filter, likelihood):
    """Filter and whole-episode evidence on a grid, no floor, one pool std 0 (a point mass)."""
    pool = validated_preferences(pool_12d.mean, pool_12d.std)
    episode = grid_episode(11, pool, occupant=0)
    pool = Preferences(pool.mean, pool.std.at[1, 2, 1].set(0.0))
    config = FilterConfig(likelihood=likelihood, grid=HOME_GRID, pseudo_count=6.0)
    assert config.floor == (0.0, 0.0)  # on a grid no floor is needed
    params = filter_params(pool, config)
    final, beliefs = run_filter(params, *episode, config)
    expected_log_evidence = brute_force_grid_log_evidence(pool, episode, config)
    expected = np.exp(expected_log_evidence - np_logsumexp(expected_log_evidence))
    # float32 cell probabilities summed over ~40 terms against float64 scipy
    np.testing.assert_allclose(np.asarray(belief_probabilities(final)), expected, atol=BELIEF_ATOL)
    evidence = np.asarray(episode_log_evidence(params, *episode, config))
    np.testing.assert_allclose(jax.nn.softmax(evidence), expected, atol=BELIEF_ATOL)
    # The evidence itself, invalid steps (11 of 24 here) adding nothing: float32 sums of log
    # probabilities against float64 scipy, measured up to 1.1e-5 nats apart
    np.testing.assert_allclose(evidence, expected_log_evidence, rtol=0, atol=1e-3)
    assert np.all(np.isfinite(np.asarray(beliefs)))


def test_grid_point_mass_entry_is_proper(run_filter):
    """A pool entry of std 0 gives its own grid point probability 1 and other points almost 0,
    and a reading off every entry's point still leaves a finite, normalised belief."""
    pool = validated_preferences([[[22.0, 50.0]], [[24.0, 50.0]]], [[[1.0, 1.0]], [[1.0, 1.0]]])
    pool = Preferences(pool.mean, jnp.zeros_like(pool.std))
    config = FilterConfig(grid=HOME_GRID)
    params = filter_params(pool, config)
    activity = np.zeros(N_STEPS, np.int32)
    valid = np.ones(N_STEPS, bool)
    humidity = np.full(N_STEPS, 50.0, np.float32)
    on_first = np.full(N_STEPS, 22.0, np.float32)
    final, _ = run_filter(params, activity, on_first, humidity, valid, config)
    np.testing.assert_allclose(np.asarray(belief_probabilities(final)), [1.0, 0.0], atol=1e-6)
    evidence = episode_log_evidence(params, activity, on_first, humidity, valid, config)
    assert float(evidence[0]) == pytest.approx(0.0, abs=1e-5)  # probability 1 per reading
    between = np.full(N_STEPS, 23.0, np.float32)  # one step from both point masses
    final, beliefs = run_filter(params, activity, between, humidity, valid, config)
    assert np.all(np.isfinite(np.asarray(beliefs)))
    np.testing.assert_allclose(np.asarray(belief_probabilities(final)), [0.5, 0.5], atol=1e-5)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"std_floor": (0.5, 0.0)}, "std_floor"),  # continuous readings need a positive floor
        ({"grid": HOME_GRID, "std_floor": (-0.5, 0.0)}, "std_floor"),
        ({"grid": (1.0, 5.0)}, "grid"),
    ],
)
def test_grid_config_errors(kwargs, field):
    with pytest.raises(ValueError, match=field):
        FilterConfig(**kwargs)


@pytest.fixture(scope="module")
def close_pool_4d():
    """A 4d pool (one preference row for every activity) of two occupants a fifth of a std
    apart, so that 24 steps leave the belief far from 0 and 1 and a wrong likelihood shows in
    it. (A fixture, not a module constant: building JAX arrays at import would start JAX's
    threads in mutmut's forkserver, and its forked children would deadlock.)"""
    return validated_preferences([[[24.0, 50.0]], [[24.2, 50.4]]], [[[1.0, 2.0]], [[1.1, 2.2]]])


def rows_of(pool, episode):
    """The episode with each activity replaced by its pool row (0 for a 4d pool): the brute
    forces index the pool by the activity itself."""
    activity, *readings = episode
    rows = activity if pool.mean.shape[1] > 1 else np.zeros_like(activity)
    return (rows, *readings)


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
@pytest.mark.parametrize("n_activities", [3, 1])
def test_evidence_equals_brute_force_log_likelihood(pool_12d, likelihood, n_activities):
    """The evidence itself, not only its softmax (the plug-in's and the conjugate's normalised
    beliefs on pool_12d agree to BELIEF_ATOL; their evidences differ by more than 0.1 nats); on a
    4d pool every activity's readings update the one row."""
    pool = validated_preferences(pool_12d.mean[:, :n_activities], pool_12d.std[:, :n_activities])
    episode = sample_episode(np.random.default_rng(13), pool, occupant=0, n_steps=N_STEPS)
    config = FilterConfig(likelihood=likelihood)
    if likelihood == "plugin":
        expected = brute_force_plugin_log_evidence(pool, rows_of(pool, episode), config.floor)
    else:
        expected = brute_force_conjugate_log_evidence(pool, rows_of(pool, episode), config)
    evidence = np.asarray(episode_log_evidence(filter_params(pool, config), *episode, config))
    # float32 sums of ~40 log densities against float64 scipy: measured up to 6e-5 nats apart;
    # the wrong likelihood or activity rows move an evidence by at least 0.17 nats
    np.testing.assert_allclose(evidence, expected, rtol=0, atol=1e-3)


def test_conjugate_filter_on_a_4d_pool_pools_the_activities(close_pool_4d, run_filter):
    """With the default start, a 4d pool's episode moments have one row, fed by every activity:
    the belief is the brute-force posterior of the episode read as one activity."""
    pool = close_pool_4d
    episode = sample_episode(np.random.default_rng(17), pool, occupant=1, n_steps=N_STEPS)
    config = FilterConfig(likelihood="conjugate", pseudo_count=6.0)
    final, _ = run_filter(filter_params(pool, config), *episode, config)
    assert final.moments.count.shape == (1,)
    assert float(final.moments.count[0]) == np.sum(episode[3])  # every valid step counted
    expected = brute_force_conjugate(pool, rows_of(pool, episode), config)
    assert 0.05 < expected[0] < 0.95  # the belief is not saturated: a wrong update would show
    np.testing.assert_allclose(np.asarray(belief_probabilities(final)), expected, atol=BELIEF_ATOL)


def test_std_floor_given_is_stored_as_a_tuple_and_applied(pool_12d):
    """A floor given as a list is kept as a tuple of floats (configs are hashable static jit
    arguments) and replaces the likelihood's own floor in filter_params."""
    config = FilterConfig(std_floor=[0.9, 2])
    assert config.std_floor == (0.9, 2.0)
    assert isinstance(config.std_floor, tuple)
    assert config.floor == (0.9, 2.0)
    assert hash(config) == hash(FilterConfig(std_floor=(0.9, 2.0)))
    params = filter_params(pool_12d, config)
    np.testing.assert_allclose(
        np.asarray(params.preferences.std),
        np.maximum(np.asarray(pool_12d.std), [0.9, 2.0]),
        rtol=1e-7,  # float32 copies of the same numbers
    )
    assert FilterConfig().floor == STD_FLOOR
    # on a grid a floor of 0 (no floor) and below 1 are allowed
    assert FilterConfig(grid=HOME_GRID, std_floor=(0.0, 0.5)).floor == (0.0, 0.5)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"std_floor": (0.0, 1.0)},
            "std_floor=(0.0, 1.0): expected two finite floats > 0 (continuous readings)",
        ),
        (
            {"std_floor": (np.inf, 1.0)},
            "std_floor=(inf, 1.0): expected two finite floats > 0 (continuous readings)",
        ),
        (
            {"grid": HOME_GRID, "std_floor": (0.0, -1.0)},
            "std_floor=(0.0, -1.0): expected two finite floats ≥ 0",
        ),
        (
            {"grid": HOME_GRID, "std_floor": (0.0, 0.0, 0.0)},
            "std_floor=(0.0, 0.0, 0.0): expected two finite floats ≥ 0",
        ),
        ({"pseudo_count": 0.0}, "pseudo_count=0.0: must be a finite float > 0"),
        ({"pseudo_count": np.inf}, "pseudo_count=inf: must be a finite float > 0"),
    ],
)
def test_filter_config_error_messages(kwargs, message):
    with pytest.raises(ValueError) as error:
        FilterConfig(**kwargs)
    assert str(error.value) == message


def cell_log_probability(mean, std, value, low, high, step):
    """scipy, float64: log cell_probability of Normal(mean, std). Above the mean the cell is
    taken in the mirror image (-value under Normal(-mean, std)), so that an upper-tail cell is a
    difference of small CDFs, not of two CDFs near 1 that cancel to 0."""
    if value <= mean:
        return np.log(cell_probability(stats.norm(mean, std), value, low, high, step))
    return np.log(cell_probability(stats.norm(-mean, std), -value, -high, -low, step))


def test_plugin_grid_tables_are_the_cell_log_probabilities(pool_12d):
    """For the plug-in filter on a grid, filter_params tabulates each entry's log probability of
    every grid point's cell (scipy Normal cells, ends censored); the conjugate filter has none."""
    config = FilterConfig(grid=HOME_GRID)
    tables = filter_params(pool_12d, config).point_log_probabilities
    assert tables is not None
    mean, std = np.asarray(pool_12d.mean, float), np.asarray(pool_12d.std, float)
    n_occupants, n_activities, _ = mean.shape
    for v, table in enumerate(tables):
        low, high, step = HOME_GRID.low[v], HOME_GRID.high[v], HOME_GRID.step[v]
        points = np.arange(low, high + step / 2, step)
        expected = np.empty((n_occupants, n_activities, points.size))
        for i, k, j in np.ndindex(expected.shape):
            expected[i, k, j] = cell_log_probability(
                mean[i, k, v], std[i, k, v], points[j], low, high, step
            )
        # float32 log probabilities (down to -180 in the far tails) against float64 scipy:
        # measured up to 1.7e-7 apart relative, float32 rounding
        np.testing.assert_allclose(np.asarray(table), expected, rtol=2e-6, atol=0)
    conjugate = FilterConfig(likelihood="conjugate", grid=HOME_GRID)
    assert filter_params(pool_12d, conjugate).point_log_probabilities is None


def plugin_grid_posterior(pool, episode, grid):
    """Posterior of z under a uniform prior from scipy Normal cell probabilities, vectorised over
    the steps (for pool stds > 0 and readings near the pool's means: no tail cancellation)."""
    activity, temperature, humidity, valid = rows_of(pool, episode)
    rows = activity[valid]
    log_joint = np.zeros(pool.mean.shape[0])
    for v, reading in enumerate((temperature, humidity)):
        x = np.asarray(reading, float)[valid]
        low, high, step = grid.low[v], grid.high[v], grid.step[v]
        lower = np.where(x - step / 2 <= low, -np.inf, x - step / 2)
        upper = np.where(x + step / 2 >= high, np.inf, x + step / 2)
        mean = np.asarray(pool.mean, float)[:, rows, v]
        std = np.asarray(pool.std, float)[:, rows, v]
        cells = stats.norm.cdf(upper, mean, std) - stats.norm.cdf(lower, mean, std)
        log_joint += np.log(cells).sum(-1)
    return np.exp(log_joint - np_logsumexp(log_joint))


def test_plugin_grid_filter_without_tables_computes_the_same_cells(close_pool_4d, run_filter):
    """The tables are a lookup of the cells' probabilities: parameters without them (the cells
    then computed at each step from config.grid) give the same beliefs on grid readings."""
    pool = close_pool_4d
    episode = grid_episode(19, pool, occupant=0)
    config = FilterConfig(grid=HOME_GRID)
    params = filter_params(pool, config)
    expected = plugin_grid_posterior(pool, episode, HOME_GRID)
    # not saturated: Gaussian densities instead of the cells move the belief by 5e-3 here
    assert 0.05 < expected[0] < 0.95
    for tables in (params.point_log_probabilities, None):
        final, _ = run_filter(params._replace(point_log_probabilities=tables), *episode, config)
        # float32 cell probabilities summed over ~40 terms against float64 scipy
        np.testing.assert_allclose(
            np.asarray(belief_probabilities(final)), expected, atol=BELIEF_ATOL
        )


def test_a_pool_entry_may_be_worth_less_than_one_observation(pool_12d):
    """pseudo_count only has to be > 0: 0.5 is accepted and adds 0.5 to the prior's kappa and
    0.25 to its alpha (a NIG updated with n observations: kappa + n, alpha + n / 2)."""
    config = FilterConfig(likelihood="conjugate", pseudo_count=0.5)
    nig = filter_params(pool_12d, config).nig
    prior = config.prior.nig()  # one (2,) NIG per variable, shared by every pool cell
    shape = pool_12d.mean.shape
    # float32 sums of numbers of order 1-10
    kappa = np.broadcast_to(np.asarray(prior.kappa, float) + 0.5, shape)
    np.testing.assert_allclose(np.asarray(nig.kappa), kappa, rtol=1e-6)
    alpha = np.broadcast_to(np.asarray(prior.alpha, float) + 0.25, shape)
    np.testing.assert_allclose(np.asarray(nig.alpha), alpha, rtol=1e-6)
