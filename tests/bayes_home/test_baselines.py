"""Tests of the neural baselines' Q-networks and their deep Q-learning step (SPEC §7)."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.baselines import (
    FEATURES,
    PAPER_LSTM_PARAMETERS,
    PAPER_TRANSFORMER_PARAMETERS,
    Batch,
    LstmQNetwork,
    QLearningConfig,
    QOutput,
    TransformerQNetwork,
    encode_step,
    epsilon_greedy,
    exploration_rate,
    init_train_state,
    parameter_count,
    td_loss,
    train_step,
)
from bayes_home.config import GridConfig

NETWORKS = (LstmQNetwork, TransformerQNetwork)
SEQUENCE = 12  # steps of the test sequences: short keeps compilation and runs fast
apply = jax.jit(lambda network, features, mask=None: network(features, mask))
apply_batch = jax.jit(lambda network, features: jax.vmap(network)(features))


@pytest.fixture(scope="module")
def networks():
    """One default-sized network of each kind, seeded."""
    return {cls: cls(jax.random.key(7)) for cls in NETWORKS}


def random_batch(rng, batch=3, steps=SEQUENCE) -> Batch:
    """Random episodes: each ends (done) at a random step, the steps after it are padding."""
    lengths = rng.integers(steps // 2, steps + 1, batch)
    positions = np.arange(steps)[None, :]
    return Batch(
        features=jnp.asarray(rng.normal(size=(batch, steps, len(FEATURES))), jnp.float32),
        actions=jnp.asarray(rng.integers(0, 5, (batch, steps)), jnp.int32),
        rewards=-jnp.asarray(rng.random((batch, steps)) < 0.3, jnp.float32),
        mask=jnp.asarray(positions < lengths[:, None]),
        done=jnp.asarray(positions == lengths[:, None] - 1),
    )


# --- features ---------------------------------------------------------------------------------


def test_encode_step_scaling():
    grid = GridConfig()
    temperatures = np.arange(grid.temperature_min, grid.temperature_max + 0.5, 1.0)
    humidities = np.arange(grid.humidity_min, grid.humidity_max + 2.5, 5.0)
    features = encode_step(2, 17.0, 65.0, 3, 1)
    expected = [
        (17.0 - temperatures.mean()) / temperatures.std(),
        (65.0 - humidities.mean()) / humidities.std(),
        1.0,  # activity 2 of 0 … 2
        3 / 5,  # occupant action 3 of 0 … 5
        1 / 4,  # SHS action 1 of 0 … 4
    ]
    assert features.shape == (5,) and features.dtype == jnp.float32
    np.testing.assert_allclose(features, expected, rtol=1e-6)  # float32 rounding only
    assert encode_step(0, 22.0, 50.0, 0)[4] == 1.0  # no SHS action given: "none" (index 4)
    batched = encode_step(jnp.zeros((4, 7), jnp.int32), 20.0, 40.0, 1)
    assert batched.shape == (4, 7, 5)


# --- shapes, causality, embeddings ------------------------------------------------------------


@pytest.mark.parametrize("cls", NETWORKS)
def test_output_shapes(networks, cls, rng):
    network = networks[cls]
    width = 175 if cls is LstmQNetwork else 120
    features = jnp.asarray(rng.normal(size=(SEQUENCE, 5)), jnp.float32)
    out = apply(network, features)
    assert isinstance(out, QOutput)
    assert out.q_values.shape == (SEQUENCE, 5) and out.embedding.shape == (width,)
    batch = jnp.asarray(rng.normal(size=(4, SEQUENCE, 5)), jnp.float32)
    batched = apply_batch(network, batch)
    assert batched.q_values.shape == (4, SEQUENCE, 5) and batched.embedding.shape == (4, width)
    # vmap is only a batch: the second sequence alone gives the same numbers (float32 rounding)
    np.testing.assert_allclose(batched.q_values[1], apply(network, batch[1]).q_values, atol=1e-5)


def test_transformer_accepts_the_full_timer_and_no_more(networks):
    network = networks[TransformerQNetwork]
    assert apply(network, jnp.zeros((140, 5))).q_values.shape == (140, 5)
    with pytest.raises(AssertionError):
        network(jnp.zeros((141, 5)))


@pytest.mark.parametrize("cls", NETWORKS)
@pytest.mark.parametrize("cut", [0, 5])
def test_outputs_depend_only_on_the_past(networks, cls, cut, rng):
    network = networks[cls]
    features = jnp.asarray(rng.normal(size=(SEQUENCE, 5)), jnp.float32)
    changed = features.at[cut + 1 :].set(jnp.asarray(rng.normal(size=(SEQUENCE - cut - 1, 5))))
    before, after = apply(network, features).q_values, apply(network, changed).q_values
    # steps ≤ cut see the same inputs: equal up to float32 rounding of different XLA fusions
    np.testing.assert_allclose(before[: cut + 1], after[: cut + 1], atol=1e-5)
    assert np.abs(before[cut + 1 :] - after[cut + 1 :]).max() > 1e-3  # the future did change


def test_lstm_embedding_is_the_last_hidden_state(networks, rng):
    network = networks[LstmQNetwork]
    features = jnp.asarray(rng.normal(size=(SEQUENCE, 5)), jnp.float32)
    # reference: the cell stepped by hand over the ReLU'd kernel-1 convolution (a per-step affine)
    weight, bias = network.conv.weight[:, :, 0], network.conv.bias[:, 0]
    hidden = cell = jnp.zeros(175)
    for x_t in features:
        hidden, cell = network.cell(jax.nn.relu(weight @ x_t + bias), (hidden, cell))
    out = apply(network, features)
    np.testing.assert_allclose(out.embedding, hidden, atol=1e-5)  # float32, scan vs loop
    expected_q = network.head.weight @ jnp.tanh(hidden) + network.head.bias
    np.testing.assert_allclose(out.q_values[-1], expected_q, atol=1e-5)


def test_lstm_mask_skips_steps(networks, rng):
    network = networks[LstmQNetwork]
    features = jnp.asarray(rng.normal(size=(SEQUENCE, 5)), jnp.float32)
    mask = jnp.asarray(rng.random(SEQUENCE) < 0.6).at[0].set(True)
    masked = apply(network, features, mask).embedding
    compressed = apply(network, features[np.asarray(mask)]).embedding
    np.testing.assert_allclose(masked, compressed, atol=1e-5)  # float32 rounding only
    assert np.abs(masked - apply(network, features).embedding).max() > 1e-3


def test_transformer_embedding_is_the_output_at_the_last_unmasked_step(networks, rng):
    network = networks[TransformerQNetwork]
    features = jnp.asarray(rng.normal(size=(SEQUENCE, 5)), jnp.float32)
    last = 6
    mask = jnp.arange(SEQUENCE) <= last
    # causal attention: the encoder output at step `last` is the one of the sequence cut there
    cut = apply(network, features[: last + 1]).embedding
    np.testing.assert_allclose(apply(network, features, mask).embedding, cut, atol=1e-5)
    assert np.abs(cut - apply(network, features).embedding).max() > 1e-3


def test_output_relu_option(rng):
    features = jnp.asarray(rng.normal(size=(SEQUENCE, 5)), jnp.float32)
    key = jax.random.key(3)
    for cls in NETWORKS:
        linear = apply(cls(key), features).q_values
        relu = apply(cls(key, output_relu=True), features).q_values
        assert (linear < 0).any()  # a linear output can be negative, as SHS Q-values are
        np.testing.assert_array_equal(relu, jnp.maximum(linear, 0.0))


# --- parameter counts -------------------------------------------------------------------------


def test_lstm_parameter_count_by_hand(networks):
    features, filters, hidden, actions = 5, 32, 175, 5
    conv = features * filters + filters  # kernel 1: a weight per (input, filter) and a bias
    lstm = 4 * hidden * (filters + hidden) + 4 * hidden  # 4 gates, input + recurrent + bias
    dense = hidden * actions + actions
    assert parameter_count(networks[LstmQNetwork]) == conv + lstm + dense == 146_672
    # 416 (0.28 %) more than the paper's 146,256
    assert abs(146_672 - PAPER_LSTM_PARAMETERS) / PAPER_LSTM_PARAMETERS < 0.003


def test_transformer_parameter_count_by_hand(networks):
    features, width, feedforward, steps, actions = 5, 120, 480, 140, 5
    input_layer = features * width + width
    positions = steps * width
    attention = 4 * (width * width + width)  # query, key, value and output projections
    norm = 2 * width  # scale and offset
    block = attention + norm + (width * feedforward + feedforward) + (feedforward * width + width)
    block += norm
    head = norm + width * actions + actions
    expected = input_layer + positions + block + head
    assert parameter_count(networks[TransformerQNetwork]) == expected == 192_725
    # 1,107 (0.57 %) fewer than the paper's 193,832
    assert abs(expected - PAPER_TRANSFORMER_PARAMETERS) / PAPER_TRANSFORMER_PARAMETERS < 0.006


def test_parameter_count_ignores_non_float_leaves():
    tree = {"weights": jnp.ones((3, 4)), "count": jnp.zeros((), jnp.int32), "name": "x"}
    assert parameter_count(tree) == 12


# --- TD loss ----------------------------------------------------------------------------------


class LookupQ(eqx.Module):
    """A 'network' whose Q-values are its input features times a scale: a lookup table."""

    scale: jax.Array

    def __call__(self, features, mask=None):
        return QOutput(self.scale * features, features[-1], features)


def test_td_loss_hand_computed(rng):
    batch = random_batch(rng, batch=2, steps=6)
    online, target, discount = LookupQ(jnp.array(1.0)), LookupQ(jnp.array(2.0)), 0.9
    q, q_target = np.asarray(batch.features), 2.0 * np.asarray(batch.features)
    mask, done = np.asarray(batch.mask), np.asarray(batch.done)
    total, count = 0.0, 0
    for b in range(2):
        for t in range(6):
            if not mask[b, t]:
                continue
            bootstrap = t + 1 < 6 and mask[b, t + 1] and not done[b, t]
            y = batch.rewards[b, t] + (discount * q_target[b, t + 1].max() if bootstrap else 0.0)
            total += (q[b, t, batch.actions[b, t]] - y) ** 2
            count += 1
    loss = td_loss(online, target, batch, discount)
    np.testing.assert_allclose(loss, total / count, rtol=1e-5)  # float32 sums


def test_td_loss_does_not_bootstrap_past_the_end():
    features = jnp.zeros((2, 3, 5)).at[..., 4].set(10.0)  # Q(·, none) = 10 everywhere
    batch = Batch(
        features=features,
        actions=jnp.full((2, 3), 4),
        rewards=jnp.zeros((2, 3)),
        mask=jnp.array([[True, True, False], [True, True, True]]),
        done=jnp.array([[False, False, False], [True, False, False]]),
    )
    model = LookupQ(jnp.array(1.0))
    # a bootstrapped step costs (10 − 0.5·10)² = 25, one without bootstrap (10 − 0)² = 100.
    # episode 0: step 0 bootstraps, step 1 is followed by padding, step 2 is padding (unscored);
    # episode 1: step 0 is done, step 1 bootstraps, step 2 is the last of the sequence.
    expected = (25.0 + 100.0 + 100.0 + 25.0 + 100.0) / 5
    np.testing.assert_allclose(td_loss(model, model, batch, 0.5), expected, rtol=1e-6)


def test_td_loss_gradient_flows_through_online_only(rng):
    batch = random_batch(rng)
    grad_online, grad_target = jax.grad(td_loss, argnums=(0, 1))(
        LookupQ(jnp.array(1.0)), LookupQ(jnp.array(2.0)), batch
    )
    assert grad_target.scale == 0.0 and grad_online.scale != 0.0


# --- training ---------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", NETWORKS)
def test_one_step_lowers_the_loss_and_overfits_a_tiny_batch(cls, rng):
    config = QLearningConfig()
    batch = random_batch(rng, batch=2, steps=8)
    state = init_train_state(jax.random.key(0), cls, config)
    before = td_loss(state.online, state.target, batch, config.discount)
    stepped, loss = train_step(state, batch, config)
    np.testing.assert_allclose(loss, before, rtol=1e-5)  # the returned loss is the one before
    assert td_loss(stepped.online, state.target, batch, config.discount) < before
    for _ in range(150):
        stepped, loss = train_step(stepped, batch, config)
    final = td_loss(stepped.online, stepped.target, batch, config.discount)
    # 151 Adam steps on 2 episodes: the networks memorise them; 2 % of the initial loss leaves
    # room for the target network's jumps at each sync
    assert final < 0.02 * before, (float(before), float(final))


def test_target_syncs_exactly_every_c_updates(rng):
    config = QLearningConfig(target_sync_period=7)
    batch = random_batch(rng)
    build = lambda key: LstmQNetwork(key, filters=4, hidden=8)  # noqa: E731 small: fast
    state = init_train_state(jax.random.key(1), build, config)

    def leaves(tree):
        return [np.asarray(leaf) for leaf in jax.tree.leaves(tree)]

    def identical(a, b):
        return all(np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b), strict=True))

    assert identical(state.target, state.online)
    synced = state.online  # the online network at the last sync (at first: the initial one)
    for update in range(1, 15):
        state, _ = train_step(state, batch, config)
        assert int(state.update_count) == update
        if update % 7:
            assert not identical(state.target, state.online), update
            assert identical(state.target, synced), update
        else:
            assert identical(state.target, state.online), update
            synced = state.online


def test_init_train_state_vmaps_over_seeds():
    build = lambda key: LstmQNetwork(key, filters=4, hidden=8)  # noqa: E731 small: fast
    states = jax.vmap(lambda key: init_train_state(key, build, QLearningConfig()))(
        jax.random.split(jax.random.key(2), 3)
    )
    weights = states.online.head.weight
    assert weights.shape == (3, 5, 8) and not np.array_equal(weights[0], weights[1])


# --- exploration ------------------------------------------------------------------------------


def test_epsilon_greedy_frequencies():
    q = jnp.array([0.0, -1.0, 2.0, -3.0, 1.0])
    keys = jax.random.split(jax.random.key(5), 20_000)
    greedy = jax.vmap(lambda key: epsilon_greedy(key, q, 0.0))(keys)
    assert (greedy == 2).all()
    actions = np.asarray(jax.vmap(lambda key: epsilon_greedy(key, q, 0.5))(keys))
    frequencies = np.bincount(actions, minlength=5) / actions.size
    expected = np.full(5, 0.1) + np.eye(5)[2] * 0.5  # half uniform, half the argmax
    # 20,000 draws: binomial sd ≤ 0.0035; 5 sd
    np.testing.assert_allclose(frequencies, expected, atol=0.018)


def test_exploration_rate_decays_to_the_floor():
    config = QLearningConfig()
    np.testing.assert_allclose(exploration_rate(config, 0, 175), 1.0)
    np.testing.assert_allclose(exploration_rate(config, 35, 175), np.exp(-1.0), rtol=1e-6)
    np.testing.assert_allclose(exploration_rate(config, 175, 175), max(0.005, np.exp(-5.0)))
    assert exploration_rate(dataclasses.replace(config, epsilon_decay=50.0), 175, 175) == 0.005


# --- validation -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("learning_rate", 0.0),
        ("learning_rate", float("nan")),
        ("discount", 1.5),
        ("target_sync_period", 0),
        ("target_sync_period", 2.5),
        ("epsilon_min", -0.1),
        ("epsilon_decay", -1.0),
    ],
)
def test_config_validation_names_field_and_value(field, value):
    with pytest.raises(ValueError, match=rf"q_learning\.{field} = {value!r} is not allowed"):
        QLearningConfig(**{field: value})


def test_config_defaults_are_the_papers():
    config = QLearningConfig()
    assert (config.learning_rate, config.discount, config.target_sync_period) == (0.0013, 0.98, 7)
    assert config.epsilon_min == 0.005


@pytest.mark.parametrize(
    ("cls", "field", "value", "allowed"),
    [
        (LstmQNetwork, "hidden", 0, "a positive integer"),
        (LstmQNetwork, "filters", 2.0, "a positive integer"),
        (TransformerQNetwork, "width", 100, "a multiple of heads = 3"),
        (TransformerQNetwork, "max_length", -1, "a positive integer"),
    ],
)
def test_network_validation_names_field_and_value(cls, field, value, allowed):
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.{field} = {value!r} .*{allowed}"):
        cls(jax.random.key(0), **{field: value})
