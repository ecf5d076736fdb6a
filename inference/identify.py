"""Who was home in each recorded episode, and a pool of known occupants fitted from labels.

``identify_episodes`` filters every episode against a pool and applies a new-occupant rule;
``fit_pool`` estimates the pool of a set of labelled episodes.
"""

from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import jax
import numpy as np

from inference.estimators import fit_preferences, moments_to_preferences
from inference.filter import FilterConfig, filter_episode, filter_params
from inference.novelty import TAU_TWO_OCCUPANTS, bayes_rule, jsd_rule
from inference.pool import Pool
from models import REPRESENTATIONS, EpisodeBatch, ReadingGrid

__all__ = [
    "BAYES_THRESHOLD",
    "NOVELTY_RULES",
    "EpisodeIdentification",
    "fit_pool",
    "identify_episodes",
]

NOVELTY_RULES = ("bayes", "jsd")
BAYES_THRESHOLD = 0.5  # [choice] declare "new" when P(new | episode) exceeds one half


class EpisodeIdentification(NamedTuple):
    """Per episode (arrays over episodes): final ``belief`` (n_episodes, n_occupants), the
    ``identified`` occupant index (highest final belief), ``new_occupant`` and its ``score``."""

    belief: np.ndarray
    identified: np.ndarray
    new_occupant: np.ndarray
    score: np.ndarray


@partial(jax.jit, static_argnames=("rule", "config"))
def _identify_batch(
    preferences, activity, temperature, humidity, valid, tau, threshold, *, rule, config
):
    """(log_belief, is_new, score) of every episode (arrays (n_episodes, n_steps)), compiled once
    per rule, config and shape (a closure jitted per call recompiled on every call)."""
    params = filter_params(preferences, config)

    def one_episode(activity, temperature, humidity, valid):
        state, _ = filter_episode(params, activity, temperature, humidity, valid, config)
        if rule == "jsd":
            episode_preferences = moments_to_preferences(state.moments, config.floor)
            counts = state.moments.count
            decision = jsd_rule(episode_preferences, counts, preferences, tau, grid=config.grid)
        else:
            decision = bayes_rule(
                activity,
                temperature,
                humidity,
                valid,
                preferences,
                config=config,
                threshold=threshold,
            )
        return state.log_belief, decision.is_new, decision.score

    return jax.vmap(one_episode)(activity, temperature, humidity, valid)


def identify_episodes(
    pool: Pool,
    episodes: EpisodeBatch,
    *,
    rule: str = "bayes",
    likelihood: str = "plugin",
    tau: float = TAU_TWO_OCCUPANTS,
    threshold: float = BAYES_THRESHOLD,
    grid: ReadingGrid | None = None,
) -> EpisodeIdentification:
    """Filter every episode against the pool and apply the new-occupant ``rule``.

    ``jsd``: the episode's running-moment preferences against the pool (paper's Algorithm 1,
    new if the smallest divergence exceeds ``tau``); ``bayes``: ``P(new | episode)`` from
    Bayesian model comparison, new if above ``threshold``. ``likelihood`` is the filter's;
    ``grid``: the grid the readings lie on (cell probabilities, no sd floor; Algorithm 1 on that
    grid), None for continuous readings (densities with the floor).
    """
    if rule not in NOVELTY_RULES:
        raise ValueError(f"rule={rule!r}: allowed {', '.join(NOVELTY_RULES)}")
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"tau={tau!r}: must be a finite number > 0")
    if not 0 < threshold < 1:
        raise ValueError(f"threshold={threshold!r}: must lie strictly between 0 and 1")
    config = FilterConfig(likelihood=likelihood, grid=grid)
    log_belief, is_new, score = _identify_batch(
        pool.preferences, *episodes, tau, threshold, rule=rule, config=config
    )
    belief = np.exp(np.asarray(log_belief, dtype=float))
    return EpisodeIdentification(
        belief=belief,
        identified=belief.argmax(axis=1),
        new_occupant=np.asarray(is_new, dtype=bool),
        score=np.asarray(score, dtype=float),
    )


def fit_pool(episodes: EpisodeBatch, labels: tuple[str, ...], representation: str = "12d") -> Pool:
    """The pool of the labelled episodes' occupants (names sorted), 12d or 4d."""
    if representation not in REPRESENTATIONS:
        raise ValueError(f"representation={representation!r}: allowed {', '.join(REPRESENTATIONS)}")
    names = tuple(sorted(set(labels)))
    indices = np.array([names.index(label) for label in labels], dtype=np.int32)
    preferences = fit_preferences(
        episodes, indices, len(names), n_activities=REPRESENTATIONS[representation]
    )
    return Pool(names=names, preferences=preferences)
