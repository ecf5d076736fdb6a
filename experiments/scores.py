"""Identification scores of a controller's logged episodes, as the summaries' cells.

A controller's log has, per seed and episode, the true occupant, the phase (0 = training, 1 =
test), the pool entry it identified (``NEW`` if declared new) and the entry it updated. Each
pool entry is mapped to the true occupant whose *training* episodes it matched most; a test
episode is then scored through that mapping (declared new, or an entry of another occupant, is
wrong). The POSHS, the LSTM and the Transformer are scored by the same functions.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from experiments.intervals import interval_summary
from experiments.metrics import (
    NEW,
    accuracy_per_occupant,
    f1_per_occupant,
    map_entries_to_occupants,
    mapped_labels,
)

__all__ = [
    "identification_fields",
    "IdentificationResult",
    "identification_cell",
    "map_training_entries",
    "predicted_occupants",
    "scores_per_seed",
    "shs_identification_cell",
    "at_test",
    "mean_at_test",
]


class IdentificationResult(Protocol):
    """The arrays of a controller's unit that its identification cell reads (leading: seed)."""

    occupant: np.ndarray  # (seeds, E) true occupant
    phase: np.ndarray  # (seeds, E) 0 = training, 1 = test
    identified: np.ndarray  # (seeds, E) pool entry, NEW if declared new
    predicted: np.ndarray  # (seeds, E) occupant through the mapping
    pool_size: np.ndarray  # (seeds,)
    occupant_reward: np.ndarray  # (seeds, E)
    th_steps: np.ndarray  # (seeds, E)


def at_test(values: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """The test episodes' values, (seeds, test E) (the phases are the same for every seed)."""
    return values[:, phase[0] == 1]


def mean_at_test(values: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Per seed, the mean of ``values`` over the test episodes, in float64 (a gain is a small
    difference of two such means)."""
    return np.asarray(at_test(values, phase), np.float64).mean(1)


def map_training_entries(
    updated_entry: np.ndarray, occupant: np.ndarray, phase: np.ndarray, capacity: int, n: int
) -> np.ndarray:
    """Each seed's pool-entry → occupant mapping from its training episodes, (seeds, capacity)."""
    training = phase[0] == 0
    return np.stack(
        [
            map_entries_to_occupants(entries[training], true[training], capacity, n)
            for entries, true in zip(updated_entry, occupant, strict=True)
        ]
    )


def predicted_occupants(identified: np.ndarray, mappings: np.ndarray) -> np.ndarray:
    """Each seed's identified entries through its mapping, (seeds, E)."""
    return np.stack(
        [
            mapped_labels(entries, mapping)
            for entries, mapping in zip(identified, mappings, strict=True)
        ]
    )


def identification_fields(log: Any, capacity: int, n: int) -> dict[str, np.ndarray]:
    """What a unit keeps of a controller's log (NumPy arrays, leading axis seed) to be scored:
    ``occupant``, ``phase``, ``identified``, ``predicted`` and ``entry_to_occupant``."""
    mappings = map_training_entries(log.updated_entry, log.occupant, log.phase, capacity, n)
    return {
        "occupant": log.occupant,
        "phase": log.phase,
        "identified": log.identified,
        "predicted": predicted_occupants(log.identified, mappings),
        "entry_to_occupant": mappings,
    }


def scores_per_seed(true: np.ndarray, predicted: np.ndarray, n: int):
    """Accuracy and F1 per seed and occupant, each (seeds, n)."""
    pairs = list(zip(true, predicted, strict=True))
    accuracy = np.stack([accuracy_per_occupant(t, p, n) for t, p in pairs])
    f1 = np.stack([f1_per_occupant(t, p, n) for t, p in pairs])
    return accuracy, f1


def identification_cell(
    true: np.ndarray, predicted: np.ndarray, letters: Sequence[str]
) -> dict[str, Any]:
    """Mean accuracy and F1 over occupants, and each occupant's, as intervals over seeds.

    ``true`` and ``predicted``: (seeds, episodes) labels of the scored episodes.
    """
    accuracy, f1 = scores_per_seed(true, predicted, len(letters))
    return {
        "mean_accuracy": interval_summary(accuracy.mean(1)),
        "mean_f1": interval_summary(f1.mean(1)),
        "per_occupant": {
            letter: {
                "accuracy": interval_summary(accuracy[:, i]),
                "f1": interval_summary(f1[:, i]),
            }
            for i, letter in enumerate(letters)
        },
    }


def shs_identification_cell(result: IdentificationResult, letters: Sequence[str]) -> dict[str, Any]:
    """A controller's test-phase cell: identification, share declared new, final pool size, and
    the occupants' reward and TH-setting steps per test episode."""
    phase = result.phase
    cell = identification_cell(
        at_test(result.occupant, phase), at_test(result.predicted, phase), letters
    )
    return cell | {
        "declared_new_at_test": interval_summary(
            (at_test(result.identified, phase) == NEW).mean(1)
        ),
        "pool_size": interval_summary(result.pool_size),
        "test_occupant_reward": interval_summary(at_test(result.occupant_reward, phase).mean(1)),
        "test_th_steps": interval_summary(at_test(result.th_steps, phase).mean(1)),
    }
