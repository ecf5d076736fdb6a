"""New-occupant rules on synthetic episodes: known vs new, closest, and monotone scores."""

import jax.numpy as jnp
import numpy as np
import pytest

from inference import (
    TAU_MANY_OCCUPANTS,
    TAU_TWO_OCCUPANTS,
    FilterConfig,
    bayes_rule,
    jsd_rule,
    moments_from_observations,
    moments_to_preferences,
)
from models import Preferences
from tests.inference.conftest import sample_episode

N_STEPS = 120  # about 40 steps per activity, as in the home


def shifted(pool: Preferences, occupant: int, shift: float) -> Preferences:
    """A one-occupant pool: ``occupant`` with its temperature means moved by ``shift`` degC."""
    mean = pool.mean[occupant : occupant + 1].at[..., 0].add(shift)
    return Preferences(mean=mean, std=pool.std[occupant : occupant + 1])


def episode_summary(episode):
    moments = moments_from_observations(*episode)
    return moments_to_preferences(moments), moments.count


def test_tau_constants():
    assert (TAU_TWO_OCCUPANTS, TAU_MANY_OCCUPANTS) == (0.13, 0.20)


@pytest.mark.parametrize("seed", [0, 1])
def test_jsd_rule_known_and_new(pool_12d, seed):
    rng = np.random.default_rng(seed)
    known = sample_episode(rng, pool_12d, occupant=0, n_steps=N_STEPS)
    decision = jsd_rule(*episode_summary(known), pool_12d, tau=0.2)
    assert not bool(decision.is_new) and int(decision.closest) == 0
    stranger = shifted(pool_12d, 0, 6.0)
    new = sample_episode(rng, stranger, occupant=0, n_steps=N_STEPS)
    decision = jsd_rule(*episode_summary(new), pool_12d, tau=0.2)
    assert bool(decision.is_new)


def test_jsd_rule_empty_pool_and_active_slots(pool_12d):
    episode = sample_episode(np.random.default_rng(2), pool_12d, occupant=1, n_steps=N_STEPS)
    summary = episode_summary(episode)
    nobody = jsd_rule(*summary, pool_12d, active=jnp.array([False, False]))
    assert bool(nobody.is_new) and float(nobody.score) == np.inf
    only_zero = jsd_rule(*summary, pool_12d, active=jnp.array([True, False]))
    assert int(only_zero.closest) == 0


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
def test_bayes_rule_known_and_new(pool_12d, likelihood):
    rng = np.random.default_rng(4)
    config = FilterConfig(likelihood=likelihood)
    for occupant in (0, 1):
        episode = sample_episode(rng, pool_12d, occupant=occupant, n_steps=N_STEPS)
        decision = bayes_rule(*episode, pool_12d, config=config)
        assert not bool(decision.is_new) and int(decision.closest) == occupant
    stranger = shifted(pool_12d, 1, -5.0)
    episode = sample_episode(rng, stranger, occupant=0, n_steps=N_STEPS)
    assert bool(bayes_rule(*episode, pool_12d, config=config).is_new)


def test_scores_grow_with_distance(pool_12d):
    """Episodes of occupant 0 moved further away score monotonically more "new" by both rules."""
    rng = np.random.default_rng(5)
    base = sample_episode(rng, pool_12d, occupant=0, n_steps=N_STEPS)
    activity, temperature, humidity, valid = base
    pool = shifted(pool_12d, 0, 0.0)  # occupant 0 alone
    jsd_scores, bayes_scores = [], []
    for shift in (0.0, 1.0, 2.0, 3.0, 5.0):
        episode = (activity, temperature + shift, humidity, valid)
        jsd_scores.append(float(jsd_rule(*episode_summary(episode), pool).score))
        bayes_scores.append(float(bayes_rule(*episode, pool).score))
    assert np.all(np.diff(jsd_scores) > 0)
    assert np.all(np.diff(bayes_scores) >= 0) and bayes_scores[-1] > 0.99 > 0.01 > bayes_scores[0]


def test_bayes_rule_prior_without_data(pool_12d):
    """With no valid observation the score is the CRP prior alpha / (n + alpha)."""
    empty = (np.zeros(4, np.int32), np.full(4, 22.0), np.full(4, 50.0), np.zeros(4, bool))
    decision = bayes_rule(*empty, pool_12d, concentration=2.0)
    assert float(decision.score) == pytest.approx(2.0 / 4.0, rel=1e-6)
    weighted = bayes_rule(
        *empty, pool_12d, concentration=1.0, counts_per_occupant=jnp.array([1, 8])
    )
    assert float(weighted.score) == pytest.approx(1.0 / 10.0, rel=1e-6)
    assert int(weighted.closest) == 1
    nobody = bayes_rule(*empty, pool_12d, active=jnp.array([False, False]))
    assert float(nobody.score) == pytest.approx(1.0) and bool(nobody.is_new)


def test_bayes_rule_threshold(pool_12d):
    empty = (np.zeros(4, np.int32), np.full(4, 22.0), np.full(4, 50.0), np.zeros(4, bool))
    assert bool(bayes_rule(*empty, pool_12d, threshold=0.2).is_new)
    assert not bool(bayes_rule(*empty, pool_12d, threshold=0.5).is_new)
