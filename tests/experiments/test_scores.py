"""Identification scores of a logged run, on a hand-worked log of two seeds."""

from typing import NamedTuple

import numpy as np
import pytest

from experiments.metrics import NEW
from experiments.scores import (
    at_test,
    map_training_entries,
    predicted_occupants,
    shs_identification_cell,
)

CAPACITY, N = 3, 2
PHASE = np.array([[0, 0, 0, 0, 1, 1, 1]] * 2)
OCCUPANT = np.array([[0, 1, 0, 1, 0, 1, 1]] * 2)
# Seed 0: entries 0 and 1 are occupants 0 and 1; its last test episode is declared new.
# Seed 1: entry 2 is occupant 0, entry 0 occupant 1; its last test episode is taken for 0.
UPDATED = np.array([[0, 1, 0, 1, 0, 1, 2], [2, 0, 2, 0, 2, 0, 2]])
IDENTIFIED = np.array([[0, 1, 0, 1, 0, 1, NEW], [2, 0, 2, 0, 2, 0, 2]])


class Log(NamedTuple):
    occupant: np.ndarray
    phase: np.ndarray
    identified: np.ndarray
    predicted: np.ndarray
    pool_size: np.ndarray
    occupant_reward: np.ndarray
    th_steps: np.ndarray


def test_entries_map_to_the_occupant_of_their_training_episodes():
    mappings = map_training_entries(UPDATED, OCCUPANT, PHASE, CAPACITY, N)
    np.testing.assert_array_equal(mappings, [[0, 1, NEW], [1, NEW, 0]])
    predicted = predicted_occupants(IDENTIFIED, mappings)
    np.testing.assert_array_equal(at_test(predicted, PHASE), [[0, 1, NEW], [0, 1, 0]])


def test_the_cell_scores_the_test_episodes_through_the_mapping():
    mappings = map_training_entries(UPDATED, OCCUPANT, PHASE, CAPACITY, N)
    log = Log(
        occupant=OCCUPANT,
        phase=PHASE,
        identified=IDENTIFIED,
        predicted=predicted_occupants(IDENTIFIED, mappings),
        pool_size=np.array([2, 2]),
        occupant_reward=np.array([[0, 0, 0, 0, 290, 280, 270]] * 2),
        th_steps=np.array([[9, 9, 9, 9, 3, 0, 6]] * 2),
    )
    cell = shs_identification_cell(log, ("a", "b"))
    # Both seeds: a right in 1 of 1 test episodes, b in 1 of 2 → mean accuracy 0.75.
    assert cell["mean_accuracy"] == {"mean": 0.75, "ci95": [0.75, 0.75]}
    # F1: seed 0 (a 1, b 2/3), seed 1 (a 2/3: one wrong claim; b 2/3).
    assert cell["mean_f1"]["mean"] == pytest.approx(((1 + 2 / 3) / 2 + 2 / 3) / 2)
    assert cell["per_occupant"]["a"]["accuracy"]["mean"] == 1.0
    assert cell["declared_new_at_test"]["mean"] == pytest.approx((1 / 3 + 0) / 2)
    assert cell["test_occupant_reward"]["mean"] == 280.0
    assert cell["test_th_steps"]["mean"] == 3.0
    assert cell["pool_size"] == {"mean": 2.0, "ci95": [2.0, 2.0]}
