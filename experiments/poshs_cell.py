"""The POSHS cell of Experiments A, B and C: the POSHS with N occupants on every seed, scored.

For every seed the POSHS trains on ``train_episodes`` episodes (a random occupant each, SHS
applied, or in shadow mode with ``shadow_training``) and is tested on ``test_episodes`` per
occupant (SHS applied), all seeds at once
(``vmap``). Each seed's log is then scored: pool entries mapped to occupants, predictions,
the belief in the true occupant per step, the Bayes-optimal oracle on the same test episodes
(``experiments.oracle``) and the new-occupant scores of the ROC.

The ROC asks whether a rule tells a known occupant from a new one. *Known*: each test episode's
scores against the final pool (the pool is frozen at test, ``learn_at_test`` False, so these
are the scores the POSHS itself logged, up to rounding). *New*: the same episode scored against
the final pool with the true occupant's entries removed (including entries its test episodes
created, so that every episode votes). Both sides come from one computation here: where
removing the occupant's entries leaves the nearest entry in place the two scores tie exactly,
as they should. (Known scores taken from the POSHS's log, computed from its filter's running
moments, differed from the recomputed new ones by rounding, and on near-tied scores that
ordering moved the paper occupants' JSD AUC from 0.982 to 0.996; README.)
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.occupants import TrainedOccupants
from bayes_home.poshs import PoshsConfig, novelty_decisions, run_poshs
from experiments.metrics import map_entries_to_occupants
from experiments.oracle import oracle_identify, oracle_preferences
from experiments.runner import ExperimentSettings, Unit, run_shs_on_seeds, unit_record
from experiments.scores import identification_fields
from inference.estimators import moments_from_observations, moments_to_preferences
from models import EpisodeBatch

__all__ = ["PoshsUnitResult", "poshs_unit", "run_poshs_cell", "roc_scores"]


class PoshsUnitResult(NamedTuple):
    """Raw results of a POSHS cell; leading axis = seed, then episode (training, then test)."""

    occupant: np.ndarray  # (seeds, E) true occupant
    phase: np.ndarray  # (seeds, E) 0 = training, 1 = test
    identified: np.ndarray  # (seeds, E) pool entry, −1 if declared new
    predicted: np.ndarray  # (seeds, E) occupant through the mapping, −1 = wrong in no class
    entry_to_occupant: np.ndarray  # (seeds, capacity) −1 for an entry no training episode matched
    pool_size: np.ndarray  # (seeds,) entries in the final pool
    belief_true: np.ndarray  # (seeds, S) mean over test episodes of the belief in the true one
    oracle_predicted: np.ndarray  # (seeds, test E)
    oracle_belief_true: np.ndarray  # (seeds, S)
    jsd_known: np.ndarray  # (seeds, test E) smallest JSD, true occupant's entries in the pool
    jsd_new: np.ndarray  # (seeds, test E) … with them removed
    bayes_known: np.ndarray  # (seeds, test E) P(new | episode), true occupant known
    bayes_new: np.ndarray  # (seeds, test E) … with its entries removed
    occupant_reward: np.ndarray  # (seeds, E) occupant's episode reward
    th_steps: np.ndarray  # (seeds, E) occupant's TH-setting steps


def _novelty_scores(pool, poshs: PoshsConfig, episode, active):
    """(JSD score, Bayes score) of one episode against the pool slots in ``active``, its
    preferences estimated from its readings (``bayes_home.poshs.novelty_decisions``)."""
    moments = moments_from_observations(*episode, poshs.n_activities)
    preferences = moments_to_preferences(moments, poshs.filter.floor)
    jsd, bayes = novelty_decisions(poshs, pool, preferences, moments.count, episode, active)
    return jsd.score, bayes.score


@functools.partial(jax.jit, static_argnames="poshs")
def roc_scores(pool, poshs: PoshsConfig, episodes, occupant, entry_to_occupant):
    """Both rules' scores of test episodes (``episodes``: activity, T, H, valid, leading axis
    episode) against the final pool, known (every active entry) and new (without the true
    ``occupant``'s entries, ``entry_to_occupant == occupant``): ((JSD known, Bayes known), (JSD
    new, Bayes new)), each (episodes,). One computation serves both sides of the ROC."""

    def one(episode, true):
        known = _novelty_scores(pool, poshs, episode, pool.active)
        new = _novelty_scores(pool, poshs, episode, pool.active & (entry_to_occupant != true))
        return known, new

    return jax.vmap(one)(episodes, occupant)


def _oracle(log, test: np.ndarray, n_occupants: int, n_levels: int, poshs: PoshsConfig):
    """The oracle's predictions and mean belief in the true occupant on one seed's test: it
    knows each occupant's TH distribution under each of its ``n_levels`` clothing levels."""
    true_test = log.occupant[test]
    episodes = EpisodeBatch(
        activity=log.activity[test],
        temperature=log.temperature[test],
        humidity=log.humidity[test],
        mask=log.valid[test],
    )
    personas = true_test * n_levels + log.clothing[test]
    preferences = oracle_preferences(
        episodes, personas, n_occupants * n_levels, config=poshs.filter
    )
    predicted, beliefs = oracle_identify(preferences, episodes, poshs.filter, n_levels)
    belief_true = np.take_along_axis(beliefs, true_test[:, None, None], axis=-1)[..., 0]
    return predicted, belief_true.mean(0), episodes


def _score_seed(
    log, pool, mapping, n_occupants: int, n_levels: int, poshs: PoshsConfig
) -> dict[str, Any]:
    """Belief curve, oracle and ROC scores of one seed's run (``log``: NumPy arrays)."""
    test = log.phase == 1
    true_test = log.occupant[test]
    belief_true = (log.belief[test] * (mapping[None, :] == true_test[:, None])[:, None, :]).sum(-1)
    oracle_predicted, oracle_belief_true, episodes = _oracle(
        log, test, n_occupants, n_levels, poshs
    )
    capacity = pool.active.shape[0]
    owners = map_entries_to_occupants(log.updated_entry, log.occupant, capacity, n_occupants)
    (jsd_known, bayes_known), (jsd_new, bayes_new) = roc_scores(
        pool, poshs, tuple(episodes), jnp.asarray(true_test), jnp.asarray(owners)
    )
    return {
        "pool_size": np.asarray(pool.active).sum(),
        "belief_true": belief_true.mean(0),
        "oracle_predicted": oracle_predicted,
        "oracle_belief_true": oracle_belief_true,
        "jsd_known": np.asarray(jsd_known),
        "jsd_new": np.asarray(jsd_new),
        "bayes_known": np.asarray(bayes_known),
        "bayes_new": np.asarray(bayes_new),
    }


def run_poshs_cell(
    settings: ExperimentSettings,
    poshs: PoshsConfig,
    train_episodes: int,
    test_episodes: int,
    occupants: Sequence[TrainedOccupants],
) -> PoshsUnitResult:
    """The POSHS on every seed at once (``occupants``: the N frozen occupants of each seed)."""
    n = len(occupants[0].config.occupants)
    poshs = poshs.for_home(occupants[0].config.home)  # the filter the POSHS itself uses
    result = run_shs_on_seeds(
        run_poshs, "poshs", settings, poshs, train_episodes, test_episodes, occupants
    )
    log = jax.tree.map(np.asarray, result.log)
    identification = identification_fields(log, poshs.capacity, n)
    per_seed = [
        _score_seed(
            jax.tree.map(lambda a, s=s: a[s], log),
            jax.tree.map(lambda a, s=s: a[s], result.state),
            identification["entry_to_occupant"][s],
            n,
            occupants[0].config.clothing_levels,
            poshs,
        )
        for s in range(len(occupants))
    ]
    scored = {name: np.stack([seed[name] for seed in per_seed]) for name in per_seed[0]}
    return PoshsUnitResult(
        **identification,
        occupant_reward=log.occupant_reward,
        th_steps=log.th_steps,
        **scored,
    )


def poshs_unit(
    name: str,
    settings: ExperimentSettings,
    band: float,
    n_occupants: int,
    poshs: PoshsConfig,
    train_episodes: int,
    test_episodes: int,
) -> Unit:
    """The runner's unit of a POSHS cell with ``n_occupants`` of comfort band ``band``."""
    record = unit_record(
        settings,
        band,
        n_occupants,
        controller="poshs",
        train_episodes=train_episodes,
        test_episodes=test_episodes,
        poshs=dataclasses.asdict(poshs),
    )
    return Unit(
        name=name,
        band=band,
        n_occupants=n_occupants,
        record=record,
        result_type=PoshsUnitResult,
        run=functools.partial(run_poshs_cell, settings, poshs, train_episodes, test_episodes),
    )
