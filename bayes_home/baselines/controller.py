"""The neural baselines as smart home systems (SPEC §7, paper Section 4): act, learn, identify.

A neural SHS is a Q-network (``LstmQNetwork`` or ``TransformerQNetwork``) over the sequence of
step features, with a target network synced every C updates (``bayes_home.baselines.dqn``).

- **Acting.** At step t the network reads the features of steps 0 … t (activity, T and H before
  the SHS acts, and the occupant's and the SHS's previous actions) and the SHS takes the ε-greedy
  action of its Q-values at t. The network steps through the episode with a cache (the LSTM's
  state, the Transformer's attention keys and values), the same Q-values as reading the whole
  prefix.
- **Learning** (training episodes only). Each episode is stored in a replay memory; at its end
  the online network takes ``updates_per_episode`` Adam steps, each on the episode just played plus
  ``batch_episodes − 1`` episodes drawn from the memory (the paper fits on the episode's memory;
  [choice] replaying earlier episodes keeps the other occupants from being forgotten).
- **Identification.** The network embeds an episode's valid steps (the occupant ``continue``s or
  ``leave``s, so the TH is what it settled on; the SHS's action feature set to ``none``): the
  LSTM's hidden state, the Transformer's encoder output, after each of them. The pool keeps,
  per known occupant, the valid steps of the latest episode matched to it; at the end of an
  episode the current network embeds the episode and every stored one ([choice] so that both
  come from the same weights), and ``inference.novelty.ks_rule`` compares them: new if every KS
  test rejects (p ≤ α), else the stored occupant with the smallest KS distance D.

Test episodes use the trained network greedily (ε = ``test_epsilon``), with the SHS's action
applied before the occupant acts, and change neither the network nor the pool. As with the POSHS,
an applied SHS yields for the rest of an episode once the occupant undoes one of its moves.

Everything is pure JAX: ``run_neural_shs(key, ...)`` is jit-able and ``jax.vmap`` runs many seeds.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from bayes_home.baselines.dqn import (
    Batch,
    QLearningConfig,
    TrainState,
    epsilon_greedy,
    exploration_rate,
    init_train_state,
    train_step,
)
from bayes_home.baselines.networks import (
    N_FEATURES,
    N_SHS_ACTIONS,
    LstmQNetwork,
    TransformerQNetwork,
    encode_step,
)
from bayes_home.config import N_ACTIVITIES, HomeConfig
from bayes_home.home import (
    SHS_NONE,
    HomeParams,
    make_home,
    shs_protocol,
    sure_of_action,
    undoes_shs_action,
)
from inference.novelty import EMBEDDING_SAMPLES, KS_ALPHA_LSTM, KS_ALPHA_TRANSFORMER, ks_rule

__all__ = [
    "NETWORKS",
    "NeuralEpisodeLog",
    "NeuralResult",
    "NeuralShsConfig",
    "build_network",
    "run_neural_shs",
]

NETWORKS = {"lstm": LstmQNetwork, "transformer": TransformerQNetwork}
# SPEC §7: significance level of the KS test per network (paper: 0.18 LSTM, 0.11 Transformer).
DEFAULT_ALPHA = {"lstm": KS_ALPHA_LSTM, "transformer": KS_ALPHA_TRANSFORMER}


@dataclass(frozen=True)
class NeuralShsConfig:
    """Settings of a neural SHS (SPEC §7); the paper's values are the defaults."""

    network: str = "lstm"  # "lstm" (Experiment B) or "transformer" (Experiment C)
    output_relu: bool = False  # the paper's ReLU on the Q-values (SPEC §7: off by default)
    q_learning: QLearningConfig = field(default_factory=QLearningConfig)
    alpha: float | None = None  # KS significance level; None = the paper's for the network
    # [choice] What the KS test compares: "steps" (each embedding component over the episode's
    # valid steps) or "components" (the paper: the last embedding's components as one sample);
    # see inference.novelty.ks_rule and the README.
    embedding_samples: str = "steps"
    capacity: int = 8  # pool slots (known occupants at most), as the POSHS
    batch_episodes: int = 8  # [choice] episodes per update: the one just played + replayed ones
    updates_per_episode: int = 2  # [choice] Adam steps after each training episode
    shadow_training: bool = True  # SPEC §4 [choice]: training actions scored, not applied
    # [choice] An applied SHS acts only when its Q-values say the occupant is this sure to press
    # the button (``bayes_home.home.sure_of_action``: Q(a) − Q(none) ≥ 2·confidence − 1), as the
    # POSHS's ``action_confidence``; 0 = act on any greedy action (the paper).
    confidence: float = 0.9
    # [choice] ... and only where the occupants pressed that button in at least ``confidence`` of
    # the training steps at this (activity, T, H): counts, unlike the network's Q-values, are
    # calibrated (the POSHS's per-state Q-tables hold the same knowledge).
    press_evidence: bool = True
    yield_on_override: bool = True  # [choice] as the POSHS: stop acting once the occupant undoes
    test_epsilon: float = 0.0  # [choice] as the POSHS: the test measures the greedy SHS

    def __post_init__(self) -> None:
        def fail(name, allowed):
            raise ValueError(f"neural.{name} = {getattr(self, name)!r} is not allowed: {allowed}")

        if self.network not in NETWORKS:
            fail("network", f"one of {sorted(NETWORKS)}")
        if self.embedding_samples not in EMBEDDING_SAMPLES:
            fail("embedding_samples", f"one of {list(EMBEDDING_SAMPLES)}")
        if self.alpha is not None and not 0 < self.alpha < 1:
            fail("alpha", "a significance level in (0, 1), or None for the paper's")
        for name in ("capacity", "batch_episodes", "updates_per_episode"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                fail(name, "a whole number ≥ 1")
        for name in ("test_epsilon", "confidence"):
            if not 0 <= getattr(self, name) <= 1:
                fail(name, "a probability in [0, 1]")

    @property
    def significance(self) -> float:
        """The KS test's α in use."""
        return DEFAULT_ALPHA[self.network] if self.alpha is None else self.alpha


def build_network(config: NeuralShsConfig, key: jax.Array):
    """A freshly initialised Q-network of the configured kind."""
    return NETWORKS[config.network](key, output_relu=config.output_relu)


class EmbeddingPool(NamedTuple):
    """Known occupants: the features and valid-step mask of the latest episode matched to each."""

    features: jax.Array  # (capacity, S, 5)
    valid: jax.Array  # (capacity, S) bool
    active: jax.Array  # (capacity,) bool


class Memory(NamedTuple):
    """Training episodes played so far (the replay memory), (train episodes, S, ...)."""

    features: jax.Array
    actions: jax.Array
    rewards: jax.Array
    mask: jax.Array
    done: jax.Array


class NeuralEpisodeLog(NamedTuple):
    """What happened in each episode (leading axis: episodes, training first, then test)."""

    phase: jax.Array  # int32, 0 = training, 1 = test
    occupant: jax.Array  # int32, true occupant index
    identified: jax.Array  # int32, pool entry with the smallest KS distance; −1 if declared new
    closest: jax.Array  # int32, pool entry with the smallest KS distance (even if declared new)
    updated_entry: jax.Array  # int32, entry the episode was matched to or created (−1 at test)
    declared_new: jax.Array  # bool
    novelty_score: jax.Array  # float, −log10 of the largest KS p-value against the known entries
    loss: jax.Array  # float, mean TD loss of the episode's updates (NaN at test)
    occupant_reward: jax.Array  # episode total
    th_steps: jax.Array  # occupant TH-setting steps
    shs_reward: jax.Array  # episode total of the SHS's reward
    shs_moves: jax.Array  # SHS actions other than ``none`` taken


class NeuralResult(NamedTuple):
    log: NeuralEpisodeLog
    train_state: TrainState
    pool: EmbeddingPool
    presses: jax.Array  # (3, nT, nH, 5) what occupants pressed at each state in training


def _episode_player(config: NeuralShsConfig, home: HomeConfig, applied: bool):
    """``play(key, network, home_params, occupant, epsilon) -> (Batch of one episode, features
    of the valid steps, valid mask, log values)``: one episode with the network acting."""
    env = make_home(dataclasses.replace(home, shs_applied=applied))
    temperatures = jnp.asarray(home.grid.temperatures, jnp.float32)
    humidities = jnp.asarray(home.grid.humidities, jnp.float32)

    def features_of(activity, temperature, humidity, occupant_action, shs_action):
        return encode_step(activity, temperature, humidity, occupant_action, shs_action, home.grid)

    grid = home.grid
    count_shape = (N_ACTIVITIES, grid.n_temperatures, grid.n_humidities, N_SHS_ACTIONS)

    def play(key, network, home_params: HomeParams, occupant, epsilon, presses):
        """``presses`` (3, nT, nH, 5): what occupants pressed at each state so far."""
        key_reset, key_steps = jax.random.split(key)
        obs, state = env.reset(key_reset, home_params, occupant)

        def step(carry, inputs):
            state, obs, cache, last_occupant, last_shs, overridden = carry
            position, key_step = inputs
            key_act, key_env = jax.random.split(key_step)
            x = features_of(
                obs.activity,
                temperatures[obs.temperature_index],
                humidities[obs.humidity_index],
                last_occupant,
                last_shs,
            )
            cache, q_values = network.step(cache, position, x)
            action = epsilon_greedy(key_act, q_values, epsilon)
            if applied:  # act ahead of the occupant only when sure what it would do
                sure = sure_of_action(q_values, action, config.confidence)
                if config.press_evidence:
                    seen = presses[obs.activity, obs.temperature_index, obs.humidity_index]
                    share = seen[action] / jnp.maximum(seen.sum(), 1.0)
                    sure = sure & (share >= config.confidence)
                action = jnp.where(sure & ~overridden, action, SHS_NONE)
            next_obs, state, shs_reward, done, record = env.step(
                key_env, state, action, home_params
            )
            undone = undoes_shs_action(action, record.occupant_action)
            overridden = overridden | (undone & config.yield_on_override)
            carry = (state, next_obs, cache, record.occupant_action, action, overridden)
            return carry, (x, action, shs_reward, record)

        start = (
            state,
            obs,
            network.init_cache(),
            jnp.int32(0),
            jnp.int32(SHS_NONE),
            jnp.bool_(False),
        )
        steps = (jnp.arange(home.max_steps), jax.random.split(key_steps, home.max_steps))
        _, (x, actions, rewards, record) = jax.lax.scan(step, start, steps)
        ends = record.active & ~jnp.roll(record.active, -1).at[-1].set(False)
        episode = Batch(x, actions, rewards, record.active, ends)
        valid = record.valid & record.active
        # [choice] What the occupant settled on, without the SHS's actions: an applied SHS's
        # moves at test would otherwise make every test episode look unlike the shadow ones.
        settled = features_of(
            record.activity, record.temperature, record.humidity, record.occupant_action, SHS_NONE
        )
        totals = (
            record.reward.sum(),
            (record.active & ~record.valid).sum(),
            record.shs_reward.sum(),
            (record.active & (record.shs_action != SHS_NONE)).sum(),
        )
        # What the occupant pressed (as an SHS action; `none` when not setting TH) where it acted.
        t_index = jnp.rint((record.temperature - grid.temperature_min) / grid.temperature_step)
        h_index = jnp.rint((record.humidity - grid.humidity_min) / grid.humidity_step)
        pressed = jnp.where(record.occupant_action >= 2, record.occupant_action - 2, SHS_NONE)
        here = (record.activity, t_index.astype(jnp.int32), h_index.astype(jnp.int32), pressed)
        episode_presses = jnp.zeros(count_shape).at[here].add(record.active)
        return episode, settled, valid, totals, episode_presses

    return play


def _identify(config: NeuralShsConfig, network, pool: EmbeddingPool, settled, valid):
    """The KS decision for an episode's valid steps against the pool, under ``network``."""
    features = jnp.concatenate([settled[None], pool.features])
    masks = jnp.concatenate([valid[None], pool.valid])
    embeddings = jax.vmap(network)(features, masks).step_embeddings
    return ks_rule(
        embeddings[0], valid, embeddings[1:], pool.valid, config.significance,
        active=pool.active, samples=config.embedding_samples,
    )  # fmt: skip


def _pool_update(pool: EmbeddingPool, decision, settled, valid) -> tuple[EmbeddingPool, jax.Array]:
    """Store the episode as a new entry (or, when the pool is full, over the closest), or as the
    latest episode of the entry it matched. Returns the pool and the entry."""
    free = ~pool.active
    add = decision.is_new & free.any()
    entry = jnp.where(add, jnp.argmax(free), decision.closest).astype(jnp.int32)
    return (
        EmbeddingPool(
            features=pool.features.at[entry].set(settled),
            valid=pool.valid.at[entry].set(valid),
            active=pool.active.at[entry].set(True),
        ),
        entry,
    )


def run_neural_shs(
    key: jax.Array,
    home_params: HomeParams,
    home: HomeConfig,
    config: NeuralShsConfig,
    train_episodes: int = 175,
    test_episodes: int = 50,
) -> NeuralResult:
    """Train a neural SHS with frozen occupants, then test it (SPEC §8 B and C).

    Training: ``train_episodes`` episodes (paper: 175), a random occupant each, the SHS in shadow
    mode (unless ``config.shadow_training`` is False), ε decaying to ε_min; after each episode the
    pool is updated and the network learns. Test: ``test_episodes`` per occupant in a random
    order, SHS applied, network and pool frozen. jit with ``home``, ``config`` and the episode
    counts static; vmap over ``key`` and ``home_params`` to run many seeds.
    """
    n_occupants = home_params.pmv.shape[0]
    q_learning = config.q_learning
    play_training = _episode_player(config, home, applied=not config.shadow_training)
    play_test = _episode_player(config, home, applied=True)
    key_network, key_train, key_test, key_who, key_order = jax.random.split(key, 5)
    who, order = shs_protocol(key_who, key_order, n_occupants, train_episodes, test_episodes)
    length = home.max_steps

    state = init_train_state(key_network, lambda k: build_network(config, k), q_learning)
    pool = EmbeddingPool(
        features=jnp.zeros((config.capacity, length, N_FEATURES)),
        valid=jnp.zeros((config.capacity, length), bool),
        active=jnp.zeros(config.capacity, bool),
    )
    memory = Memory(
        features=jnp.zeros((train_episodes, length, N_FEATURES)),
        actions=jnp.zeros((train_episodes, length), jnp.int32),
        rewards=jnp.zeros((train_episodes, length)),
        mask=jnp.zeros((train_episodes, length), bool),
        done=jnp.zeros((train_episodes, length), bool),
    )

    def log_of(phase, occupant, decision, entry, loss, totals):
        occupant_reward, th_steps, shs_reward, shs_moves = totals
        return NeuralEpisodeLog(
            phase=jnp.int32(phase),
            occupant=jnp.asarray(occupant, jnp.int32),
            identified=jnp.where(decision.is_new, -1, decision.closest).astype(jnp.int32),
            closest=decision.closest,
            updated_entry=entry,
            declared_new=decision.is_new,
            novelty_score=decision.score,
            loss=loss,
            occupant_reward=occupant_reward,
            th_steps=th_steps,
            shs_reward=shs_reward,
            shs_moves=shs_moves,
        )

    def train_episode(carry, inputs):
        state, pool, memory, presses = carry
        key, index, occupant = inputs
        key_play, key_replay = jax.random.split(key)
        epsilon = exploration_rate(q_learning, index, train_episodes)
        episode, settled, valid, totals, episode_presses = play_training(
            key_play, state.online, home_params, occupant, epsilon, presses
        )
        presses = presses + episode_presses
        decision = _identify(config, state.online, pool, settled, valid)
        pool, entry = _pool_update(pool, decision, settled, valid)
        memory = jax.tree.map(
            lambda stored, new: stored.at[index].set(new), memory, Memory(*episode)
        )

        def update(state, key_batch):
            replayed = jax.random.randint(key_batch, (config.batch_episodes - 1,), 0, index + 1)
            batch = jax.tree.map(
                lambda new, stored: jnp.concatenate([new[None], stored[replayed]]),
                episode,
                Batch(*memory),
            )
            return train_step(state, batch, q_learning)

        state, losses = jax.lax.scan(
            update, state, jax.random.split(key_replay, config.updates_per_episode)
        )
        log = log_of(0, occupant, decision, entry, losses.mean(), totals)
        return (state, pool, memory, presses), log

    def test_episode(carry, inputs):
        state, pool, presses = carry
        key, occupant = inputs
        _, settled, valid, totals, _ = play_test(
            key, state.online, home_params, occupant, config.test_epsilon, presses
        )
        decision = _identify(config, state.online, pool, settled, valid)
        nothing_updated = jnp.int32(-1)  # the pool is frozen at test
        return carry, log_of(1, occupant, decision, nothing_updated, jnp.float32(jnp.nan), totals)

    grid = home.grid
    no_presses = jnp.zeros((N_ACTIVITIES, grid.n_temperatures, grid.n_humidities, N_SHS_ACTIONS))
    (state, pool, _, presses), train_log = jax.lax.scan(
        train_episode,
        (state, pool, memory, no_presses),
        (jax.random.split(key_train, train_episodes), jnp.arange(train_episodes), who),
    )
    _, test_log = jax.lax.scan(
        test_episode, (state, pool, presses), (jax.random.split(key_test, order.shape[0]), order)
    )
    log = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), train_log, test_log)
    return NeuralResult(log=log, train_state=state, pool=pool, presses=presses)
