"""The neural baselines as smart home systems (SPEC §7, paper Section 4): act, learn, identify.

A neural SHS is a Q-network (``LstmQNetwork`` or ``TransformerQNetwork``) over the sequence of
step features, with a target network synced every C updates (``bayes_home.baselines.dqn``).

- **Acting.** At step t the network reads the features of steps 0 … t (activity, T and H before
  the SHS acts, and the occupant's and the SHS's previous actions) and the SHS takes the ε-greedy
  action of its Q-values at t. The network steps through the episode with a cache (the LSTM's
  state, the Transformer's attention keys and values), the same Q-values as reading the whole
  prefix.
- **Learning** (training episodes only). Each episode is stored in a replay memory (trained
  applied, a step whose proposal was held back keeps the proposal and its unapplied score:
  ``replayed_actions``); at its end the online network takes ``updates_per_episode`` Adam
  steps, each on the episode just played plus ``batch_episodes − 1`` episodes drawn from the
  memory (the paper fits on the episode's memory; [choice] replaying earlier episodes keeps the
  other occupants from being forgotten).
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

``make_neural_shs(config, home, train_episodes)`` is the controller on the interface of
``bayes_home.shs``; ``run_neural_shs(key, ...)`` runs it through the protocol, jit-able, and
``jax.vmap`` runs many seeds.
"""

from __future__ import annotations

import functools
import math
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
from bayes_home.config import N_ACTIVITIES, HomeConfig, check_types, reject
from bayes_home.home import SHS_NONE, HomeParams, Observation, imitation_reward, pressed_button
from bayes_home.shs import (
    PRESS_SAVING,
    WRONG_MOVE_COST,
    PlayedEpisode,
    Proposal,
    ProtocolResult,
    Shs,
    Step,
    action_margin_met,
    check_acting,
    episode_presses,
    episode_totals,
    gain_expected,
    press_share_met,
    press_threshold,
    run_protocol,
)
from inference.novelty import EMBEDDING_SAMPLES, KS_ALPHA_LSTM, KS_ALPHA_TRANSFORMER, ks_rule

__all__ = [
    "MARGIN_BIN",
    "MARGIN_BINS",
    "MARGIN_LOW",
    "NETWORKS",
    "EmbeddingPool",
    "NeuralEpisode",
    "NeuralEpisodeLog",
    "NeuralShsConfig",
    "NeuralState",
    "build_network",
    "calibrated_press_probability",
    "identify_episode",
    "margin_bin",
    "make_neural_shs",
    "replayed_actions",
    "run_neural_shs",
    "settled_features",
    "store_episode",
]

NETWORKS = {"lstm": LstmQNetwork, "transformer": TransformerQNetwork}
MARGIN_BIN = 0.1  # [choice] width of a calibration bin of Q(a) − Q(none)
MARGIN_BINS = 30  # … from −1 to 2 (the networks' margins exceed 1: README)
MARGIN_LOW = -1.0  # where the first bin starts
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
    # [choice] "gates": an applied SHS acts only when its Q-values say the occupant is sure to
    # press the button: Q(a) − Q(none) ≥ action_margin (``bayes_home.shs.action_margin_met``),
    # as the POSHS's; −1 = act on any greedy action (the paper).
    action_margin: float = 0.8
    # [choice] ... and only where the occupants pressed that button in at least this share of the
    # training steps at this (activity, T, H) (``bayes_home.shs.press_share_met``): counts, unlike
    # the network's Q-values, are calibrated (the POSHS's per-state Q-tables hold the same
    # knowledge). 0 = no such check.
    press_share: float = 0.9
    # [choice] How an applied SHS acts: "expected_gain" (default) applies the network's action a
    # when its calibrated probability that the occupant presses a exceeds the POSHS's threshold
    # (``bayes_home.shs.press_threshold`` of ``press_saving`` and ``wrong_move_cost``: 1/2). The
    # probability is the network's own: the share of its training proposals with about the same
    # margin Q(a) − Q(none) (bins of ``MARGIN_BIN`` from −1 to 2) that the occupant's press
    # matched, over the last ``calibration_memory`` training episodes or so (older ones decay);
    # trained applied, only the proposals it held back count (an applied move hides the press).
    # "gates": the earlier rule, ``action_margin`` and ``press_share`` below.
    acting: str = "expected_gain"
    press_saving: float = PRESS_SAVING
    wrong_move_cost: float = WRONG_MOVE_COST
    calibration_memory: float = 50.0
    yield_on_override: bool = True  # [choice] as the POSHS: stop acting once the occupant undoes
    test_epsilon: float = 0.0  # [choice] as the POSHS: the test measures the greedy SHS
    # [choice] Trained applied, what the replay memory keeps of a step whose proposal the acting
    # rule held back: True = the proposal and the reward it scores unapplied, as in shadow mode
    # (0 if the occupant pressed that button, else −1); False = the ``none`` taken and its
    # reward, so Q of the proposals learns only from exploration and applied moves (the
    # Transformer's margins then stopped predicting presses: README, "Experiments B and C results").
    learn_held_back: bool = True

    def __post_init__(self) -> None:
        def fail(name, allowed):
            reject("neural", name, getattr(self, name), allowed)

        check_types("neural", self)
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
        for name in ("test_epsilon", "press_share"):
            if not 0 <= getattr(self, name) <= 1:
                fail(name, "a probability in [0, 1]")
        if not -1 <= self.action_margin <= 1:
            fail("action_margin", "a difference of probabilities in [−1, 1] (−1: no check)")
        check_acting("neural", self)
        if not (math.isfinite(self.calibration_memory) and self.calibration_memory >= 1):
            fail("calibration_memory", "a number of training episodes ≥ 1")

    @property
    def press_threshold(self) -> float:
        """The calibrated press probability above which "expected_gain" applies an action."""
        return press_threshold(self.press_saving, self.wrong_move_cost)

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


class NeuralState(NamedTuple):
    """What a neural SHS knows between episodes."""

    train_state: TrainState  # online and target networks, optimiser
    pool: EmbeddingPool
    memory: Memory  # the training episodes played so far
    presses: jax.Array  # (3, nT, nH, 5) what occupants pressed at each state in training
    # (MARGIN_BINS, 2): per margin bin, the (decayed) training proposals whose button the
    # occupant pressed, and all of them
    calibration: jax.Array
    episodes: jax.Array  # int32, training episodes played (the next memory slot)


class NeuralEpisode(NamedTuple):
    """A neural SHS's working memory during an episode."""

    cache: object  # the network's step cache (LSTM state, Transformer keys and values)
    position: jax.Array  # int32, the step about to be taken
    last_occupant: jax.Array  # int32, the occupant's previous primitive
    last_shs: jax.Array  # int32, the SHS's previous action
    features: jax.Array  # (5,) the features the network read at this step
    proposal: jax.Array  # int32, the action it proposed at this step
    margin: jax.Array  # float32, Q(proposal) − Q(none) at this step


def identify_episode(config: NeuralShsConfig, network, pool: EmbeddingPool, settled, valid):
    """The KS decision for an episode's settled features (S, 5) and valid steps (S,) against the
    pool, every sequence embedded by ``network``."""
    features = jnp.concatenate([settled[None], pool.features])
    masks = jnp.concatenate([valid[None], pool.valid])
    embeddings = jax.vmap(network)(features, masks).step_embeddings
    return ks_rule(
        embeddings[0], valid, embeddings[1:], pool.valid, config.significance,
        active=pool.active, samples=config.embedding_samples,
    )  # fmt: skip


def store_episode(pool: EmbeddingPool, decision, settled, valid) -> tuple[EmbeddingPool, jax.Array]:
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


def _init_state(config: NeuralShsConfig, home: HomeConfig, train_episodes: int, key) -> NeuralState:
    """A fresh network, an empty pool, memory and press counts."""
    length, capacity, grid = home.max_steps, config.capacity, home.grid
    return NeuralState(
        train_state=init_train_state(key, lambda k: build_network(config, k), config.q_learning),
        pool=EmbeddingPool(
            features=jnp.zeros((capacity, length, N_FEATURES)),
            valid=jnp.zeros((capacity, length), bool),
            active=jnp.zeros(capacity, bool),
        ),
        memory=Memory(
            features=jnp.zeros((train_episodes, length, N_FEATURES)),
            actions=jnp.zeros((train_episodes, length), jnp.int32),
            rewards=jnp.zeros((train_episodes, length)),
            mask=jnp.zeros((train_episodes, length), bool),
            done=jnp.zeros((train_episodes, length), bool),
        ),
        presses=jnp.zeros((N_ACTIVITIES, grid.n_temperatures, grid.n_humidities, N_SHS_ACTIONS)),
        calibration=jnp.zeros((MARGIN_BINS, 2)),
        episodes=jnp.int32(0),
    )


def settled_features(home: HomeConfig, record) -> jax.Array:
    """The features (S, 5) of what the occupant settled on in an episode's records (S,), with
    the SHS's action feature set to ``none``.

    [choice] Without the SHS's actions: an applied SHS's moves at test would otherwise make every
    test episode look unlike the shadow ones."""
    return encode_step(
        record.activity, record.temperature, record.humidity, record.occupant_action, SHS_NONE,
        home.grid,
    )  # fmt: skip


def _begin(state: NeuralState) -> NeuralEpisode:
    cache = state.train_state.online.init_cache()
    none = jnp.int32(SHS_NONE)
    return NeuralEpisode(
        cache, jnp.int32(0), jnp.int32(0), none, jnp.zeros(N_FEATURES), none, jnp.float32(0.0)
    )


def margin_bin(margin) -> jax.Array:
    """The calibration bin (int32) of a margin Q(a) − Q(none): ``MARGIN_BIN`` wide from
    ``MARGIN_LOW``, the ends open."""
    bins = jnp.floor((margin - MARGIN_LOW) / MARGIN_BIN)
    return jnp.clip(bins, 0, MARGIN_BINS - 1).astype(jnp.int32)


def calibrated_press_probability(calibration, margin) -> jax.Array:
    """P(the occupant presses the proposed button | its margin's bin): the bin's share of matched
    training proposals, with one pseudo-proposal half matched (a bin never seen gives 1/2)."""
    bins = margin_bin(margin)
    return (calibration[bins, 0] + 0.5) / (calibration[bins, 1] + 1.0)


def _calibration_counts(proposal, margin, steps: Step) -> jax.Array:
    """(MARGIN_BINS, 2): an episode's proposals other than ``none`` per margin bin, and those
    whose button the occupant pressed at that step. Only proposals that did not move TH count:
    once a move is applied, what the occupant would have pressed is no longer seen."""
    record = steps.record
    moved = (record.temperature_index != steps.observation.temperature_index) | (
        record.humidity_index != steps.observation.humidity_index
    )
    proposed = record.active & (proposal != SHS_NONE) & ~moved
    matched = proposed & (pressed_button(record.occupant_action) == proposal)
    bins = margin_bin(margin)
    counts = jnp.zeros((MARGIN_BINS, 2))
    return counts.at[bins, 0].add(matched).at[bins, 1].add(proposed)


def replayed_actions(steps: Step, proposal, learn_held_back: bool) -> tuple[jax.Array, jax.Array]:
    """The actions (S,) int32 and SHS rewards (S,) the replay memory keeps of an episode's steps:
    those taken, except, with ``learn_held_back``, where a proposal (S,) other than ``none`` was
    held back (``none`` taken on a real step): there the proposal and the reward it scores
    unapplied (SPEC §4: 0 if it is the button the occupant pressed, else −1)."""
    if not learn_held_back:
        return steps.action, steps.shs_reward
    record = steps.record
    held = record.active & (proposal != SHS_NONE) & (steps.action == SHS_NONE)
    unapplied = imitation_reward(proposal, pressed_button(record.occupant_action))
    return jnp.where(held, proposal, steps.action), jnp.where(held, unapplied, steps.shs_reward)


def _act(config: NeuralShsConfig, home: HomeConfig, key, state: NeuralState,
         episode: NeuralEpisode, obs: Observation, epsilon):  # fmt: skip
    """Step the network on this step's features (TH before the SHS acts, the previous actions)."""
    temperatures = jnp.asarray(home.grid.temperatures, jnp.float32)
    humidities = jnp.asarray(home.grid.humidities, jnp.float32)
    x = encode_step(
        obs.activity, temperatures[obs.temperature_index], humidities[obs.humidity_index],
        episode.last_occupant, episode.last_shs, home.grid,
    )  # fmt: skip
    cache, q_values = state.train_state.online.step(episode.cache, episode.position, x)
    action = epsilon_greedy(key, q_values, epsilon)
    margin = q_values[action] - q_values[SHS_NONE]
    if config.acting == "gates":
        sure = action_margin_met(q_values, action, config.action_margin) & press_share_met(
            state.presses, obs, action, config.press_share
        )
    else:
        probability = calibrated_press_probability(state.calibration, margin)
        sure = gain_expected(probability, action, config.press_threshold)
    episode = episode._replace(cache=cache, features=x, proposal=action, margin=margin)
    return episode, Proposal(action, sure)


def _observe(state: NeuralState, episode: NeuralEpisode, step: Step):
    episode = episode._replace(
        position=episode.position + 1,
        last_occupant=step.record.occupant_action,
        last_shs=step.action,
    )
    return episode, (episode.features, episode.proposal, episode.margin)


def _learn(config: NeuralShsConfig, key, state: NeuralState, episode: Batch):
    """Store the episode in the replay memory and take the Adam steps: (state, losses)."""
    index = state.episodes
    memory = jax.tree.map(lambda stored, new: stored.at[index].set(new), state.memory,
                          Memory(*episode))  # fmt: skip

    def update(train_state, key_batch):
        replayed = jax.random.randint(key_batch, (config.batch_episodes - 1,), 0, index + 1)
        batch = jax.tree.map(
            lambda new, stored: jnp.concatenate([new[None], stored[replayed]]),
            episode,
            Batch(*memory),
        )
        return train_step(train_state, batch, config.q_learning)

    train_state, losses = jax.lax.scan(
        update, state.train_state, jax.random.split(key, config.updates_per_episode)
    )
    return state._replace(train_state=train_state, memory=memory, episodes=index + 1), losses


def _end_episode(config: NeuralShsConfig, home: HomeConfig, key, state: NeuralState, episode,
                 played: PlayedEpisode, learning: bool):  # fmt: skip
    """Identify by the KS rule; when ``learning``, count presses, store the episode, learn."""
    steps, record = played.steps, played.steps.record
    valid = record.valid & record.active
    settled = settled_features(home, record)
    decision = identify_episode(config, state.train_state.online, state.pool, settled, valid)
    entry, loss = jnp.int32(-1), jnp.float32(jnp.nan)  # the pool is frozen at test
    if learning:
        features, proposal, margin = played.traces
        presses = state.presses + episode_presses(record, state.presses.shape)
        calibration = state.calibration * (1 - 1 / config.calibration_memory) + (
            _calibration_counts(proposal, margin, steps)
        )
        pool, entry = store_episode(state.pool, decision, settled, valid)
        ends = record.active & ~jnp.roll(record.active, -1).at[-1].set(False)
        actions, rewards = replayed_actions(steps, proposal, config.learn_held_back)
        batch = Batch(features, actions, rewards, record.active, ends)
        known = state._replace(pool=pool, presses=presses, calibration=calibration)
        state, losses = _learn(config, key, known, batch)
        loss = losses.mean()
    log = NeuralEpisodeLog(
        phase=played.phase,
        occupant=played.occupant,
        identified=jnp.where(decision.is_new, -1, decision.closest).astype(jnp.int32),
        closest=decision.closest,
        updated_entry=entry,
        declared_new=decision.is_new,
        novelty_score=decision.score,
        loss=loss,
        **episode_totals(record)._asdict(),
    )
    return state, log


def make_neural_shs(config: NeuralShsConfig, home: HomeConfig, train_episodes: int) -> Shs:
    """A neural SHS (``bayes_home.shs``) whose replay memory holds ``train_episodes`` episodes."""
    bind = functools.partial
    return Shs(
        init=bind(_init_state, config, home, train_episodes),
        begin=_begin,
        act=bind(_act, config, home),
        observe=_observe,
        end_episode=bind(_end_episode, config, home),
        exploration=bind(exploration_rate, config.q_learning),
        test_epsilon=config.test_epsilon,
        shadow_training=config.shadow_training,
        learns_at_test=False,
        yield_on_override=config.yield_on_override,
        random_init=True,
        random_learning=True,
    )


def run_neural_shs(
    key: jax.Array,
    home_params: HomeParams,
    home: HomeConfig,
    config: NeuralShsConfig,
    train_episodes: int = 175,
    test_episodes: int = 50,
) -> ProtocolResult:
    """Train a neural SHS with frozen occupants, then test it (SPEC §8 B and C): the protocol of
    ``bayes_home.shs`` with ``make_neural_shs``; the result's ``state`` is a ``NeuralState``.

    Training: ``train_episodes`` episodes (paper: 175), a random occupant each, the SHS in shadow
    mode (unless ``config.shadow_training`` is False), ε decaying to ε_min; after each episode the
    pool is updated and the network learns. Test: ``test_episodes`` per occupant in a random
    order, SHS applied, network and pool frozen.
    """
    shs = make_neural_shs(config, home, train_episodes)
    return run_protocol(shs, key, home_params, home, train_episodes, test_episodes)
