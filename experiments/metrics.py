"""Scores of an identifier: pool-to-occupant mapping, accuracy, F1, intervals over seeds, ROC.

Plain NumPy on logged labels (no JAX): these run once per experiment cell on small arrays.
Labels are occupant indices 0 … N − 1; ``NEW`` (−1) marks an episode declared new or identified
as a pool entry that maps to no occupant, and counts as a wrong prediction in no one's class.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import stats

__all__ = [
    "CONFIDENCE",
    "NEW",
    "RocCurve",
    "SeedInterval",
    "accuracy_per_occupant",
    "f1_per_occupant",
    "interval_over_seeds",
    "map_entries_to_occupants",
    "mapped_labels",
    "roc_curve",
]

NEW = -1  # label of "declared new" and of pool entries no training episode matched
CONFIDENCE = 0.95  # SPEC §9: every table cell is a mean with a 95% interval over seeds


class SeedInterval(NamedTuple):
    """Mean over seeds with a Student-t interval (floats, or arrays for per-step curves).

    ``low`` and ``high`` are NaN with a single seed (no spread to estimate).
    """

    mean: float | np.ndarray
    low: float | np.ndarray
    high: float | np.ndarray
    seeds: int


class RocCurve(NamedTuple):
    """ROC of a score (larger = more likely positive); thresholds in decreasing order.

    ``false_positive_rate[j]``/``true_positive_rate[j]`` are the rates of ``score >=
    thresholds[j]``; the curve starts at (0, 0) (threshold +inf) and ends at (1, 1).
    """

    false_positive_rate: np.ndarray
    true_positive_rate: np.ndarray
    thresholds: np.ndarray
    auc: float


def _labels(values, name: str) -> np.ndarray:
    array = np.asarray(values)
    if array.ndim != 1 or not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"{name}: expected a 1-d array of integer labels, got {array.dtype}")
    return array


def map_entries_to_occupants(entries, occupants, n_entries: int, n_occupants: int) -> np.ndarray:
    """Map each pool entry to the true occupant whose episodes it matched most (majority).

    ``entries`` (n_episodes,): the entry each training episode updated or created;
    ``occupants`` (n_episodes,): the true occupant of each. Returns (n_entries,) occupant
    indices; an entry no episode matched maps to ``NEW``. Ties go to the lower occupant index.
    """
    entries, occupants = _labels(entries, "entries"), _labels(occupants, "occupants")
    if entries.shape != occupants.shape:
        raise ValueError(f"entries {entries.shape} and occupants {occupants.shape} differ")
    if entries.size and not (0 <= entries.min() and entries.max() < n_entries):
        raise ValueError(f"entries: values must lie in 0..{n_entries - 1}")
    if occupants.size and not (0 <= occupants.min() and occupants.max() < n_occupants):
        raise ValueError(f"occupants: values must lie in 0..{n_occupants - 1}")
    votes = np.zeros((n_entries, n_occupants), dtype=np.int64)
    np.add.at(votes, (entries, occupants), 1)
    return np.where(votes.sum(1) > 0, votes.argmax(1), NEW)


def mapped_labels(identified, entry_to_occupant) -> np.ndarray:
    """Predicted occupants: each identified entry through the mapping; ``NEW`` stays ``NEW``."""
    identified = _labels(identified, "identified")
    mapping = np.asarray(entry_to_occupant)
    return np.where(identified == NEW, NEW, mapping[np.maximum(identified, 0)])


def _check_pair(true, predicted, n_occupants: int) -> tuple[np.ndarray, np.ndarray]:
    true, predicted = _labels(true, "true"), _labels(predicted, "predicted")
    if true.shape != predicted.shape:
        raise ValueError(f"true {true.shape} and predicted {predicted.shape} differ")
    if true.size and not (0 <= true.min() and true.max() < n_occupants):
        raise ValueError(f"true: labels must lie in 0..{n_occupants - 1}")
    if predicted.size and not (NEW <= predicted.min() and predicted.max() < n_occupants):
        raise ValueError(f"predicted: labels must lie in {NEW}..{n_occupants - 1}")
    return true, predicted


def accuracy_per_occupant(true, predicted, n_occupants: int) -> np.ndarray:
    """Fraction of each occupant's episodes identified correctly, (n_occupants,) (NaN if none)."""
    true, predicted = _check_pair(true, predicted, n_occupants)
    episodes = np.bincount(true, minlength=n_occupants)
    correct = np.bincount(true[true == predicted], minlength=n_occupants)
    return np.where(episodes > 0, correct / np.maximum(episodes, 1), np.nan)


def f1_per_occupant(true, predicted, n_occupants: int) -> np.ndarray:
    """F1 of each occupant's class, 2TP / (2TP + FP + FN), (n_occupants,).

    ``NEW`` predictions are false negatives of the true class and false positives of none. An
    occupant with no episode and no prediction (0 / 0) scores 0.
    """
    true, predicted = _check_pair(true, predicted, n_occupants)
    hits = true == predicted
    true_positive = np.bincount(true[hits], minlength=n_occupants)
    actual = np.bincount(true, minlength=n_occupants)
    claimed = np.bincount(predicted[predicted != NEW], minlength=n_occupants)
    denominator = actual + claimed  # = 2TP + FN + FP
    return np.where(denominator > 0, 2 * true_positive / np.maximum(denominator, 1), 0.0)


def interval_over_seeds(values, confidence: float = CONFIDENCE) -> SeedInterval:
    """Mean over the leading (seed) axis with the Student-t interval mean ± t_{n−1} · s / √n.

    ``values`` (n_seeds,) gives floats; (n_seeds, ...) gives arrays of the trailing shape.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim == 0 or values.shape[0] == 0 or not np.all(np.isfinite(values)):
        raise ValueError(
            f"values of shape {values.shape}: expected finite values with a leading seed axis"
        )
    if not 0 < confidence < 1:
        raise ValueError(f"confidence={confidence!r}: allowed a probability in (0, 1)")
    n_seeds = values.shape[0]
    mean = values.mean(axis=0)
    if n_seeds == 1:
        half = np.full_like(mean, np.nan)
    else:
        half = stats.t.ppf(0.5 + confidence / 2, n_seeds - 1) * stats.sem(values, axis=0)
    if values.ndim == 1:
        mean, half = float(mean), float(half)
    return SeedInterval(mean=mean, low=mean - half, high=mean + half, seeds=n_seeds)


def roc_curve(negative_scores, positive_scores) -> RocCurve:
    """ROC curve and area of a score separating positives (larger) from negatives.

    Every distinct score is a threshold (``score >= threshold`` is called positive); the area is
    the trapezoid under the curve, equal to P(positive score > negative score) with ties counted
    half (the Mann-Whitney statistic). Scores may be ±inf, not NaN.
    """
    negative = np.asarray(negative_scores, dtype=float).ravel()
    positive = np.asarray(positive_scores, dtype=float).ravel()
    if negative.size == 0 or positive.size == 0:
        raise ValueError(
            f"roc_curve needs negatives and positives, got {negative.size} and {positive.size}"
        )
    if np.isnan(negative).any() or np.isnan(positive).any():
        raise ValueError("roc_curve: scores must not be NaN")
    thresholds = np.unique(np.concatenate([negative, positive]))[::-1]
    # Counts of scores >= each threshold, by binary search in the sorted scores.
    true_positive = positive.size - np.searchsorted(np.sort(positive), thresholds, side="left")
    false_positive = negative.size - np.searchsorted(np.sort(negative), thresholds, side="left")
    true_positive_rate = np.concatenate([[0.0], true_positive / positive.size])
    false_positive_rate = np.concatenate([[0.0], false_positive / negative.size])
    auc = float(np.trapezoid(true_positive_rate, false_positive_rate))
    return RocCurve(
        false_positive_rate=false_positive_rate,
        true_positive_rate=true_positive_rate,
        thresholds=np.concatenate([[np.inf], thresholds]),
        auc=auc,
    )
