"""Scores of Experiment A against hand-made cases and independent references (scipy, loops)."""

import numpy as np
import pytest
from scipy import stats

from experiments.metrics import (
    NEW,
    accuracy_per_occupant,
    f1_per_occupant,
    interval_over_seeds,
    map_entries_to_occupants,
    mapped_labels,
    roc_curve,
)


def test_mapping_takes_the_majority_and_leaves_unmatched_entries_unmapped():
    entries = np.array([0, 0, 1, 1, 1, 2, 4, 4])
    occupants = np.array([0, 0, 1, 0, 1, 1, 0, 1])
    mapping = map_entries_to_occupants(entries, occupants, n_entries=5, n_occupants=2)
    # entry 1: two votes for occupant 1, one for 0; entry 3: no episode; entry 4: a tie -> 0.
    np.testing.assert_array_equal(mapping, [0, 1, 1, NEW, 0])


def test_mapped_labels_keep_new_and_route_entries_through_the_mapping():
    mapping = np.array([0, 1, 1, NEW])
    predicted = mapped_labels(np.array([0, NEW, 2, 3, 1]), mapping)
    np.testing.assert_array_equal(predicted, [0, NEW, 1, NEW, 1])


def test_accuracy_and_f1_on_a_hand_made_confusion():
    # Occupant 0: 3 episodes, one right, one declared new, one taken for occupant 1.
    true = np.array([0, 0, 0, 1, 1])
    predicted = np.array([0, NEW, 1, 1, 1])
    np.testing.assert_allclose(accuracy_per_occupant(true, predicted, 2), [1 / 3, 1.0])
    # Class 0: TP 1, FP 0, FN 2 -> 2/(2+2); class 1: TP 2, FP 1, FN 0 -> 4/5.
    np.testing.assert_allclose(f1_per_occupant(true, predicted, 2), [0.5, 0.8])


def test_the_last_occupant_never_identified_scores_zero():
    """Occupant 1 has an episode but is never predicted: its rows of the counts are empty, and
    they must still be counted as zeros, not stretched from occupant 0's."""
    true, predicted = np.array([0, 1]), np.array([0, 0])
    np.testing.assert_array_equal(accuracy_per_occupant(true, predicted, 2), [1.0, 0.0])
    np.testing.assert_allclose(f1_per_occupant(true, predicted, 2), [2 / 3, 0.0], rtol=1e-15)


def test_an_occupant_without_episodes_has_nan_accuracy_and_zero_f1():
    true, predicted = np.array([0, 0]), np.array([0, 0])
    assert np.isnan(accuracy_per_occupant(true, predicted, 2)[1])
    assert f1_per_occupant(true, predicted, 2)[1] == 0.0


def _f1_by_loops(true, predicted, n_occupants):
    """Reference F1 from precision and recall, counted one episode at a time."""
    scores = []
    for occupant in range(n_occupants):
        tp = sum(t == occupant and p == occupant for t, p in zip(true, predicted, strict=True))
        fp = sum(t != occupant and p == occupant for t, p in zip(true, predicted, strict=True))
        fn = sum(t == occupant and p != occupant for t, p in zip(true, predicted, strict=True))
        precision = tp / (tp + fp) if tp + fp else 0.0
        recall = tp / (tp + fn) if tp + fn else 0.0
        total = precision + recall
        scores.append(2 * precision * recall / total if total else 0.0)
    return np.array(scores)


@pytest.mark.parametrize("n_occupants", [2, 3, 5])
def test_f1_and_accuracy_match_a_loop_reference(rng, n_occupants):
    true = rng.integers(0, n_occupants, 200)
    predicted = np.where(rng.random(200) < 0.6, true, rng.integers(NEW, n_occupants, 200))
    # Exact rational arithmetic on small counts: only float rounding separates the two.
    np.testing.assert_allclose(
        f1_per_occupant(true, predicted, n_occupants),
        _f1_by_loops(true, predicted, n_occupants),
        rtol=1e-12,
    )
    recall = [np.mean(predicted[true == i] == i) for i in range(n_occupants)]
    np.testing.assert_allclose(accuracy_per_occupant(true, predicted, n_occupants), recall)


def test_labels_are_checked():
    with pytest.raises(ValueError, match="differ"):
        f1_per_occupant(np.array([0, 1]), np.array([0]), 2)
    with pytest.raises(ValueError, match="true: labels must lie in 0..1"):
        accuracy_per_occupant(np.array([0, 2]), np.array([0, 1]), 2)
    with pytest.raises(ValueError, match="predicted"):
        accuracy_per_occupant(np.array([0, 1]), np.array([0, -2]), 2)
    with pytest.raises(ValueError, match="integer labels"):
        mapped_labels(np.array([0.5]), np.array([0]))
    with pytest.raises(ValueError, match="entries: values must lie in 0..2"):
        map_entries_to_occupants(np.array([3]), np.array([0]), 3, 2)


@pytest.mark.parametrize(
    "entries, occupants, message",
    [
        ([0.5], [0], r"^entries: expected a 1-d array of integer labels, got float64$"),
        ([0], [0.5], r"^occupants: expected a 1-d array of integer labels, got float64$"),
        ([0, 1], [0], r"^entries \(2,\) and occupants \(1,\) differ$"),
        ([0], [-1], r"^occupants: values must lie in 0\.\.1$"),
        ([0], [2], r"^occupants: values must lie in 0\.\.1$"),  # one past the last occupant
    ],
)
def test_the_mapping_refuses_bad_labels_naming_them(entries, occupants, message):
    with pytest.raises(ValueError, match=message):
        map_entries_to_occupants(np.array(entries), np.array(occupants), 3, 2)


@pytest.mark.parametrize(
    "true, predicted, message",
    [
        ([0.5], [0], r"^true: expected a 1-d array of integer labels, got float64$"),
        ([0], [0.5], r"^predicted: expected a 1-d array of integer labels, got float64$"),
        ([0], [2], r"^predicted: labels must lie in -1\.\.1$"),  # one past the last occupant
    ],
)
def test_scores_refuse_bad_labels_naming_them(true, predicted, message):
    for score in (accuracy_per_occupant, f1_per_occupant):
        with pytest.raises(ValueError, match=message):
            score(np.array(true), np.array(predicted), 2)


def test_mapped_labels_names_the_identified_labels_it_refuses():
    with pytest.raises(ValueError, match=r"^identified: expected a 1-d array of integer labels"):
        mapped_labels(np.array([0.5]), np.array([0]))


def test_interval_is_scipys_student_t_interval(rng):
    values = rng.normal(0.8, 0.05, 10)
    interval = interval_over_seeds(values)
    low, high = stats.t.interval(0.95, 9, loc=values.mean(), scale=stats.sem(values))
    # Same formula evaluated two ways: agreement to float rounding.
    assert interval.mean == pytest.approx(values.mean(), rel=1e-12)
    assert (interval.low, interval.high) == pytest.approx((low, high), rel=1e-12)
    assert interval.seeds == 10


def test_interval_of_curves_is_taken_per_point_and_one_seed_has_no_bounds(rng):
    curves = rng.random((4, 7))
    interval = interval_over_seeds(curves)
    assert interval.mean.shape == interval.low.shape == (7,)
    assert interval_over_seeds(curves[:, 3]).high == pytest.approx(interval.high[3], rel=1e-12)
    single = interval_over_seeds([0.7])
    assert single.mean == 0.7 and np.isnan(single.low) and np.isnan(single.high)
    one_seed = interval_over_seeds(curves[:1])  # a curve from one seed: a NaN band, as floats
    assert one_seed.low.dtype == one_seed.high.dtype == np.float64
    assert one_seed.low.shape == (7,) and np.isnan(one_seed.low).all()


@pytest.mark.parametrize("confidence", [0.0, 1.0, 1.5])
def test_interval_refuses_a_confidence_outside_zero_one(confidence):
    message = rf"^confidence={confidence!r}: allowed a probability in \(0, 1\)$"
    with pytest.raises(ValueError, match=message):
        interval_over_seeds([0.5, 0.7], confidence=confidence)


@pytest.mark.parametrize("values", [[], [0.5, np.nan]])
def test_interval_rejects_empty_or_nan(values):
    with pytest.raises(ValueError, match="finite values"):
        interval_over_seeds(values)


def test_roc_area_is_the_mann_whitney_statistic_with_ties_and_infinities(rng):
    negative = rng.integers(0, 6, 40).astype(float)
    positive = np.append(rng.integers(2, 9, 30).astype(float), np.inf)
    curve = roc_curve(negative, positive)
    u = stats.mannwhitneyu(positive, negative, alternative="two-sided").statistic
    # The trapezoid of a step ROC with ties equals U / (n_pos n_neg) up to float rounding.
    assert curve.auc == pytest.approx(u / (positive.size * negative.size), rel=1e-12)
    assert (curve.false_positive_rate[0], curve.true_positive_rate[0]) == (0.0, 0.0)
    assert (curve.false_positive_rate[-1], curve.true_positive_rate[-1]) == (1.0, 1.0)
    assert np.all(np.diff(curve.false_positive_rate) >= 0)
    assert np.all(np.diff(curve.true_positive_rate) >= 0)


def test_roc_of_separated_scores():
    assert roc_curve([0.1, 0.2], [0.3, 0.4]).auc == 1.0
    assert roc_curve([0.3, 0.4], [0.1, 0.2]).auc == 0.0


def test_roc_rejects_missing_classes_and_nan():
    with pytest.raises(ValueError, match="negatives and positives"):
        roc_curve([], [0.5])
    with pytest.raises(ValueError, match="^roc_curve: scores must not be NaN$"):
        roc_curve([np.nan], [0.5])
    with pytest.raises(ValueError, match="^roc_curve: scores must not be NaN$"):
        roc_curve([0.5], [0.2, np.nan])


def test_roc_curve_of_a_hand_made_case():
    """Negatives 0.1, 0.4 and positives 0.4, 0.8: each distinct score is a threshold, from the
    top; at 0.4 the tie counts both the positive and the negative in."""
    curve = roc_curve([0.1, 0.4], [0.4, 0.8])
    np.testing.assert_array_equal(curve.thresholds, [np.inf, 0.8, 0.4, 0.1])
    np.testing.assert_array_equal(curve.true_positive_rate, [0.0, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(curve.false_positive_rate, [0.0, 0.0, 0.5, 1.0])
    assert curve.auc == 0.875  # 3.5 of the 4 pairs: (0.4, 0.4) counts half
