"""The neural baselines' Q-networks (SPEC §7): a DRQN (Conv1D → LSTM) and a causal Transformer.

Both read a sequence of per-step features (``encode_step``, 5 numbers a step, never the occupant's
identity) and return, for every step, the Q-values of the 5 SHS actions, plus an embedding of the
sequence (used later to identify the occupant). Both are equinox modules whose leaves are all
arrays, so they pass through ``jax.jit``/``jax.vmap`` and optax as plain pytrees; a batch of
sequences is ``jax.vmap(network)(features)``.

An optional boolean ``mask`` (S,) marks the steps that count. The LSTM skips masked steps (its state
carries over unchanged, so the embedding equals that of the sequence with those steps removed);
the Transformer lets no step attend to a masked one (each step always sees itself). The embedding
is taken at the last unmasked step (step 0 when none is).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from bayes_home.config import N_ACTIVITIES, GridConfig
from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS, SHS_NONE

__all__ = [
    "FEATURES",
    "MAX_SEQUENCE_LENGTH",
    "PAPER_LSTM_PARAMETERS",
    "PAPER_TRANSFORMER_PARAMETERS",
    "LstmQNetwork",
    "QOutput",
    "TransformerQNetwork",
    "encode_step",
    "parameter_count",
]

# The 5 features of a step, in order (SPEC §7: T, H, activity and the occupant's action among them).
FEATURES = ("temperature", "humidity", "activity", "occupant_action", "shs_action")
N_FEATURES = len(FEATURES)
N_SHS_ACTIONS = len(SHS_ACTIONS)
MAX_SEQUENCE_LENGTH = 140  # SPEC §1: the episode timer (steps); the Transformer's positions.
PAPER_LSTM_PARAMETERS = 146_256  # SPEC §7 / paper Section 4: the LSTM baseline's count.
PAPER_TRANSFORMER_PARAMETERS = 193_832  # SPEC §7 / paper Section 4: the Transformer's count.
LSTM_CONV_FILTERS = 32  # SPEC §7: Conv1D(32 filters, kernel 1, stride 1, ReLU).
LSTM_HIDDEN = 175  # SPEC §7: LSTM(175).
TRANSFORMER_HEADS = 3  # SPEC §7: 3 attention heads.
# [choice] width 120 (40 per head) and feed-forward 480 (4 × width, the usual ratio) put the
# parameter count at 192,725, 0.57 % below the paper's 193,832.
TRANSFORMER_WIDTH = 120
TRANSFORMER_FEEDFORWARD = 480


def _grid_moments(low: float, high: float, step: float) -> tuple[float, float]:
    """Mean and standard deviation of the evenly spaced grid low, low + step, …, high."""
    levels = int(round((high - low) / step)) + 1
    return (low + high) / 2, step * math.sqrt((levels**2 - 1) / 12)


def encode_step(
    activity,
    temperature,
    humidity,
    occupant_action,
    shs_action=SHS_NONE,
    grid: GridConfig | None = None,
) -> jax.Array:
    """The (5,) float32 features of one step, in the order of ``FEATURES``.

    ``temperature`` (°C) and ``humidity`` (%RH) are standardised by the mean and standard
    deviation of the home's grid (uniform over its levels), so they span about ±1.6;
    ``activity`` (0 … 2), ``occupant_action`` (index into ``OCCUPANT_ACTIONS``) and ``shs_action``
    (index into ``SHS_ACTIONS``, ``none`` when omitted) are divided by their largest index, so
    they lie in [0, 1]. Which step's actions to pass (e.g. the previous ones, known before the SHS
    acts) is the caller's choice. Works elementwise, so arrays of steps give (..., 5).
    """
    grid = GridConfig() if grid is None else grid
    temperature_mean, temperature_sd = _grid_moments(
        grid.temperature_min, grid.temperature_max, grid.temperature_step
    )
    humidity_mean, humidity_sd = _grid_moments(
        grid.humidity_min, grid.humidity_max, grid.humidity_step
    )
    features = (
        (jnp.asarray(temperature, jnp.float32) - temperature_mean) / temperature_sd,
        (jnp.asarray(humidity, jnp.float32) - humidity_mean) / humidity_sd,
        jnp.asarray(activity, jnp.float32) / (N_ACTIVITIES - 1),
        jnp.asarray(occupant_action, jnp.float32) / (len(OCCUPANT_ACTIONS) - 1),
        jnp.asarray(shs_action, jnp.float32) / (N_SHS_ACTIONS - 1),
    )
    return jnp.stack(jnp.broadcast_arrays(*features), axis=-1).astype(jnp.float32)


class QOutput(NamedTuple):
    """What a Q-network returns for one sequence of S steps."""

    q_values: jax.Array  # (S, 5), Q of each SHS action at each step
    embedding: jax.Array  # (E,), the sequence's embedding at its last unmasked step
    step_embeddings: jax.Array  # (S, E), the embedding after each step (LSTM: masked steps repeat)


def _check_positive(owner: str, name: str, value) -> None:
    if not (isinstance(value, int) and value > 0):
        raise ValueError(f"{owner}.{name} = {value!r} is not allowed: a positive integer")


def _last_index(mask: jax.Array) -> jax.Array:
    """Index of the last True of a (S,) mask; 0 when there is none."""
    positions = jnp.arange(mask.shape[0])
    return jnp.max(jnp.where(mask, positions, 0))


def _q_values(head: eqx.nn.Linear, hidden: jax.Array, output_relu: bool) -> jax.Array:
    """Q-values (5,) of one step from its (hidden,) features; the paper's ReLU optional."""
    q_values = head(hidden)
    return jax.nn.relu(q_values) if output_relu else q_values


class LstmQNetwork(eqx.Module):
    """DRQN: Conv1D(32, kernel 1, ReLU) → LSTM(175) → tanh → Dense(5) per step (SPEC §7).

    The embedding is the LSTM's hidden state h (175,) after the last unmasked step. The paper's
    ReLU on the Q-values is ``output_relu=True``; the default is linear, as SHS rewards are ≤ 0.
    """

    conv: eqx.nn.Conv1d
    cell: eqx.nn.LSTMCell
    head: eqx.nn.Linear
    output_relu: bool = eqx.field(static=True)

    def __init__(
        self,
        key: jax.Array,
        *,
        filters: int = LSTM_CONV_FILTERS,
        hidden: int = LSTM_HIDDEN,
        output_relu: bool = False,
    ):
        _check_positive("LstmQNetwork", "filters", filters)
        _check_positive("LstmQNetwork", "hidden", hidden)
        key_conv, key_cell, key_head = jax.random.split(key, 3)
        self.conv = eqx.nn.Conv1d(N_FEATURES, filters, kernel_size=1, stride=1, key=key_conv)
        self.cell = eqx.nn.LSTMCell(filters, hidden, key=key_cell)
        self.head = eqx.nn.Linear(hidden, N_SHS_ACTIONS, key=key_head)
        self.output_relu = output_relu

    def __call__(self, features: jax.Array, mask: jax.Array | None = None) -> QOutput:
        """Q-values (S, 5) and the last hidden state (175,) of a (S, 5) feature sequence."""
        assert features.shape[-1] == N_FEATURES, features.shape
        mask = jnp.ones(features.shape[0], bool) if mask is None else mask
        convolved = jax.nn.relu(self.conv(features.T)).T  # Conv1d wants (channels, length)

        def step(carry, inputs):
            x_t, keep_t = inputs
            new = self.cell(x_t, carry)
            carry = jax.tree.map(lambda n, o: jnp.where(keep_t, n, o), new, carry)
            return carry, carry[0]

        (last_hidden, _), hidden = jax.lax.scan(step, self.init_cache(), (convolved, mask))
        q_values = jax.vmap(lambda h: _q_values(self.head, h, self.output_relu))(jnp.tanh(hidden))
        return QOutput(q_values, last_hidden, hidden)

    def init_cache(self) -> tuple[jax.Array, jax.Array]:
        """The LSTM state (h, c) before the first step: zeros."""
        zeros = jnp.zeros(self.cell.hidden_size, jnp.float32)
        return zeros, zeros

    def step(self, cache, position, x: jax.Array) -> tuple[tuple[jax.Array, jax.Array], jax.Array]:
        """One step of acting: the new (h, c) and the Q-values (5,) of step ``position``.

        Stepping through a sequence gives exactly the Q-values of ``__call__`` on it (unmasked);
        ``position`` is unused (the LSTM's state carries the past).
        """
        del position
        convolved = jax.nn.relu(self.conv(x[:, None]))[:, 0]
        cache = self.cell(convolved, cache)
        return cache, _q_values(self.head, jnp.tanh(cache[0]), self.output_relu)


class CausalSelfAttention(eqx.Module):
    """Multi-head self-attention where step t attends to the unmasked steps ≤ t (and itself)."""

    to_query: eqx.nn.Linear
    to_key: eqx.nn.Linear
    to_value: eqx.nn.Linear
    to_output: eqx.nn.Linear
    heads: int = eqx.field(static=True)

    def __init__(self, key: jax.Array, width: int, heads: int):
        keys = jax.random.split(key, 4)
        self.to_query, self.to_key, self.to_value, self.to_output = (
            eqx.nn.Linear(width, width, key=k) for k in keys
        )
        self.heads = heads

    def step(self, cache, position, x: jax.Array):
        """Attention output (width,) of step ``position`` given the keys and values of the steps
        before it in ``cache`` ((max_length, width) each); returns the updated cache too."""
        keys, values = cache
        keys = keys.at[position].set(self.to_key(x))
        values = values.at[position].set(self.to_value(x))
        heads = self.heads
        q = self.to_query(x).reshape(heads, -1)
        scores = jnp.einsum("hd,thd->ht", q, keys.reshape(keys.shape[0], heads, -1))
        scores = scores / math.sqrt(x.shape[0] // heads)
        allowed = jnp.arange(keys.shape[0]) <= position
        weights = jax.nn.softmax(jnp.where(allowed[None], scores, -jnp.inf), axis=-1)
        attended = jnp.einsum("ht,thd->hd", weights, values.reshape(values.shape[0], heads, -1))
        return (keys, values), self.to_output(attended.reshape(-1))

    def __call__(self, x: jax.Array, mask: jax.Array) -> jax.Array:
        length, width = x.shape

        def split(projection):  # (S, width) → (heads, S, width / heads)
            return jax.vmap(projection)(x).reshape(length, self.heads, -1).transpose(1, 0, 2)

        q, k, v = split(self.to_query), split(self.to_key), split(self.to_value)
        scores = jnp.einsum("hsd,htd->hst", q, k) / math.sqrt(width // self.heads)
        causal = jnp.tril(jnp.ones((length, length), bool)) & mask[None, :]
        allowed = causal | jnp.eye(length, dtype=bool)
        weights = jax.nn.softmax(jnp.where(allowed, scores, -jnp.inf), axis=-1)
        attended = jnp.einsum("hst,htd->shd", weights, v).reshape(length, width)
        return jax.vmap(self.to_output)(attended)


class TransformerQNetwork(eqx.Module):
    """Linear → causal transformer encoder (3 heads) → ReLU → layer norm → Dense(5) (SPEC §7).

    One post-norm encoder block (as Keras' and PyTorch's defaults): x ← LN(x + attention(x)),
    x ← LN(x + FF(x)) with FF = Linear(width, feedforward) → ReLU → Linear(feedforward, width).
    Learned positional embeddings for up to ``max_length`` = 140 steps. The embedding is the
    encoder output (width,) at the last unmasked step, which under the causal mask summarises the
    whole sequence up to there.
    """

    input_layer: eqx.nn.Linear
    positions: jax.Array  # (max_length, width)
    attention: CausalSelfAttention
    attention_norm: eqx.nn.LayerNorm
    feedforward_in: eqx.nn.Linear
    feedforward_out: eqx.nn.Linear
    feedforward_norm: eqx.nn.LayerNorm
    output_norm: eqx.nn.LayerNorm
    head: eqx.nn.Linear
    output_relu: bool = eqx.field(static=True)

    def __init__(
        self,
        key: jax.Array,
        *,
        width: int = TRANSFORMER_WIDTH,
        heads: int = TRANSFORMER_HEADS,
        feedforward: int = TRANSFORMER_FEEDFORWARD,
        max_length: int = MAX_SEQUENCE_LENGTH,
        output_relu: bool = False,
    ):
        for name, value in (
            ("width", width),
            ("heads", heads),
            ("feedforward", feedforward),
            ("max_length", max_length),
        ):
            _check_positive("TransformerQNetwork", name, value)
        if width % heads:
            raise ValueError(
                f"TransformerQNetwork.width = {width!r} is not allowed: "
                f"a multiple of heads = {heads}"
            )
        keys = jax.random.split(key, 6)
        self.input_layer = eqx.nn.Linear(N_FEATURES, width, key=keys[0])
        self.positions = 0.02 * jax.random.normal(keys[1], (max_length, width))
        self.attention = CausalSelfAttention(keys[2], width, heads)
        self.attention_norm = eqx.nn.LayerNorm(width)
        self.feedforward_in = eqx.nn.Linear(width, feedforward, key=keys[3])
        self.feedforward_out = eqx.nn.Linear(feedforward, width, key=keys[4])
        self.feedforward_norm = eqx.nn.LayerNorm(width)
        self.output_norm = eqx.nn.LayerNorm(width)
        self.head = eqx.nn.Linear(width, N_SHS_ACTIONS, key=keys[5])
        self.output_relu = output_relu

    def __call__(self, features: jax.Array, mask: jax.Array | None = None) -> QOutput:
        """Q-values (S, 5) and the encoder output (width,) at the last unmasked step; S ≤ 140."""
        length = features.shape[0]
        assert features.shape[-1] == N_FEATURES, features.shape
        assert length <= self.positions.shape[0], (length, self.positions.shape)
        mask = jnp.ones(length, bool) if mask is None else mask
        x = jax.vmap(self.input_layer)(features) + self.positions[:length]
        encoded = jax.vmap(self._after_attention)(x, self.attention(x, mask))
        q_values = jax.vmap(self._q_values)(encoded)
        return QOutput(q_values, encoded[_last_index(mask)], encoded)

    def _after_attention(self, x: jax.Array, attended: jax.Array) -> jax.Array:
        """The rest of the encoder block at one step: (width,) → encoder output (width,)."""
        x = self.attention_norm(x + attended)
        hidden = self.feedforward_out(jax.nn.relu(self.feedforward_in(x)))
        return self.feedforward_norm(x + hidden)

    def _q_values(self, encoded: jax.Array) -> jax.Array:
        return _q_values(self.head, self.output_norm(jax.nn.relu(encoded)), self.output_relu)

    def init_cache(self) -> tuple[jax.Array, jax.Array]:
        """Attention keys and values of the steps seen so far: zeros, (max_length, width) each."""
        zeros = jnp.zeros(self.positions.shape, jnp.float32)
        return zeros, zeros

    def step(self, cache, position, x: jax.Array) -> tuple[tuple[jax.Array, jax.Array], jax.Array]:
        """One step of acting: the updated key/value cache and the Q-values (5,) at ``position``.

        Stepping through a sequence gives the Q-values of ``__call__`` on it (unmasked), at the
        cost of one step's attention instead of the whole sequence's.
        """
        x = self.input_layer(x) + self.positions[position]
        cache, attended = self.attention.step(cache, position, x)
        return cache, self._q_values(self._after_attention(x, attended))


def parameter_count(model) -> int:
    """Number of trainable numbers: the sizes of the model's inexact (floating) array leaves."""
    leaves = jax.tree.leaves(eqx.filter(model, eqx.is_inexact_array))
    return sum(int(leaf.size) for leaf in leaves)
