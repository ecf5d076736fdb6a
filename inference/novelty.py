"""End-of-episode new-occupant rules: the paper's JSD threshold and Bayesian model comparison.

Both return a ``NoveltyDecision``: the decision, a continuous score (larger = more likely new,
for ROC curves over the threshold) and the closest known occupant.
"""

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from jax.scipy.special import logsumexp

from inference.divergences import preference_divergence
from inference.estimators import moments_from_observations, nig_log_marginal_likelihood
from inference.filter import FilterConfig, episode_log_evidence, filter_params
from models import Preferences

__all__ = [
    "TAU_MANY_OCCUPANTS",
    "TAU_TWO_OCCUPANTS",
    "NoveltyDecision",
    "bayes_rule",
    "jsd_rule",
]

TAU_TWO_OCCUPANTS = 0.13  # tau_JSD with 2 occupants (paper, SPEC section 5)
TAU_MANY_OCCUPANTS = 0.20  # tau_JSD for 12d with more occupants (paper, SPEC section 5)


class NoveltyDecision(NamedTuple):
    """``is_new`` bool; ``score`` float (larger = more likely new); ``closest`` int32 occupant."""

    is_new: Array
    score: Array
    closest: Array


def _active_mask(active: Array | None, n_occupants: int) -> Array:
    """Which pool slots hold an occupant, (n_occupants,) bool (all by default)."""
    return jnp.ones((n_occupants,), bool) if active is None else jnp.asarray(active, bool)


@partial(jax.jit, static_argnames=("method", "combine"))
def jsd_rule(
    episode_preferences: Preferences,
    counts: Array,
    pool_preferences: Preferences,
    tau: float = TAU_TWO_OCCUPANTS,
    *,
    active: Array | None = None,
    method: str = "algorithm1",
    combine: str = "mean",
    amplification: float = 1.0,
) -> NoveltyDecision:
    """The paper's rule: new if the smallest divergence to the pool exceeds ``tau``.

    Episode preferences (n_activities, 2) with ``counts`` (n_activities,); pool
    (n_occupants, n_activities, 2); ``active`` (n_occupants,) marks used pool slots (an empty pool
    makes every episode new). Divergence options as ``preference_divergence``. ``score`` is the
    smallest divergence, ``closest`` its occupant.
    """
    divergences = preference_divergence(
        episode_preferences,
        pool_preferences,
        counts,
        method=method,
        combine=combine,
        amplification=amplification,
    )
    divergences = jnp.where(_active_mask(active, divergences.shape[0]), divergences, jnp.inf)
    score = jnp.min(divergences)
    return NoveltyDecision(
        is_new=score > tau, score=score, closest=jnp.argmin(divergences).astype(jnp.int32)
    )


@partial(jax.jit, static_argnames=("config",))
def bayes_rule(
    activity: Array,
    temperature: Array,
    humidity: Array,
    valid: Array,
    pool_preferences: Preferences,
    *,
    config: FilterConfig | None = None,
    concentration: float = 1.0,
    counts_per_occupant: Array | None = None,
    threshold: float = 0.5,
    active: Array | None = None,
) -> NoveltyDecision:
    """Bayesian model comparison of "a known occupant" against "a fresh occupant".

    Evidence of the episode (arrays (n_steps,)) under each known occupant as the filter computes
    it (``config.likelihood``: plug-in or conjugate, ``episode_log_evidence``), and under a fresh
    occupant whose preferences are drawn from ``config.prior.nig()`` (closed-form NIG marginal
    likelihood). Prior: a Chinese restaurant process, ``P(new) = alpha / (n + alpha)`` and
    ``P(known i) = n_i / (n + alpha)`` with ``alpha = concentration``, ``n_i`` the episodes seen of
    each occupant (``counts_per_occupant``, 1 each if not given) and ``n = sum n_i`` over ``active``
    slots. ``score = P(new | episode)``, ``is_new = score > threshold``, ``closest`` the most
    probable known occupant. ``config`` defaults to ``FilterConfig()``.
    """
    config = FilterConfig() if config is None else config
    params = filter_params(pool_preferences, config)
    n_occupants, n_activities = params.preferences.mean.shape[:2]
    seen = (
        jnp.ones((n_occupants,))
        if counts_per_occupant is None
        else jnp.asarray(counts_per_occupant, dtype=jnp.result_type(float))
    )
    seen = jnp.where(_active_mask(active, n_occupants), seen, 0.0)
    log_normaliser = jnp.log(seen.sum() + concentration)
    log_known = (
        jnp.log(seen)
        - log_normaliser
        + episode_log_evidence(params, activity, temperature, humidity, valid, config)
    )
    moments = moments_from_observations(activity, temperature, humidity, valid, n_activities)
    fresh_evidence = nig_log_marginal_likelihood(
        config.prior.nig(), moments.count[:, None], moments.mean, moments.sum_squares
    ).sum()
    log_new = jnp.log(concentration) - log_normaliser + fresh_evidence
    score = jnp.exp(log_new - logsumexp(jnp.append(log_known, log_new)))
    return NoveltyDecision(
        is_new=score > threshold, score=score, closest=jnp.argmax(log_known).astype(jnp.int32)
    )
