"""Figures of the offline diagnostics and the posterior predictive check they draw on.

- ``plot_trace`` and ``plot_posterior``: ArviZ's trace and marginal posterior of every
  preference variable of a fitted DataTree (``inference.diagnostics.to_datatree``);
- ``plot_ppc``: replicated temperature/humidity readings drawn from the model (``z`` drawn from
  its enumerated posterior, ``replicate_observations``) against the observed ones, per activity.
"""

from __future__ import annotations

import arviz
import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import xarray as xr
from jax import Array
from matplotlib.figure import Figure

from inference.diagnostics import (
    CI_PROB,
    PREFERENCE_VARIABLES,
    identity_log_posterior,
    occupant_log_likelihoods,
    posterior_preferences,
)
from models import EpisodeBatch, Preferences, occupant_model

__all__ = ["plot_posterior", "plot_ppc", "plot_trace", "replicate_observations"]

PPC_REPLICATES = 50  # posterior draws replicated for the posterior predictive check


def replicate_observations(
    key: Array, preferences: Preferences, identities: Array, episodes: EpisodeBatch
) -> EpisodeBatch:
    """Readings replicated from the model: the episodes' activities and mask, the given
    ``identities`` (n_episodes,) and fixed ``preferences`` (n_occupants, n_activities, 2).

    The model's own observation sites, sampled (``observed=False``) with ``z`` conditioned.
    """
    n_occupants, n_activities = preferences.mean.shape[:2]
    conditioned = numpyro.handlers.condition(occupant_model, {"z": jnp.asarray(identities)})
    trace = numpyro.handlers.trace(numpyro.handlers.seed(conditioned, key)).get_trace(
        episodes,
        n_occupants,
        n_activities=n_activities,
        preferences=preferences,
        observed=False,
    )
    return episodes._replace(
        temperature=trace["temperature"]["value"], humidity=trace["humidity"]["value"]
    )


def _posterior_replicates(
    key: Array, tree: xr.DataTree, episodes: EpisodeBatch, num_replicates: int
) -> tuple[np.ndarray, np.ndarray]:
    """Replicated (temperature, humidity), each (num_replicates, n_episodes, n_steps): for
    randomly chosen draws, ``z`` from its enumerated posterior, readings from the model."""
    preferences = posterior_preferences(tree)
    flat = Preferences(*(part.reshape(-1, *part.shape[2:]) for part in preferences))
    log_identity = identity_log_posterior(occupant_log_likelihoods(flat, episodes))
    key_draws, key_replicate = jax.random.split(key)
    n_draws = flat.mean.shape[0]
    chosen = jax.random.choice(key_draws, n_draws, (min(num_replicates, n_draws),), replace=False)

    def one(replicate_key: Array, draw: Array) -> tuple[Array, Array]:
        key_z, key_readings = jax.random.split(replicate_key)
        z = jax.random.categorical(key_z, jnp.asarray(log_identity)[draw])
        preferences_draw = Preferences(jnp.asarray(flat.mean)[draw], jnp.asarray(flat.std)[draw])
        replicated = replicate_observations(key_readings, preferences_draw, z, episodes)
        return replicated.temperature, replicated.humidity

    keys = jax.random.split(key_replicate, chosen.shape[0])
    temperature, humidity = jax.vmap(one)(keys, chosen)
    return np.asarray(temperature), np.asarray(humidity)


def _figure_of(collection, title: str) -> Figure:
    """The matplotlib figure of an arviz-plots PlotCollection, titled."""
    figure = collection.viz["figure"].item()
    figure.suptitle(title)
    return figure


def plot_trace(tree: xr.DataTree) -> Figure:
    """Trace and marginal density per chain of every preference variable."""
    collection = arviz.plot_trace_dist(
        tree, var_names=list(PREFERENCE_VARIABLES), backend="matplotlib"
    )
    return _figure_of(collection, "NUTS traces (one line per chain)")


def plot_posterior(tree: xr.DataTree, ci_prob: float = CI_PROB) -> Figure:
    """Marginal posterior of every preference parameter with its HDI and mean."""
    collection = arviz.plot_dist(
        tree,
        var_names=list(PREFERENCE_VARIABLES),
        ci_kind="hdi",
        ci_prob=ci_prob,
        point_estimate="mean",
        backend="matplotlib",
        col_wrap=6,
        figure_kwargs={"figsize": (18, 15)},
    )
    return _figure_of(collection, f"Posterior of the preferences ({ci_prob:.0%} HDI)")


def plot_ppc(
    key: Array, tree: xr.DataTree, episodes: EpisodeBatch, num_replicates: int = PPC_REPLICATES
) -> Figure:
    """Posterior predictive check: empirical CDFs of the valid readings per activity, observed
    (black) against ``num_replicates`` replications from the posterior (thin blue)."""
    temperature, humidity = _posterior_replicates(key, tree, episodes, num_replicates)
    mask = np.asarray(episodes.mask)
    activity = np.asarray(episodes.activity)
    observed = {
        "temperature": np.asarray(episodes.temperature),
        "humidity": np.asarray(episodes.humidity),
    }
    replicated = {"temperature": temperature, "humidity": humidity}
    units = {"temperature": "temperature (°C)", "humidity": "humidity (%RH)"}
    n_activities = int(activity[mask].max()) + 1
    figure = Figure(figsize=(4 * n_activities, 6), layout="constrained")
    axes = figure.subplots(2, n_activities, squeeze=False)
    for row, variable in enumerate(("temperature", "humidity")):
        for k in range(n_activities):
            selected = mask & (activity == k)
            axis = axes[row, k]
            for replicate in replicated[variable]:
                _plot_ecdf(axis, replicate[selected], color="tab:blue", alpha=0.15, linewidth=0.8)
            _plot_ecdf(axis, observed[variable][selected], color="black", linewidth=1.6)
            axis.set_xlabel(units[variable])
            axis.set_title(f"activity {k}")
            axis.set_ylabel("ECDF")
    figure.suptitle("Posterior predictive check: observed (black) vs replicated (blue)")
    return figure


def _plot_ecdf(axis, values: np.ndarray, **style) -> None:
    values = np.sort(values)
    if values.size:
        axis.step(values, np.arange(1, values.size + 1) / values.size, where="post", **style)
