"""The home step of ``bayes_home.home`` as a plain NumPy loop on one home: the benchmark reference.

``bayes-home bench`` times these loops beside the compiled, vmapped JAX step, so that its
nanoseconds per home-step can be read against what one CPU core does with the same step written
plainly. They follow the same rules (SPEC §1–§3): the SHS push first, the activity level, the
TH-setting option, the reward, the root at a stint's end and, when learning, the three Q-updates
of ``bayes_home.policy.learn`` with an optional backward replay. Random numbers come from a NumPy
``Generator``, so a learning run is the same process as the JAX one but not the same draws; a
frozen (greedy) episode is the same episode, step for step (a test checks it).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from bayes_home.config import ACTIVITY_LENGTH, N_ACTIVITIES, HomeConfig, TrainingConfig
from bayes_home.policy import CONTINUE, LEAVE, SET_TH, OccupantTables

__all__ = ["NumpyStep", "numpy_episode", "numpy_learn"]

_TEMPERATURE_MOVE = (1, -1, 0, 0, 0)  # per TH action code (incT, decT, incH, decH, none)
_HUMIDITY_MOVE = (0, 0, 1, -1, 0)
_NO_ACTION = 4


class NumpyStep(NamedTuple):
    """One step of a NumPy episode: what was done where, and what learning needs of it."""

    activity: int
    progress: int  # t_k before the step
    temperature_index: int  # TH at which the occupant acted
    humidity_index: int
    choice: int  # activity-level action
    th_action: int  # option action (used when choice is setTH)
    reward: float
    next_progress: int  # t_k to bootstrap from (clamped to 39)
    next_temperature_index: int
    next_humidity_index: int
    activity_over: bool
    stint_start: tuple[int, int, int]
    stint_return: float
    stint_discount: float
    root_progress: tuple[int, int, int]
    root_update: bool


def _choose(rng: np.random.Generator, q: np.ndarray, epsilon: float, allowed=None) -> int:
    """ε-greedy, ties among the best broken at random; the first best when ``epsilon`` is 0."""
    allowed = np.ones(q.shape, bool) if allowed is None else allowed
    masked = np.where(allowed, q, -np.inf)
    if epsilon == 0:
        return int(np.argmax(masked))
    candidates = allowed if rng.random() < epsilon else masked == masked.max()
    return int(rng.choice(np.flatnonzero(candidates)))


def _move(t_index: int, h_index: int, action: int, home: HomeConfig) -> tuple[int, int]:
    t_index = min(max(t_index + _TEMPERATURE_MOVE[action], 0), home.grid.n_temperatures - 1)
    h_index = min(max(h_index + _HUMIDITY_MOVE[action], 0), home.grid.n_humidities - 1)
    return t_index, h_index


def _pressable(home: HomeConfig, t_index: int, h_index: int, learning: bool) -> np.ndarray:
    skip = home.skip_clamped_buttons == "always" or (
        home.skip_clamped_buttons == "frozen" and not learning
    )
    n_t, n_h = home.grid.n_temperatures, home.grid.n_humidities
    movable = np.array([t_index < n_t - 1, t_index > 0, h_index < n_h - 1, h_index > 0])
    return movable | (not skip)


def _choose_activity(rng, root: np.ndarray, progress: list[int], epsilon: float) -> int:
    unfinished = np.array(progress) < ACTIVITY_LENGTH
    return _choose(rng, root[progress[0], progress[1], progress[2]], epsilon, unfinished)


def numpy_learn(training: TrainingConfig, tables: OccupantTables, s: NumpyStep, pmv, alpha):
    """The Q-updates of ``bayes_home.policy.learn`` for one step, in place; ``tables`` and
    ``pmv`` (3, nT, nH) of one learner (no occupant or clothing axes)."""
    k, t, here_t, here_h = s.activity, s.progress, s.temperature_index, s.humidity_index
    next_value = tables.activity[k, s.next_progress, s.next_temperature_index,
                                 s.next_humidity_index].max()  # fmt: skip
    current_value = tables.activity[k, t, here_t, here_h].max()
    discount = (
        training.discount_activity_setting if s.choice == SET_TH else training.discount_activity
    )
    target = s.reward + discount * (0.0 if s.activity_over else next_value)
    q = tables.activity[k, t, here_t, here_h, s.choice]
    tables.activity[k, t, here_t, here_h, s.choice] = q + alpha * (target - q)
    if s.choice == SET_TH:
        gain = abs(pmv[k, here_t, here_h]) - abs(
            pmv[k, s.next_temperature_index, s.next_humidity_index]
        )
        target = (
            -training.setting_effort
            + training.setting_shaping * gain
            + training.discount_setting * (next_value - current_value)
        )
        q = tables.setting[k, here_t, here_h, s.th_action]
        tables.setting[k, here_t, here_h, s.th_action] = q + alpha * (target - q)
    if s.root_update:
        unfinished = np.array(s.root_progress) < ACTIVITY_LENGTH
        row = tables.root[s.root_progress]
        next_root = row[unfinished].max() if unfinished.any() else 0.0
        index = (*s.stint_start, k)
        q = tables.root[index]
        tables.root[index] = q + alpha * (s.stint_return + s.stint_discount * next_root - q)


def numpy_episode(rng: np.random.Generator, home: HomeConfig, training: TrainingConfig,
                  tables: OccupantTables, reward_table: np.ndarray, cost_table: np.ndarray,
                  penalty: np.ndarray, pmv: np.ndarray, epsilon: float = 0.0,
                  alpha: float | None = None, start: tuple[int, int] | None = None,
                  ) -> list[NumpyStep]:  # fmt: skip
    """One episode of one learner (``tables``, ``penalty`` and ``pmv`` without occupant or
    clothing axes) from TH grid indices ``start`` (default: the reset point), no SHS.

    With ``alpha`` the occupant learns as in training (pushes at ``training.disturbance_rate``,
    the tables updated in place, then the backward replay if configured); without it, it acts
    with ``epsilon`` (0: greedy, frozen). Returns the live steps.
    """
    learning = alpha is not None
    t_index, h_index = home.grid.reset_index if start is None else start
    progress = [0] * N_ACTIVITIES
    activity = _choose_activity(rng, tables.root, progress, epsilon)
    stint_start, stint_return, stint_discount = tuple(progress), 0.0, 1.0
    steps: list[NumpyStep] = []
    while True:
        if learning and training.disturbance_rate > 0 and rng.random() < training.disturbance_rate:
            t_index, h_index = _move(t_index, h_index, int(rng.integers(4)), home)
        k, t = activity, progress[activity]
        choice = _choose(rng, tables.activity[k, t, t_index, h_index], epsilon)
        pressable = _pressable(home, t_index, h_index, learning)
        th_action = _choose(rng, tables.setting[k, t_index, h_index], epsilon, pressable)
        setting = choice == SET_TH
        next_t, next_h = _move(t_index, h_index, th_action if setting else _NO_ACTION, home)
        if choice == CONTINUE:
            reward = float(reward_table[k, t] + penalty[k, t_index, h_index])
        elif choice == LEAVE:
            reward = -float(cost_table[k, t])
        else:
            reward = -training.setting_effort
        progress[k] += 0 if setting else 1
        completed = progress[k] >= ACTIVITY_LENGTH
        stint_over = choice == LEAVE or completed
        all_complete = min(progress) >= ACTIVITY_LENGTH
        done = all_complete or len(steps) + 1 >= home.max_steps
        stint_return += stint_discount * reward
        stint_discount *= training.discount_root
        step = NumpyStep(
            k, t, t_index, h_index, choice, th_action, reward,
            min(progress[k], ACTIVITY_LENGTH - 1), next_t, next_h, stint_over, stint_start,
            stint_return, stint_discount, tuple(progress), stint_over or done,
        )  # fmt: skip
        steps.append(step)
        if learning:
            numpy_learn(training, tables, step, pmv, alpha)
        if stint_over and not all_complete:
            activity = _choose_activity(rng, tables.root, progress, epsilon)
        if stint_over:
            stint_start, stint_return, stint_discount = tuple(progress), 0.0, 1.0
        t_index, h_index = next_t, next_h
        if done:
            break
    if learning and training.backward_replay:
        for step in reversed(steps):
            numpy_learn(training, tables, step, pmv, alpha)
    return steps
