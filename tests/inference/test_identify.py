"""``identify_episodes`` and ``fit_pool`` on episodes drawn from known preferences."""

import numpy as np
import pytest
from scipy.special import softmax
from scipy.stats import norm

from inference import Pool, fit_pool, identify_episodes
from models import episode_batch, validated_preferences
from tests.inference.conftest import sample_episode

N_STEPS = 120  # 40 steps per activity, about 32 of them valid
LABELS = [0, 1, 1, 0]
STRANGER_MEAN = np.array([[[19.0, 40.0], [18.0, 40.0], [17.0, 40.0]]])  # far from both


@pytest.fixture(scope="module")
def episodes(pool_12d):
    """Four episodes of the pool's occupants (``LABELS``), then one of a stranger."""
    rng = np.random.default_rng(3)
    stranger = validated_preferences(STRANGER_MEAN, np.asarray(pool_12d.std)[:1])
    drawn = [sample_episode(rng, pool_12d, label, N_STEPS) for label in LABELS]
    drawn.append(sample_episode(rng, stranger, 0, N_STEPS))
    activity, temperature, humidity, valid = (
        np.stack(column) for column in zip(*drawn, strict=True)
    )
    return episode_batch(activity, temperature, humidity, valid)


def _scipy_belief(pool_12d, episodes, index: int) -> np.ndarray:
    """Independent reference: softmax of the summed Gaussian log densities of the valid steps."""
    valid = np.asarray(episodes.mask[index])
    activity = np.asarray(episodes.activity[index])[valid]
    readings = np.stack(
        [np.asarray(episodes.temperature[index]), np.asarray(episodes.humidity[index])], -1
    )[valid]
    mean, std = np.asarray(pool_12d.mean), np.asarray(pool_12d.std)
    return softmax(norm.logpdf(readings[None], mean[:, activity], std[:, activity]).sum((1, 2)))


def test_plugin_belief_matches_scipy_and_names_the_occupant(pool_12d, episodes):
    result = identify_episodes(Pool(("a", "b"), pool_12d), episodes)
    assert result.belief.shape == (5, 2) and result.score.shape == (5,)
    for index in range(len(LABELS)):
        # float32 sums of ~100 log densities: about 1e-5 relative, beliefs near 0 or 1
        np.testing.assert_allclose(
            result.belief[index], _scipy_belief(pool_12d, episodes, index), atol=1e-4
        )
    np.testing.assert_array_equal(result.identified[:4], LABELS)
    assert result.new_occupant.tolist() == [False] * 4 + [True]  # the Bayes rule at 0.5
    assert result.score[4] > result.score[:4].max()


def test_the_jsd_rule_flags_the_stranger(pool_12d, episodes):
    result = identify_episodes(Pool(("a", "b"), pool_12d), episodes, rule="jsd")
    assert result.new_occupant[4] and result.score[4] > result.score[:4].max()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"rule": "ks"}, "rule='ks': allowed bayes, jsd"),
        ({"tau": 0.0}, "tau=0.0: must be a finite number > 0"),
        ({"tau": float("nan")}, "tau=nan"),
        ({"threshold": 1.0}, "threshold=1.0: must lie strictly between 0 and 1"),
    ],
)
def test_bad_settings_are_named(pool_12d, episodes, options, message):
    with pytest.raises(ValueError, match=message):
        identify_episodes(Pool(("a", "b"), pool_12d), episodes, **options)


def test_fit_pool_sorts_names_and_estimates_each_occupant(pool_12d, episodes):
    known = episodes._replace(**{name: value[:4] for name, value in episodes._asdict().items()})
    pool = fit_pool(known, ("b", "a", "a", "b"), "12d")  # labels 0 1 1 0 as names b a a b
    assert pool.names == ("a", "b")
    mean = np.asarray(pool.preferences.mean)
    # ~64 valid readings per cell with sds up to 2.5: 4 standard errors are about 1.3
    np.testing.assert_allclose(mean, np.asarray(pool_12d.mean)[::-1], atol=1.3)
    assert fit_pool(known, ("b", "a", "a", "b"), "4d").preferences.mean.shape == (2, 1, 2)


def test_fit_pool_rejects_an_unknown_representation(episodes):
    with pytest.raises(ValueError, match="representation='6d': allowed 12d, 4d"):
        fit_pool(episodes, ("a",) * 5, "6d")
