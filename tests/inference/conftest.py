"""Shared small pools and synthetic episodes for the inference tests."""

import numpy as np
import pytest
from scipy import stats

from models import Preferences, validated_preferences


def sample_episode(
    rng: np.random.Generator, preferences: Preferences, occupant: int, n_steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(activity, temperature, humidity, valid) of one synthetic episode of ``occupant``.

    Activities 0, 1, 2 follow each other in blocks (a 4d pool uses its single row for all);
    about 20% of steps are invalid.
    """
    activity = np.repeat(np.arange(3), -(-n_steps // 3))[:n_steps]
    rows = activity if preferences.mean.shape[1] > 1 else np.zeros_like(activity)
    mean = np.asarray(preferences.mean)[occupant, rows]
    std = np.asarray(preferences.std)[occupant, rows]
    readings = rng.normal(mean, std)
    valid = rng.random(n_steps) > 0.2
    return activity.astype(np.int32), readings[:, 0], readings[:, 1], valid


@pytest.fixture(scope="session")
def pool_12d() -> Preferences:
    """Two occupants whose preferences differ by about one std per activity (12d)."""
    mean = np.array(
        [
            [[26.0, 50.0], [24.0, 50.0], [22.0, 45.0]],
            [[25.0, 52.0], [23.5, 48.0], [21.0, 45.0]],
        ]
    )
    std = np.array(
        [
            [[1.0, 2.0], [0.8, 1.5], [1.2, 2.5]],
            [[0.9, 1.8], [1.0, 2.0], [0.7, 1.2]],
        ]
    )
    return validated_preferences(mean, std)


def student_t_predictive_then_update(nig, cell, reading):
    """scipy's Student-t predictive of the NIG arrays ``nig`` = (loc, kappa, alpha, beta) at index
    ``cell`` for the next reading; then the arrays updated in place with ``reading`` taken as an
    exact value (the conjugate filter's update, written out)."""
    loc, kappa, alpha, beta = nig
    scale = np.sqrt(beta[cell] * (kappa[cell] + 1) / (alpha[cell] * kappa[cell]))
    # a copy of loc: a slice ``cell`` is a view, which the update below would move under the law
    law = stats.t(df=2 * alpha[cell], loc=np.array(loc[cell]), scale=scale)
    new_kappa = kappa[cell] + 1
    beta[cell] += kappa[cell] * (reading - loc[cell]) ** 2 / (2 * new_kappa)
    loc[cell] = (kappa[cell] * loc[cell] + reading) / new_kappa
    kappa[cell], alpha[cell] = new_kappa, alpha[cell] + 0.5
    return law
