"""The daily-aims model: the aims' quadrature against scipy's adaptive integration, a block of
equal readings as one piece of evidence, and the numpyro model's sampled aims against the
integrated likelihood it states."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro.handlers import condition, seed, trace
from numpyro.infer.util import log_density
from scipy import integrate, stats

from models import (
    ReadingGrid,
    aim_log_likelihood,
    episode_aim_log_likelihood,
    episode_batch,
    occupant_model,
    reading_counts,
    validated_preferences,
)

GRID = ReadingGrid(low=(15.0, 30.0), high=(29.0, 70.0), step=(1.0, 5.0))  # the home's (SPEC §1)


def cell_probability(reading, aim, std, variable):
    """scipy: the probability of ``reading``'s grid cell under Normal(aim, std), ends censored."""
    low, high, step = GRID.low[variable], GRID.high[variable], GRID.step[variable]
    lower = -np.inf if reading - step / 2 <= low else reading - step / 2
    upper = np.inf if reading + step / 2 >= high else reading + step / 2
    return stats.norm.cdf(upper, aim, std) - stats.norm.cdf(lower, aim, std)


def integrated_log_likelihood(readings, mean, std, within_std, variable):
    """scipy.integrate.quad of prod_t P(reading_t | aim, within) * Normal(aim | mean, std)."""

    def integrand(aim):
        cells = [cell_probability(x, aim, within_std, variable) for x in readings]
        return np.prod(cells) * stats.norm.pdf(aim, mean, std)

    step = GRID.step[variable]
    breaks = sorted({x + side * step / 2 for x in readings for side in (-1, 1)})
    value, _ = integrate.quad(
        integrand, mean - 12 * std, mean + 12 * std, points=breaks, limit=200, epsrel=1e-10
    )
    return np.log(value)


def one_episode(temperature, humidity, activity=None):
    n_steps = len(temperature)
    activity = np.zeros(n_steps, int) if activity is None else np.asarray(activity)
    return episode_batch(activity[None], np.asarray([temperature]), np.asarray([humidity]))


def aims_of(episodes, mean, std, within_std):
    """``episode_aim_log_likelihood`` of one occupant whose three activity rows are equal."""
    preferences = validated_preferences(
        np.broadcast_to(mean, (1, 3, 2)), np.broadcast_to(std, (1, 3, 2))
    )
    return episode_aim_log_likelihood(preferences, jnp.asarray(within_std), episodes, GRID)


# Measured in float64 against quad: ≤ 1.1e-3 nats when the spread within a day is at least one
# node (a 20th of a step); float32 sums of a few terms add ~1e-5.
QUADRATURE_ATOL = 2e-3


@pytest.mark.parametrize(
    "temperature, humidity, mean, std, within_std",
    [
        ([24, 24, 25, 24], [50, 50, 50, 55], (24.3, 52.0), (0.8, 3.0), (0.4, 2.0)),
        ([29, 29], [70, 70], (28.7, 68.0), (0.5, 2.0), (0.3, 1.0)),  # censored top cells
        ([24] * 40, [50] * 40, (24.3, 52.0), (0.8, 3.0), (0.1, 0.5)),  # a settled block
        ([15, 16, 15], [30, 30, 35], (15.6, 33.0), (1.5, 4.0), (0.6, 3.0)),  # censored bottom
    ],
)
def test_integrated_aims_match_adaptive_quadrature(temperature, humidity, mean, std, within_std):
    got = float(aims_of(one_episode(temperature, humidity), mean, std, within_std)[0, 0])
    expected = sum(
        integrated_log_likelihood(readings, mean[v], std[v], within_std[v], v)
        for v, readings in enumerate((temperature, humidity))
    )
    assert got == pytest.approx(expected, abs=QUADRATURE_ATOL)


def test_a_settled_block_is_one_piece_of_evidence():
    """With no spread within a day, 40 equal readings weigh about as much as 1: the probability
    that the aim falls in their cell (scipy), not that probability to the 40th power."""
    mean, std, tiny = (24.3, 52.0), (0.8, 3.0), (1e-6, 1e-6)
    in_cell = np.log(cell_probability(24, mean[0], std[0], 0)) + np.log(
        cell_probability(50, mean[1], std[1], 1)
    )
    one = float(aims_of(one_episode([24], [50]), mean, std, tiny)[0, 0])
    forty = float(aims_of(one_episode([24] * 40, [50] * 40), mean, std, tiny)[0, 0])
    assert one == pytest.approx(in_cell, abs=QUADRATURE_ATOL)
    # Within-day spreads below a fiftieth of a step are raised to it (models.grid), so the
    # model computed is the one at that spread: 40 readings then need the aim about two of
    # those spreads inside the cell's edges (quad at the raised spread). The quadrature resolves
    # that spread to 0.03 nats (float64, measured), less than one node.
    floor = (0.02 * GRID.step[0], 0.02 * GRID.step[1])
    at_floor = sum(
        integrated_log_likelihood([point] * 40, mean[v], std[v], floor[v], v)
        for v, point in enumerate((24, 50))
    )
    assert forty == pytest.approx(at_floor, abs=0.05)
    assert one - 0.2 < forty < one  # not 40 times the evidence of one reading


def test_activities_without_readings_and_masked_steps_contribute_nothing():
    mean, std, within = (24.3, 52.0), (0.8, 3.0), (0.3, 1.0)
    alone = aims_of(one_episode([24, 24], [50, 50]), mean, std, within)
    padded = episode_batch(
        np.array([[0, 0, 1, 2]]),
        np.array([[24.0, 24.0, 19.0, np.nan]]),
        np.array([[50.0, 50.0, 60.0, 50.0]]),
        mask=np.array([[True, True, False, True]]),
    )
    np.testing.assert_allclose(aims_of(padded, mean, std, within), alone, rtol=1e-6)


def test_counts_per_episode_activity_and_grid_point():
    episodes = episode_batch(
        np.array([[0, 0, 1, 1], [2, 2, 2, 0]]),
        np.array([[24.0, 24.0, 22.0, 23.0], [21.0, 21.0, 21.0, 29.0]]),
        np.array([[50.0, 55.0, 50.0, 50.0], [70.0, 70.0, 65.0, 30.0]]),
        mask=np.array([[True, True, True, False], [True, True, True, True]]),
    )
    readings = jnp.stack([episodes.temperature, episodes.humidity], -1)
    temperature, humidity = reading_counts(episodes.activity, readings, episodes.mask, GRID, 3)
    assert temperature.shape == (2, 3, 15) and humidity.shape == (2, 3, 9)
    assert temperature[0, 0, 24 - 15] == 2 and temperature[0, 1, 22 - 15] == 1
    assert temperature[0].sum() == 3  # the masked reading is not counted
    assert temperature[1, 2, 21 - 15] == 3 and temperature[1, 0, 29 - 15] == 1
    assert humidity[1, 2, (70 - 30) // 5] == 2 and humidity[1, 2, (65 - 30) // 5] == 1


def test_two_occupants_are_scored_apart_and_4d_shares_one_row():
    preferences = validated_preferences(
        [[[26.0, 50.0], [24.0, 50.0], [23.0, 50.0]], [[23.0, 50.0], [21.0, 50.0], [22.0, 50.0]]],
        np.full((2, 3, 2), 0.7),
    )
    episodes = one_episode([26] * 5 + [24] * 5 + [23] * 5, [50] * 15, [0] * 5 + [1] * 5 + [2] * 5)
    within = jnp.asarray((0.2, 1.0))
    per_occupant = episode_aim_log_likelihood(preferences, within, episodes, GRID)
    assert per_occupant[0, 0] > per_occupant[0, 1] + 5  # the first occupant's days
    four_d = validated_preferences(preferences.mean[:, :1], preferences.std[:, :1])
    rows_all_zero = validated_preferences(
        np.repeat(preferences.mean[:, :1], 3, 1), np.repeat(preferences.std[:, :1], 3, 1)
    )
    np.testing.assert_allclose(
        episode_aim_log_likelihood(four_d, within, episodes, GRID),
        episode_aim_log_likelihood(rows_all_zero, within, episodes, GRID),
        rtol=1e-6,
    )


def test_the_sampled_model_draws_blocks_the_integrated_likelihood_predicts():
    """The model's generative path (aims sampled, then readings) and its marginalised factor
    state one assumption: the share of sampled one-reading days at each temperature equals the
    probability the integrated likelihood gives a one-reading day there."""
    preferences = validated_preferences([[[24.4, 50.0]] * 3], [[[0.9, 2.0]] * 3])
    within = jnp.asarray((0.3, 1.0))
    n_days = 4000
    days = episode_batch(np.zeros((n_days, 1), int), np.full((n_days, 1), 24.0),
                         np.full((n_days, 1), 50.0))  # fmt: skip
    model = condition(occupant_model, {"z": jnp.zeros(n_days, jnp.int32)})
    sampled = trace(seed(model, jax.random.key(3))).get_trace(
        days, 1, preferences=preferences, observed=False, grid=GRID, daily_aims=True,
        within_std=within,
    )  # fmt: skip
    temperatures = np.asarray(sampled["temperature"]["value"][:, 0])
    humidities = np.asarray(sampled["humidity"]["value"][:, 0])
    for point in (22.0, 23.0, 24.0, 25.0, 26.0):
        day = one_episode([point], [50.0])
        log_probability = episode_aim_log_likelihood(preferences, within, day, GRID)[0, 0]
        probability = float(jnp.exp(log_probability))
        share = np.mean((temperatures == point) & (humidities == 50.0))
        # binomial sampling error of 4000 days: 4 standard errors (+ the quadrature's 1e-3)
        se = np.sqrt(probability * (1 - probability) / n_days)
        assert share == pytest.approx(probability, abs=4 * se + 1e-3)


def test_the_model_density_conditions_on_aims():
    """With z and the aims given, the model's log density is the aims' Normal plus each
    reading's cell probability around its day's aim (scipy)."""
    preferences = validated_preferences([[[24.0, 50.0], [22.0, 45.0], [23.0, 55.0]]],
                                        [[[0.8, 2.0], [0.6, 3.0], [1.0, 2.5]]])  # fmt: skip
    episodes = one_episode([24, 25, 22], [50, 50, 45], [0, 0, 1])
    aims = {"temperature_aim": jnp.array([[24.3, 22.2, 23.0]]),
            "humidity_aim": jnp.array([[51.0, 44.0, 55.0]])}  # fmt: skip
    within = (0.4, 1.5)
    got, _ = log_density(
        occupant_model, (episodes, 1),
        dict(preferences=preferences, grid=GRID, daily_aims=True, within_std=jnp.array(within)),
        {"z": jnp.array([0]), **aims},
    )  # fmt: skip
    mean, std = np.asarray(preferences.mean[0]), np.asarray(preferences.std[0])
    expected = 0.0
    for v, name in enumerate(("temperature_aim", "humidity_aim")):
        expected += stats.norm.logpdf(np.asarray(aims[name][0]), mean[:, v], std[:, v]).sum()
    for step, k in enumerate((0, 0, 1)):
        for v, readings in enumerate((episodes.temperature, episodes.humidity)):
            aim = float(aims[("temperature_aim", "humidity_aim")[v]][0, k])
            expected += np.log(cell_probability(float(readings[0, step]), aim, within[v], v))
    # float32 sums of ~12 log terms of size ~1
    assert float(got) == pytest.approx(expected, rel=1e-5)


def test_daily_aims_need_a_grid():
    preferences = validated_preferences([[[24.0, 50.0]] * 3], [[[0.8, 2.0]] * 3])
    with pytest.raises(ValueError, match="daily_aims=True needs readings on a grid"):
        log_density(
            occupant_model, (one_episode([24], [50]), 1),
            dict(preferences=preferences, daily_aims=True, within_std=jnp.array((0.1, 0.5)),
                 marginalize_identity=True),
            {},
        )  # fmt: skip


def test_the_direct_quadrature_call_matches_the_episode_wrapper():
    mean = jnp.asarray([[[24.3, 52.0]] * 3])
    std = jnp.asarray([[[0.8, 3.0]] * 3])
    episodes = one_episode([24, 24, 25], [50, 55, 50], [0, 1, 2])
    readings = jnp.stack([episodes.temperature, episodes.humidity], -1)
    counts = reading_counts(episodes.activity, readings, episodes.mask, GRID, 3)
    direct = aim_log_likelihood(mean, std, jnp.asarray((0.3, 1.0)), counts, GRID, jnp.arange(3))
    np.testing.assert_allclose(direct, aims_of(episodes, (24.3, 52.0), (0.8, 3.0), (0.3, 1.0)))
