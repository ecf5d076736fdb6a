"""Figures of the offline diagnostics and the posterior predictive check they draw on.

- ``plot_trace`` and ``plot_posterior``: ArviZ's trace and marginal posterior of every
  preference variable of a fitted DataTree (``inference.diagnostics.to_datatree``);
- ``plot_ppc``: replicated temperature/humidity readings drawn from the model (``z`` drawn from
  its enumerated posterior, ``replicate_observations``) against the observed ones, per activity,
  as empirical CDFs; for readings on a grid ``plot_grid_ppc``: the share of readings at each grid
  point, observed (bars) against the replicates' 90 % band (``grid_ppc``), whose coverage
  ``ppc_coverage`` counts.
"""

from __future__ import annotations

from typing import NamedTuple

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
    identity_log_posterior,
    occupant_log_likelihoods,
    posterior_preferences,
    posterior_within_std,
    summary_variables,
)
from models import EpisodeBatch, Preferences, ReadingGrid, occupant_model

__all__ = [
    "PPC_BAND",
    "GridPpc",
    "grid_ppc",
    "plot_grid_ppc",
    "plot_posterior",
    "plot_ppc",
    "plot_trace",
    "ppc_coverage",
    "replicate_observations",
]

PPC_REPLICATES = 50  # posterior draws replicated for the posterior predictive check
PPC_BAND = 0.9  # central share of the replicated frequencies drawn as the band (grid PPC)
_VARIABLES = ("temperature", "humidity")
_UNITS = {"temperature": "temperature (°C)", "humidity": "humidity (%RH)"}


def replicate_observations(
    key: Array,
    preferences: Preferences,
    identities: Array,
    episodes: EpisodeBatch,
    grid: ReadingGrid | None = None,
    within_std=None,
) -> EpisodeBatch:
    """Readings replicated from the model: the episodes' activities and mask, the given
    ``identities`` (n_episodes,) and fixed ``preferences`` (n_occupants, n_activities, 2).

    The model's own observation sites, sampled (``observed=False``) with ``z`` conditioned;
    on ``grid`` they are grid points (the discretised model). With ``within_std`` (2,) the
    daily-aims model's: every episode draws new aims (new days of the same occupants, with the
    episodes' activities), the readings scatter around them.
    """
    n_occupants, n_activities = preferences.mean.shape[:2]
    conditioned = numpyro.handlers.condition(occupant_model, {"z": jnp.asarray(identities)})
    trace = numpyro.handlers.trace(numpyro.handlers.seed(conditioned, key)).get_trace(
        episodes,
        n_occupants,
        n_activities=n_activities,
        preferences=preferences,
        observed=False,
        grid=grid,
        daily_aims=within_std is not None,
        within_std=within_std,
    )
    return episodes._replace(
        temperature=trace["temperature"]["value"], humidity=trace["humidity"]["value"]
    )


def _posterior_replicates(
    key: Array,
    tree: xr.DataTree,
    episodes: EpisodeBatch,
    num_replicates: int,
    grid: ReadingGrid | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Replicated (temperature, humidity), each (num_replicates, n_episodes, n_steps): for
    randomly chosen draws, ``z`` from its enumerated posterior, readings from the model (the
    daily-aims model's if the tree is one: ``posterior_within_std``)."""
    preferences = posterior_preferences(tree)
    flat = Preferences(*(part.reshape(-1, *part.shape[2:]) for part in preferences))
    within_std = posterior_within_std(tree)
    if within_std is not None:
        within_std = jnp.asarray(within_std.reshape(-1, 2))
    log_identity = identity_log_posterior(
        occupant_log_likelihoods(flat, episodes, grid, within_std)
    )
    key_draws, key_replicate = jax.random.split(key)
    n_draws = flat.mean.shape[0]
    chosen = jax.random.choice(key_draws, n_draws, (min(num_replicates, n_draws),), replace=False)

    def one(replicate_key: Array, draw: Array) -> tuple[Array, Array]:
        key_z, key_readings = jax.random.split(replicate_key)
        z = jax.random.categorical(key_z, jnp.asarray(log_identity)[draw])
        preferences_draw = Preferences(jnp.asarray(flat.mean)[draw], jnp.asarray(flat.std)[draw])
        within = None if within_std is None else within_std[draw]
        replicated = replicate_observations(
            key_readings, preferences_draw, z, episodes, grid, within
        )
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
        tree, var_names=summary_variables(tree), backend="matplotlib"
    )
    return _figure_of(collection, "NUTS traces (one line per chain)")


def plot_posterior(tree: xr.DataTree, ci_prob: float = CI_PROB) -> Figure:
    """Marginal posterior of every preference parameter with its HDI and mean."""
    collection = arviz.plot_dist(
        tree,
        var_names=summary_variables(tree),
        ci_kind="hdi",
        ci_prob=ci_prob,
        point_estimate="mean",
        backend="matplotlib",
        col_wrap=6,
        figure_kwargs={"figsize": (18, 15)},
    )
    return _figure_of(collection, f"Posterior of the preferences ({ci_prob:.0%} HDI)")


class GridPpc(NamedTuple):
    """Shares of the valid readings at each grid point, per (variable, activity):
    ``observed[variable][k]`` (n_points,), ``replicated[variable][k]`` (n_replicates, n_points),
    ``points[variable]`` the grid points."""

    points: dict
    observed: dict
    replicated: dict


def _shares(values: np.ndarray, selected: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Share of the selected values at each grid point (nearest point), (..., n_points)."""
    index = np.abs(values[..., None] - points).argmin(-1)
    counts = ((index[..., None] == np.arange(points.size)) & selected[..., None]).sum((-3, -2))
    return counts / max(int(selected.sum()), 1)


def grid_ppc(
    key: Array,
    tree: xr.DataTree,
    episodes: EpisodeBatch,
    grid: ReadingGrid,
    num_replicates: int = PPC_REPLICATES,
) -> GridPpc:
    """The grid posterior predictive check's statistics: per variable and activity, the share
    of valid readings at each grid point, observed and in each replicate of the posterior."""
    replicated = dict(
        zip(
            _VARIABLES,
            _posterior_replicates(key, tree, episodes, num_replicates, grid),
            strict=True,
        )
    )
    mask, activity = np.asarray(episodes.mask), np.asarray(episodes.activity)
    n_activities = int(activity[mask].max()) + 1
    points = {name: grid.points(v) for v, name in enumerate(_VARIABLES)}
    observed, copies = {}, {}
    for name in _VARIABLES:
        data = np.asarray(getattr(episodes, name))
        selections = [mask & (activity == k) for k in range(n_activities)]
        observed[name] = [_shares(data, s, points[name]) for s in selections]
        copies[name] = [
            np.stack([_shares(r, s, points[name]) for r in replicated[name]]) for s in selections
        ]
    return GridPpc(points=points, observed=observed, replicated=copies)


def _band(replicated: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper end of the central ``band`` of the replicated shares, per grid point."""
    return tuple(np.quantile(replicated, [(1 - band) / 2, (1 + band) / 2], axis=0))


def ppc_coverage(ppc: GridPpc, band: float = PPC_BAND) -> tuple[int, int]:
    """(grid points with data whose observed share lies inside the replicates' ``band``,
    grid points with data), over every variable and activity."""
    inside = total = 0
    for name in _VARIABLES:
        for observed, replicated in zip(ppc.observed[name], ppc.replicated[name], strict=True):
            low, high = _band(replicated, band)
            has_data = observed > 0
            inside += int((has_data & (observed >= low) & (observed <= high)).sum())
            total += int(has_data.sum())
    return inside, total


def plot_grid_ppc(ppc: GridPpc, band: float = PPC_BAND) -> Figure:
    """Observed share of readings at each grid point (bars) against the replicates' central
    ``band`` (orange range, median dot), per variable (rows) and activity (columns)."""
    n_activities = len(ppc.observed["temperature"])
    figure = Figure(figsize=(4 * n_activities, 6), layout="constrained")
    axes = figure.subplots(2, n_activities, squeeze=False)
    for row, name in enumerate(_VARIABLES):
        points = ppc.points[name]
        width = 0.8 * (points[1] - points[0])
        for k in range(n_activities):
            axis = axes[row, k]
            low, high = _band(ppc.replicated[name][k], band)
            axis.bar(points, ppc.observed[name][k], width=width, color="0.3", label="observed")
            middle = np.median(ppc.replicated[name][k], axis=0)
            axis.errorbar(
                points, middle, yerr=[middle - low, high - middle], fmt="o", color="tab:orange",
                markersize=3, capsize=3, label=f"replicated, {band:.0%} band",
            )  # fmt: skip
            axis.set_xlabel(_UNITS[name])
            axis.set_ylabel("share of readings")
            axis.set_title(f"activity {k}")
    axes[0, 0].legend(loc="upper left", fontsize="small")
    inside, total = ppc_coverage(ppc, band)
    figure.suptitle(
        f"Posterior predictive check on the readings' grid: {inside} of {total} grid points "
        f"with data inside the replicates' {band:.0%} band"
    )
    return figure


def plot_ppc(
    key: Array,
    tree: xr.DataTree,
    episodes: EpisodeBatch,
    num_replicates: int = PPC_REPLICATES,
) -> Figure:
    """Posterior predictive check: empirical CDFs of the valid readings per activity, observed
    (black) against ``num_replicates`` replications from the posterior (thin blue). For readings
    on a grid: ``plot_grid_ppc(grid_ppc(...))``."""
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
