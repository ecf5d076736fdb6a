"""Tests of the POSHS controller (SPEC §5): Q update, pool logic, the cautious applied SHS, shadow
training and ``run_poshs`` end to end.

Every rollout uses occupants a and c of the paper's occupant model (one outfit, reset-only
training: ``paper_occupant_model``) in a home whose timer is cut to 60 steps: occupant a then
reaches only two of its three activities, which exercises the "activity without a valid
observation" branches, and every compiled function stays small. The frozen occupant acts greedily
without drawing random numbers and always wears the same clothing, so in shadow mode its episode
is the same for every key; several tests lean on that and check it first.
"""

import dataclasses
import inspect

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.config import N_ACTIVITIES, HomeConfig
from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS, SHS_NONE, Observation
from bayes_home.occupants import make_rollout
from bayes_home.poshs import (
    PoolState,
    PoshsConfig,
    init_pool,
    make_poshs,
    parameter_count,
    q_update,
    run_poshs,
)
from bayes_home.shs import plan_protocol, run_episode
from inference.novelty import bayes_rule
from models import STD_FLOOR, Preferences

HOME = HomeConfig(max_steps=60)  # short timer: small compiled functions, one activity unobserved
CONFIG = PoshsConfig(capacity=3)  # 2 occupants + one spare slot
TRAIN_EPISODES = 30
TEST_EPISODES = 10  # per occupant
SEED = 0
GRID = HOME.grid
N_T, N_H = GRID.n_temperatures, GRID.n_humidities
DEC_T = SHS_ACTIONS.index("decT")
INC_T = SHS_ACTIONS.index("incT")
# Float32 running moments (Welford) against float64 numpy: agreement to ~1e-6 relative on values
# of order 10-60, so 1e-4 absolute leaves room without hiding a wrong formula (errors ≥ 0.01).
MOMENT_ATOL = 1e-4


# ----------------------------------------------------------------------------------------------
# Helpers and fixtures


def _grid_indices(temperature, humidity):
    """Grid indices of logged readings (°C, %RH)."""
    t_index = np.rint((np.asarray(temperature) - GRID.temperature_min) / GRID.temperature_step)
    h_index = np.rint((np.asarray(humidity) - GRID.humidity_min) / GRID.humidity_step)
    return t_index.astype(int), h_index.astype(int)


# The std floor the POSHS applies to an episode's sd: none, as it reads the home's grid.
GRID_FLOOR = CONFIG.for_home(HOME).filter.floor


def _episode_moments(log, floor=GRID_FLOOR):
    """Per-activity (count, mean, floored population sd) of the log's valid readings, numpy."""
    valid, activity = np.asarray(log.valid), np.asarray(log.activity)
    readings = np.stack([np.asarray(log.temperature), np.asarray(log.humidity)], -1)
    counts = np.zeros(N_ACTIVITIES, int)
    mean = np.zeros((N_ACTIVITIES, 2))
    std = np.zeros((N_ACTIVITIES, 2))
    for k in range(N_ACTIVITIES):
        chosen = readings[valid & (activity == k)].astype(np.float64)
        counts[k] = len(chosen)
        if counts[k]:
            mean[k], std[k] = chosen.mean(0), np.maximum(chosen.std(0), floor)
    return counts, mean, std


def _pool(mean, std, active, seen, q=None, visits=None, presses=None):
    """A hand-built pool of CONFIG's capacity; Q-tables default to zero, never visited, no
    presses counted."""
    shape = (CONFIG.capacity, N_ACTIVITIES, N_T, N_H, 5)
    q = np.zeros(shape) if q is None else q
    visits = np.zeros(shape, np.int32) if visits is None else visits
    presses = np.zeros(shape) if presses is None else presses
    return PoolState(
        mean=jnp.asarray(mean, jnp.float32),
        std=jnp.asarray(std, jnp.float32),
        active=jnp.asarray(active, bool),
        seen=jnp.asarray(seen, jnp.int32),
        q=jnp.asarray(q, jnp.float32),
        visits=jnp.asarray(visits, jnp.int32),
        presses=jnp.asarray(presses, jnp.float32),
    )


FAR = ((15.0, 70.0), (0.5, 1.0))  # a preference no trained occupant is near (grid corner)
FARTHER = ((29.0, 30.0), (0.5, 1.0))


def _entry(mean, std):
    """(n_activities, 2) arrays of one pool entry with the same preference in every activity."""
    return np.tile(mean, (N_ACTIVITIES, 1)), np.tile(std, (N_ACTIVITIES, 1))


@pytest.fixture(scope="module")
def params(paper_model_trained):
    """Occupants a and c (the paper's occupant model, seed 0): their TH habits differ in the
    activities a 60-step episode reaches (a and b share 23 °C / 50 %RH there, so could not be
    told apart)."""
    return paper_model_trained.params()


def shadow_episode_of(config: PoshsConfig):
    """A compiled training episode of the protocol (SHS scored, not applied, learning):
    ``(key, pool, params, occupant, epsilon) -> (pool, log)``."""
    return jax.jit(run_episode(make_poshs(config, HOME), HOME, False, learning=True, phase=0))


@pytest.fixture(scope="module")
def shadow_episode():
    """One compiled training episode, shared by every pool test."""
    return shadow_episode_of(CONFIG)


@pytest.fixture(scope="module")
def solo(shadow_episode, params):
    """Occupant a's episode against an empty pool: its log and numpy moments."""
    pool, log = shadow_episode(jax.random.key(SEED), init_pool(CONFIG, HOME), params, 0, 0.0)
    return pool, log, _episode_moments(log)


def _run_shadow(shadow_episode, params, pool, key=SEED, occupant=0):
    updated, log = shadow_episode(jax.random.key(key), pool, params, occupant, 0.0)
    return jax.tree.map(np.asarray, updated), jax.tree.map(np.asarray, log)


@pytest.fixture(scope="module")
def run_jit():
    return jax.jit(run_poshs, static_argnums=(2, 3, 4, 5))


@pytest.fixture(scope="module")
def result(run_jit, params):
    out = run_jit(jax.random.key(SEED), params, HOME, CONFIG, TRAIN_EPISODES, TEST_EPISODES)
    return jax.tree.map(np.asarray, out)


# ----------------------------------------------------------------------------------------------
# Q update, parameter count, initial tables


TABLE = (2, 1, 3, 2, 5)  # 2 slots, 1 activity, 3 × 2 grid, 5 actions


@pytest.mark.parametrize("terminal", [False, True])
@pytest.mark.parametrize("first_visit", [False, True])
def test_q_update_matches_hand_computed_formula(rng, terminal, first_visit):
    q = rng.normal(size=TABLE).astype(np.float32)
    visits = np.full(TABLE, 0 if first_visit else 3, np.int32)
    obs_t, a_t, obs_tp1 = (0, 1, 0), 3, (0, 2, 1)
    r_t, b_t, alpha, gamma = -1.0, np.array([0.25, 0.75], np.float32), 0.05, 0.98
    updated, counted = q_update(
        jnp.asarray(q), jnp.asarray(visits), obs_t, a_t, r_t, b_t, obs_tp1, terminal, alpha, gamma
    )
    updated, counted = np.asarray(updated), np.asarray(counted)
    rate = 1.0 if first_visit else alpha  # [choice] α = 1 on an entry's first visit
    expected = q.copy()
    for i in range(2):
        bootstrap = 0.0 if terminal else gamma * q[i, 0, 2, 1].max()
        expected[i, 0, 1, 0, a_t] = (1 - rate) * q[i, 0, 1, 0, a_t] + rate * (
            r_t * b_t[i] + bootstrap
        )
    changed = np.zeros(q.shape, bool)
    changed[:, 0, 1, 0, a_t] = True
    np.testing.assert_array_equal(updated[~changed], q[~changed])  # untouched, bit for bit
    # float32 arithmetic of a handful of terms of order 1: 1e-6 is a few ulps
    np.testing.assert_allclose(updated[changed], expected[changed], atol=1e-6)
    assert not np.allclose(updated[changed], q[changed])  # the update did move the entries
    np.testing.assert_array_equal(counted, visits + changed)  # one more visit, there only


def test_q_update_bootstraps_from_the_old_value_on_a_self_loop(rng):
    q = rng.normal(size=TABLE).astype(np.float32)
    obs = (0, 1, 1)
    b_t = np.array([1.0, 0.0], np.float32)
    visits = jnp.ones(TABLE, jnp.int32)
    updated, _ = q_update(jnp.asarray(q), visits, obs, 4, -1.0, b_t, obs, False, 0.5, 0.9)
    expected = 0.5 * q[:, 0, 1, 1, 4] + 0.5 * (-1.0 * b_t + 0.9 * q[:, 0, 1, 1].max(-1))
    np.testing.assert_allclose(updated[:, 0, 1, 1, 4], expected, atol=1e-6)  # a few float32 ulps


@pytest.mark.parametrize("visited_before", [0, 2])
def test_q_update_with_zero_learning_rate_changes_nothing(rng, visited_before):
    q = rng.normal(size=TABLE).astype(np.float32)
    visits = np.full(TABLE, visited_before, np.int32)
    b_t = np.array([0.5, 0.5], np.float32)
    updated, counted = q_update(
        jnp.asarray(q), jnp.asarray(visits), (0, 0, 1), 0, -1.0, b_t, (0, 1, 1), False, 0.0, 0.98
    )
    np.testing.assert_array_equal(np.asarray(updated), q)  # padding steps teach nothing
    np.testing.assert_array_equal(np.asarray(counted), visits)  # and are not counted


def test_parameter_count_matches_the_paper():
    assert parameter_count(5, HomeConfig()) == 10125  # paper, Section 5
    assert parameter_count(2, HomeConfig()) == 4050


@pytest.mark.parametrize("representation, n_activities", [("12d", 3), ("4d", 1)])
def test_init_pool_is_empty(representation, n_activities):
    config = PoshsConfig(capacity=4, representation=representation)
    pool = init_pool(config, HomeConfig())
    assert pool.mean.shape == pool.std.shape == (4, n_activities, 2)
    assert not np.asarray(pool.active).any()
    np.testing.assert_array_equal(pool.seen, np.zeros(4, np.int32))
    assert pool.q.shape == pool.visits.shape == (4, N_ACTIVITIES, 15, 9, 5)
    assert not np.asarray(pool.q).any() and not np.asarray(pool.visits).any()  # nothing tried
    # The dtypes PoolState documents: counts int32, flags bool, values float32.
    dtypes = {name: str(getattr(pool, name).dtype) for name in pool._fields}
    assert dtypes == {
        "mean": "float32", "std": "float32", "active": "bool", "seen": "int32",
        "q": "float32", "visits": "int32", "presses": "float32",
    }  # fmt: skip


# ----------------------------------------------------------------------------------------------
# Configuration errors


@pytest.mark.parametrize(
    "name, value",
    [
        ("capacity", 0),
        ("capacity", 2.0),
        ("representation", "8d"),
        ("rule", "ks"),
        ("combine", "median"),
        ("tau", 0.0),
        ("tau", float("nan")),
        ("tau", float("inf")),
        ("bayes_threshold", 1.0),
        ("bayes_threshold", 0.0),
        ("concentration", 0.0),
        ("learning_rate", 0.0),
        ("learning_rate", 1.5),
        ("discount", 1.0),
        ("discount", -0.1),
        ("epsilon_min", -0.01),
        ("test_epsilon", 1.5),
        ("belief_threshold", 1.01),
        ("action_margin", -1.1),
        ("moving_average", 2.0),
        ("acting", "always"),
        ("press_saving", 0.0),
        ("wrong_move_cost", float("nan")),
        ("press_prior", -1.0),
        ("shadow_training", "no"),  # a flag is true or false, not a truthy string
        ("tau", "0.13"),
        ("learn_at_test", 0),
    ],
)
def test_config_errors_name_the_field_and_value(name, value):
    with pytest.raises(ValueError) as error:
        PoshsConfig(**{name: value})
    message = str(error.value)
    assert f"poshs.{name} = {value!r}" in message
    assert "not allowed" in message


def test_config_defaults_are_the_papers():
    config = PoshsConfig()
    assert (config.learning_rate, config.discount) == (0.05, 0.98)  # SPEC §5
    assert (config.epsilon_min, config.moving_average, config.tau) == (0.005, 0.5, 0.13)
    assert config.n_activities == 3 and PoshsConfig(representation="4d").n_activities == 1


@pytest.mark.parametrize("train_episodes, test_episodes", [(0, 5), (5, 0)])
def test_run_poshs_rejects_empty_phases(params, train_episodes, test_episodes):
    with pytest.raises(ValueError, match=f"train_episodes = {train_episodes}"):
        run_poshs(jax.random.key(0), params, HOME, CONFIG, train_episodes, test_episodes)


# ----------------------------------------------------------------------------------------------
# Pool logic: known occupant, new occupant, full pool


def test_solo_episode_is_deterministic_and_leaves_an_activity_unobserved(
    shadow_episode, params, solo
):
    _, log, (counts, _, _) = solo
    _, other = _run_shadow(shadow_episode, params, init_pool(CONFIG, HOME), key=SEED + 1)
    np.testing.assert_array_equal(other.temperature, log.temperature)  # frozen greedy occupant
    np.testing.assert_array_equal(other.humidity, log.humidity)
    assert (counts > 0).sum() == 2, counts  # the tests below need observed and unobserved rows


def test_first_episode_into_an_empty_pool_is_new(solo):
    pool, log, _ = solo
    assert bool(log.declared_new) and int(log.identified) == -1 and int(log.updated_entry) == 0
    np.testing.assert_array_equal(np.asarray(pool.active), [True, False, False])


@pytest.mark.parametrize("weight", [CONFIG.moving_average, 0.2])  # 0.2: weights not swapped
def test_known_occupant_updates_its_entry_by_moving_average(params, solo, weight):
    _, log_solo, _ = solo
    # continuous readings below: the episode's sd is floored at the continuous floor
    counts, episode_mean, episode_std = _episode_moments(log_solo, STD_FLOOR)
    observed = counts > 0
    stored_mean = np.where(observed[:, None], episode_mean + [0.05, 0.2], [26.0, 45.0])
    stored_std = np.where(observed[:, None], episode_std * 1.1, [1.5, 3.0])
    far_mean, far_std = _entry(*FAR)
    mean = np.stack([stored_mean, far_mean, far_mean])
    std = np.stack([stored_std, far_std, far_std])
    pool = _pool(mean, std, [True, True, False], [4, 2, 0])
    # The blend's arithmetic does not depend on how readings are scored; continuous readings keep
    # the small shift above close (on the grid, 0.05 °C across a cell boundary moves a reading's
    # whole distribution, and the JSD rule would call the episode new).
    config = dataclasses.replace(CONFIG, readings="continuous", moving_average=weight)
    updated, log = _run_shadow(shadow_episode_of(config), params, pool)
    assert log.jsd_score < CONFIG.tau  # precondition: the stored entry is close enough
    assert not log.declared_new and log.updated_entry == 0 and log.identified == 0
    m = weight
    expected_mean = np.where(
        observed[:, None], (1 - m) * episode_mean + m * stored_mean, stored_mean
    )
    expected_std = np.where(observed[:, None], (1 - m) * episode_std + m * stored_std, stored_std)
    np.testing.assert_allclose(updated.mean[0], expected_mean, atol=MOMENT_ATOL)
    np.testing.assert_allclose(updated.std[0], expected_std, atol=MOMENT_ATOL)
    np.testing.assert_array_equal(updated.mean[1:], mean[1:])  # other entries untouched
    np.testing.assert_array_equal(updated.std[1:], std[1:])
    np.testing.assert_array_equal(updated.active, [True, True, False])
    np.testing.assert_array_equal(updated.seen, [5, 2, 0])


def test_far_episode_creates_a_new_entry_with_a_fresh_q_table(shadow_episode, params, solo):
    _, log_solo, (counts, episode_mean, episode_std) = solo
    far_mean, far_std = _entry(*FAR)
    mean, std = np.stack([far_mean] * 3), np.stack([far_std] * 3)
    # Leftovers in the free slots: a new entry must not inherit them.
    q = np.zeros((3, N_ACTIVITIES, N_T, N_H, 5), np.float32)
    q[1:] = 7.0
    visits = np.zeros(q.shape, np.int32)
    visits[1:] = 5
    pool = _pool(mean, std, [True, False, False], [3, 0, 0], q, visits)
    updated, log = _run_shadow(shadow_episode, params, pool)
    assert log.jsd_score > CONFIG.tau
    assert log.declared_new and log.identified == -1 and log.updated_entry == 1  # first free slot
    np.testing.assert_array_equal(updated.active, [True, True, False])
    np.testing.assert_array_equal(updated.seen, [3, 1, 0])
    observed = counts > 0
    prior = CONFIG.filter.prior
    expected_mean = np.where(observed[:, None], episode_mean, prior.mean_loc)
    expected_std = np.where(observed[:, None], episode_std, prior.mean_scale)
    np.testing.assert_allclose(updated.mean[1], expected_mean, atol=MOMENT_ATOL)
    np.testing.assert_allclose(updated.std[1], expected_std, atol=MOMENT_ATOL)
    np.testing.assert_array_equal(updated.mean[[0, 2]], mean[[0, 2]])
    # The new Q-table starts from zero, unvisited, then learns from this episode's (o_t, a_t) only.
    visited = np.zeros((N_ACTIVITIES, N_T, N_H, 5), bool)
    t_index, h_index = _grid_indices(log.temperature, log.humidity)  # shadow: TH of o_t
    visited[log.activity, t_index, h_index, log.shs_action] = True
    assert not updated.q[1][~visited].any() and not updated.visits[1][~visited].any()
    assert updated.q[1].max() <= 0.0  # SHS rewards ≤ 0 from a zero table: nothing of the 7s left
    live_steps = log.valid.sum() + log.th_steps
    assert updated.visits[1].sum() == live_steps  # one count per real step, none of the 5s left
    np.testing.assert_array_equal(log.temperature, log_solo.temperature)


def test_full_pool_updates_the_closest_entry_instead(shadow_episode, params, solo):
    _, _, (counts, episode_mean, episode_std) = solo
    observed = counts > 0
    near_mean = episode_mean + [2.5, 0.0]  # too far to be "known", nearer than the others
    near_std = np.maximum(episode_std, [2.0, 4.0])
    far_mean, far_std = _entry(*FAR)
    farther_mean, farther_std = _entry(*FARTHER)
    mean = np.stack([far_mean, near_mean, farther_mean])
    std = np.stack([far_std, near_std, farther_std])
    pool = _pool(mean, std, [True, True, True], [1, 1, 1])
    updated, log = _run_shadow(shadow_episode, params, pool)
    assert log.jsd_score > CONFIG.tau and log.declared_new and log.identified == -1
    assert log.updated_entry == 1
    m = CONFIG.moving_average
    expected_mean = np.where(observed[:, None], (1 - m) * episode_mean + m * near_mean, near_mean)
    np.testing.assert_allclose(updated.mean[1], expected_mean, atol=MOMENT_ATOL)
    np.testing.assert_array_equal(updated.mean[[0, 2]], mean[[0, 2]])
    np.testing.assert_array_equal(updated.active, [True, True, True])
    np.testing.assert_array_equal(updated.seen, [1, 2, 1])


# ----------------------------------------------------------------------------------------------
# The earlier cautious rule ("gates") of the applied SHS


def _applied_episode(**overrides):
    config = dataclasses.replace(CONFIG, **overrides)
    return jax.jit(run_episode(make_poshs(config, HOME), HOME, True, learning=False, phase=1))


@pytest.fixture(scope="module")
def certain_only():
    """Applied SHS that acts only on a belief of exactly 1 and never yields."""
    return _applied_episode(acting="gates", belief_threshold=1.0, yield_on_override=False)


@pytest.fixture(scope="module")
def certain_yielding():
    return _applied_episode(acting="gates", belief_threshold=1.0, yield_on_override=True)


def _decrease_temperature_pool(solo_moments, active):
    """Entry 0 = occupant a's own preference, the others far; every Q-table prefers decT."""
    counts, episode_mean, episode_std = solo_moments
    far_mean, far_std = _entry(*FAR)
    mean = np.stack([episode_mean, far_mean, far_mean])
    std = np.stack([np.maximum(episode_std, STD_FLOOR), far_std, far_std])
    q = np.full((3, N_ACTIVITIES, N_T, N_H, 5), -1.0, np.float32)
    q[..., DEC_T] = 0.0
    visits = np.ones(q.shape, np.int32)  # every action tried: greedy may pick any of them
    return _pool(mean, std, active, [1, 1, 1], q, visits)


def _gating_belief(pool, log):
    """The belief each step's SHS action was chosen from: the start prior, then step t − 1's."""
    active = np.asarray(pool.active)
    start = active / active.sum()
    return np.concatenate([start[None], np.asarray(log.belief)[:-1]]).max(-1)


def test_confidence_one_acts_only_on_a_certain_belief(certain_only, params, solo):
    pool = _decrease_temperature_pool(solo[2], [True, True, False])
    returned, log = certain_only(jax.random.key(SEED), pool, params, 0, 0.0)
    gate = _gating_belief(pool, log)
    action = np.asarray(log.shs_action)
    # Greedy on Q_net is decT everywhere, so the whole policy is: decT iff the belief is 1.
    np.testing.assert_array_equal(action, np.where(gate == 1.0, DEC_T, SHS_NONE))
    assert (gate < 1.0).any() and (gate == 1.0).any()  # both branches happened
    for got, sent in zip(returned, pool, strict=True):  # learning=False: the pool is unchanged
        np.testing.assert_array_equal(np.asarray(got), np.asarray(sent))


def test_a_move_the_q_values_are_unsure_of_is_not_applied(certain_only, params, solo):
    pool = _decrease_temperature_pool(solo[2], [True, True, False])
    # decT beats none by 0.5 only: below PoshsConfig.action_margin = 0.8.
    unsure = pool._replace(q=jnp.where(pool.q == 0.0, -0.5, pool.q))
    _, log = certain_only(jax.random.key(SEED), unsure, params, 0, 0.0)
    assert np.all(np.asarray(log.shs_action) == SHS_NONE)


def test_split_belief_never_acts(certain_only, params, solo):
    pool = _decrease_temperature_pool(solo[2], [True, True, False])
    twin = pool._replace(
        mean=pool.mean.at[1].set(pool.mean[0]), std=pool.std.at[1].set(pool.std[0])
    )
    _, log = certain_only(jax.random.key(SEED), twin, params, 0, 0.0)
    assert np.all(np.asarray(log.shs_action) == SHS_NONE)  # belief stays 1/2 : 1/2


def _overrides(shs_action, occupant_action):
    """Steps where the occupant's TH primitive undid the SHS's action of the same step."""
    shs, occupant = np.asarray(shs_action), np.asarray(occupant_action)
    undo = {SHS_ACTIONS.index(a): OCCUPANT_ACTIONS.index(b) for a, b in [
        ("incT", "decT"), ("decT", "incT"), ("incH", "decH"), ("decH", "incH")
    ]}  # fmt: skip
    return np.array([s != SHS_NONE and occupant[t] == undo[s] for t, s in enumerate(shs)])


def test_shs_yields_after_the_occupant_undoes_its_action(
    certain_yielding, certain_only, params, solo
):
    pool = _decrease_temperature_pool(solo[2], [True, False, False])  # sure from the start
    _, log = certain_yielding(jax.random.key(SEED), pool, params, 0, 0.0)
    override = _overrides(log.shs_action, log.occupant_action)
    assert override.any()  # occupant a wants it warmer than 18 °C and undoes the decT
    first = int(np.argmax(override))
    action = np.asarray(log.shs_action)
    assert np.all(action[: first + 1] == DEC_T)
    assert np.all(action[first + 1 :] == SHS_NONE)
    # Without yielding, the same SHS goes on fighting the occupant.
    _, stubborn = certain_only(jax.random.key(SEED), pool, params, 0, 0.0)
    assert (np.asarray(stubborn.shs_action)[first + 1 :] == DEC_T).any()


# ----------------------------------------------------------------------------------------------
# The expected-gain rule (the default): act on the belief-weighted press probability


@pytest.fixture(scope="module")
def expected_gain():
    """Applied SHS on the default rule that never yields (so every step's decision shows)."""
    return _applied_episode(yield_on_override=False)


def _pressing_pool(solo_moments, presses_of_entry, twin=False):
    """Entries 0 and 1 (2 unused), each pressing its own button 10 times at every state (the
    rest of its count on ``none``: never); ``twin`` gives entry 1 entry 0's preference so the
    belief stays split."""
    pool = _decrease_temperature_pool(solo_moments, [True, True, False])
    presses = np.zeros((3, N_ACTIVITIES, N_T, N_H, 5), np.float32)
    for entry, button in enumerate(presses_of_entry):
        presses[entry, ..., button] = 10.0
    pool = pool._replace(presses=jnp.asarray(presses))
    if twin:
        pool = pool._replace(
            mean=pool.mean.at[1].set(pool.mean[0]), std=pool.std.at[1].set(pool.std[0])
        )
    return pool


def test_every_entry_agreeing_acts_on_a_split_belief(expected_gain, params, solo):
    pool = _pressing_pool(solo[2], [DEC_T, DEC_T], twin=True)
    _, log = expected_gain(jax.random.key(SEED), pool, params, 0, 0.0)
    # twin entries score every reading alike: 1/2 each, up to float32 normalisation
    np.testing.assert_allclose(np.asarray(log.belief)[:, :2], 0.5, atol=1e-6)
    # P(decT) = (10 + 0.2) / (10 + 1) = 0.93 under both entries (press_prior 1): above 1/2.
    assert np.all(np.asarray(log.shs_action) == DEC_T)


def test_entries_that_disagree_under_a_split_belief_do_not_act(expected_gain, params, solo):
    pool = _pressing_pool(solo[2], [DEC_T, INC_T], twin=True)
    _, log = expected_gain(jax.random.key(SEED), pool, params, 0, 0.0)
    # P(decT) = P(incT) = (10.2 + 0.2) / 2 / 11 = 0.47 ≤ 1/2: pressing either does not pay.
    assert np.all(np.asarray(log.shs_action) == SHS_NONE)


def test_the_entry_the_belief_settles_on_decides(expected_gain, params, solo):
    pool = _pressing_pool(solo[2], [DEC_T, INC_T])  # entry 0 is occupant a's preference
    _, log = expected_gain(jax.random.key(SEED), pool, params, 0, 0.0)
    belief = _gating_belief(pool, log)
    belief_in_a = np.concatenate([[0.5], np.asarray(log.belief)[:-1, 0]])
    assert CONFIG.press_prior == 1.0  # 1/5 pseudo-press per action: (10 + 0.2) / 11, 0.2 / 11
    p_dec = belief_in_a * 10.2 / 11 + (1 - belief_in_a) * 0.2 / 11
    p_inc = belief_in_a * 0.2 / 11 + (1 - belief_in_a) * 10.2 / 11
    expected = np.select([p_dec > 0.5, p_inc > 0.5], [DEC_T, INC_T], SHS_NONE)
    np.testing.assert_array_equal(np.asarray(log.shs_action), expected)
    assert (belief < 1.0).any() and (expected == DEC_T).any() and (expected == SHS_NONE).any()


RULES_APART = dataclasses.replace(
    CONFIG, tau=10.0, bayes_threshold=1e-6, combine="max", concentration=3.0
)


def test_the_configured_rule_and_combination_decide(shadow_episode, params, solo):
    """Occupant c's episode against a pool holding a's entry, under thresholds that make the two
    rules disagree: the JSD rule in use, with a τ no divergence reaches (√ln 2 · amplification
    is the largest), keeps the episode known although the Bayes rule, at a threshold of 1e-6,
    calls it new; the score in use is the JSD rule's. ``combine="max"`` scores the largest
    per-activity divergence, above the mean of the default run on the same episode (shadow
    training: the SHS does not move c)."""
    key, pool = jax.random.key(SEED), solo[0]
    _, log = shadow_episode_of(RULES_APART)(key, pool, params, 1, 0.0)
    _, default = shadow_episode(key, pool, params, 1, 0.0)
    assert RULES_APART.rule == "jsd" and not bool(log.declared_new)
    assert float(log.novelty_score) == float(log.jsd_score) < RULES_APART.tau
    assert float(log.bayes_score) > RULES_APART.bayes_threshold  # the Bayes rule: c is new
    np.testing.assert_array_equal(log.temperature, default.temperature)  # the same episode
    assert float(log.jsd_score) > float(default.jsd_score) == float(default.novelty_score)


def test_the_configured_amplification_scales_the_jsd_score(shadow_episode, params, solo):
    """Algorithm 1's score is ``amplification · sqrt(JS)``: occupant c's episode against a's
    entry scores twice the default with amplification 2 (the mean over activities of scaled
    divergences; float32: a few ulps)."""
    key, pool = jax.random.key(SEED), solo[0]
    amplified = dataclasses.replace(CONFIG, amplification=2.0)
    _, log = shadow_episode_of(amplified)(key, pool, params, 1, 0.0)
    _, default = shadow_episode(key, pool, params, 1, 0.0)
    assert float(default.jsd_score) > 0.0
    assert float(log.jsd_score) == pytest.approx(2.0 * float(default.jsd_score), rel=1e-5)


def test_the_bayes_rule_gets_the_pools_counts_and_concentration(params, solo):
    """Occupant a's own episode, its entry seen 4 times: the logged P(new) is ``bayes_rule``'s
    with the pool's counts and the configured concentration (3, not the default 1): the
    Chinese-restaurant prior weighs a new occupant 3 against the entry's 4."""
    pool = solo[0]._replace(seen=solo[0].seen.at[0].set(4))
    _, log = shadow_episode_of(RULES_APART)(jax.random.key(SEED), pool, params, 0, 0.0)
    expected = bayes_rule(
        log.activity, log.temperature, log.humidity, log.valid, Preferences(pool.mean, pool.std),
        config=RULES_APART.for_home(HOME).filter, concentration=3.0,
        counts_per_occupant=pool.seen, threshold=RULES_APART.bayes_threshold, active=pool.active,
    )  # fmt: skip
    assert 0.0 < float(expected.score) < 1.0  # not saturated: the prior shows in it
    # the same float32 arithmetic, jitted inside the controller and called here: a few ulps
    np.testing.assert_allclose(float(log.bayes_score), float(expected.score), rtol=1e-5)


def test_the_bayes_rule_decides_at_its_configured_threshold(params, solo):
    """``rule = "bayes"`` with a threshold of 1e-35: occupant a's own episode (its entry seen 4
    times) has a tiny but positive P(new) (5e-32 measured), above that threshold and below the
    default, so it is declared new, which the JSD rule (τ = 10) would not do."""
    pool = solo[0]._replace(seen=solo[0].seen.at[0].set(4))
    bayes = dataclasses.replace(RULES_APART, rule="bayes", bayes_threshold=1e-35)
    _, log = shadow_episode_of(bayes)(jax.random.key(SEED), pool, params, 0, 0.0)
    assert bayes.bayes_threshold < float(log.bayes_score) < PoshsConfig().bayes_threshold
    assert float(log.jsd_score) < bayes.tau  # the JSD rule: known
    assert bool(log.declared_new) and float(log.novelty_score) == float(log.bayes_score)


def test_exploration_draws_every_action(shadow_episode, params, solo):
    """With ε = 1 every proposal is a uniform draw over the five SHS actions, incT (index 0) and
    ``none`` included; in shadow training the log holds the proposals, and they do not move the
    occupant, so its valid steps are a fair sample of them. In n ≥ 50 uniform draws a given
    action is missing with probability 0.8^n < 2e-5, and a share above 1/2 is rarer still."""
    _, log = shadow_episode(jax.random.key(SEED), solo[0], params, 0, 1.0)
    actions = np.asarray(log.shs_action)[np.asarray(log.valid)]
    counts = np.bincount(actions, minlength=len(SHS_ACTIONS))
    assert actions.size >= 50 and len(counts) == len(SHS_ACTIONS)
    assert np.all(counts > 0) and counts.max() < actions.size / 2


@pytest.mark.parametrize("episode", [0, 1, 10, 59, 60, 119])
def test_exploration_decays_as_documented(episode):
    """ε_x = max(ε_min, exp(−decay · x / training episodes)) (PoshsConfig.epsilon_decay): from 1
    at the first episode down to the floor, which it reaches at x = N · ln(1/ε_min) / decay."""
    n = 120
    expected = max(CONFIG.epsilon_min, np.exp(-CONFIG.epsilon_decay * episode / n))
    # float32 exp against float64: a few ulps of a number ≤ 1
    assert float(make_poshs(CONFIG, HOME).exploration(episode, n)) == pytest.approx(expected)


# A state of the hand-set pools below: activity 1, T index 4, H index 2.
STATE = (1, 4, 2)


def _greedy_proposal(config: PoshsConfig, pool: PoolState):
    """The proposal of ``config``'s POSHS over ``pool`` at ``STATE``, ε = 0, at an episode's
    start (the belief uniform over the pool's known entries)."""
    shs = make_poshs(config, HOME)
    obs = Observation(*(jnp.int32(index) for index in STATE))
    return shs.act(jax.random.key(SEED), pool, shs.begin(pool), obs, 0.0)[1]


@pytest.mark.parametrize(
    ("tried", "q_values", "expected"),
    [
        # incT and none tried: incT's better value wins, never an untried action
        ((INC_T, SHS_NONE), (-0.5, -3.0, -3.0, -3.0, -1.0), INC_T),
        # every tried action worse than none: none, not an untried one at the paper's zero
        ((DEC_T, SHS_NONE), (0.0, -2.0, 0.0, 0.0, -1.0), SHS_NONE),
    ],
)
def test_the_greedy_proposal_is_the_best_tried_action(tried, q_values, expected):
    """The gated rule proposes, at ε = 0, the best of the actions the trusted entry has tried
    in this state (``none`` always counts as tried)."""
    config = PoshsConfig(capacity=3, acting="gates")
    pool = init_pool(config, HOME)
    here = (0, *STATE)  # entry 0
    pool = pool._replace(
        active=pool.active.at[0].set(True),
        q=pool.q.at[here].set(jnp.asarray(q_values)),
        visits=pool.visits.at[(*here, jnp.asarray(tried))].set(1),
    )
    assert int(_greedy_proposal(config, pool).action) == expected


def test_an_action_tried_by_half_the_belief_is_not_known():
    """Two entries, the belief split evenly between them: incT tried by one only is not known
    (known needs more than half the belief), so the greedy proposal is ``none`` although incT's
    belief-weighted value is the higher."""
    config = PoshsConfig(capacity=3, acting="gates")
    pool = init_pool(config, HOME)
    q = pool.q.at[(0, *STATE)].set(jnp.array([-0.2, -3.0, -3.0, -3.0, -1.0]))
    q = q.at[(1, *STATE, SHS_NONE)].set(-1.0)
    visits = pool.visits.at[(0, *STATE, INC_T)].set(1).at[(slice(0, 2), *STATE, SHS_NONE)].set(1)
    pool = pool._replace(active=pool.active.at[:2].set(True), q=q, visits=visits)
    assert int(_greedy_proposal(config, pool).action) == SHS_NONE


@pytest.mark.parametrize(
    ("prior", "presses", "expected"),
    [(5.0, 3, SHS_NONE), (5.0, 4, INC_T), (1.0, 0, SHS_NONE), (1.0, 1, INC_T)],
)
def test_a_press_pays_only_above_the_threshold(prior, presses, expected):
    """Expected gain (the default rule): with a prior of 5 pseudo-presses, 3 presses of incT
    seen at a state give p(incT) = (3 + 1) / (3 + 5) = 1/2, exactly the threshold of equal
    saving and cost, which does not pay; 4 give 5/9, which does, and the move is sure. Under the
    default prior of 1, one press gives (1 + 0.2) / 2 = 0.6 and pays; none gives 1/5."""
    config = PoshsConfig(capacity=3, press_prior=prior)
    assert PoshsConfig().press_prior == 1.0 and config.press_threshold == 0.5
    pool = init_pool(config, HOME)
    pool = pool._replace(
        active=pool.active.at[0].set(True),
        presses=pool.presses.at[0, *STATE, INC_T].set(presses),
    )
    proposal = _greedy_proposal(config, pool)
    assert int(proposal.action) == expected
    assert bool(proposal.sure)


def test_the_protocol_settings_reach_the_shs():
    """What the shared protocol reads from the SHS is the config's, not the interface's
    defaults: each setting here differs from its default."""
    config = PoshsConfig(
        capacity=3, test_epsilon=0.3, shadow_training=False, learn_at_test=True,
        yield_on_override=False,
    )  # fmt: skip
    shs = make_poshs(config, HOME)
    assert shs.test_epsilon == 0.3
    assert shs.shadow_training is False
    assert shs.learns_at_test is True
    assert shs.yield_on_override is False


def test_run_poshs_defaults_are_the_papers_protocol(params):
    """SPEC §8 A: 150 training episodes, then 50 test episodes per occupant. The signature says
    so, and a call without the counts logs 150 + 2 × 50 episodes (traced for its shapes only,
    not compiled or run)."""
    defaults = inspect.signature(run_poshs).parameters
    assert defaults["train_episodes"].default == 150
    assert defaults["test_episodes"].default == 50
    shapes = jax.eval_shape(lambda key: run_poshs(key, params, HOME, CONFIG), jax.random.key(0))
    assert shapes.log.phase.shape == (150 + 2 * 50,)


# ----------------------------------------------------------------------------------------------
# run_poshs end to end


def test_run_poshs_log_shapes_and_phases(result):
    log, pool = result
    n_episodes = TRAIN_EPISODES + 2 * TEST_EPISODES
    assert log.phase.shape == log.occupant.shape == log.identified.shape == (n_episodes,)
    assert log.belief.shape == (n_episodes, HOME.max_steps, CONFIG.capacity)
    for name in ("activity", "temperature", "humidity", "valid", "shs_action", "occupant_action"):
        assert getattr(log, name).shape == (n_episodes, HOME.max_steps), name
    np.testing.assert_array_equal(log.phase, [0] * TRAIN_EPISODES + [1] * 2 * TEST_EPISODES)
    np.testing.assert_array_equal(np.bincount(log.occupant[TRAIN_EPISODES:]), [TEST_EPISODES] * 2)
    assert set(np.unique(log.occupant[:TRAIN_EPISODES])) == {0, 1}
    assert pool.q.shape == (CONFIG.capacity, N_ACTIVITIES, N_T, N_H, 5)


def test_beliefs_are_normalised_over_the_active_entries(result):
    log, _ = result
    # float32 log beliefs renormalised at each of 60 steps: rounding accumulates to ~2e-5
    np.testing.assert_allclose(log.belief.sum(-1), 1.0, atol=1e-4)
    for episode in range(1, TRAIN_EPISODES):
        known = np.unique(log.updated_entry[:episode])
        unknown = np.setdiff1d(np.arange(CONFIG.capacity), known)
        assert np.all(log.belief[episode][:, unknown] == 0.0), episode


def _majority_mapping(log):
    """Pool entry → the true occupant most of its training episodes came from."""
    training = log.phase == 0
    return {
        entry: np.bincount(log.occupant[training & (log.updated_entry == entry)]).argmax()
        for entry in np.unique(log.updated_entry[training])
    }


def test_training_identifies_the_occupants(result):
    log, _ = result
    mapping = _majority_mapping(log)
    last = slice(TRAIN_EPISODES - 10, TRAIN_EPISODES)
    matched = [
        mapping[e] == o for e, o in zip(log.updated_entry[last], log.occupant[last], strict=True)
    ]
    assert np.mean(matched) >= 0.7  # chance with two occupants is 0.5
    assert len(set(mapping.values())) == 2  # each occupant has an entry of its own


def test_shadow_training_leaves_the_occupants_trajectory_alone(result, params):
    log, _ = result
    training = slice(0, TRAIN_EPISODES)
    assert (log.shs_action[training] != SHS_NONE).any()  # ε-greedy did try to act (scored only)
    rollout = jax.jit(jax.vmap(make_rollout(HOME), (None, None, 0)))
    alone = jax.tree.map(np.asarray, rollout(jax.random.key(SEED + 7), params, jnp.arange(2)))
    own = alone.temperature[log.occupant[training]]
    np.testing.assert_array_equal(log.temperature[training], own)
    np.testing.assert_array_equal(log.humidity[training], alone.humidity[log.occupant[training]])
    np.testing.assert_array_equal(
        log.occupant_action[training], alone.occupant_action[log.occupant[training]]
    )


def test_applied_test_phase_presses_only_what_pays_and_yields(result):
    """Every test move is the button with the highest belief-weighted press probability under
    the trained pool (recomputed here in NumPy), above 1/2; none after an undo."""
    log, pool = result
    known = np.unique(log.updated_entry[:TRAIN_EPISODES])
    start = np.zeros(CONFIG.capacity)
    start[known] = 1.0 / len(known)
    counts = np.asarray(pool.presses, np.float64)
    prior = CONFIG.press_prior
    probability = (counts + prior / 5) / (counts.sum(-1, keepdims=True) + prior)
    t_move, h_move = np.array([1, -1, 0, 0, 0]), np.array([0, 0, 1, -1, 0])
    temperatures, humidities = np.asarray(HOME.grid.temperatures), np.asarray(HOME.grid.humidities)
    checked = 0
    for episode in range(TRAIN_EPISODES, len(log.phase)):
        belief = np.concatenate([start[None], log.belief[episode][:-1]])
        action = log.shs_action[episode]
        for t in np.flatnonzero(action != SHS_NONE):
            t_index = np.searchsorted(temperatures, log.temperature[episode, t]) - t_move[action[t]]
            h_index = np.searchsorted(humidities, log.humidity[episode, t]) - h_move[action[t]]
            k = log.activity[episode, t]
            p = belief[t] @ probability[:, k, t_index, h_index]
            assert p[action[t]] > 0.5 and action[t] == np.argmax(p[:SHS_NONE]), (episode, t)
            checked += 1
        override = _overrides(action, log.occupant_action[episode])
        if override.any():
            assert np.all(action[np.argmax(override) + 1 :] == SHS_NONE), episode
    assert checked > 0  # the trained SHS acted at test


def test_learn_at_test_false_keeps_the_trained_pool(result, shadow_episode, params):
    log, final = result
    assert final.seen.sum() == TRAIN_EPISODES  # no test episode was counted
    # Rebuild the training phase episode by episode (the protocol's plan and ε schedule).
    plan = plan_protocol(make_poshs(CONFIG, HOME), jax.random.key(SEED), 2, TRAIN_EPISODES, 1)
    pool = init_pool(CONFIG, HOME)
    for x, key in enumerate(plan.train_keys):
        epsilon = max(CONFIG.epsilon_min, np.exp(-CONFIG.epsilon_decay * x / TRAIN_EPISODES))
        pool, episode_log = shadow_episode(key, pool, params, log.occupant[x], epsilon)
        assert episode_log.updated_entry == log.updated_entry[x], x
    np.testing.assert_array_equal(np.asarray(pool.active), final.active)
    np.testing.assert_array_equal(np.asarray(pool.seen), final.seen)
    # The same float32 computation compiled in a different context: fusion may change last bits.
    np.testing.assert_allclose(np.asarray(pool.mean), final.mean, atol=1e-5)
    np.testing.assert_allclose(np.asarray(pool.std), final.std, atol=1e-5)
    np.testing.assert_allclose(np.asarray(pool.q), final.q, atol=1e-5)


def test_vmap_over_keys_equals_separate_calls(run_jit, params, result):
    def seeded(key, home_params):
        return run_poshs(key, home_params, HOME, CONFIG, TRAIN_EPISODES, TEST_EPISODES)

    keys = jax.random.split(jax.random.key(SEED + 1), 2)
    together = jax.tree.map(np.asarray, jax.jit(jax.vmap(seeded, (0, None)))(keys, params))
    for i in range(2):
        alone = run_jit(keys[i], params, HOME, CONFIG, TRAIN_EPISODES, TEST_EPISODES)
        for name, value in alone.log._asdict().items():
            batched, value = getattr(together.log, name)[i], np.asarray(value)
            if np.issubdtype(value.dtype, np.floating):
                # batched kernels may reorder float32 sums: a few ulps of values of order 1-300
                np.testing.assert_allclose(batched, value, atol=1e-4, err_msg=name)
            else:
                np.testing.assert_array_equal(batched, value, err_msg=name)
        np.testing.assert_allclose(together.state.q[i], np.asarray(alone.state.q), atol=1e-5)
        np.testing.assert_array_equal(together.state.active[i], np.asarray(alone.state.active))


def test_learn_at_test_true_goes_on_counting(run_jit, params):
    config = dataclasses.replace(CONFIG, learn_at_test=True)
    out = run_jit(jax.random.key(SEED), params, HOME, config, TRAIN_EPISODES, TEST_EPISODES)
    assert int(out.state.seen.sum()) == TRAIN_EPISODES + 2 * TEST_EPISODES
