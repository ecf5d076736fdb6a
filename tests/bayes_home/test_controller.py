"""Tests of the neural SHS (SPEC §7): acting step by step, configuration, the pool of stored
episodes, the applied SHS's gate and ``run_neural_shs`` end to end.

The rollouts use the briefly trained occupants a and b of ``tests/bayes_home/conftest.py`` in a
home whose timer is cut to 40 steps, and a run of 6 training and 2 test episodes per occupant: the
networks learn next to nothing, which the gate tests lean on (their Q-values differ by far less
than 1), so these tests check the plumbing and the rules, not how well the SHS does.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.baselines import LstmQNetwork, TransformerQNetwork
from bayes_home.baselines.controller import (
    MARGIN_BINS,
    EmbeddingPool,
    NeuralShsConfig,
    build_network,
    calibrated_press_probability,
    identify_episode,
    make_neural_shs,
    margin_bin,
    replayed_actions,
    run_neural_shs,
    settled_features,
    store_episode,
)
from bayes_home.config import HomeConfig
from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS, SHS_NONE
from bayes_home.shs import (
    PlayedEpisode,
    episode_totals,
    plan_protocol,
    play_episode,
    undoes_shs_action,
)
from inference.novelty import NoveltyDecision

HOME = HomeConfig(max_steps=40)  # short timer: fast episodes, still a few TH settings each
TRAIN_EPISODES = 6
TEST_EPISODES = 2  # per occupant
N_OCCUPANTS = 2
SEED = 0
SEQUENCE = 12  # steps of the synthetic feature sequences of the network tests
NETWORK_CLASSES = (LstmQNetwork, TransformerQNetwork)
# Stepping with a cache and reading the whole sequence are the same float32 arithmetic in a
# different order (one step's matrix products against the whole sequence's): a few ulps of
# values of order 1, so 1e-5 absolute.
STEP_ATOL = 1e-5


def run_config(network: str, **overrides) -> NeuralShsConfig:
    """The end-to-end runs' SHS: small pool and updates (fast); at test, random actions gated by
    a margin of 1 (act only if Q(a) − Q(none) ≥ 1) and presses seen at every step there (the
    earlier "gates" rule)."""
    settings = dict(
        network=network,
        acting="gates",
        capacity=3,  # 2 occupants + one spare slot
        batch_episodes=2,
        updates_per_episode=1,
        action_margin=1.0,
        press_share=1.0,
        test_epsilon=1.0,
    )
    return NeuralShsConfig(**(settings | overrides))


@functools.cache
def _applied_play(config: NeuralShsConfig):
    """jit(vmap) over (key, occupant) of an applied episode, compiled once per config."""
    shs = make_neural_shs(config, HOME, TRAIN_EPISODES)
    play = jax.vmap(play_episode(shs, HOME, applied=True), in_axes=(0, None, None, 0, None))
    return shs, jax.jit(play)


def applied_player(config: NeuralShsConfig, network, presses, calibration=None):
    """``play(keys, params, occupants, epsilon) -> (steps, features)``: applied episodes of the
    SHS with ``network``, the occupants' ``presses`` (3, nT, nH, 5) and, if given, the margin
    ``calibration`` (MARGIN_BINS, 2), vmapped over (key, occupant)."""
    shs, play = _applied_play(config)
    state = shs.init(jax.random.key(0))
    state = state._replace(
        train_state=state.train_state._replace(online=network), presses=jnp.asarray(presses)
    )
    if calibration is not None:
        state = state._replace(calibration=jnp.asarray(calibration, jnp.float32))

    def run(keys, params, occupants, epsilon):
        _, steps, (features, _, _) = play(keys, state, params, occupants, epsilon)
        return steps, features

    return run


def decoded_occupant_actions(settled) -> np.ndarray:
    """The occupant's action at each step, read back from the settled step features."""
    settled = np.asarray(settled)
    return np.rint(settled[..., 3] * (len(OCCUPANT_ACTIONS) - 1)).astype(np.int32)


def greedy_margin(network, features) -> tuple[np.ndarray, np.ndarray]:
    """The greedy action of each step and its Q-value margin over ``none``, (episodes, steps)."""
    q_values = np.asarray(jax.vmap(network)(features).q_values)
    greedy = q_values.argmax(-1)
    best = np.take_along_axis(q_values, greedy[..., None], -1)[..., 0]
    return greedy, best - q_values[..., SHS_NONE]


@pytest.fixture(scope="module")
def params(small_trained):
    return small_trained.params()


# ----------------------------------------------------------------------------------------------
# Networks: acting step by step


@pytest.fixture(scope="module")
def networks():
    """One default-sized network of each kind, seeded."""
    return {cls: cls(jax.random.key(11)) for cls in NETWORK_CLASSES}


@jax.jit
def stepped_q_values(network, features):
    """Q-values (S, 5) of ``network.step`` scanned over ``features`` from ``init_cache()``."""

    def step(cache, inputs):
        position, x = inputs
        return network.step(cache, position, x)

    positions = jnp.arange(features.shape[0])
    _, q_values = jax.lax.scan(step, network.init_cache(), (positions, features))
    return q_values


apply = jax.jit(lambda network, features, mask=None: network(features, mask))


@pytest.mark.parametrize("cls", NETWORK_CLASSES)
def test_stepping_gives_the_q_values_of_the_whole_sequence(networks, cls, rng):
    network = networks[cls]
    features = jnp.asarray(rng.normal(size=(SEQUENCE, 5)), jnp.float32)
    whole = np.asarray(apply(network, features).q_values)
    np.testing.assert_allclose(stepped_q_values(network, features), whole, atol=STEP_ATOL)
    assert np.abs(np.diff(whole, axis=0)).max() > 1e-3  # the steps differ: not a constant


@pytest.mark.parametrize("cls", NETWORK_CLASSES)
def test_embedding_is_the_last_step_embedding(networks, cls, rng):
    network = networks[cls]
    features = jnp.asarray(rng.normal(size=(SEQUENCE, 5)), jnp.float32)
    out = apply(network, features)
    np.testing.assert_array_equal(out.step_embeddings[-1], out.embedding)  # the same array
    mask = jnp.arange(SEQUENCE) < SEQUENCE - 3
    masked = apply(network, features, mask)
    np.testing.assert_array_equal(masked.step_embeddings[SEQUENCE - 4], masked.embedding)


def test_lstm_step_embeddings_repeat_over_masked_steps(networks, rng):
    network = networks[LstmQNetwork]
    features = jnp.asarray(rng.normal(size=(SEQUENCE, 5)), jnp.float32)
    mask = np.array([False, True, True, False, False, True, False, True, True, True, False, False])
    steps = np.asarray(apply(network, features, jnp.asarray(mask)).step_embeddings)
    assert not steps[0].any()  # nothing kept yet: the initial state, zeros
    for t in range(1, SEQUENCE):
        if mask[t]:
            assert np.abs(steps[t] - steps[t - 1]).max() > 1e-3, t  # a kept step moves the state
        else:
            np.testing.assert_array_equal(steps[t], steps[t - 1], err_msg=str(t))


# ----------------------------------------------------------------------------------------------
# Configuration


@pytest.mark.parametrize(
    "name, value",
    [
        ("network", "gru"),
        ("alpha", 0.0),
        ("alpha", 1.5),
        ("capacity", 0),
        ("capacity", 2.0),
        ("batch_episodes", 0),
        ("updates_per_episode", 0),
        ("embedding_samples", "x"),
        ("action_margin", 1.5),
        ("press_share", -0.1),
        ("test_epsilon", -0.1),
        ("acting", "always"),
        ("press_saving", -1.0),
        ("wrong_move_cost", float("inf")),
        ("calibration_memory", 0.5),
        ("learn_held_back", "yes"),  # a flag is true or false, not a truthy string
        ("shadow_training", 1),
        ("batch_episodes", "8"),
    ],
)
def test_config_errors_name_the_field_and_value(name, value):
    with pytest.raises(ValueError) as error:
        NeuralShsConfig(**{name: value})
    assert f"neural.{name} = {value!r} is not allowed" in str(error.value)


def test_significance_is_the_papers_unless_set():
    assert NeuralShsConfig(network="lstm").significance == 0.18  # paper, SPEC §7
    assert NeuralShsConfig(network="transformer").significance == 0.11
    for network in ("lstm", "transformer"):
        assert NeuralShsConfig(network=network, alpha=0.05).significance == 0.05


@pytest.mark.parametrize("train_episodes, test_episodes", [(0, 2), (6, 0)])
def test_run_rejects_empty_phases(params, train_episodes, test_episodes):
    with pytest.raises(ValueError, match=f"train_episodes = {train_episodes}"):
        run_neural_shs(
            jax.random.key(SEED), params, HOME, run_config("lstm"), train_episodes, test_episodes
        )


# ----------------------------------------------------------------------------------------------
# The pool update


POOL_STEPS = 4


def stored_pool(active) -> EmbeddingPool:
    """A pool of 3 slots whose stored episodes are distinct numbers, ``active`` as given."""
    features = np.arange(3 * POOL_STEPS * 5, dtype=np.float32).reshape(3, POOL_STEPS, 5)
    valid = np.array([[1, 1, 0, 0], [1, 0, 1, 0], [0, 1, 1, 1]], bool)
    return EmbeddingPool(jnp.asarray(features), jnp.asarray(valid), jnp.asarray(active, bool))


@pytest.mark.parametrize(
    "active, is_new, closest, entry",
    [
        ([True, True, False], True, 1, 2),  # new, a free slot: the first free one
        ([False, True, False], True, 1, 0),  # ... the first, not the last, free slot
        ([True, True, True], True, 1, 1),  # new, full pool: over the closest
        ([True, True, False], False, 0, 0),  # known: its entry's latest episode
    ],
)
def test_pool_update(active, is_new, closest, entry):
    pool = stored_pool(active)
    settled = jnp.full((POOL_STEPS, 5), -1.0)
    valid = jnp.array([True, False, False, True])
    decision = NoveltyDecision(jnp.bool_(is_new), jnp.float32(2.0), jnp.int32(closest))
    updated, updated_entry = store_episode(pool, decision, settled, valid)
    assert int(updated_entry) == entry
    others = np.arange(3) != entry
    np.testing.assert_array_equal(updated.features[entry], settled)
    np.testing.assert_array_equal(updated.valid[entry], valid)
    np.testing.assert_array_equal(updated.features[others], pool.features[others])
    np.testing.assert_array_equal(updated.valid[others], pool.valid[others])
    np.testing.assert_array_equal(updated.active, np.asarray(active) | (np.arange(3) == entry))


# ----------------------------------------------------------------------------------------------
# run_neural_shs end to end


run_jit = jax.jit(run_neural_shs, static_argnums=(2, 3, 4, 5))


@pytest.fixture(scope="module", params=["lstm", "transformer"])
def run(request, params):
    """(config, result, numpy log) of one seeded tiny run of each network."""
    config = run_config(request.param)
    result = run_jit(jax.random.key(SEED), params, HOME, config, TRAIN_EPISODES, TEST_EPISODES)
    return config, result, jax.tree.map(np.asarray, result.log)


@pytest.fixture(scope="module")
def replayed(run, params):
    """The test phase played again outside ``run_neural_shs`` (the protocol's plan) with the
    final network, pool and press counts: (occupants, steps, features, totals, decisions)."""
    config, result, _ = run
    shs = make_neural_shs(config, HOME, TRAIN_EPISODES)
    plan = plan_protocol(shs, jax.random.key(SEED), N_OCCUPANTS, TRAIN_EPISODES, TEST_EPISODES)
    network = result.state.train_state.online
    play = applied_player(config, network, result.state.presses)
    steps, features = play(plan.test_keys, params, plan.test_occupants, config.test_epsilon)
    record = steps.record

    @jax.jit
    def identify(record):
        settled = jax.vmap(lambda r: settled_features(HOME, r))(record)
        valid = record.valid & record.active
        decide = jax.vmap(lambda f, v: identify_episode(config, network, result.state.pool, f, v))
        return decide(settled, valid)

    totals = jax.tree.map(np.asarray, jax.vmap(episode_totals)(record))
    occupants = np.asarray(plan.test_occupants)
    return occupants, steps, features, totals, identify(record)


def test_log_shapes_and_phases(run):
    _, _, log = run
    n_episodes = TRAIN_EPISODES + N_OCCUPANTS * TEST_EPISODES
    for name, value in log._asdict().items():
        assert value.shape == (n_episodes,), name
    np.testing.assert_array_equal(
        log.phase, [0] * TRAIN_EPISODES + [1] * (n_episodes - TRAIN_EPISODES)
    )
    testing = log.phase == 1
    np.testing.assert_array_equal(np.bincount(log.occupant[testing]), [TEST_EPISODES] * 2)
    assert set(log.occupant[~testing]) <= {0, 1}


def test_losses_train_only(run):
    _, _, log = run
    training = log.phase == 0
    assert np.isfinite(log.loss[training]).all() and (log.loss[training] >= 0).all()
    assert np.isnan(log.loss[~training]).all()  # the test phase does not learn


def test_episode_totals_are_counts(run):
    _, _, log = run
    assert (log.th_steps >= 0).all() and (log.th_steps <= HOME.max_steps).all()
    assert (log.shs_moves >= 0).all() and (log.shs_moves <= HOME.max_steps).all()
    assert (log.shs_reward <= 0).all()  # SHS rewards are ≤ 0 (SPEC §4)
    assert log.shs_moves[0] > 0  # ε = 1 in the first training episode: moves scored (shadow)


def test_training_fills_the_pool_by_the_rule(run):
    config, result, log = run
    assert log.declared_new[0] and log.updated_entry[0] == 0  # an empty pool: new, slot 0
    assert log.novelty_score[0] == pytest.approx(30.0)  # no p-value: the 1e-30 floor
    in_use = []  # entries filled so far, in order
    for k in range(TRAIN_EPISODES):
        expected_identified = -1 if log.declared_new[k] else log.closest[k]
        assert log.identified[k] == expected_identified, k
        if log.declared_new[k] and len(in_use) < config.capacity:
            expected_entry = len(in_use)  # slots fill in order: the first free one is next
        else:
            assert log.closest[k] in in_use, k  # matched or overwritten: a known entry
            expected_entry = log.closest[k]
        assert log.updated_entry[k] == expected_entry, k
        in_use = in_use if expected_entry in in_use else [*in_use, expected_entry]
    active = np.asarray(result.state.pool.active)
    np.testing.assert_array_equal(np.flatnonzero(active), sorted(in_use))


def test_test_phase_identifies_among_the_trained_entries(run):
    _, result, log = run
    testing = log.phase == 1
    known = set(np.flatnonzero(np.asarray(result.state.pool.active)))
    assert set(log.identified[testing]) <= known | {-1}
    assert set(log.closest[testing]) <= known
    assert np.all(log.updated_entry[testing] == -1)  # the pool is frozen at test


def test_test_phase_uses_the_final_network_and_an_unchanged_pool(run, replayed):
    _, _, log = run
    order, _, _, totals, decisions = replayed
    testing = log.phase == 1
    np.testing.assert_array_equal(log.occupant[testing], order)
    occupant_reward, th_steps, shs_reward, shs_moves = totals
    np.testing.assert_array_equal(log.th_steps[testing], th_steps)
    np.testing.assert_array_equal(log.occupant_reward[testing], occupant_reward)
    np.testing.assert_array_equal(log.shs_moves[testing], shs_moves)
    # every test episode against the pool as training left it: had an earlier test episode been
    # stored, the later decisions would differ
    np.testing.assert_array_equal(log.declared_new[testing], np.asarray(decisions.is_new))
    np.testing.assert_array_equal(log.closest[testing], np.asarray(decisions.closest))
    # the same float32 KS arithmetic in a differently batched program: a few ulps of −log10 p
    np.testing.assert_allclose(log.novelty_score[testing], decisions.score, atol=1e-5)


def test_margin_one_never_acts_on_small_q_margins(run, replayed):
    config, result, log = run
    assert config.action_margin == 1.0 and config.test_epsilon == 1.0  # random actions, gated
    _, steps, features, _, _ = replayed
    q_values = np.asarray(jax.vmap(result.state.train_state.online)(features).q_values)
    margins = q_values - q_values[..., SHS_NONE : SHS_NONE + 1]
    assert margins[np.asarray(steps.record.active)].max() < 1.0  # precondition: barely trained
    np.testing.assert_array_equal(log.shs_moves[log.phase == 1], 0)


def test_vmap_over_keys_equals_separate_calls(params):
    config = run_config("lstm")

    def seeded(key):
        return run_neural_shs(key, params, HOME, config, TRAIN_EPISODES, TEST_EPISODES)

    keys = jax.random.split(jax.random.key(SEED + 1), 2)
    together = jax.tree.map(np.asarray, jax.jit(jax.vmap(seeded))(keys).log)
    for i in range(2):
        alone = run_jit(keys[i], params, HOME, config, TRAIN_EPISODES, TEST_EPISODES).log
        for name, value in alone._asdict().items():
            batched, value = getattr(together, name)[i], np.asarray(value)
            assert batched.shape == value.shape, name
            if np.issubdtype(value.dtype, np.floating):
                # batched kernels may reorder float32 sums: a few ulps of values of order 1-40
                np.testing.assert_allclose(batched, value, atol=1e-4, err_msg=name)
            else:
                np.testing.assert_array_equal(batched, value, err_msg=name)
    assert not np.allclose(together.loss[0][:TRAIN_EPISODES], together.loss[1][:TRAIN_EPISODES])


# ----------------------------------------------------------------------------------------------
# The applied SHS: the margin and press-share gates, yielding to the occupant


GATE_MARGIN = 0.1  # splits a fresh Transformer's margins (0-0.5)
GATE_KEYS = 4  # episodes per gate check


def no_presses():
    """Press counts of a controller that has seen nothing: (3, nT, nH, 5) zeros."""
    grid = HOME.grid
    return np.zeros((3, grid.n_temperatures, grid.n_humidities, len(SHS_ACTIONS)), np.float32)


def test_applied_shs_acts_only_when_the_q_margin_clears_the_threshold(params):
    config = NeuralShsConfig(
        network="transformer",
        acting="gates",
        action_margin=GATE_MARGIN,
        yield_on_override=False,
        press_share=0.0,  # the Q-margin alone
    )
    network = build_network(config, jax.random.key(5))
    occupants = jnp.arange(GATE_KEYS) % N_OCCUPANTS
    keys = jax.random.split(jax.random.key(SEED + 2), GATE_KEYS)
    steps, features = applied_player(config, network, no_presses())(keys, params, occupants, 0.0)
    active, actions = np.asarray(steps.record.active), np.asarray(steps.action)
    greedy, margin = greedy_margin(network, features)
    # no margin so close to the threshold that float32 stepping could fall on the other side
    assert (np.abs(margin - GATE_MARGIN)[active] > 10 * STEP_ATOL).all()
    expected = np.where(margin >= GATE_MARGIN, greedy, SHS_NONE)  # greedy (ε = 0), gated
    np.testing.assert_array_equal(actions[active], expected[active])
    proposed = active & (greedy != SHS_NONE)
    assert (margin[proposed] >= GATE_MARGIN).any() and (margin[proposed] < GATE_MARGIN).any()
    np.testing.assert_array_equal(np.asarray(steps.record.shs_action), actions)


def test_applied_shs_yields_once_the_occupant_undoes_a_move(params):
    config = NeuralShsConfig(network="lstm", acting="gates", action_margin=-1.0, press_share=0.0)
    network = build_network(config, jax.random.key(6))
    occupants = jnp.arange(GATE_KEYS) % N_OCCUPANTS
    keys = jax.random.split(jax.random.key(SEED + 3), GATE_KEYS)
    steps, _ = applied_player(config, network, no_presses())(keys, params, occupants, 1.0)
    record = steps.record
    active, actions = np.asarray(record.active), np.asarray(steps.action)
    # the settled features carry what the occupant did, never the SHS's action
    settled = np.asarray(jax.vmap(lambda r: settled_features(HOME, r))(record))
    np.testing.assert_array_equal(settled[..., 4][active], 1.0)  # `none`, scaled
    occupant_action = decoded_occupant_actions(settled)
    np.testing.assert_array_equal(
        occupant_action[active], np.asarray(record.occupant_action)[active]
    )
    assert ((actions != SHS_NONE) & active).sum() > 0  # random actions (ε = 1) through open gates
    undone = np.asarray(undoes_shs_action(actions, occupant_action)) & active
    assert undone.any()  # the occupant did undo a move somewhere
    for episode in np.flatnonzero(undone.any(1)):
        after = np.arange(HOME.max_steps) > np.argmax(undone[episode])
        assert (actions[episode][after & active[episode]] == SHS_NONE).all(), episode


# The gate tests' Transformer whose press-share rule lets no move through without recorded presses
NO_EVIDENCE = NeuralShsConfig(
    network="transformer", acting="gates", action_margin=GATE_MARGIN, press_share=0.55
)


def test_applied_shs_needs_evidence_of_the_press_where_it_acts(params):
    # The margin test's setting, where the Q-margin alone lets moves through: without any
    # recorded press at a state, the press-share rule lets none through.
    config = NO_EVIDENCE
    network = build_network(config, jax.random.key(5))
    occupants = jnp.arange(GATE_KEYS) % N_OCCUPANTS
    keys = jax.random.split(jax.random.key(SEED + 2), GATE_KEYS)
    steps, _ = applied_player(config, network, no_presses())(keys, params, occupants, 0.0)
    assert (np.asarray(steps.action) == SHS_NONE).all()
    # Every button pressed equally often everywhere: no share reaches 0.55 either.
    steps, _ = applied_player(config, network, no_presses() + 1.0)(keys, params, occupants, 0.0)
    assert (np.asarray(steps.action) == SHS_NONE).all()


def test_trained_applied_the_memory_keeps_held_back_proposals_scored_unapplied(params):
    """Trained applied with every move held back (no recorded press passes the press-share rule),
    the SHS takes ``none`` at every step; the replay memory keeps each real step's proposal
    instead, scored as in shadow mode: 0 where the occupant pressed that button (or set no TH,
    for a proposed ``none``), else −1, recomputed here from the actions' names. With
    ``learn_held_back`` False it keeps what was taken (checked at a training episode's end too)."""
    shs, play = _applied_play(NO_EVIDENCE)  # the episodes played applied, as trained applied
    state = shs.init(jax.random.key(5))
    occupants = jnp.arange(GATE_KEYS) % N_OCCUPANTS
    keys = jax.random.split(jax.random.key(SEED + 4), GATE_KEYS)
    episodes, steps, traces = play(keys, state, params, occupants, 1.0)  # random proposals
    record = jax.tree.map(np.asarray, steps.record)
    proposals = traces[1]  # the traces are (features, proposal, margin) per step
    proposal = np.asarray(proposals)
    assert (np.asarray(steps.action) == SHS_NONE).all()
    pressed = np.array([[OCCUPANT_ACTIONS[a] for a in row] for row in record.occupant_action])
    proposed = np.array([[SHS_ACTIONS[a] for a in row] for row in proposal])
    unset = np.isin(pressed, ("continue", "leave"))
    matched = (pressed == proposed) | ((proposed == "none") & unset)
    real = record.active
    buttons = real & (proposed != "none")
    assert (buttons & matched).any() and (buttons & ~matched).any()

    actions, rewards = jax.vmap(lambda s, p: replayed_actions(s, p, True))(steps, proposals)
    np.testing.assert_array_equal(np.asarray(actions), np.where(real, proposal, SHS_NONE))
    np.testing.assert_array_equal(np.asarray(rewards), np.where(real & ~matched, -1.0, 0.0))
    taken = jax.vmap(lambda s, p: replayed_actions(s, p, False))(steps, proposals)
    for kept, lived in zip(taken, (steps.action, steps.shs_reward), strict=True):
        np.testing.assert_array_equal(np.asarray(kept), np.asarray(lived))

    # what a training episode's end stores in the memory, for the first episode
    episode, first_steps, first_traces = jax.tree.map(
        lambda leaf: leaf[0], (episodes, steps, traces)
    )
    played = PlayedEpisode(jnp.int32(0), occupants[0], first_steps, first_traces)

    def stored(controller):
        """The first memory slot after ``controller``'s training end of that episode."""
        end = jax.jit(lambda *args: controller.end_episode(*args, True))
        after, _ = end(jax.random.key(SEED), state, episode, played)
        return np.asarray(after.memory.actions[0]), np.asarray(after.memory.rewards[0])

    for kept, expected in zip(stored(shs), (actions[0], rewards[0]), strict=True):
        np.testing.assert_array_equal(kept, np.asarray(expected))
    taken_only, _ = _applied_play(dataclasses.replace(NO_EVIDENCE, learn_held_back=False))
    lived = (first_steps.action, first_steps.shs_reward)
    for kept, expected in zip(stored(taken_only), lived, strict=True):
        np.testing.assert_array_equal(kept, np.asarray(expected))


def test_margin_bins_and_calibrated_probability_by_hand():
    margins = jnp.array([-5.0, -1.0, -0.95, 0.0, 0.349, 1.99, 2.0, 7.0])
    np.testing.assert_array_equal(margin_bin(margins), [0, 0, 0, 10, 13, 29, 29, 29])
    calibration = np.zeros((MARGIN_BINS, 2), np.float32)
    calibration[13] = (6.0, 8.0)  # 6 of 8 proposals with a margin in [0.3, 0.4) were pressed
    got = calibrated_press_probability(jnp.asarray(calibration), jnp.array([0.35, 0.05]))
    np.testing.assert_allclose(got, [6.5 / 9.0, 0.5], rtol=1e-6)  # a bin never seen: 1/2


def test_expected_gain_applies_the_moves_its_calibration_says_pay(params):
    """A hand-set calibration (bins of margins ≥ 0.3 pressed 9 times of 10, the others 1 of 10):
    every applied step's action is the greedy one where its bin's probability > 1/2, else
    ``none`` (recomputed from the network's Q-values outside the SHS)."""
    config = NeuralShsConfig(network="transformer", yield_on_override=False)
    network = build_network(config, jax.random.key(5))
    calibration = np.tile(np.float32([1.0, 10.0]), (MARGIN_BINS, 1))
    calibration[13:] = (9.0, 10.0)  # bins from margin 0.3 up
    occupants = jnp.arange(GATE_KEYS) % N_OCCUPANTS
    keys = jax.random.split(jax.random.key(SEED + 2), GATE_KEYS)
    play = applied_player(config, network, no_presses(), calibration)
    steps, features = play(keys, params, occupants, 0.0)
    active, actions = np.asarray(steps.record.active), np.asarray(steps.action)
    greedy, margin = greedy_margin(network, features)
    proposed = active & (greedy != SHS_NONE)
    # no margin so close to the edge at 0.3 that float32 stepping could fall on its other side
    assert (np.abs(margin - 0.3)[proposed] > 10 * STEP_ATOL).all()
    bins = np.clip(np.floor((margin + 1.0) / 0.1), 0, MARGIN_BINS - 1).astype(int)
    probability = (calibration[bins, 0] + 0.5) / (calibration[bins, 1] + 1.0)
    expected = np.where(probability > 0.5, greedy, SHS_NONE)
    np.testing.assert_array_equal(actions[active], expected[active])
    assert (probability[proposed] > 0.5).any() and (probability[proposed] < 0.5).any()


def test_calibration_counts_the_training_proposals_the_occupant_matched(run):
    """The final calibration holds at most one count per real training step, and matches only
    where the occupant pressed a button."""
    config, result, log = run
    calibration = np.asarray(result.state.calibration)
    training = log.phase == 0
    # matches and tries decay by the same float32 factor: their order holds to a few ulps of ≤ 50
    assert (calibration[:, 0] <= calibration[:, 1] + 1e-5).all() and calibration.min() >= 0
    assert 0 < calibration[:, 1].sum() <= HOME.max_steps * training.sum()
    assert calibration[:, 0].sum() <= log.th_steps[training].sum()


def test_press_counts_record_what_the_occupant_pressed(run):
    config, result, log = run
    presses = np.asarray(result.state.presses)
    training = log.phase == 0
    # one count per real training step: TH presses plus steps without one (`none`)
    assert presses.sum() > 0 and presses.min() >= 0
    assert presses[..., :4].sum() == log.th_steps[training].sum()
