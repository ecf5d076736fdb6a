"""The ceiling: a Bayes-optimal identifier that knows every occupant's true TH distributions.

Per seed, each true occupant's preferences are estimated from many of its own frozen episodes
(all valid observations of its test episodes, per activity and per clothing level when the
occupants dress differently from day to day: mean and sd raised to the filter's floor), and each
episode is identified by the argmax of the exact posterior under those preferences (the plug-in
filter of ``inference.filter``, uniform prior; an occupant's posterior sums over its clothing
levels). No pool, no mapping and no "new" answer: its errors come only from the occupants'
overlap.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import logsumexp

from inference.estimators import moments_from_observations, moments_to_preferences
from inference.filter import FilterConfig, filter_episode, filter_params
from models import N_ACTIVITIES, EpisodeBatch, Preferences

__all__ = ["oracle_identify", "oracle_preferences"]


def oracle_preferences(
    episodes: EpisodeBatch,
    occupants,
    n_occupants: int,
    n_activities: int = N_ACTIVITIES,
    config: FilterConfig | None = None,
) -> Preferences:
    """True occupants' preferences (n_occupants, n_activities, 2) from their labelled episodes.

    ``episodes`` arrays (n_episodes, n_steps) with ``mask`` the valid steps; ``occupants``
    (n_episodes,) the true occupant of each. Per occupant and activity: the mean and population
    sd of the valid observations, sd raised to the floor of ``config`` (``FilterConfig()`` by
    default). An activity an occupant was never seen in gets the prior's mean and spread
    (``config.prior``): the same for everyone, so it cannot tell occupants apart.
    """
    config = FilterConfig() if config is None else config
    labels = jnp.asarray(np.asarray(occupants))

    def fit_one(occupant):
        valid = episodes.mask & (labels[:, None] == occupant)
        moments = moments_from_observations(
            episodes.activity, episodes.temperature, episodes.humidity, valid, n_activities
        )
        return moments.count, moments_to_preferences(moments, config.floor)

    count, fitted = jax.vmap(fit_one)(jnp.arange(n_occupants))
    seen = (count > 0)[..., None]
    prior_mean = jnp.asarray(config.prior.mean_loc, fitted.mean.dtype)
    prior_spread = jnp.asarray(config.prior.mean_scale, fitted.std.dtype)
    return Preferences(
        mean=jnp.where(seen, fitted.mean, prior_mean),
        std=jnp.where(seen, fitted.std, prior_spread),
    )


@functools.partial(jax.jit, static_argnames="config")
def _posterior(params, episodes: EpisodeBatch, config: FilterConfig):
    """Final log belief (n_episodes, n_occupants) and beliefs after every step of each episode."""

    def one_episode(activity, temperature, humidity, valid):
        state, beliefs = filter_episode(params, activity, temperature, humidity, valid, config)
        return state.log_belief, beliefs

    return jax.vmap(one_episode)(*episodes)


def oracle_identify(
    preferences: Preferences,
    episodes: EpisodeBatch,
    config: FilterConfig | None = None,
    levels_per_occupant: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Identify each episode by the exact posterior under ``preferences`` (plug-in likelihood).

    With ``levels_per_occupant`` = C > 1, ``preferences`` has one row per occupant and clothing
    level (occupant i, level c at row i·C + c): an occupant's episode is a mixture over its
    levels, all equally likely a priori, so its posterior is the sum of its levels' posteriors.
    Returns the identified occupant (n_episodes,) and the belief in each occupant after every
    step (n_episodes, n_steps, n_occupants).
    """
    config = dataclasses.replace(config or FilterConfig(), likelihood="plugin")
    log_belief, beliefs = _posterior(filter_params(preferences, config), episodes, config)
    log_belief, beliefs = np.asarray(log_belief), np.asarray(beliefs)
    if levels_per_occupant > 1:
        log_belief = logsumexp(
            log_belief.reshape(*log_belief.shape[:-1], -1, levels_per_occupant), -1
        )
        beliefs = beliefs.reshape(*beliefs.shape[:-1], -1, levels_per_occupant).sum(-1)
    return log_belief.argmax(axis=1), beliefs
