"""End-of-episode new-occupant rules: the paper's JSD threshold, Bayesian model comparison, and
the neural baselines' Kolmogorov–Smirnov test of embeddings.

Both return a ``NoveltyDecision``: the decision, a continuous score (larger = more likely new,
for ROC curves over the threshold) and the closest known occupant.
"""

import dataclasses
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from jax.scipy.special import logsumexp

from inference.divergences import ks_two_sample, preference_divergence
from inference.estimators import moments_from_observations, nig_log_marginal_likelihood
from inference.filter import FilterConfig, FilterParams, episode_log_evidence, filter_params
from models import NormalInverseGamma, Preferences, ReadingGrid

__all__ = [
    "EMBEDDING_SAMPLES",
    "KS_ALPHA_LSTM",
    "KS_ALPHA_TRANSFORMER",
    "TAU_MANY_OCCUPANTS",
    "TAU_TWO_OCCUPANTS",
    "NoveltyDecision",
    "bayes_rule",
    "jsd_rule",
    "ks_rule",
]

TAU_TWO_OCCUPANTS = 0.13  # tau_JSD with 2 occupants (paper, SPEC section 5)
TAU_MANY_OCCUPANTS = 0.20  # tau_JSD for 12d with more occupants (paper, SPEC section 5)
KS_ALPHA_LSTM = 0.18  # KS significance level of the LSTM baseline (paper, SPEC section 7)
KS_ALPHA_TRANSFORMER = 0.11  # ... of the Transformer baseline (paper, SPEC section 7)


class NoveltyDecision(NamedTuple):
    """``is_new`` bool; ``score`` float (larger = more likely new); ``closest`` int32 occupant."""

    is_new: Array
    score: Array
    closest: Array


def _active_mask(active: Array | None, n_occupants: int) -> Array:
    """Which pool slots hold an occupant, (n_occupants,) bool (all by default)."""
    return jnp.ones((n_occupants,), bool) if active is None else jnp.asarray(active, bool)


@partial(jax.jit, static_argnames=("method", "combine", "grid"))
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
    grid: ReadingGrid | None = None,
) -> NoveltyDecision:
    """The paper's rule: new if the smallest divergence to the pool exceeds ``tau``.

    Episode preferences (n_activities, 2) with ``counts`` (n_activities,); pool
    (n_occupants, n_activities, 2); ``active`` (n_occupants,) marks used pool slots (an empty pool
    makes every episode new). Divergence options as ``preference_divergence`` (``grid``: the
    readings' grid, on which Algorithm 1 then compares the preferences). ``score`` is the
    smallest divergence, ``closest`` its occupant.
    """
    divergences = preference_divergence(
        episode_preferences,
        pool_preferences,
        counts,
        method=method,
        combine=combine,
        amplification=amplification,
        grid=grid,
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
    fresh_evidence = _fresh_log_evidence(
        activity, temperature, humidity, valid, config, n_activities
    )
    log_new = jnp.log(concentration) - log_normaliser + fresh_evidence
    score = jnp.exp(log_new - logsumexp(jnp.append(log_known, log_new)))
    return NoveltyDecision(
        is_new=score > threshold, score=score, closest=jnp.argmax(log_known).astype(jnp.int32)
    )


def _fresh_log_evidence(activity, temperature, humidity, valid, config: FilterConfig, n_activities):
    """Log evidence of the episode under an occupant drawn from ``config.prior.nig()``: the
    closed-form NIG marginal likelihood, or on a grid the product of its discretised Student-t
    predictives (``episode_log_evidence`` of the conjugate filter with the prior as its entry)."""
    nig = config.prior.nig()
    if config.grid is None:
        moments = moments_from_observations(activity, temperature, humidity, valid, n_activities)
        return nig_log_marginal_likelihood(
            nig, moments.count[:, None], moments.mean, moments.sum_squares
        ).sum()
    shape = (1, n_activities, 2)
    fresh = FilterParams(
        preferences=Preferences(mean=jnp.broadcast_to(nig.loc, shape), std=jnp.ones(shape)),
        nig=NormalInverseGamma(*(jnp.broadcast_to(part, shape) for part in nig)),
    )
    conjugate = dataclasses.replace(config, likelihood="conjugate")
    return episode_log_evidence(fresh, activity, temperature, humidity, valid, conjugate)[0]


EMBEDDING_SAMPLES = ("steps", "components")


@partial(jax.jit, static_argnames=("samples",))
def ks_rule(
    embeddings: Array,
    mask: Array,
    pool_embeddings: Array,
    pool_mask: Array,
    alpha: float = KS_ALPHA_LSTM,
    *,
    active: Array | None = None,
    samples: str = "steps",
) -> NoveltyDecision:
    """The neural baselines' rule (SPEC §7): two-sample KS tests of an episode's embeddings
    against each stored episode's; p ≤ ``alpha`` means a different occupant.

    ``embeddings`` (S, E) after each step with ``mask`` (S,) marking the steps that count (the
    valid ones); the pool (n_occupants, S, E) and (n_occupants, S); ``active`` (n_occupants,)
    marks used slots. What the test compares (``samples``):

    - ``"steps"`` [choice, default]: for each embedding component, its values over the episode's
      kept steps against the stored episode's; D and p are the medians over components.
    - ``"components"`` (the paper): the E components of the embedding at the last kept step
      against the stored one's, as two samples of E values. A permutation of the components
      leaves this test unchanged, and layer-normalised or saturated embeddings of different
      occupants share their spread of values, so it rarely tells occupants apart (README).

    New when every known occupant differs (or none is known). ``closest`` is the known occupant
    with the smallest D; ``score`` is −log10 of the largest p-value (larger = more likely new;
    the log keeps p-values far below α apart, floored at 1e-30).
    """
    if samples not in EMBEDDING_SAMPLES:
        raise ValueError(
            f"ks_rule samples = {samples!r} is not allowed: one of {EMBEDDING_SAMPLES}"
        )

    def last_kept(sequence, kept):
        positions = jnp.arange(kept.shape[0])
        return sequence[jnp.max(jnp.where(kept, positions, 0))]

    def test(stored, stored_mask):
        if samples == "components":
            return ks_two_sample(last_kept(embeddings, mask), last_kept(stored, stored_mask))
        statistic, p_value = jax.vmap(ks_two_sample, in_axes=(1, 1, None, None))(
            embeddings, stored, mask, stored_mask
        )
        return jnp.median(statistic), jnp.median(p_value)

    statistics, p_values = jax.vmap(test)(pool_embeddings, pool_mask)
    known = _active_mask(active, pool_embeddings.shape[0])
    p_values = jnp.where(known, p_values, 0.0)
    best_p = jnp.max(p_values)
    closest = jnp.argmin(jnp.where(known, statistics, jnp.inf)).astype(jnp.int32)
    is_new = ~known.any() | (best_p <= alpha)
    score = -jnp.log10(jnp.maximum(best_p, 1e-30))
    return NoveltyDecision(is_new=is_new, score=score, closest=closest)
