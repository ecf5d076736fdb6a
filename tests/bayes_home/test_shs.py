"""Tests of the SHS interface (``bayes_home.shs``): the shared acting rules, who is home, the
protocol's plan and runs of a hand-made controller through ``run_protocol``.

The hand-made controllers record what the protocol hands them, so the tests can check the
protocol's wiring (phases, occupants, ε, applied or shadow, yielding) from the outside.
"""

import dataclasses
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.config import HomeConfig
from bayes_home.home import (
    OCCUPANT_ACTIONS,
    SHS_ACTIONS,
    SHS_NONE,
    Observation,
    StepRecord,
    make_home,
)
from bayes_home.shs import (
    ACTING_RULES,
    Proposal,
    Shs,
    action_margin_met,
    belief_gate,
    check_acting,
    episode_presses,
    episode_totals,
    gain_expected,
    no_exploration,
    plan_protocol,
    play_episode,
    press_log_evidence,
    press_probabilities,
    press_share_met,
    press_threshold,
    run_episode,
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


@pytest.mark.parametrize("prior", [0.2, 1.0, 5.0])
def test_press_log_evidence_is_the_dirichlet_multinomials(prior, rng):
    """Against scipy's Dirichlet-multinomial: its log pmf of each state's counts less the
    multinomial coefficient (the evidence of the presses in the order they came), summed over
    the states; a state never seen adds nothing. Tolerance: float32 log-gamma sums of a few
    hundred nats."""
    from scipy.special import gammaln
    from scipy.stats import dirichlet_multinomial

    counts = rng.integers(0, 12, size=(4, 3, 5)).astype(float)
    counts[0, 0] = 0.0
    expected = 0.0
    for state in counts.reshape(-1, 5):
        n = state.sum()
        if n:
            coefficient = gammaln(n + 1) - gammaln(state + 1).sum()
            expected += dirichlet_multinomial.logpmf(state, np.full(5, prior / 5), n) - coefficient
    got = float(press_log_evidence(jnp.asarray(counts), prior))
    np.testing.assert_allclose(got, expected, rtol=1e-5)
    assert float(press_log_evidence(jnp.zeros((2, 5)), prior)) == 0.0


def test_presses_of_one_button_per_state_favour_the_sparser_prior():
    one_button = jnp.array([[6.0, 0, 0, 0, 0], [0, 0, 0, 0, 9.0], [0, 3.0, 0, 0, 0]])
    mixed = jnp.array([[2.0, 2, 2, 2, 2], [1.0, 2, 1, 2, 1]])
    assert press_log_evidence(one_button, 1.0) > press_log_evidence(one_button, 5.0)
    assert press_log_evidence(mixed, 5.0) > press_log_evidence(mixed, 1.0)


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


def test_action_margin_passes_at_exactly_the_margin():
    """≥, not >: a margin met exactly passes (0.5 and 1.0 are exact in float32, so the
    difference is exactly 0.5)."""
    q = jnp.array([-0.5, -1.0, -1.0, -1.0, -1.0], jnp.float32)
    assert bool(action_margin_met(q, INC_T, 0.5))
    assert not bool(action_margin_met(q, INC_T, 0.5 + 1e-6))


def test_press_share_of_a_single_press():
    """One press seen: its share is 1/1 (the floor of 1 on the count only guards 0/0)."""
    presses = np.zeros((3, 15, 9, 5), np.float32)
    presses[2, 0, 8, INC_T] = 1.0
    obs = Observation(jnp.int32(2), jnp.int32(0), jnp.int32(8))
    assert bool(press_share_met(jnp.asarray(presses), obs, INC_T, 1.0))
    assert not bool(press_share_met(jnp.asarray(presses), obs, DEC_T, 1e-6))


def test_press_probabilities_normalise_over_the_last_axis_of_any_batch():
    """Counts (2, 3, 5): each row of 5 against a NumPy re-derivation (float32 sums: rtol 1e-6)."""
    counts = np.random.default_rng(0).integers(0, 7, (2, 3, 5)).astype(np.float32)
    prior = 2.5
    expected = (counts + prior / 5) / (counts.sum(-1, keepdims=True) + prior)
    got = np.asarray(press_probabilities(jnp.asarray(counts), prior))
    np.testing.assert_allclose(got, expected, rtol=1e-6)
    np.testing.assert_allclose(got.sum(-1), 1.0, rtol=1e-6)


def test_no_exploration_is_zero_and_the_default():
    assert no_exploration(jnp.int32(3), 10).dtype == jnp.float32
    assert float(no_exploration(jnp.int32(3), 10)) == 0.0
    assert float(no_exploration(0, 1)) == 0.0
    assert Shs(*(None,) * 5).exploration is no_exploration


def acting_config(**fields):
    return types.SimpleNamespace(
        **{"acting": "gates", "press_saving": 0.5, "wrong_move_cost": 2.0, **fields}
    )


@pytest.mark.parametrize("acting", ACTING_RULES)
def test_check_acting_accepts_every_rule_and_small_positive_rewards(acting):
    assert ACTING_RULES == ("expected_gain", "gates")
    # 0.5 and 1e-3: positive rewards below 1 are allowed
    check_acting("Cfg", acting_config(acting=acting, press_saving=1e-3, wrong_move_cost=0.5))


@pytest.mark.parametrize(
    "fields, message",
    [
        (
            {"acting": "greedy"},
            "Cfg.acting = 'greedy' is not allowed: one of ('expected_gain', 'gates')",
        ),
        *(
            (
                {name: value},
                f"Cfg.{name} = {value!r} is not allowed: a positive reward (occupant reward units)",
            )
            for name in ("press_saving", "wrong_move_cost")
            for value in (0.0, -1.0, float("inf"), float("nan"))
        ),
    ],
)
def test_check_acting_rejects_with_the_configs_message(fields, message):
    with pytest.raises(ValueError) as error:
        check_acting("Cfg", acting_config(**fields))
    assert str(error.value) == message


def step_records(**fields) -> StepRecord:
    """A StepRecord (S,) with the given fields and zeros (False) elsewhere."""
    n = len(next(iter(fields.values())))
    bools = ("active", "valid")
    floats = ("temperature", "humidity", "reward", "shs_reward")
    values = {}
    for name in StepRecord._fields:
        dtype = bool if name in bools else np.float32 if name in floats else np.int32
        values[name] = jnp.asarray(np.asarray(fields.get(name, np.zeros(n)), dtype))
    return StepRecord(**values)


def test_episode_presses_counts_active_presses_as_shs_actions():
    """Every occupant primitive once at its own (activity, T, H), plus a repeat and an inactive
    step, against counts made by hand: continue and leave count as ``none``, incT..decH (2..5)
    as SHS actions 0..3, and steps after the episode (inactive) not at all."""
    occupant_action = [0, 1, 2, 3, 4, 5, 2, 3]
    activity = [0, 1, 2, 0, 1, 2, 2, 1]
    t_index = [0, 1, 2, 3, 4, 5, 2, 6]
    h_index = [0, 1, 2, 3, 4, 5, 2, 7]
    active = [True] * 7 + [False]
    record = step_records(
        occupant_action=occupant_action,
        activity=activity,
        temperature_index=t_index,
        humidity_index=h_index,
        active=active,
    )
    expected = np.zeros((3, 8, 9, 5))
    expected[0, 0, 0, SHS_NONE] = 1  # continue
    expected[1, 1, 1, SHS_NONE] = 1  # leave
    expected[2, 2, 2, SHS_ACTIONS.index("incT")] = 2  # incT, twice at the same place
    expected[0, 3, 3, SHS_ACTIONS.index("decT")] = 1
    expected[1, 4, 4, SHS_ACTIONS.index("incH")] = 1
    expected[2, 5, 5, SHS_ACTIONS.index("decH")] = 1
    # the inactive decT at (1, 6, 7) is not counted
    got = episode_presses(record, (3, 8, 9, 5))
    assert got.shape == (3, 8, 9, 5)
    np.testing.assert_array_equal(np.asarray(got), expected)


def test_episode_totals_by_hand():
    """Five steps, the last two padding: only active steps off TH count as TH steps and only
    active SHS moves other than ``none`` as moves (sums of a few float32 exact in binary)."""
    record = step_records(
        active=[True, True, True, False, False],
        valid=[True, False, False, True, False],
        shs_action=[SHS_NONE, INC_T, SHS_NONE, DEC_T, INC_T],
        reward=[-0.5, -1.0, 0.25, 0.0, 0.0],
        shs_reward=[0.0, -1.0, -1.0, 0.0, 0.0],
    )
    totals = episode_totals(record)
    assert int(totals.th_steps) == 2
    assert int(totals.shs_moves) == 1
    assert float(totals.occupant_reward) == -1.25
    assert float(totals.shs_reward) == -2.0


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

    Its log per episode: the phase, the occupant, ε at the first step, whether it was learning,
    the state (count) that ``begin``, ``act`` and ``observe`` were handed at the first step and
    that ``act`` was handed at the last (from the episode ``end_episode`` gets), the key data
    of ``end_episode``'s key (zeros when it got None, flagged by the next entry) and the
    episode's totals."""

    def act(key, count, episode, observation, epsilon):
        return (jnp.float32(epsilon), count, episode[2]), Proposal(
            jnp.int32(SHS_NONE), jnp.bool_(True)
        )

    def end_episode(key, count, episode, played, learning):
        epsilon, act_count, begin_count, observe_count = (t[0] for t in played.traces)
        key_data = jnp.zeros(2, jnp.uint32) if key is None else jax.random.key_data(key)
        log = (played.phase, played.occupant, epsilon, jnp.bool_(learning))
        seen = (begin_count, act_count, observe_count, episode[1])
        log = (*log, *seen, key_data, jnp.bool_(key is None))
        return count + learning, (*log, episode_totals(played.steps.record))

    return Shs(
        init=lambda key: jnp.int32(0),
        begin=lambda count: (jnp.float32(-1.0), jnp.int32(-1), count),
        act=act,
        observe=lambda count, episode, step: (episode, (episode[0], episode[1], episode[2], count)),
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


@pytest.mark.parametrize("shadow_training", [True, False])
@pytest.mark.parametrize("learns_at_test", [False, True])
def test_protocol_phases_occupants_epsilon_and_learning(params, learns_at_test, shadow_training):
    """Training and test episodes run as one scan (phase, ε, mode and learning are data of each
    episode): every episode sees its own phase's, trained in shadow mode or applied."""

    def exploration(index, episodes):
        return index / episodes  # ε of training episode x: x / E, to see it arrive

    shs = idle_shs(
        exploration=exploration,
        test_epsilon=0.25,
        learns_at_test=learns_at_test,
        shadow_training=shadow_training,
    )
    result = run_jit(shs, jax.random.key(0), params, HOME, TRAIN_EPISODES, TEST_EPISODES)
    log = jax.tree.map(np.asarray, result.log)
    phase, occupant, epsilon, learning, *seen, key_data, no_key, totals = log
    n_test = 2 * TEST_EPISODES
    np.testing.assert_array_equal(phase, [0] * TRAIN_EPISODES + [1] * n_test)
    plan = plan_protocol(shs, jax.random.key(0), 2, TRAIN_EPISODES, TEST_EPISODES)
    np.testing.assert_array_equal(occupant[:TRAIN_EPISODES], plan.train_occupants)
    np.testing.assert_array_equal(occupant[TRAIN_EPISODES:], plan.test_occupants)
    np.testing.assert_allclose(epsilon[:TRAIN_EPISODES], np.arange(TRAIN_EPISODES) / 5)
    np.testing.assert_array_equal(epsilon[TRAIN_EPISODES:], 0.25)
    np.testing.assert_array_equal(learning, [True] * TRAIN_EPISODES + [learns_at_test] * n_test)
    assert int(result.state) == TRAIN_EPISODES + learns_at_test * n_test
    # each episode's begin, act and observe see the state as the episodes before it left it
    before = np.r_[np.arange(TRAIN_EPISODES), TRAIN_EPISODES + learns_at_test * np.arange(n_test)]
    for count in seen:
        np.testing.assert_array_equal(count, before)
    # no random_learning: end_episode gets no key, learning or not
    assert no_key.all() and not key_data.any()
    assert (totals.shs_moves == 0).all() and (totals.shs_reward <= 0).all()


def test_run_episode_logs_an_int32_occupant_and_its_phase(params):
    """One episode run on its own, the occupant given as int8: the log holds it as int32 (as
    PlayedEpisode documents), the phase given, and a state left as it was (not learning)."""
    run = jax.jit(run_episode(idle_shs(), HOME, applied=True, learning=False, phase=1))
    state, log = run(jax.random.key(5), jnp.int32(7), params, np.int8(1), 0.5)
    phase, occupant, epsilon, learning, *seen, _, no_key, _ = log
    assert occupant.dtype == jnp.int32 and int(occupant) == 1
    assert phase.dtype == jnp.int32 and int(phase) == 1
    assert float(epsilon) == 0.5 and not bool(learning) and bool(no_key)
    assert int(state) == 7 and all(int(count) == 7 for count in seen)


@pytest.mark.parametrize("shadow_training", [True, False])
def test_protocol_splits_an_init_key_and_a_learning_key_only_for_learning_episodes(
    params, shadow_training
):
    """random_init and random_learning: ``init`` gets the plan's init key (here it starts the
    count at a randint of it, re-derived from the plan), each learning episode's key is split and
    the second half goes to ``end_episode`` (jax.random.split of the plan's episode key); test
    episodes that do not learn get None, also when they share a scan with the training ones."""

    def init(key):
        return jax.random.randint(key, (), 100, 200, jnp.int32)

    facts = {"random_init": True, "random_learning": True, "shadow_training": shadow_training}
    shs = idle_shs(**facts)._replace(init=init)
    result = run_jit(shs, jax.random.key(4), params, HOME, 3, 1)
    *_, key_data, no_key, _ = jax.tree.map(np.asarray, result.log)
    plan = plan_protocol(shs, jax.random.key(4), 2, 3, 1)
    assert int(result.state) == int(init(plan.init_key)) + 3  # 3 learning episodes
    expected = [jax.random.key_data(jax.random.split(key)[1]) for key in plan.train_keys]
    np.testing.assert_array_equal(key_data[:3], np.stack(expected))
    np.testing.assert_array_equal(no_key, [False] * 3 + [True] * 2)
    assert not key_data[3:].any()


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


def recording_shs(sees_home: bool) -> Shs:
    """An SHS that proposes incT at even steps and decH at odd ones, sure except at every third
    step, and records what it is handed: its trace per step is (key data of ``act``'s key, the
    state and what ``act`` saw, the Step ``observe`` got). With ``sees_home`` it is shown a
    HomeView and records its observation, home state and the occupants' PMV offsets."""
    proposals = jnp.array([INC_T, SHS_ACTIONS.index("decH")], jnp.int32)

    def act(key, state, t, seen, epsilon):
        if sees_home:
            seen = (seen.observation, seen.home_state, seen.home_params.pmv)
        proposal = Proposal(proposals[t % 2], t % 3 != 0)
        return (t, jax.random.key_data(key), state, seen), proposal

    def observe(state, episode, step):
        t, *handed = episode
        return t + 1, (*handed, step)

    return Shs(
        init=lambda key: jnp.int32(0),
        begin=lambda state: jnp.int32(0),
        act=act,
        observe=observe,
        end_episode=lambda key, state, episode, played, learning: (state, ()),
        sees_home=sees_home,
    )


@pytest.mark.parametrize("applied, sees_home", [(True, False), (False, False), (True, True)])
def test_play_episode_against_a_loop_over_the_home(params, applied, sees_home):
    """play_episode against a Python loop over the home's own reset and step with the same keys
    (split as documented: reset and steps, then act and home per step): what ``act`` is handed
    (its key, the state, the observation or the HomeView), the action taken (applied: only sure
    proposals, none once the occupant undid one; shadow: every proposal) and every field of each
    Step. The same float32 computations in the same order: exact equality."""
    key, occupant = jax.random.key(8), 1
    play = jax.jit(play_episode(recording_shs(sees_home), HOME, applied))
    t_end, _, (key_data, state, seen, steps) = jax.tree.map(
        np.asarray, play(key, jnp.int32(3), params, occupant, 0.0)
    )
    assert int(t_end) == HOME.max_steps
    np.testing.assert_array_equal(state, 3)  # the state play was given, at every step

    env = make_home(dataclasses.replace(HOME, shs_applied=applied))
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    undo = {"incT": "decT", "decT": "incT", "incH": "decH", "decH": "incH"}
    key_reset, key_steps = jax.random.split(key)
    observation, home_state = reset(key_reset, params, occupant)
    overridden, want_keys, want_seen, want_steps = False, [], [], []
    for t, key_step in enumerate(jax.random.split(key_steps, HOME.max_steps)):
        key_act, key_env = jax.random.split(key_step)
        want_keys.append(jax.random.key_data(key_act))
        want_seen.append((observation, home_state, params.pmv) if sees_home else observation)
        proposal = INC_T if t % 2 == 0 else SHS_ACTIONS.index("decH")
        action = proposal if not applied or (t % 3 != 0 and not overridden) else SHS_NONE
        next_observation, home_state, shs_reward, done, record = step(
            key_env, home_state, jnp.int32(action), params
        )
        occupant_move = OCCUPANT_ACTIONS[int(record.occupant_action)]
        if action != SHS_NONE and occupant_move == undo[SHS_ACTIONS[action]]:
            overridden = True
        want_steps.append(
            (observation, jnp.int32(action), shs_reward, next_observation, done, record)
        )
        observation = next_observation
    np.testing.assert_array_equal(key_data, np.stack(want_keys))
    for got, want in [(seen, want_seen), (steps, want_steps)]:
        want = jax.tree.map(lambda *leaves: np.stack(leaves), *want)
        for got_leaf, want_leaf in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            np.testing.assert_array_equal(got_leaf, want_leaf)
    if applied:
        assert overridden  # the occupant undid a move: holding back was exercised
