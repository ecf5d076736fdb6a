"""The occupant's start tables: the comfort distance, the felt-comfort start (against hand-computed
values and a brute-force distance) and the paper's optimistic start, per clothing level; and its
ε-greedy choices against NumPy's argmax and JAX's own categorical sampler."""

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.config import HomeConfig, OccupantSpec, TrainingConfig
from bayes_home.home import home_params
from bayes_home.policy import (
    CONTINUE,
    LEAVE,
    SET_TH,
    comfort_distance,
    epsilon_greedy,
    felt_comfort_tables,
    first_argmax,
    initial_tables,
)
from bayes_home.schedules import activity_rewards, leave_costs

TRAINING = TrainingConfig()
HOME = HomeConfig()
INC_T, DEC_T, INC_H, DEC_H = 0, 1, 2, 3
# float32 tables of values of order 1–100 against float64 sums: relative 1e-5.
RTOL = 1e-5


def brute_force_distance(penalty: np.ndarray) -> np.ndarray:
    """L1 grid distance from each point to the nearest point of the grid's least penalty."""
    n_t, n_h = penalty.shape
    best = [(t, h) for t, h in itertools.product(range(n_t), range(n_h))
            if penalty[t, h] == penalty.max()]  # fmt: skip
    distance = np.empty((n_t, n_h), int)
    for t, h in itertools.product(range(n_t), range(n_h)):
        distance[t, h] = min(abs(t - bt) + abs(h - bh) for bt, bh in best)
    return distance


def test_comfort_distance_by_hand():
    penalty = np.array([[-1.0, 0.0, -1.0], [-2.0, -1.0, -1.0], [-3.0, -2.0, 0.0]])
    np.testing.assert_array_equal(comfort_distance(penalty), [[1, 0, 1], [2, 1, 1], [2, 1, 0]])
    # No point inside the band: the least uncomfortable ones are the target.
    np.testing.assert_array_equal(comfort_distance(penalty - 1.0), comfort_distance(penalty))


def test_comfort_distance_equals_a_brute_force_loop(rng):
    # The comfort tiers 0, −1, −2, −3 (SPEC §2) at random: ties and several targets per grid.
    penalty = -rng.integers(0, 4, size=(2, 3, 3, 7, 5)).astype(np.float32)
    penalty[0, 0, 0] = -2.0  # one grid with no point in the band
    got = comfort_distance(penalty)
    assert got.shape == penalty.shape
    for index in np.ndindex(penalty.shape[:-2]):
        np.testing.assert_array_equal(got[index], brute_force_distance(penalty[index]), str(index))


# A 3 × 2 grid, the same for the three activities: comfortable only at (0, 0), the comfort
# distance t + h, too warm everywhere (PMV > 0) and more so away from (0, 0).
HAND_PENALTY = np.array([[0.0, -1.0], [-1.0, -2.0], [-2.0, -3.0]], np.float32)
HAND_PMV = np.array([[0.1, 0.6], [0.7, 1.2], [1.3, 1.8]], np.float32)


def hand_tables(training=TRAINING):
    shape = (1, 1, 3, 3, 2)
    pmv = np.broadcast_to(HAND_PMV, shape)
    penalty = np.broadcast_to(HAND_PENALTY, shape)
    return felt_comfort_tables(training, pmv, penalty)


def discounted_rest(rewards, t, gamma):
    """Σ_{s ≥ t} γ^(s − t) rewards[s], the plain loop."""
    return sum(gamma ** (s - t) * rewards[s] for s in range(t, len(rewards)))


def test_felt_comfort_continue_is_the_discounted_rest_of_the_activity_at_this_comfort():
    activity, _ = hand_tables()
    assert activity.shape == (1, 1, 3, 40, 3, 2, 3)
    rewards, gamma = activity_rewards(), TRAINING.discount_activity
    for k, t in itertools.product(range(3), (0, 7, 39)):
        for (t_index, h_index), penalty in np.ndenumerate(HAND_PENALTY):
            # Every continue from t to the end, each earning r_k(s) plus this TH's penalty.
            want = discounted_rest(rewards[k] + penalty, t, gamma)
            got = activity[0, 0, k, t, t_index, h_index, CONTINUE]
            np.testing.assert_allclose(got, want, rtol=RTOL, err_msg=str((k, t, t_index, h_index)))


def test_felt_comfort_set_th_walks_to_comfort_and_leave_costs_c_k():
    activity, _ = hand_tables()
    rewards, costs = activity_rewards(), leave_costs()
    gamma = TRAINING.discount_activity
    for k, t in itertools.product(range(3), (0, 12, 38)):
        bound = discounted_rest(rewards[k], t, gamma)  # the rest of the activity, comfortable
        # d presses of effort 1 (undiscounted: discount_activity_setting = 1), at least one.
        want = bound - np.maximum([[0, 1], [1, 2], [2, 3]], 1)
        got = activity[0, 0, k, t, :, :, SET_TH]
        np.testing.assert_allclose(got, want, rtol=RTOL)
        np.testing.assert_array_equal(activity[0, 0, k, t, :, :, LEAVE], -costs[k, t])


def test_felt_comfort_set_th_discounts_the_walk():
    training = dataclasses.replace(TRAINING, discount_activity_setting=0.9)
    activity, _ = hand_tables(training)
    bound = discounted_rest(activity_rewards()[1], 4, TRAINING.discount_activity)
    # From (2, 1), 3 presses: −1 − 0.9 − 0.81, then the activity's rest discounted by 0.9³.
    want = 0.9**3 * bound - (1 + 0.9 + 0.81)
    np.testing.assert_allclose(activity[0, 0, 1, 4, 2, 1, SET_TH], want, rtol=RTOL)


def test_felt_comfort_option_by_hand():
    _, setting = hand_tables()
    assert setting.shape == (1, 1, 3, 3, 2, 4)
    # At (1, 0), one press from comfort; its value at t = 0 is setTH's (walk there: bound − 1),
    # comfort's (0, 0) is continue's (the bound), both of the same bound, which cancels.
    # option = −effort + shaping (|PMV| here − |PMV| there) + γ_setting (V there − V here).
    want = {
        DEC_T: -1 + (0.7 - 0.1) + 0.9 * (0 - -1),  # to comfort
        INC_T: -1 + (0.7 - 1.3) + 0.9 * (-2 - -1),  # away, one more step to walk back
        INC_H: -1 + (0.7 - 1.2) + 0.9 * (-2 - -1),
        DEC_H: -1.0,  # clamped at the grid's end: no change, the effort alone
    }
    for k in range(3):
        for action, value in want.items():
            np.testing.assert_allclose(setting[0, 0, k, 1, 0, action], value, rtol=RTOL)
        assert setting[0, 0, k, 1, 0].argmax() == DEC_T


def test_felt_comfort_option_points_toward_comfort_for_the_papers_occupants():
    # Every occupant a … e at every clothing level: from every TH outside its band the option's
    # greedy button takes it one grid step nearer to the band, from the first episode.
    occupants = tuple(OccupantSpec.paper(name) for name in "abcde")
    params = home_params(occupants, HOME, training=TRAINING)
    penalty = np.asarray(params.penalty)
    distance = comfort_distance(penalty)  # (5, 3, 3, nT, nH)
    n_t, n_h = distance.shape[-2:]
    t, h = np.meshgrid(np.arange(n_t), np.arange(n_h), indexing="ij")
    after = {
        INC_T: (np.minimum(t + 1, n_t - 1), h),
        DEC_T: (np.maximum(t - 1, 0), h),
        INC_H: (t, np.minimum(h + 1, n_h - 1)),
        DEC_H: (t, np.maximum(h - 1, 0)),
    }
    best = np.asarray(params.tables.setting).argmax(-1)
    moved = np.select([best == a for a in after], [distance[..., *after[a]] for a in after])
    outside = distance > 0
    assert outside.any() and (distance == 0).any()
    assert (moved[outside] == distance[outside] - 1).all()


def test_felt_comfort_continues_inside_the_band():
    params = home_params((OccupantSpec.paper("a"),), HOME, training=TRAINING)
    inside = np.asarray(params.penalty) == 0  # (1, 3, 3, nT, nH)
    choice = np.asarray(params.tables.activity).argmax(-1)  # (1, 3, 3, 40, nT, nH)
    assert (choice.transpose(0, 1, 2, 4, 5, 3)[inside] == CONTINUE).all()


def test_home_params_start_from_the_felt_comfort_tables():
    occupants = (OccupantSpec.paper("a"), OccupantSpec.paper("c"))
    params = home_params(occupants, HOME, training=TRAINING)
    activity, setting = felt_comfort_tables(
        TRAINING, np.asarray(params.pmv), np.asarray(params.penalty)
    )
    np.testing.assert_array_equal(params.tables.activity, activity)
    np.testing.assert_array_equal(params.tables.setting, setting)
    np.testing.assert_array_equal(params.tables.root, 0.0)
    assert params.tables.root.shape == (2, 3, 41, 41, 41, 3)
    # Each clothing level starts from its own comfort: the levels' tables differ.
    assert not np.array_equal(activity[:, 0], activity[:, 2])


def test_the_felt_comfort_start_needs_the_comfort_tables():
    with pytest.raises(ValueError, match="felt_comfort_start needs the occupants' comfort"):
        initial_tables(2, HOME, TRAINING, 3)


@pytest.mark.parametrize("optimistic", [True, False])
def test_the_papers_start_is_the_same_at_every_clothing_level(optimistic):
    training = TrainingConfig(felt_comfort_start=False, optimistic_start=optimistic)
    tables = initial_tables(2, HOME, training, clothing_levels=3)
    assert tables.activity.shape == (2, 3, 3, 40, 15, 9, 3)
    assert tables.setting.shape == (2, 3, 3, 15, 9, 4)
    for table in tables:
        np.testing.assert_array_equal(table, np.broadcast_to(table[:1, :1], table.shape))
    continue_value = np.asarray(tables.activity)[0, 0, :, :, 0, 0, CONTINUE]
    if optimistic:  # the upper bound: every continue comfortable
        bound = [[discounted_rest(r, t, 0.95) for t in range(40)] for r in activity_rewards()]
        np.testing.assert_allclose(continue_value, bound, rtol=RTOL)
    else:
        assert not np.asarray(tables.activity).any()


def test_felt_comfort_stays_at_the_least_uncomfortable_th_when_none_is_comfortable():
    # Warmly dressed (1.5 clo) at met 1.4, no grid point is inside d_0.25 in activity 2: the
    # target is the least uncomfortable point, and walking there from there cannot pay.
    spec = OccupantSpec("warm", met=(1.0, 1.2, 1.4), clothing=1.5)
    params = home_params((spec,), HOME, training=TRAINING)
    penalty = np.asarray(params.penalty)[0, :, 2]  # (3 levels, nT, nH)
    assert (penalty.max(axis=(-2, -1)) < 0).all()  # precondition: no comfortable TH
    activity = np.asarray(params.tables.activity)[0, :, 2, 0]  # (3, nT, nH, 3) at t = 0
    for level in range(3):
        target = np.unravel_index(penalty[level].argmax(), penalty[level].shape)
        q = activity[level][target]
        assert q[CONTINUE] > q[SET_TH], (level, q)


# -- ε-greedy choices -------------------------------------------------------------------------


@pytest.mark.parametrize("n_actions", [1, 2, 3, 4, 5])
def test_first_argmax_is_numpys_argmax_with_ties_and_excluded_actions(rng, n_actions):
    # Values from a small set (many ties) with −inf for excluded actions, whole rows of −inf too.
    values = rng.choice([-np.inf, -1.0, 0.0, 0.5, 2.0], size=(2000, n_actions))
    np.testing.assert_array_equal(first_argmax(jnp.asarray(values)), np.argmax(values, axis=-1))


def _categorical_reference(key, q, epsilon, allowed):
    """The ε-greedy choice through JAX's documented sampler (``jax.random.categorical``)."""
    key_explore, key_pick = jax.random.split(key)
    masked = jnp.where(allowed, q, -jnp.inf)
    best = allowed & (masked == masked.max())
    candidates = jnp.where(jax.random.uniform(key_explore) < epsilon, allowed, best)
    return jax.random.categorical(key_pick, jnp.where(candidates, 0.0, -jnp.inf))


@pytest.mark.parametrize("epsilon", [0.0, 0.3, 1.0])
@pytest.mark.parametrize("n_actions", [3, 4])
def test_epsilon_greedy_is_jax_categorical_over_the_candidates(rng, epsilon, n_actions):
    # Tied Q-values and random masks (at least one action allowed), a traced ε: the same
    # choice as the categorical sampler for every key.
    size = 3000
    q = jnp.asarray(rng.choice([0.0, 1.0, 1.5], size=(size, n_actions)))
    allowed = rng.random((size, n_actions)) < 0.7
    allowed[np.arange(size), rng.integers(0, n_actions, size)] = True
    keys = jax.random.split(jax.random.key(11), size)

    @jax.jit
    def both(keys, q, allowed, epsilon):
        def each(choose):
            return jax.vmap(lambda key, q, allowed: choose(key, q, epsilon, allowed))(
                keys, q, allowed
            )

        return each(epsilon_greedy), each(_categorical_reference)

    ours, reference = both(keys, q, jnp.asarray(allowed), epsilon)
    np.testing.assert_array_equal(ours, reference)
    assert np.asarray(allowed)[np.arange(size), np.asarray(ours)].all()


def test_a_frozen_occupant_takes_the_lowest_best_action_without_noise():
    q = jnp.asarray([1.0, 3.0, 3.0, 0.0])
    assert epsilon_greedy(None, q, 0) == 1
    assert epsilon_greedy(None, q, 0.0, jnp.asarray([True, False, True, True])) == 2


def test_a_traced_epsilon_of_0_picks_uniformly_among_the_tied_best():
    q = jnp.asarray([1.0, 3.0, 3.0, 0.0])
    keys = jax.random.split(jax.random.key(3), 4000)
    picks = np.asarray(jax.vmap(lambda key: epsilon_greedy(key, q, jnp.float32(0.0)))(keys))
    assert set(np.unique(picks)) == {1, 2}
    # 4000 fair coin flips: the share of 1 is 0.5 within 5 standard errors (0.04).
    assert abs((picks == 1).mean() - 0.5) < 0.04
