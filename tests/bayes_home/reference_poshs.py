"""A plain NumPy reference of the POSHS's end of episode (SPEC §5), for the replay tests only.

Written from the spec and the paper's Algorithms 3 and 4, not from ``bayes_home.poshs``: loops
over steps and pool slots in float64, one step at a time, so that every weight, bootstrap and
terminal flag is visible. What the reference does not re-derive, it takes as an input:

- the new-occupant decision (the rules are checked against their own references in
  ``tests/inference/test_novelty.py``) and, for a known occupant, the entry the rule matched;
- the beliefs ``b_t`` of the Q update, which the caller computes with the public belief filter
  (checked against numpyro's enumeration in ``tests/inference/test_filter.py``) under the pool
  this reference updated.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class ReferencePool(NamedTuple):
    """The POSHS's memory as float64 / int / bool NumPy arrays (the fields of ``PoolState``)."""

    mean: np.ndarray  # (capacity, n_activities, 2)
    std: np.ndarray
    active: np.ndarray  # (capacity,) bool
    seen: np.ndarray  # (capacity,) int
    q: np.ndarray  # (capacity, 3, nT, nH, 5)
    visits: np.ndarray  # (capacity, 3, nT, nH, 5) int
    presses: np.ndarray  # (capacity, 3, nT, nH, 5): what the occupant pressed where it acted


class EpisodeMemory(NamedTuple):
    """One episode's steps as NumPy arrays (S,): what the SHS saw, did and was scored."""

    observation: np.ndarray  # (S, 3) activity, T index, H index before the SHS acted
    action: np.ndarray  # (S,) SHS action taken
    shs_reward: np.ndarray  # (S,)
    next_observation: np.ndarray  # (S, 3)
    done: np.ndarray  # (S,) bool
    active: np.ndarray  # (S,) bool, a real step (not padding after the end)
    activity: np.ndarray  # (S,) the occupant's activity at which it acted
    temperature: np.ndarray  # (S,) °C
    humidity: np.ndarray  # (S,) %RH
    valid: np.ndarray  # (S,) bool, a continue / leave step of a real step
    temperature_index: np.ndarray  # (S,) grid index of ``temperature``
    humidity_index: np.ndarray  # (S,) grid index of ``humidity``
    occupant_action: np.ndarray  # (S,) continue, leave, incT, decT, incH, decH (0 … 5)


def copy_pool(pool) -> ReferencePool:
    """A float64 NumPy copy of any pool with the ``PoolState`` fields."""
    return ReferencePool(
        mean=np.array(pool.mean, np.float64),
        std=np.array(pool.std, np.float64),
        active=np.array(pool.active, bool),
        seen=np.array(pool.seen, np.int64),
        q=np.array(pool.q, np.float64),
        visits=np.array(pool.visits, np.int64),
        presses=np.array(pool.presses, np.float64),
    )


def episode_preferences(memory: EpisodeMemory, n_activities: int, std_floor):
    """(count (n_activities,), mean, population sd floored (n_activities, 2)) of the valid
    readings; 4d (``n_activities`` 1) pools the activities. Unobserved rows: mean 0, the floor."""
    rows = np.zeros_like(memory.activity) if n_activities == 1 else memory.activity
    readings = np.stack([memory.temperature, memory.humidity], -1).astype(np.float64)
    count = np.zeros(n_activities, np.int64)
    mean = np.zeros((n_activities, 2))
    std = np.tile(np.asarray(std_floor, np.float64), (n_activities, 1))
    for row in range(n_activities):
        chosen = readings[memory.valid & (rows == row)]
        count[row] = len(chosen)
        if count[row]:
            mean[row] = chosen.mean(0)
            std[row] = np.maximum(chosen.std(0), std_floor)
    return count, mean, std


def first_free_slot(active: np.ndarray) -> int | None:
    """The lowest unused pool slot, None when every slot holds an occupant."""
    free = np.flatnonzero(~active)
    return int(free[0]) if free.size else None


def pool_step(pool: ReferencePool, memory: EpisodeMemory, declared_new: bool, matched: int,
              moving_average: float, prior_mean, prior_spread, std_floor):  # fmt: skip
    """The new-occupant / pool step (Algorithm 4): (updated pool, entry).

    Declared new with a free slot: the episode's preference goes into the lowest free slot
    (unobserved activities: the prior's mean, its spread as sd) with a zero, unvisited Q-table.
    Otherwise the ``matched`` entry (the rule's closest; with every slot in use the closest
    takes a new occupant too) moves to ``(1 − m) episode + m stored`` where observed.
    """
    n_activities = pool.mean.shape[1]
    count, mean, std = episode_preferences(memory, n_activities, std_floor)
    observed = (count > 0)[:, None]
    pool = ReferencePool(*(np.array(part) for part in pool))
    free = first_free_slot(pool.active)
    if declared_new and free is not None:
        entry = free
        pool.mean[entry] = np.where(observed, mean, np.asarray(prior_mean, np.float64))
        pool.std[entry] = np.where(observed, std, np.asarray(prior_spread, np.float64))
        pool.q[entry] = 0.0
        pool.visits[entry] = 0
        pool.presses[entry] = 0.0
    else:
        entry = matched
        m = moving_average
        pool.mean[entry] = np.where(
            observed, (1 - m) * mean + m * pool.mean[entry], pool.mean[entry]
        )
        pool.std[entry] = np.where(observed, (1 - m) * std + m * pool.std[entry], pool.std[entry])
    pool.active[entry] = True
    pool.seen[entry] += 1
    return pool, entry


def count_presses(pool: ReferencePool, memory: EpisodeMemory, entry: int) -> ReferencePool:
    """The entry's press counts after the episode: one more at every real step's (activity, T,
    H) for the button the occupant pressed there, as an SHS action (incT … decH are SHS actions
    0 … 3), or for ``none`` (4) when it did not set TH."""
    presses = pool.presses.copy()
    for t in np.flatnonzero(memory.active):
        action = memory.occupant_action[t]
        pressed = action - 2 if action >= 2 else 4
        cell = (memory.activity[t], memory.temperature_index[t], memory.humidity_index[t])
        presses[(entry, *cell, pressed)] += 1
    return pool._replace(presses=presses)


def q_learning(pool: ReferencePool, memory: EpisodeMemory, beliefs: np.ndarray,
               learning_rate: float, discount: float) -> ReferencePool:  # fmt: skip
    """Algorithm 3 over the episode memory, step by step, slot by slot:

    Q_i(o_t, a_t) ← (1 − α) Q_i(o_t, a_t) + α [r_t · b_t(i) + γ max_a' Q_i(o_{t+1}, a')],

    no bootstrap after the step that ends the episode, α = 1 on an entry's first visit (the
    project's choice), padding steps skipped. ``beliefs`` (S, capacity): b_t, the belief the
    SHS held *before* step t's reading (the prior at t = 0).
    """
    q, visits = pool.q.copy(), pool.visits.copy()
    for t in np.flatnonzero(memory.active):
        k, i_t, i_h = memory.observation[t]
        k1, j_t, j_h = memory.next_observation[t]
        a = memory.action[t]
        for slot in range(q.shape[0]):
            bootstrap = 0.0 if memory.done[t] else q[slot, k1, j_t, j_h].max()
            target = memory.shs_reward[t] * beliefs[t, slot] + discount * bootstrap
            rate = 1.0 if visits[slot, k, i_t, i_h, a] == 0 else learning_rate
            old = q[slot, k, i_t, i_h, a]
            q[slot, k, i_t, i_h, a] = (1 - rate) * old + rate * target
            visits[slot, k, i_t, i_h, a] += 1
    return pool._replace(q=q, visits=visits)
