"""The activity rewards r_k(t) and leave costs c_k(t) against SPEC §3, written out independently."""

import numpy as np
import pytest

from bayes_home.schedules import MAX_EPISODE_REWARD, activity_rewards, leave_costs

PROGRESS = range(40)  # SPEC §3: t_k = 0 … 39


def spec_reward(k: int, t: int) -> float:
    """r_k(t) transcribed from SPEC §3, one branch per sentence."""
    if k == 0:
        return min(t, 40 - t) if t % 5 == 0 else 0
    peaks = {
        1: {1: 25, 2: 25, 16: 15, 17: 15, 37: 5, 38: 5},
        2: {5: 8, 6: 8, 12: 16, 13: 16, 20: 10, 21: 10, 25: 4, 26: 4, 37: 24, 38: 24},
    }
    return peaks[k].get(t, 0)


def spec_cost(k: int, t: int) -> float:
    """c_k(t) transcribed from SPEC §3 (strict inequalities kept)."""
    if k == 0:
        bands = [(t < 6, 1), (6 < t < 11, 3), (11 < t < 16, 5), (16 < t < 21, 9)]
        bands += [(21 < t < 26, 11), (26 < t < 31, 2), (31 < t < 39, 1)]
    elif k == 1:
        bands = [(t < 3, 10), (3 < t < 10 or 18 < t < 30, 2), (9 < t < 18, 8), (30 <= t < 39, 4)]
    else:
        bands = [(t < 7, 3), (7 < t < 14, 8), (14 < t < 22, 6), (22 < t < 27, 4), (27 < t < 39, 2)]
    return next((value for inside, value in bands if inside), 0)


def test_tables_have_one_entry_per_activity_and_progress():
    assert activity_rewards().shape == (3, 40)
    assert leave_costs().shape == (3, 40)


def test_rewards_equal_the_spec_formulas():
    expected = np.array([[spec_reward(k, t) for t in PROGRESS] for k in range(3)])
    np.testing.assert_array_equal(activity_rewards(), expected)


def test_reward_sums_and_episode_maximum():
    # SPEC §3: Σ r_0 = 80, Σ r_1 = 90, Σ r_2 = 124, maximum episode reward 294 (exact integers).
    np.testing.assert_array_equal(activity_rewards().sum(axis=1), [80, 90, 124])
    assert activity_rewards().sum() == MAX_EPISODE_REWARD == 294


def test_costs_equal_the_spec_formulas():
    expected = np.array([[spec_cost(k, t) for t in PROGRESS] for k in range(3)])
    np.testing.assert_array_equal(leave_costs(), expected)


# Each side of every boundary of c_k, values read off SPEC §3 by hand.
COST_BOUNDARIES = {
    0: {0: 1, 5: 1, 6: 0, 7: 3, 10: 3, 11: 0, 12: 5, 15: 5, 16: 0, 17: 9, 20: 9, 21: 0,
        22: 11, 25: 11, 26: 0, 27: 2, 30: 2, 31: 0, 32: 1, 38: 1, 39: 0},
    1: {0: 10, 2: 10, 3: 0, 4: 2, 9: 2, 10: 8, 17: 8, 18: 0, 19: 2, 29: 2, 30: 4, 38: 4, 39: 0},
    2: {0: 3, 6: 3, 7: 0, 8: 8, 13: 8, 14: 0, 15: 6, 21: 6, 22: 0, 23: 4, 26: 4, 27: 0, 28: 2,
        38: 2, 39: 0},
}  # fmt: skip


@pytest.mark.parametrize(
    ("activity", "progress", "cost"),
    [(k, t, c) for k, values in COST_BOUNDARIES.items() for t, c in values.items()],
)
def test_cost_at_each_boundary(activity, progress, cost):
    assert leave_costs()[activity, progress] == cost
