"""Tests of the SHS interface (``bayes_home.shs``): the shared acting rules, who is home, the
protocol's plan and runs of a hand-made controller through ``run_protocol``.

The hand-made controllers record what the protocol hands them, so the tests can check the
protocol's wiring (phases, occupants, ε, applied or shadow, yielding) from the outside.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.config import HomeConfig
from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS, SHS_NONE, Observation
from bayes_home.shs import (
    Proposal,
    Shs,
    action_margin_met,
    belief_gate,
    episode_totals,
    gain_expected,
    plan_protocol,
    press_probabilities,
    press_share_met,
    press_threshold,
    run_protocol,
    undoes_shs_action,
    who_is_home,
    yields,
)

HOME = HomeConfig(max_steps=40)  # short timer: small compiled functions
TRAIN_EPISODES = 5
TEST_EPISODES = 3  # per occupant
INC_T, DEC_T = SHS_ACTIONS.index("incT"), SHS_ACTIONS.index("decT")


@pytest.fixture(scope="module")
def params(small_trained):
    return small_trained.params()


# ----------------------------------------------------------------------------------------------
# The acting rules


def test_action_margin_asks_for_a_margin_over_none():
    q = jnp.array([-0.1, -1.0, -1.0, -1.0, -0.95])  # incT beats none by 0.85
    assert bool(action_margin_met(q, INC_T, 0.8))
    assert not bool(action_margin_met(q, INC_T, 0.9))
    assert not bool(action_margin_met(q, DEC_T, 0.0))  # decT is worse than none: −0.05 < 0
    assert bool(action_margin_met(q, DEC_T, -1.0))  # −1: any action
    assert bool(action_margin_met(q, SHS_NONE, 1.0))  # leaving TH alone is always safe


def test_belief_gate_needs_one_entry_at_the_threshold():
    assert bool(belief_gate(jnp.array([0.05, 0.9, 0.05]), 0.9))
    assert not bool(belief_gate(jnp.array([0.5, 0.45, 0.05]), 0.9))
    assert bool(belief_gate(jnp.array([0.5, 0.5]), 0.0))  # 0: always act


def test_press_share_counts_the_presses_at_the_observed_state():
    presses = np.zeros((3, 15, 9, 5), np.float32)
    presses[1, 4, 2] = [9, 0, 0, 0, 1]  # at activity 1, T index 4, H index 2: 90 % incT
    obs = Observation(jnp.int32(1), jnp.int32(4), jnp.int32(2))
    presses = jnp.asarray(presses)
    assert bool(press_share_met(presses, obs, INC_T, 0.9))
    assert not bool(press_share_met(presses, obs, INC_T, 0.95))
    assert not bool(press_share_met(presses, obs, DEC_T, 0.5))
    elsewhere = Observation(jnp.int32(0), jnp.int32(4), jnp.int32(2))  # nothing seen there
    assert not bool(press_share_met(presses, elsewhere, INC_T, 0.5))
    assert bool(press_share_met(presses, elsewhere, INC_T, 0.0))  # 0: no check


@pytest.mark.parametrize("saving, cost", [(1.0, 1.0), (1.0, 2.0), (2.0, 1.0), (0.5, 3.0)])
def test_press_threshold_is_where_the_expected_gain_turns_positive(saving, cost):
    """Brute force over p: applying pays (p · saving − (1 − p) · cost > 0) exactly above it."""
    threshold = press_threshold(saving, cost)
    p = np.linspace(0.0, 1.0, 10001)
    pays = p * saving - (1 - p) * cost > 0
    assert np.all(p[pays] > threshold - 1e-12) and np.all(p[~pays] <= threshold + 1e-12)
    assert gain_expected(threshold + 1e-3, INC_T, threshold)
    assert not gain_expected(threshold, DEC_T, threshold)  # at the threshold: no gain
    assert gain_expected(0.0, SHS_NONE, threshold)  # doing nothing is always allowed


def test_press_probabilities_add_a_symmetric_dirichlet_prior():
    counts = jnp.array([[3.0, 0.0, 0.0, 0.0, 1.0], [0.0] * 5])
    got = np.asarray(press_probabilities(counts, 1.0))
    np.testing.assert_allclose(got[0], np.array([3.2, 0.2, 0.2, 0.2, 1.2]) / 5.0, rtol=1e-6)
    np.testing.assert_allclose(got[1], 0.2, rtol=1e-6)  # never seen: uniform
    np.testing.assert_allclose(got.sum(-1), 1.0, rtol=1e-6)


def test_undoes_shs_action_table():
    shs = jnp.arange(len(SHS_ACTIONS))[:, None]
    occupant = jnp.arange(len(OCCUPANT_ACTIONS))[None, :]
    expected = np.zeros((len(SHS_ACTIONS), len(OCCUPANT_ACTIONS)), bool)
    for shs_move, occupant_move in [
        ("incT", "decT"), ("decT", "incT"), ("incH", "decH"), ("decH", "incH")
    ]:  # fmt: skip
        expected[SHS_ACTIONS.index(shs_move), OCCUPANT_ACTIONS.index(occupant_move)] = True
    # same moves (incT, incT), other primitives and "none" are never an undo
    np.testing.assert_array_equal(undoes_shs_action(shs, occupant), expected)


def test_yields_once_undone_and_stays_yielded():
    dec_t_by_occupant = OCCUPANT_ACTIONS.index("decT")
    assert bool(yields(jnp.bool_(False), INC_T, dec_t_by_occupant, True))
    assert not bool(yields(jnp.bool_(False), INC_T, dec_t_by_occupant, False))  # switched off
    assert not bool(yields(jnp.bool_(False), INC_T, OCCUPANT_ACTIONS.index("continue"), True))
    assert bool(yields(jnp.bool_(True), SHS_NONE, 0, True))  # once yielded, for the episode


# ----------------------------------------------------------------------------------------------
# Who is home, the plan


def test_who_is_home_counts():
    who, order = who_is_home(jax.random.key(0), jax.random.key(1), 3, 50, 4)
    assert who.shape == (50,) and set(np.unique(who)) == {0, 1, 2}
    np.testing.assert_array_equal(np.bincount(order), [4, 4, 4])  # each occupant 4 times
    assert not np.array_equal(order, np.sort(order))  # shuffled


@pytest.mark.parametrize("train_episodes, test_episodes", [(0, 5), (5, 0)])
def test_who_is_home_rejects_empty_phases(train_episodes, test_episodes):
    with pytest.raises(ValueError, match=f"train_episodes = {train_episodes}"):
        who_is_home(jax.random.key(0), jax.random.key(1), 2, train_episodes, test_episodes)


def idle_shs(**facts) -> Shs:
    """An SHS that never moves and whose state counts the episodes it ended while learning.

    Its log per episode: the phase, the occupant, ε at the first step (its trace), whether it
    was learning, and the episode's totals."""

    def act(key, count, episode, observation, epsilon):
        return jnp.float32(epsilon), Proposal(jnp.int32(SHS_NONE), jnp.bool_(True))

    def end_episode(key, count, epsilon, played, learning):
        log = (played.phase, played.occupant, played.traces[0], jnp.bool_(learning))
        return count + learning, (*log, episode_totals(played.steps.record))

    return Shs(
        init=lambda key: jnp.int32(0),
        begin=lambda count: jnp.float32(-1.0),
        act=act,
        observe=lambda count, epsilon, step: (epsilon, epsilon),
        end_episode=end_episode,
        **facts,
    )


@pytest.mark.parametrize("random_init", [False, True])
def test_plan_splits_an_init_key_only_for_a_random_init(random_init):
    plan = plan_protocol(idle_shs(random_init=random_init), jax.random.key(3), 2, 4, 2)
    assert (plan.init_key is not None) == random_init
    keys = [plan.train_keys, plan.test_keys] + ([plan.init_key[None]] if random_init else [])
    data = np.concatenate([jax.random.key_data(k).reshape(len(k), -1) for k in keys])
    assert len(np.unique(data, axis=0)) == len(data)  # every episode has a key of its own
    assert plan.train_occupants.shape == (4,) and plan.test_occupants.shape == (4,)


# ----------------------------------------------------------------------------------------------
# The protocol with a hand-made controller


run_jit = jax.jit(run_protocol, static_argnums=(0, 3, 4, 5))


@pytest.mark.parametrize("learns_at_test", [False, True])
def test_protocol_phases_occupants_epsilon_and_learning(params, learns_at_test):
    def exploration(index, episodes):
        return index / episodes  # ε of training episode x: x / E, to see it arrive

    shs = idle_shs(exploration=exploration, test_epsilon=0.25, learns_at_test=learns_at_test)
    result = run_jit(shs, jax.random.key(0), params, HOME, TRAIN_EPISODES, TEST_EPISODES)
    phase, occupant, epsilon, learning, totals = jax.tree.map(np.asarray, result.log)
    n_test = 2 * TEST_EPISODES
    np.testing.assert_array_equal(phase, [0] * TRAIN_EPISODES + [1] * n_test)
    plan = plan_protocol(shs, jax.random.key(0), 2, TRAIN_EPISODES, TEST_EPISODES)
    np.testing.assert_array_equal(occupant[:TRAIN_EPISODES], plan.train_occupants)
    np.testing.assert_array_equal(occupant[TRAIN_EPISODES:], plan.test_occupants)
    np.testing.assert_allclose(epsilon[:TRAIN_EPISODES], np.arange(TRAIN_EPISODES) / 5)
    np.testing.assert_array_equal(epsilon[TRAIN_EPISODES:], 0.25)
    np.testing.assert_array_equal(learning, [True] * TRAIN_EPISODES + [learns_at_test] * n_test)
    assert int(result.state) == TRAIN_EPISODES + learns_at_test * n_test
    assert (totals.shs_moves == 0).all() and (totals.shs_reward <= 0).all()


def pushy_shs(sure: bool, yield_on_override: bool, shadow_training: bool = True) -> Shs:
    """An SHS that proposes decT at every step (``sure`` as given); its trace: the action the
    protocol took for it, from the step."""

    def act(key, state, episode, observation, epsilon):
        return episode, Proposal(jnp.int32(DEC_T), jnp.bool_(sure))

    def end_episode(key, state, episode, played, learning):
        record = played.steps.record
        return state, (played.steps.action, record.occupant_action, record.active)

    return Shs(
        init=lambda key: (),
        begin=lambda state: (),
        act=act,
        observe=lambda state, episode, step: (episode, ()),
        end_episode=end_episode,
        shadow_training=shadow_training,
        yield_on_override=yield_on_override,
    )


def test_unsure_proposals_are_held_back_at_test_but_scored_in_shadow(params):
    result = run_jit(pushy_shs(False, True), jax.random.key(1), params, HOME, 2, 1)
    action, _, active = jax.tree.map(np.asarray, result.log)
    assert (action[:2][active[:2]] == DEC_T).all()  # shadow training: scored as proposed
    assert (action[2:][active[2:]] == SHS_NONE).all()  # applied: not sure, so `none`


def test_sure_proposals_are_applied_until_the_occupant_undoes_one(params):
    undo = OCCUPANT_ACTIONS.index("incT")
    for yielding in (True, False):
        result = run_jit(pushy_shs(True, yielding), jax.random.key(1), params, HOME, 1, 2)
        action, occupant_action, active = jax.tree.map(np.asarray, result.log)
        undone = (action == DEC_T) & (occupant_action == undo) & active
        assert undone[1:].any()  # the occupants (warmer than 18 °C) undo the decT at test
        for episode in range(1, len(action)):
            if undone[episode].any():
                after = np.arange(HOME.max_steps) > np.argmax(undone[episode])
                held = action[episode][after & active[episode]] == SHS_NONE
                assert held.all() if yielding else not held.any(), (yielding, episode)
