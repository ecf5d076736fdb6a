"""Scores recomputed by hand from saved unit arrays, for the aggregation tests of Experiments A,
B and C: counting loops and pairwise comparisons, none of ``experiments.metrics``'s code."""

import numpy as np

# A summary's mean and ours are the same few float64 numbers summed in another order: 1e-12.
SAME_SUM = 1e-12


def hand_scores(true, predicted, n):
    """Accuracy and F1 per occupant by counting episodes one by one (−1: wrong, in no class)."""
    accuracy, f1 = [], []
    for occupant in range(n):
        pairs = list(zip(true, predicted, strict=True))
        mine = [p for t, p in pairs if t == occupant]
        accuracy.append(sum(p == occupant for p in mine) / len(mine))
        hits = sum(t == occupant and p == occupant for t, p in pairs)
        false_alarms = sum(t != occupant and p == occupant for t, p in pairs)
        misses = sum(t == occupant and p != occupant for t, p in pairs)
        denominator = 2 * hits + false_alarms + misses
        f1.append(2 * hits / denominator if denominator else 0.0)
    return accuracy, f1


def hand_mean(values):
    """The mean by Python's ``sum``, one float at a time."""
    values = [float(v) for v in values]
    return sum(values) / len(values)


def hand_auc(negative, positive):
    """P(a positive scores above a negative), ties half: every pair compared."""
    pairs = [(p > q) + 0.5 * (p == q) for p in positive for q in negative]
    return sum(pairs) / len(pairs)


def unit_arrays(folder, name):
    """Every array of a saved unit (``folder/units/name.npz``) as a dict."""
    with np.load(folder / "units" / f"{name}.npz") as unit:
        return {key: unit[key] for key in unit.files}
