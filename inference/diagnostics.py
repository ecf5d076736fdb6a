"""Offline diagnostics of the occupant model: NUTS on logged episodes and what ArviZ derives.

The episodes' identities are unknown: NUTS runs on ``models.occupant_model`` with ``z``
marginalised (one ``logsumexp`` factor per episode) and label switching broken by ordering the
occupants' activity-0 temperature means. From the draws:

- the posterior of each episode's identity, by enumeration: per draw, the softmax over occupants
  of ``log pi + log p(episode | occupant)`` (``models.episode_log_likelihood``, the likelihood the
  model itself uses), stored as the posterior variable ``identity_probability``;
- summaries (mean, sd, HDI, ``r_hat``, bulk/tail ESS); the trace and posterior plots and the
  posterior predictive check are in ``inference.diagnostic_plots``;
- LOO (PSIS) over episodes of the 12d model (one preference per activity) against the 4d model
  (one per occupant), from the per-episode factor ``episode_log_likelihood``.

Readings on a grid (``models.ReadingGrid``: the home's, or found in a log by
``inference.readings.reading_grid``) are fitted with the discretised likelihood and no sd floor;
the continuous Gaussian model (with its floor) is then fitted too and joins the LOO comparison
as "12d continuous". For LOO its posterior draws score the readings' grid cells (its Gaussian
integrated over each cell), so both models are judged on the same events; a density is not a
probability (a Gaussian of sd 1 %RH has density 0.4 per %RH at its mean, "2.0" per 5 %RH cell).

Chains start from a data-driven point (episodes split into quantile groups of their mean
temperature, jittered per chain): started from the prior, a two-occupant chain can settle in a
mode where one occupant explains every episode and the other sits unused at its prior.
"""

import dataclasses
import functools
from collections.abc import Mapping
from typing import NamedTuple

import arviz
import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import pandas as pd
import xarray as xr
from jax import Array
from jax.scipy.special import log_softmax, logsumexp
from numpyro.infer import MCMC, NUTS
from numpyro.infer.util import unconstrain_fn

from inference.nuts_settings import CHAIN_METHODS, CI_PROB, NutsConfig
from models import (
    N_ACTIVITIES,
    REPRESENTATIONS,
    EpisodeBatch,
    PreferencePrior,
    Preferences,
    ReadingGrid,
    activity_index,
    episode_aim_log_likelihood,
    episode_log_likelihood,
    occupant_model,
)

__all__ = [
    "CHAIN_METHODS",
    "CI_PROB",
    "CONTINUOUS",
    "IDENTITY_VARIABLE",
    "INDEPENDENT",
    "PREFERENCE_VARIABLES",
    "WITHIN_VARIABLES",
    "DiagnosticsResult",
    "NutsConfig",
    "compare_representations",
    "fit_nuts",
    "identity_log_posterior",
    "initial_preferences",
    "marginal_episode_log_likelihood",
    "occupant_log_likelihoods",
    "posterior_preferences",
    "posterior_within_std",
    "preference_summary",
    "run_diagnostics",
    "summary_variables",
    "to_datatree",
]

PREFERENCE_VARIABLES = ("temperature_mean", "temperature_std", "humidity_mean", "humidity_std")
WITHIN_VARIABLES = ("temperature_within_std", "humidity_within_std")  # daily-aims model only
IDENTITY_VARIABLE = "identity_probability"
_INIT_JITTER = 0.05  # relative spread of the chains' starting points around the data-driven one
# [choice] (°C, %RH) smallest starting sd when the prior has no floor (grid readings): a tenth of
# the home's steps; readings of one value would otherwise start a chain at sd 0, log(0) = -inf.
_START_STD = (0.1, 0.5)
CONTINUOUS = "12d continuous"  # the LOO table's name of the continuous model beside a grid's
INDEPENDENT = "12d independent"  # the grid model whose readings are independent (no daily aims)


class DiagnosticsResult(NamedTuple):
    """What ``run_diagnostics`` derives: the 12d and 4d posteriors (ArviZ DataTrees), the 12d
    ``summary`` table, the ``loo`` comparison table (pandas DataFrames), the grid, and every
    fitted posterior by its name in the LOO table (``trees``)."""

    posterior: xr.DataTree
    posterior_4d: xr.DataTree
    summary: pd.DataFrame
    loo: pd.DataFrame
    grid: ReadingGrid | None = None  # the readings' grid the models were fitted on, if any
    trees: Mapping[str, xr.DataTree] | None = None


def _check_episodes(episodes: EpisodeBatch, n_occupants: int) -> None:
    """ValueError unless every occupant can have an episode and every episode has a reading."""
    if not isinstance(n_occupants, int) or n_occupants < 1:
        raise ValueError(f"n_occupants={n_occupants!r}: must be an integer >= 1")
    n_episodes = episodes.activity.shape[0]
    if n_episodes < n_occupants:
        raise ValueError(
            f"episodes: {n_episodes} episode(s) for n_occupants={n_occupants}; need at least one "
            "episode per occupant"
        )
    empty = np.flatnonzero(~np.asarray(episodes.mask).any(axis=1))
    if empty.size:
        raise ValueError(f"episodes: batch row(s) {empty.tolist()} have no valid observation")


def initial_preferences(
    episodes: EpisodeBatch, n_occupants: int, n_activities: int, prior: PreferencePrior
) -> Preferences:
    """A data-driven starting point (n_occupants, n_activities, 2).

    Episodes are sorted by their mean temperature and cut into ``n_occupants`` groups of (nearly)
    equal size; each group's masked mean and sd per preference row (sd at least 1.1 times the
    prior's floor; an empty row takes the prior's location) become one occupant, and occupants
    are sorted by their row-0 temperature mean, as the model's ordering requires.
    """
    mask = np.asarray(episodes.mask)
    readings = np.stack([np.asarray(episodes.temperature), np.asarray(episodes.humidity)], -1)
    rows = np.asarray(activity_index(episodes.activity, n_activities))
    episode_temperature = np.where(mask, readings[..., 0], 0.0).sum(1) / mask.sum(1)
    groups = np.array_split(np.argsort(episode_temperature, kind="stable"), n_occupants)
    floor = _start_floor(prior)
    mean = np.empty((n_occupants, n_activities, 2))
    std = np.empty((n_occupants, n_activities, 2))
    for occupant, group in enumerate(groups):
        for row in range(n_activities):
            selected = mask[group] & (rows[group] == row)
            values = readings[group][selected]  # (n_values, 2)
            if values.shape[0] == 0:
                mean[occupant, row], std[occupant, row] = prior.mean_loc, 2.0 * floor
                continue
            mean[occupant, row] = values.mean(0)
            std[occupant, row] = np.maximum(values.std(0), 1.1 * floor)
    order = np.argsort(mean[:, 0, 0], kind="stable")
    return Preferences(mean=mean[order], std=std[order])


def _start_floor(prior: PreferencePrior) -> np.ndarray:
    """The smallest sd a chain may start from: the prior's floor, or ``_START_STD`` without one."""
    return np.maximum(np.asarray(prior.std_floor), _START_STD)


def _site_values(preferences: Preferences, within_std=None) -> dict[str, np.ndarray]:
    """Constrained values of the model's latent sites (ordered variant) for ``preferences``
    (and, for the daily-aims model, its spread within a day ``within_std`` (2,))."""
    mean, std = np.asarray(preferences.mean), np.asarray(preferences.std)
    values = {
        "temperature_mean_ordered": mean[:, 0, 0],
        "humidity_mean": mean[..., 1],
        "temperature_std": std[..., 0],
        "humidity_std": std[..., 1],
    }
    if mean.shape[1] > 1:
        values["temperature_mean_rest"] = mean[:, 1:, 0]
    if within_std is not None:
        values.update(zip(WITHIN_VARIABLES, np.asarray(within_std), strict=True))
    return values


def _chain_initial_params(
    key: Array,
    start: Preferences,
    model,
    episodes: EpisodeBatch,
    config: NutsConfig,
    daily_aims: bool = False,
) -> dict[str, Array]:
    """Unconstrained starting points, one jittered copy of ``start`` per chain; the daily-aims
    model's spread within a day starts at ``_START_STD`` (readings of a day mostly repeat).

    With several chains every site has a leading chain axis; numpyro expects a single chain's
    starting point without one, so with ``num_chains == 1`` that chain's point is returned as is.
    """
    floor = _start_floor(config.prior)
    per_chain = []
    for chain_key in jax.random.split(key, config.num_chains):
        key_mean, key_std = jax.random.split(chain_key)
        std = np.asarray(start.std)
        noise_mean = np.asarray(jax.random.normal(key_mean, std.shape))
        noise_std = np.asarray(jax.random.normal(key_std, std.shape))
        mean = np.asarray(start.mean) + _INIT_JITTER * std * noise_mean
        jittered_std = np.maximum(std * np.exp(_INIT_JITTER * noise_std), 1.05 * floor)
        order = np.argsort(mean[:, 0, 0], kind="stable")
        within = np.asarray(_START_STD) if daily_aims else None
        values = _site_values(Preferences(mean=mean[order], std=jittered_std[order]), within)
        per_chain.append(unconstrain_fn(model, (episodes,), {}, values))
    if config.num_chains == 1:
        return per_chain[0]
    return jax.tree.map(lambda *arrays: jnp.stack(arrays), *per_chain)


def fit_nuts(
    key: Array,
    episodes: EpisodeBatch,
    n_occupants: int,
    n_activities: int = N_ACTIVITIES,
    config: NutsConfig = NutsConfig(),
    grid: ReadingGrid | None = None,
    daily_aims: bool = False,
) -> MCMC:
    """NUTS on the episodes with identities marginalised and occupants ordered; the fitted MCMC.

    ``n_activities`` is 3 (12d) or 1 (4d); ``grid``: the readings' grid (discretised
    likelihood) or None (Gaussian densities); ``daily_aims``: each episode's activities have an
    aim the readings scatter around (``models.aims``; needs ``grid``), else every reading is an
    independent draw. Raises ValueError on fewer episodes than occupants or an episode without
    valid observations.
    """
    _check_episodes(episodes, n_occupants)
    # Only the episodes are traced arguments (jit_model_args): a refit on other data of the same
    # shape reuses the compiled sampler (and JAX's persistent compilation cache, if enabled).
    model = functools.partial(
        occupant_model,
        n_occupants=n_occupants,
        n_activities=n_activities,
        prior=config.prior,
        marginalize_identity=True,
        order_occupants=True,
        grid=grid,
        daily_aims=daily_aims,
    )
    key_init, key_run = jax.random.split(key)
    start = initial_preferences(episodes, n_occupants, n_activities, config.prior)
    init_params = _chain_initial_params(key_init, start, model, episodes, config, daily_aims)
    mcmc = MCMC(
        NUTS(
            model,
            target_accept_prob=config.target_accept_prob,
            max_tree_depth=config.max_tree_depth,
        ),
        num_warmup=config.num_warmup,
        num_samples=config.num_draws,
        num_chains=config.num_chains,
        chain_method=config.chain_method,
        progress_bar=config.progress_bar,
        jit_model_args=True,
    )
    mcmc.run(key_run, episodes, init_params=init_params)
    return mcmc


def posterior_preferences(tree: xr.DataTree) -> Preferences:
    """Posterior draws as Preferences with arrays (chain, draw, n_occupants, n_activities, 2)."""
    posterior = tree["posterior"]

    def stacked(variable: str) -> np.ndarray:
        parts = [posterior[f"temperature_{variable}"], posterior[f"humidity_{variable}"]]
        return np.stack(
            [part.transpose("chain", "draw", "occupant", "activity").values for part in parts],
            axis=-1,
        )

    return Preferences(mean=stacked("mean"), std=stacked("std"))


def posterior_within_std(tree: xr.DataTree) -> np.ndarray | None:
    """The daily-aims model's spread within a day, (chain, draw, 2) (°C, %RH), or None for a
    model without daily aims."""
    posterior = tree["posterior"]
    if WITHIN_VARIABLES[0] not in posterior.data_vars:
        return None
    return np.stack([posterior[name].values for name in WITHIN_VARIABLES], axis=-1)


@functools.partial(jax.jit, static_argnames="grid")
def _draw_log_likelihoods(flat: Preferences, episodes: EpisodeBatch, grid, within_std) -> Array:
    """The model's per-episode, per-occupant log-likelihood for each of the flattened draws,
    (n_draws, n_episodes, N): ``episode_aim_log_likelihood`` with ``within_std``
    (n_draws, 2), ``episode_log_likelihood`` when it is None."""
    if within_std is None:
        return jax.vmap(episode_log_likelihood, in_axes=(0, None, None))(flat, episodes, grid)
    return jax.vmap(episode_aim_log_likelihood, in_axes=(0, 0, None, None))(
        flat, within_std, episodes, grid
    )


def occupant_log_likelihoods(
    preferences: Preferences,
    episodes: EpisodeBatch,
    grid: ReadingGrid | None = None,
    within_std=None,
) -> Array:
    """Log-likelihood of each episode under each occupant, per posterior draw.

    ``preferences`` arrays (*draws, n_occupants, n_activities, 2); returns
    (*draws, n_episodes, n_occupants), the model's episode log-likelihood at every draw (cell
    probabilities on ``grid``, densities without one); with ``within_std`` (*draws, 2) the
    daily-aims model's, aims integrated out.
    """
    mean = jnp.asarray(preferences.mean)
    std = jnp.asarray(preferences.std)
    draw_shape = mean.shape[:-3]
    flat = Preferences(
        mean=mean.reshape(-1, *mean.shape[-3:]), std=std.reshape(-1, *std.shape[-3:])
    )
    if within_std is not None:
        within_std = jnp.asarray(within_std).reshape(-1, 2)
    log_likelihood = _draw_log_likelihoods(flat, episodes, grid, within_std)
    return log_likelihood.reshape(*draw_shape, *log_likelihood.shape[-2:])


def identity_log_posterior(occupant_log_likelihood: Array) -> Array:
    """Log posterior of each episode's identity by enumeration, uniform prior on occupants:
    the log-softmax over the last axis (occupants) of ``occupant_log_likelihoods``."""
    return log_softmax(occupant_log_likelihood, axis=-1)  # a uniform pi cancels


def marginal_episode_log_likelihood(occupant_log_likelihood: Array) -> Array:
    """The model's per-episode factor ``logsumexp_i(log pi_i + log p(episode | i))`` with a
    uniform ``pi``, from ``occupant_log_likelihoods``: the pointwise unit of LOO."""
    n_occupants = occupant_log_likelihood.shape[-1]
    return logsumexp(occupant_log_likelihood, axis=-1) - jnp.log(n_occupants)


def to_datatree(
    mcmc: MCMC,
    episodes: EpisodeBatch,
    episode_ids,
    n_activities: int = N_ACTIVITIES,
    grid: ReadingGrid | None = None,
    scoring_grid: ReadingGrid | None = None,
) -> xr.DataTree:
    """ArviZ DataTree of a fitted ``fit_nuts``: posterior (the four preference variables over
    (occupant, activity), the sampler's own sites, and ``identity_probability`` over
    (episode, occupant)), sample stats, the per-episode ``log_likelihood`` and the observations
    (``observed_data``: temperature, humidity NaN where not valid; activity). A daily-aims fit
    also holds its spread within a day (``WITHIN_VARIABLES``) and says so in the posterior's
    attribute ``daily_aims`` (1, else 0).

    ``grid`` is the one the model was fitted on (recorded in the posterior's attributes);
    ``scoring_grid``, if given, is the grid whose cells the stored per-episode log-likelihood
    scores instead (a continuous model judged on grid readings, for LOO beside a grid model)."""
    # What ``arviz.from_numpyro`` builds of a fit_nuts run, without the eager trace of the whole
    # model it runs to find the observed sites (seconds per model, compiling op by op): this
    # function writes its own observed_data. device_get makes the extra fields NumPy, so xarray's
    # reductions of ``diverging`` do not warn (int64 of a 32-bit JAX array).
    samples = jax.device_get(mcmc.get_samples(group_by_chain=True))
    stats = jax.device_get(mcmc.get_extra_fields(group_by_chain=True))
    n_occupants = int(samples["temperature_std"].shape[-2])
    activity_coords = list(range(n_activities)) if n_activities > 1 else ["all"]
    coords = {
        "occupant": list(range(n_occupants)),
        "activity": activity_coords,
        "episode": [int(e) for e in episode_ids],
    }
    dims = {name: ["occupant", "activity"] for name in PREFERENCE_VARIABLES}
    dims["temperature_mean_ordered"] = ["occupant"]
    dims["temperature_mean_rest"] = ["occupant", "activity_rest"]
    coords["activity_rest"] = activity_coords[1:]
    tree = xr.DataTree.from_dict({
        "posterior": arviz.dict_to_dataset(
            samples, inference_library=numpyro, coords=coords, dims=dims
        ),
        "sample_stats": arviz.dict_to_dataset(stats, inference_library=numpyro),
    })  # fmt: skip
    within_std = posterior_within_std(tree)
    per_occupant = occupant_log_likelihoods(posterior_preferences(tree), episodes, grid, within_std)
    identity = np.exp(np.asarray(identity_log_posterior(per_occupant)))
    posterior = tree["posterior"].to_dataset()
    posterior[IDENTITY_VARIABLE] = xr.DataArray(
        identity,
        dims=("chain", "draw", "episode", "occupant"),
        coords={"episode": coords["episode"], "occupant": coords["occupant"]},
        attrs={"description": "posterior probability of each episode's occupant, per draw"},
    )
    if grid is not None:
        posterior.attrs["reading_grid"] = [*grid.low, *grid.high, *grid.step]
    posterior.attrs["daily_aims"] = int(within_std is not None)
    tree["posterior"] = xr.DataTree(posterior)
    if scoring_grid is not None:
        per_occupant = occupant_log_likelihoods(posterior_preferences(tree), episodes, scoring_grid)
    log_likelihood = xr.Dataset(
        {
            "episode_log_likelihood": (
                ("chain", "draw", "episode"),
                np.asarray(marginal_episode_log_likelihood(per_occupant)),
            )
        },
        coords={
            "chain": posterior["chain"],
            "draw": posterior["draw"],
            "episode": coords["episode"],
        },
    )
    tree["log_likelihood"] = xr.DataTree(log_likelihood)
    mask = np.asarray(episodes.mask)
    observed = xr.Dataset(
        {
            "temperature": (("episode", "step"), np.where(mask, episodes.temperature, np.nan)),
            "humidity": (("episode", "step"), np.where(mask, episodes.humidity, np.nan)),
            "activity": (("episode", "step"), np.asarray(episodes.activity)),
        },
        coords={"episode": coords["episode"]},
    )
    tree["observed_data"] = xr.DataTree(observed)
    return tree


def summary_variables(tree: xr.DataTree) -> list[str]:
    """The fitted model's parameters worth summarising: the preferences, and the spread within
    a day for the daily-aims model."""
    within = [name for name in WITHIN_VARIABLES if name in tree["posterior"].data_vars]
    return [*PREFERENCE_VARIABLES, *within]


def preference_summary(tree: xr.DataTree, ci_prob: float = CI_PROB) -> pd.DataFrame:
    """ArviZ summary of the preference variables (and a daily-aims model's spread within a
    day): mean, sd, HDI bounds, ESS (bulk, tail), ``r_hat`` and Monte Carlo standard errors; one
    row per (variable, occupant, activity)."""
    return arviz.summary(
        tree,
        var_names=summary_variables(tree),
        ci_prob=ci_prob,
        ci_kind="hdi",
        round_to="none",
    )


def compare_representations(trees: Mapping[str, xr.DataTree]) -> pd.DataFrame:
    """PSIS-LOO comparison over episodes (``arviz.compare``), best model first: ``elpd``,
    ``elpd_diff`` against the best, their standard errors, ``p`` and stacking weights."""
    return arviz.compare(dict(trees), var_name="episode_log_likelihood", round_to="none")


def run_diagnostics(
    key: Array,
    episodes: EpisodeBatch,
    episode_ids,
    n_occupants: int,
    config: NutsConfig = NutsConfig(),
    grid: ReadingGrid | None = None,
) -> DiagnosticsResult:
    """Fit the 12d and the 4d model by NUTS, summarise the 12d one, compare both by LOO.

    With ``grid`` both are the discretised daily-aims models (``models.aims``) without an sd
    floor; the discretised 12d model with independent readings (``INDEPENDENT``) and the
    continuous 12d model (``CONTINUOUS``, ``config.prior``'s floor) are fitted as well and
    compared beside them.
    """
    floor_free = dataclasses.replace(config.prior, std_floor=(0.0, 0.0))
    fitted = config if grid is None else dataclasses.replace(config, prior=floor_free)
    trees = {}
    for key_fit, (name, n_activities) in zip(
        jax.random.split(key, len(REPRESENTATIONS)), REPRESENTATIONS.items(), strict=True
    ):
        mcmc = fit_nuts(key_fit, episodes, n_occupants, n_activities, fitted, grid,
                        daily_aims=grid is not None)  # fmt: skip
        trees[name] = to_datatree(mcmc, episodes, episode_ids, n_activities, grid)
    if grid is not None:
        key_independent, key_continuous = (
            jax.random.fold_in(key, len(REPRESENTATIONS) + i) for i in range(2)
        )
        mcmc = fit_nuts(key_independent, episodes, n_occupants, N_ACTIVITIES, fitted, grid)
        trees[INDEPENDENT] = to_datatree(mcmc, episodes, episode_ids, N_ACTIVITIES, grid)
        mcmc = fit_nuts(key_continuous, episodes, n_occupants, N_ACTIVITIES, config)
        trees[CONTINUOUS] = to_datatree(
            mcmc, episodes, episode_ids, N_ACTIVITIES, scoring_grid=grid
        )
    return DiagnosticsResult(
        posterior=trees["12d"],
        posterior_4d=trees["4d"],
        summary=preference_summary(trees["12d"]),
        loo=compare_representations(trees),
        grid=grid,
        trees=trees,
    )
