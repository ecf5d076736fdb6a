"""JS divergences against scipy quadrature and their properties; KS against scipy.stats."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate as integrate
import scipy.stats as stats
from hypothesis import given, settings
from hypothesis import strategies as st

from inference import (
    jsd_algorithm1,
    jsd_gaussian,
    jsd_on_grid,
    ks_two_sample,
    preference_divergence,
)
from models import Preferences, ReadingGrid

LN2 = float(np.log(2.0))
PAIRS = [
    (22.0, 1.0, 23.0, 1.0),
    (22.0, 0.5, 22.0, 3.0),
    (20.0, 1.0, 28.0, 0.5),
    (50.0, 1.0, 60.0, 5.0),
    (22.0, 0.5, 22.0, 10.0),
    (45.0, 1.0, 47.0, 1.5),
]
# The quadrature JS in float32: measured against scipy within 2e-7; 1e-6 leaves room.
QUADRATURE_ATOL = 1e-6
# Algorithm 1 on a 512-point grid over +/-6 std: discretisation and truncation (2e-9 mass)
# errors measured below 2e-7 on PAIRS; 1e-5 on the squared value is a loose discretisation bound.
ALGORITHM1_ATOL = 1e-5
PROPERTY_SETTINGS = settings(max_examples=30, derandomize=True, deadline=None)


def scipy_jsd(mean_a, std_a, mean_b, std_b):
    """JS divergence by adaptive quadrature (float64) of the pointwise mixture divergence."""

    def integrand(x):
        a = stats.norm.pdf(x, mean_a, std_a)
        b = stats.norm.pdf(x, mean_b, std_b)
        m = 0.5 * (a + b)
        return 0.5 * ((a * np.log(a / m) if a > 0 else 0.0) + (b * np.log(b / m) if b > 0 else 0.0))

    low = min(mean_a - 12 * std_a, mean_b - 12 * std_b)
    high = max(mean_a + 12 * std_a, mean_b + 12 * std_b)
    return integrate.quad(integrand, low, high, points=[mean_a, mean_b], limit=500)[0]


@pytest.mark.parametrize("pair", PAIRS)
def test_gaussian_jsd_matches_scipy_quadrature(pair):
    assert float(jsd_gaussian(*pair)) == pytest.approx(scipy_jsd(*pair), abs=QUADRATURE_ATOL)


@pytest.mark.parametrize("jit", [False, True])
def test_algorithm1_approximates_exact_jsd(jit):
    function = jax.jit(jsd_algorithm1) if jit else jsd_algorithm1
    parameters = [jnp.array(column) for column in zip(*PAIRS, strict=True)]
    squared = np.asarray(function(*parameters)) ** 2
    exact = np.asarray(jsd_gaussian(*parameters))
    np.testing.assert_allclose(squared, exact, atol=ALGORITHM1_ATOL)


def test_amplification_scales_and_far_pairs_reach_ln2():
    base = float(jsd_algorithm1(22.0, 1.0, 23.0, 1.0))
    assert float(jsd_algorithm1(22.0, 1.0, 23.0, 1.0, amplification=3.0)) == pytest.approx(
        3 * base, rel=1e-6
    )
    # 40 std apart: no overlap in float32, divergence ln 2 (sqrt for Algorithm 1)
    assert float(jsd_gaussian(30.0, 1.0, 70.0, 1.0)) == pytest.approx(LN2, abs=1e-6)
    assert float(jsd_algorithm1(30.0, 1.0, 70.0, 1.0)) == pytest.approx(np.sqrt(LN2), abs=1e-6)


gaussian = st.tuples(st.floats(15.0, 70.0), st.floats(0.3, 8.0))


@PROPERTY_SETTINGS
@given(a=gaussian, b=gaussian)
def test_jsd_symmetric_bounded_and_zero_on_identical(a, b):
    for function in (jsd_gaussian, lambda *p: jsd_algorithm1(*p) ** 2):
        forward = float(function(*a, *b))
        backward = float(function(*b, *a))
        assert forward == pytest.approx(backward, abs=1e-6)  # float32 rounding only
        assert -1e-7 <= forward <= LN2 + 1e-6
        assert float(function(*a, *a)) == pytest.approx(0.0, abs=1e-6)


def test_ks_matches_scipy(rng):
    for x, y in (
        (rng.normal(0, 1, 50), rng.normal(0.5, 1, 70)),
        (rng.normal(0, 1, 300), rng.normal(0, 2, 200)),
        (rng.integers(0, 5, 40).astype(float), rng.integers(0, 6, 60).astype(float)),  # ties
    ):
        statistic, pvalue = ks_two_sample(jnp.asarray(x), jnp.asarray(y))
        reference = stats.ks_2samp(x, y)
        # D is a ratio of integer counts: exact up to float32 rounding
        assert float(statistic) == pytest.approx(reference.statistic, abs=1e-6)
        effective = len(x) * len(y) / (len(x) + len(y))
        asymptotic = stats.kstwobign.sf(np.sqrt(effective) * reference.statistic)
        assert float(pvalue) == pytest.approx(asymptotic, abs=1e-5)  # float32 series


def test_ks_large_samples_agree_with_scipy_asymptotic(rng):
    x, y = rng.normal(0, 1, 2000), rng.normal(0.05, 1, 1500)
    _, pvalue = ks_two_sample(jnp.asarray(x), jnp.asarray(y))
    # scipy's "asymp" uses kstwo(round(n_eff)); it approaches kstwobign as n grows
    assert float(pvalue) == pytest.approx(stats.ks_2samp(x, y, method="asymp").pvalue, abs=5e-3)
    _, same = ks_two_sample(jnp.asarray(x), jnp.asarray(x))
    assert float(same) == 1.0


def test_masked_ks_equals_ks_of_the_kept_values(rng):
    x, y = rng.normal(0, 1, 60), rng.normal(0.3, 1.5, 45)
    x_mask, y_mask = rng.random(60) < 0.7, rng.random(45) < 0.5
    masked = ks_two_sample(jnp.asarray(x), jnp.asarray(y), jnp.asarray(x_mask), jnp.asarray(y_mask))
    kept = ks_two_sample(jnp.asarray(x[x_mask]), jnp.asarray(y[y_mask]))
    # the same sorted counts either way: equal up to float32 rounding of the count ratios
    np.testing.assert_allclose(np.asarray(masked), np.asarray(kept), atol=1e-6)
    assert float(masked[0]) == pytest.approx(
        stats.ks_2samp(x[x_mask], y[y_mask]).statistic, abs=1e-6
    )


def cells(mean, std):
    return Preferences(mean=jnp.asarray(mean, dtype=float), std=jnp.asarray(std, dtype=float))


def test_preference_divergence_combines_observed_activities():
    episode = cells([[22.0, 50.0], [24.0, 50.0], [0.0, 0.0]], np.ones((3, 2)))
    stored = cells([[23.0, 50.0], [24.0, 55.0], [30.0, 30.0]], np.ones((3, 2)))
    counts = jnp.array([4, 6, 0])
    per_cell = np.asarray(jsd_algorithm1(episode.mean, episode.std, stored.mean, stored.std))
    mean = float(preference_divergence(episode, stored, counts))
    assert mean == pytest.approx(per_cell[:2].mean(), rel=1e-6)
    largest = float(preference_divergence(episode, stored, counts, combine="max"))
    assert largest == pytest.approx(per_cell[:2].max(), rel=1e-6)
    exact = float(preference_divergence(episode, stored, counts, method="gaussian"))
    assert exact == pytest.approx(mean, abs=1e-4)  # same quantity, no discretisation
    none = preference_divergence(episode, stored, jnp.zeros(3, int))
    assert float(none) == np.inf


def test_preference_divergence_broadcasts_over_a_pool():
    episode = cells(np.full((3, 2), 22.0), np.ones((3, 2)))
    pool = cells(np.stack([np.full((3, 2), 22.0), np.full((3, 2), 25.0)]), np.ones((2, 3, 2)))
    divergences = np.asarray(preference_divergence(episode, pool, jnp.ones(3, int)))
    assert divergences.shape == (2,)
    assert divergences[0] == pytest.approx(0.0, abs=1e-3) and divergences[1] > 0.5


@pytest.mark.parametrize(("option", "value"), [("method", "kl"), ("combine", "median")])
def test_preference_divergence_errors(option, value):
    episode = cells(np.zeros((3, 2)), np.ones((3, 2)))
    with pytest.raises(ValueError, match=option):
        preference_divergence(episode, episode, jnp.ones(3), **{option: value})


@pytest.mark.parametrize(
    ("a", "b"),
    [((22.3, 0.8), (23.1, 1.4)), ((22.0, 0.0), (22.2, 0.0)), ((15.2, 2.0), (28.7, 0.3))],
)
def test_jsd_on_grid_is_the_js_of_the_readings_distributions(a, b):
    """Against scipy's Jensen-Shannon distance of the two cell-probability vectors of the
    1 °C grid 15..29 (ends censored); std 0 is a point mass on the mean's cell."""
    points = np.arange(15.0, 30.0)

    def cells(mean, std):
        law = stats.norm(mean, max(std, 1e-9))  # the std -> 0 limit for scipy
        upper = np.append(points[:-1] + 0.5, np.inf)
        lower = np.insert(points[1:] - 0.5, 0, -np.inf)
        return law.cdf(upper) - law.cdf(lower)

    from scipy.spatial.distance import jensenshannon

    expected = jensenshannon(cells(*a), cells(*b))  # sqrt(JS), natural log
    got = jsd_on_grid(*a, *b, low=15.0, high=29.0, step=1.0)
    # float32 cell probabilities; the square root amplifies errors of a JS near 0
    assert float(got) == pytest.approx(expected, abs=2e-3)


def test_preference_divergence_on_a_grid_uses_the_grid():
    grid = ReadingGrid(low=(15.0, 30.0), high=(29.0, 70.0), step=(1.0, 5.0))
    same_cell = Preferences(mean=jnp.array([[22.1, 50.0]]), std=jnp.zeros((1, 2)))
    other = Preferences(mean=jnp.array([[[21.9, 51.0]]]), std=jnp.zeros((1, 1, 2)))
    counts = jnp.array([40])
    # both point masses on the cell (22 °C, 50 %RH): the same readings, divergence 0
    assert float(preference_divergence(same_cell, other, counts, grid=grid)[0]) == pytest.approx(0)
    apart = Preferences(mean=jnp.array([[[24.0, 50.0]]]), std=jnp.zeros((1, 1, 2)))
    # temperature cells disjoint (sqrt(ln 2)), humidity equal (0): the mean of the two
    value = float(preference_divergence(same_cell, apart, counts, grid=grid)[0])
    assert value == pytest.approx(np.sqrt(np.log(2.0)) / 2, abs=1e-5)
