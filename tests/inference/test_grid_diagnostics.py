"""Readings on a grid: finding a log's grid, and the discretised daily-aims model's NUTS fit,
PPC and LOO beside the independent-readings and the continuous model.

``make test`` checks the grid branch of ``run_diagnostics`` on a tiny fit (6 days, 30 draws,
trees at most 5 deep: about 60 s, most of it XLA compiling: the four samplers, and some 860
single operations of the models evaluated outside jit, by numpyro's initialisation and by
``to_datatree``). What the fit finds (sd posteriors free of the floor, LOO's order by many
standard errors, the PPC's coverage) needs 16 days and 200 draws, four minutes of NUTS: those
checks are marked ``slow`` (``make test-slow``)."""

import jax
import numpy as np
import pytest

from inference.diagnostic_plots import (
    grid_ppc,
    plot_grid_ppc,
    ppc_coverage,
    replicate_observations,
)
from inference.diagnostics import CONTINUOUS, INDEPENDENT, NutsConfig, run_diagnostics
from inference.readings import reading_grid
from models import Preferences, ReadingGrid, episode_batch

HOME_GRID = ReadingGrid(low=(15.0, 30.0), high=(29.0, 70.0), step=(1.0, 5.0))
N_EPISODES, STEPS_PER_ACTIVITY = 16, 20
MEAN = np.array(
    [
        [[24.4, 50.0], [22.8, 50.0], [21.6, 45.0]],
        [[26.2, 50.0], [24.1, 55.0], [22.3, 50.0]],
    ]
)
# Aims spread between days by about a grid step in temperature; humidity never leaves one grid
# point (sd ~0), as the home's occupants, who are nearly indifferent to humidity, behave. Within
# a day the readings stay on the aim's point, as the home's settled occupants do (the fit of a
# simulated log finds 0.01 °C): blocks of 20 equal readings, but for aims near a cell's edge.
STD = np.broadcast_to(np.array([0.7, 0.05]), MEAN.shape)
WITHIN_STD = np.array([0.01, 0.5])
# Small chains: what is checked (floor-free sd, PPC, LOO order) is far beyond their noise.
SMALL = NutsConfig(num_chains=1, num_draws=200, num_warmup=200)
# The tiny fit's trees at most 5 deep (31 leapfrog steps a draw): 30 warm-up draws leave a
# small step. Measured in a fresh process: 64 s in all at depth 5, 73 s at the default 10.
TINY_EPISODES = 6
TINY = NutsConfig(num_chains=1, num_draws=30, num_warmup=30, max_tree_depth=5)
pytestmark = pytest.mark.filterwarnings("ignore:Estimated shape parameter of Pareto")


def test_reading_grid_of_home_like_values():
    rng = np.random.default_rng(0)
    temperature = rng.integers(18, 27, size=(10, 30)).astype(float)
    humidity = 5.0 * rng.integers(8, 12, size=(10, 30))
    grid = reading_grid(temperature, humidity)
    assert grid.step == (1.0, 5.0)
    assert grid.low == (temperature.min(), humidity.min())
    assert grid.high == (temperature.max(), humidity.max())
    # float32 values of the same grid, and NaN or masked readings, change nothing
    spoiled = temperature.astype(np.float32)
    spoiled[0, 0] = np.nan
    assert reading_grid(spoiled, humidity, np.ones(humidity.shape, bool)) == grid


@pytest.mark.parametrize(
    "case", ["continuous", "one humidity value", "off the grid", "too many points"]
)
def test_reading_grid_none_when_the_values_show_no_grid(case):
    rng = np.random.default_rng(1)
    temperature = rng.integers(18, 27, size=400).astype(float)
    humidity = 5.0 * rng.integers(8, 12, size=400)
    if case == "continuous":
        temperature = rng.normal(22.0, 1.0, size=400)
    elif case == "one humidity value":
        humidity = np.full(400, 50.0)  # the step cannot be seen in one value
    elif case == "off the grid":
        temperature[:5] += 0.3
    else:
        temperature = np.concatenate([[0.0, 2000.0], np.repeat([1.0], 398)])
    assert reading_grid(temperature, humidity) is None


def days_on_the_grid(n_episodes: int, steps_per_activity: int):
    """Episodes of the two occupants in turn, each activity a day's block of grid readings."""
    activity = np.repeat(np.arange(3), steps_per_activity)[None].repeat(n_episodes, 0)
    template = episode_batch(activity, np.zeros(activity.shape), np.zeros(activity.shape))
    preferences = Preferences(mean=MEAN, std=STD)
    labels = np.arange(n_episodes) % 2
    return replicate_observations(
        jax.random.key(3), preferences, labels, template, HOME_GRID, WITHIN_STD
    )


@pytest.fixture(scope="module")
def grid_episodes():
    return days_on_the_grid(N_EPISODES, STEPS_PER_ACTIVITY)


@pytest.fixture(scope="module")
def grid_result(grid_episodes):
    return run_diagnostics(jax.random.key(4), grid_episodes, range(N_EPISODES), 2, SMALL, HOME_GRID)


@pytest.fixture(scope="module")
def tiny_episodes():
    return days_on_the_grid(TINY_EPISODES, 10)


@pytest.fixture(scope="module")
def tiny_result(tiny_episodes):
    return run_diagnostics(
        jax.random.key(4), tiny_episodes, range(TINY_EPISODES), 2, TINY, HOME_GRID
    )


def _means(summary, prefix):
    return summary.loc[[i for i in summary.index if i.startswith(prefix)], "mean"]


def test_the_grid_branch_fits_and_compares_four_models(tiny_result, tiny_episodes):
    """Plumbing: the four fits are kept and compared, the posterior records its grid, the
    summary has both spreads, and the PPC has a share per grid point. Even this tiny fit ranks
    the daily-aims 12d model first: measured, it leads the 4d one by 18 nats (4.7 dse) and the
    other two by 114 nats or more (5.3 dse or more)."""
    loo = tiny_result.loo
    assert set(loo.index) == {"12d", "4d", INDEPENDENT, CONTINUOUS}
    assert set(tiny_result.trees) == set(loo.index)
    assert loo.index[0] == "12d"
    recorded = tiny_result.posterior["posterior"].attrs["reading_grid"]
    assert list(recorded) == [*HOME_GRID.low, *HOME_GRID.high, *HOME_GRID.step]
    for prefix in ("temperature_std", "temperature_within_std", "humidity_within_std"):
        assert len(_means(tiny_result.summary, prefix)) > 0
    ppc = grid_ppc(jax.random.key(5), tiny_result.posterior, tiny_episodes, HOME_GRID)
    for name in ("temperature", "humidity"):
        assert len(ppc.observed[name]) == 3  # one panel per activity
        for shares in ppc.observed[name]:
            assert shares.sum() == pytest.approx(1.0)
    assert "grid points" in plot_grid_ppc(ppc).texts[0].get_text()


def test_replicated_grid_readings_are_grid_points(grid_episodes):
    for v, name in enumerate(("temperature", "humidity")):
        values = np.asarray(getattr(grid_episodes, name))
        assert np.all(np.isin(values, HOME_GRID.points(v)))


def test_the_days_are_blocks_of_repeated_readings(grid_episodes):
    """The fixture is what the home logs: most (episode, activity) readings on one point."""
    temperature = np.asarray(grid_episodes.temperature)
    activity = np.asarray(grid_episodes.activity)
    points_per_day = [
        np.unique(temperature[e][activity[e] == k]).size
        for e in range(N_EPISODES)
        for k in range(3)
    ]
    assert np.mean(np.equal(points_per_day, 1)) > 0.9


@pytest.mark.slow
def test_grid_model_needs_no_floor(grid_result):
    """Humidity never leaves its grid point: its sd posteriors (between and within days) lie
    mostly below the continuous model's 1 %RH floor, which a floored model cannot do; the
    temperature sd between days is found near the truth (0.7 °C) and the spread within a day
    near 0."""
    summary = grid_result.summary
    # 8 days in one 5 %RH cell say only that the sd between days is small against the cell: the
    # likelihood is flat up to about 1 %RH, so the posterior is the prior cut there (means ~0.6).
    between = grid_result.posterior["posterior"]["humidity_std"].median(("chain", "draw"))
    assert float(between.max()) < 1.0
    assert _means(summary, "humidity_within_std").max() < 0.6
    # 8 days per (occupant, activity): each sd is a loose estimate, their mean within ~30 %
    assert _means(summary, "temperature_std").mean() == pytest.approx(0.7, rel=0.3)
    assert _means(summary, "temperature_within_std").max() < 0.2


@pytest.mark.slow
def test_loo_prefers_the_daily_aims_model(grid_result):
    """On days of repeated grid readings the discretised daily-aims 12d model predicts the
    episodes better than the discretised model of independent readings and the continuous one
    (whose densities are scored as cell probabilities), by many standard errors."""
    loo = grid_result.loo
    assert loo.index[0] == "12d"
    for other in (INDEPENDENT, CONTINUOUS):
        assert loo.loc[other, "elpd_diff"] < -4 * loo.loc[other, "dse"]


@pytest.mark.slow
def test_grid_ppc_covers_the_observed_shares(grid_result, grid_episodes):
    """Data drawn from the model itself: the observed share at each grid point with data lies
    inside the replicates' 90 % band at about 90 % of the points or more."""
    ppc = grid_ppc(jax.random.key(5), grid_result.posterior, grid_episodes, HOME_GRID)
    inside, total = ppc_coverage(ppc)
    assert total >= 12  # every activity and variable has data at one point at least
    assert inside / total >= 0.8  # 90 % band: a few points may fall out by chance
