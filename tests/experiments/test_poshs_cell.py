"""The ROC's scores of the POSHS cell: known and new sides from one computation, so an episode
whose nearest entry stays in the pool ties exactly, and each side is the public rules' own
score against its slots."""

import jax.numpy as jnp
import numpy as np

from bayes_home.config import HomeConfig
from bayes_home.poshs import init_pool
from experiments.poshs_cell import roc_scores
from experiments.settings import experiment_poshs_config
from inference.estimators import moments_from_observations, moments_to_preferences
from inference.novelty import bayes_rule, jsd_rule
from models import Preferences

STEPS = 12  # readings per episode, four per activity
# (°C, %RH) per activity of three entries: the first two alike (two occupants' habits
# coincide), the third apart
HABITS = np.array(
    [
        [[24.0, 50.0], [22.0, 45.0], [21.0, 40.0]],
        [[24.0, 50.0], [22.0, 45.0], [21.0, 40.0]],
        [[27.0, 60.0], [25.0, 55.0], [26.0, 50.0]],
    ]
)
OWNERS = np.array([0, 1, 2])  # entry -> occupant (the other slots are unused)


def _pool(config):
    pool = init_pool(config, HomeConfig())
    slots = len(HABITS)
    return pool._replace(
        mean=pool.mean.at[:slots].set(HABITS),
        std=pool.std.at[:slots].set(0.5),
        active=pool.active.at[:slots].set(True),
        seen=pool.seen.at[:slots].set(10),
    )


def _episode(habit, shift=0.0):
    """Four readings per activity at ``habit`` (3, 2), temperatures moved by ``shift`` °C."""
    activity = np.repeat(np.arange(3), STEPS // 3)
    return (
        jnp.asarray(activity),
        jnp.asarray(habit[activity, 0] + shift),
        jnp.asarray(habit[activity, 1]),
        jnp.ones(STEPS, bool),
    )


def _stacked(episodes):
    return tuple(jnp.stack(parts) for parts in zip(*episodes, strict=True))


def _reference(pool, config, episode, active):
    """Both rules called directly on the episode against the slots in ``active``."""
    activity, temperature, humidity, valid = episode
    moments = moments_from_observations(activity, temperature, humidity, valid, 3)
    known = Preferences(pool.mean, pool.std)
    jsd = jsd_rule(
        moments_to_preferences(moments, config.filter.floor), moments.count, known, config.tau,
        active=active, combine=config.combine, amplification=config.amplification,
        grid=config.filter.grid,
    )  # fmt: skip
    bayes = bayes_rule(
        activity, temperature, humidity, valid, known, config=config.filter,
        concentration=config.concentration, counts_per_occupant=pool.seen, active=active,
    )  # fmt: skip
    return float(jsd.score), float(bayes.score)


def test_both_sides_are_the_rules_scores_and_tie_where_the_nearest_entry_stays():
    config = experiment_poshs_config().for_home(HomeConfig())
    pool = _pool(config)
    episodes = [_episode(HABITS[0], shift=0.3), _episode(HABITS[2], shift=1.0)]
    occupants = jnp.array([0, 2])
    owners = jnp.full(config.capacity, -1).at[: len(OWNERS)].set(OWNERS)
    (jsd_known, bayes_known), (jsd_new, bayes_new) = roc_scores(
        pool, config, _stacked(episodes), occupants, owners
    )
    for i, (episode, occupant) in enumerate(zip(episodes, [0, 2], strict=True)):
        # the same float32 programs on either side: equal up to the rounding of a jit
        expected_known = _reference(pool, config, episode, pool.active)
        expected_new = _reference(pool, config, episode, pool.active & (owners != occupant))
        np.testing.assert_allclose([jsd_known[i], bayes_known[i]], expected_known, atol=1e-6)
        np.testing.assert_allclose([jsd_new[i], bayes_new[i]], expected_new, atol=1e-6)
    # occupant 0's habit is also occupant 1's entry: removing its own leaves an equal nearest
    # entry, and the two sides, from one computation, tie bit for bit (a tie away from 0)
    assert jsd_known[0] > 0 and jsd_new[0] == jsd_known[0]
    # occupant 2 has no look-alike: without its entry the episode is far from every other
    assert jsd_new[1] > jsd_known[1] and bayes_new[1] > bayes_known[1]
