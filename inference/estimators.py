"""Preference estimators: running moments (the paper's mu_e, sigma_e), the conjugate NIG update,
the paper's moving-average pool update and the offline fit of a pool from labelled episodes."""

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.scipy.special import gammaln

from models import (
    N_ACTIVITIES,
    N_VARIABLES,
    STD_FLOOR,
    EpisodeBatch,
    NormalInverseGamma,
    Preferences,
    activity_index,
    floor_std,
)

__all__ = [
    "MOVING_AVERAGE_WEIGHT",
    "MomentState",
    "fit_preferences",
    "init_moments",
    "moments_from_observations",
    "moments_to_preferences",
    "moving_average_update",
    "nig_from_preferences",
    "nig_log_marginal_likelihood",
    "nig_update",
    "nig_update_from_data",
    "update_moments",
]

MOVING_AVERAGE_WEIGHT = 0.5  # m, weight of the stored preference (paper, Algorithm 4)


class MomentState(NamedTuple):
    """Welford running moments per activity of (temperature, humidity).

    ``count`` int32 (n_activities,) valid observations; ``mean`` (n_activities, 2) running mean;
    ``sum_squares`` (n_activities, 2) sum of squared deviations from the running mean.
    """

    count: Array
    mean: Array
    sum_squares: Array


def init_moments(n_activities: int = N_ACTIVITIES) -> MomentState:
    """Empty moments for ``n_activities`` activities (1 for the 4d representation)."""
    return MomentState(
        count=jnp.zeros((n_activities,), jnp.int32),
        mean=jnp.zeros((n_activities, N_VARIABLES)),
        sum_squares=jnp.zeros((n_activities, N_VARIABLES)),
    )


def update_moments(
    state: MomentState, activity: Array, temperature: Array, humidity: Array, valid: Array
) -> MomentState:
    """Add one observation (Welford's one-pass update); unchanged if invalid or NaN."""
    valid = jnp.asarray(valid) & jnp.isfinite(temperature) & jnp.isfinite(humidity)
    row = activity_index(activity, state.count.shape[0])
    reading = jnp.stack([temperature, humidity]).astype(state.mean.dtype)
    count = state.count[row] + 1
    delta = reading - state.mean[row]
    mean = state.mean[row] + delta / count
    sum_squares = state.sum_squares[row] + delta * (reading - mean)
    return MomentState(
        count=state.count.at[row].set(jnp.where(valid, count, state.count[row])),
        mean=state.mean.at[row].set(jnp.where(valid, mean, state.mean[row])),
        sum_squares=state.sum_squares.at[row].set(
            jnp.where(valid, sum_squares, state.sum_squares[row])
        ),
    )


@partial(jax.jit, static_argnames=("n_activities",))
def moments_from_observations(
    activity: Array,
    temperature: Array,
    humidity: Array,
    valid: Array,
    n_activities: int = N_ACTIVITIES,
) -> MomentState:
    """Moments of a sequence of observations (any shape, flattened in order)."""

    def step(state, observation):
        return update_moments(state, *observation), None

    observations = [jnp.ravel(jnp.asarray(a)) for a in (activity, temperature, humidity, valid)]
    state, _ = jax.lax.scan(step, init_moments(n_activities), observations)
    return state


def moments_to_preferences(
    state: MomentState, std_floor: tuple[float, float] = STD_FLOOR
) -> Preferences:
    """The episode's preferences, shape (n_activities, 2).

    ``mean`` is the sample mean and ``std`` the population sd (the paper's sigma_e, divisor C),
    raised to ``std_floor``. Activities without observations get mean 0 and the floor; use
    ``state.count`` to exclude them.
    """
    count = jnp.maximum(state.count, 1)[:, None]
    std = jnp.sqrt(jnp.maximum(state.sum_squares, 0.0) / count)
    return Preferences(mean=state.mean, std=floor_std(std, std_floor))


def nig_update(prior: NormalInverseGamma, count: Array, mean: Array, sum_squares: Array):
    """NIG posterior from sufficient statistics (closed form, elementwise, broadcasting).

    ``count`` observations with sample mean ``mean`` and sum of squared deviations
    ``sum_squares``; ``count = 0`` returns the prior.
    """
    count = jnp.asarray(count, dtype=jnp.result_type(float))
    kappa = prior.kappa + count
    return NormalInverseGamma(
        loc=(prior.kappa * prior.loc + count * mean) / kappa,
        kappa=kappa,
        alpha=prior.alpha + 0.5 * count,
        beta=prior.beta
        + 0.5 * sum_squares
        + 0.5 * prior.kappa * count * (mean - prior.loc) ** 2 / kappa,
    )


def _statistics(values: Array, mask: Array | None) -> tuple[Array, Array, Array]:
    """(count, mean, sum of squared deviations) over the last axis of ``values``, masked."""
    values = jnp.asarray(values)
    mask = jnp.ones(values.shape, bool) if mask is None else jnp.asarray(mask)
    mask = mask & jnp.isfinite(values)
    values = jnp.where(mask, values, 0.0)
    count = mask.sum(-1)
    mean = values.sum(-1) / jnp.maximum(count, 1)
    sum_squares = jnp.where(mask, (values - mean[..., None]) ** 2, 0.0).sum(-1)
    return count, mean, sum_squares


def nig_update_from_data(prior: NormalInverseGamma, values: Array, mask: Array | None = None):
    """NIG posterior after the observations on the last axis of ``values`` (masked, NaN skipped)."""
    return nig_update(prior, *_statistics(values, mask))


def nig_log_marginal_likelihood(
    prior: NormalInverseGamma, count: Array, mean: Array, sum_squares: Array
) -> Array:
    """Log marginal likelihood of data with these statistics under the NIG prior (elementwise).

    ``log p(x_1..n) = lgamma(a_n) - lgamma(a_0) + a_0 log b_0 - a_n log b_n
    + (log k_0 - log k_n) / 2 - (n / 2) log(2 pi)``; 0 when ``count = 0``.
    """
    posterior = nig_update(prior, count, mean, sum_squares)
    count = jnp.asarray(count, dtype=posterior.kappa.dtype)
    return (
        gammaln(posterior.alpha)
        - gammaln(prior.alpha)
        + prior.alpha * jnp.log(prior.beta)
        - posterior.alpha * jnp.log(posterior.beta)
        + 0.5 * (jnp.log(prior.kappa) - jnp.log(posterior.kappa))
        - 0.5 * count * jnp.log(2.0 * jnp.pi)
    )


def nig_from_preferences(
    preferences: Preferences, prior: NormalInverseGamma, pseudo_count: float
) -> NormalInverseGamma:
    """NIG posterior of a pool entry read as a data summary.

    Each (occupant, activity, variable) cell is treated as ``pseudo_count`` observations with
    sample mean ``mean`` and population sd ``std``; the result is ``prior`` updated with them,
    every field broadcast to the shape of ``preferences.mean``.
    """
    count = jnp.asarray(pseudo_count, dtype=jnp.result_type(float))
    posterior = nig_update(prior, count, preferences.mean, count * preferences.std**2)
    shape = jnp.shape(preferences.mean)
    return NormalInverseGamma(*(jnp.broadcast_to(part, shape) for part in posterior))


def moving_average_update(
    stored: Preferences,
    episode: Preferences,
    counts: Array,
    weight: float = MOVING_AVERAGE_WEIGHT,
) -> Preferences:
    """The paper's pool update ``new = (1 - m) episode + m stored`` for mean and std.

    Shapes (n_activities, 2) (or broadcastable); ``counts`` (n_activities,) valid observations of
    the episode per activity. Activities without any keep the stored values: the episode carries
    no information about them (its estimate there is a placeholder).
    """
    observed = (jnp.asarray(counts) > 0)[..., None]

    def blend(stored_value: Array, episode_value: Array) -> Array:
        updated = (1.0 - weight) * episode_value + weight * stored_value
        return jnp.where(observed, updated, stored_value)

    return Preferences(mean=blend(stored.mean, episode.mean), std=blend(stored.std, episode.std))


def fit_preferences(
    episodes: EpisodeBatch,
    labels,
    n_occupants: int,
    n_activities: int = N_ACTIVITIES,
    std_floor: tuple[float, float] = STD_FLOOR,
) -> Preferences:
    """Per-occupant preferences (n_occupants, n_activities, 2) from labelled episodes.

    All valid observations of an occupant's episodes are pooled per activity (sample mean,
    population sd raised to ``std_floor``). ``labels`` int (n_episodes,) in 0..n_occupants-1.
    Raises ValueError on bad labels or an (occupant, activity) without any valid observation.
    """
    labels = np.asarray(labels)
    n_episodes = episodes.activity.shape[0]
    if labels.shape != (n_episodes,) or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"labels shape {labels.shape}: expected ({n_episodes},) integers")
    if labels.size and (labels.min() < 0 or labels.max() >= n_occupants):
        raise ValueError(f"labels={labels.tolist()}: allowed 0..{n_occupants - 1}")

    def fit_one(occupant: Array) -> MomentState:
        valid = episodes.mask & (jnp.asarray(labels)[:, None] == occupant)
        return moments_from_observations(
            episodes.activity, episodes.temperature, episodes.humidity, valid, n_activities
        )

    moments = jax.vmap(fit_one)(jnp.arange(n_occupants))
    empty = np.argwhere(np.asarray(moments.count) == 0)
    if empty.size:
        occupant, activity = empty[0]
        raise ValueError(
            f"occupant {occupant}, activity {activity}: no valid observation to estimate from"
        )
    return jax.vmap(lambda state: moments_to_preferences(state, std_floor))(moments)
