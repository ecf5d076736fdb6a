"""Reward and cost schedules of the occupant's three activities (SPEC §3, the authors' code).

``continue`` at progress t of activity k earns ``activity_rewards()[k, t]``; ``leave`` at progress t
costs ``leave_costs()[k, t]``. Both are (3, 40) tables indexed by activity and progress 0 … 39.
"""

import numpy as np

from bayes_home.config import ACTIVITY_LENGTH, N_ACTIVITIES

__all__ = ["MAX_EPISODE_REWARD", "activity_rewards", "leave_costs"]

MAX_EPISODE_REWARD = 294.0  # SPEC §3: 80 + 90 + 124, every continue inside the comfort band.


def activity_rewards() -> np.ndarray:
    """Reward of ``continue`` at each progress step, shape (3, 40)."""
    t = np.arange(ACTIVITY_LENGTH)
    rewards = np.zeros((N_ACTIVITIES, ACTIVITY_LENGTH), dtype=np.float32)
    rewards[0] = np.where(t % 5 == 0, np.minimum(t, ACTIVITY_LENGTH - t), 0)
    for activity, peaks in (
        (1, {(1, 2): 25, (16, 17): 15, (37, 38): 5}),
        (2, {(5, 6): 8, (12, 13): 16, (20, 21): 10, (25, 26): 4, (37, 38): 24}),
    ):
        for steps, value in peaks.items():
            rewards[activity, list(steps)] = value
    return rewards


def leave_costs() -> np.ndarray:
    """Cost (a positive number, subtracted) of ``leave`` at each progress step, shape (3, 40).

    The strict inequalities of the authors' code leave gaps (e.g. t = 6 for activity 0) where
    leaving costs nothing; they are kept as specified.
    """
    t = np.arange(ACTIVITY_LENGTH)
    costs = np.zeros((N_ACTIVITIES, ACTIVITY_LENGTH), dtype=np.float32)
    costs[0] = np.select(
        [
            t < 6,
            (6 < t) & (t < 11),
            (11 < t) & (t < 16),
            (16 < t) & (t < 21),
            (21 < t) & (t < 26),
            (26 < t) & (t < 31),
            (31 < t) & (t < 39),
        ],
        [1, 3, 5, 9, 11, 2, 1],
        0,
    )
    costs[1] = np.select(
        [
            t < 3,
            ((3 < t) & (t < 10)) | ((18 < t) & (t < 30)),
            (9 < t) & (t < 18),
            (30 <= t) & (t < 39),
        ],
        [10, 2, 8, 4],
        0,
    )
    costs[2] = np.select(
        [t < 7, (7 < t) & (t < 14), (14 < t) & (t < 22), (22 < t) & (t < 27), (27 < t) & (t < 39)],
        [3, 8, 6, 4, 2],
        0,
    )
    return costs
