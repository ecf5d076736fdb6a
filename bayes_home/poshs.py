"""The POSHS: a smart home that identifies its occupant from the TH it settles on (SPEC §5).

Per pool entry i (a known occupant): a Q-table Q_i over (activity, T, H) × 5 SHS actions and a TH
preference (mean and sd of T and H per activity: 12d; or pooled over activities: 4d). During an
episode the belief over the entries is the online filter of ``inference.filter`` (posterior of
step t = prior of step t + 1, uniform over the known entries at the start); the SHS acts
ε-greedily on Q_net = Σ_i b_t(i) Q_i. At the end of the episode a new-occupant rule (the paper's
JSD threshold or Bayesian model comparison) either adds the episode's preference with a zero
Q-table, or blends it into the closest entry (moving average, m = 0.5); then every Q_i is updated
from the episode memory, Q_i ← (1 − α) Q_i + α [r b_t(i) + γ max Q_i(o_{t+1})].

Choices where the paper is silent (README):

- The b_t of the Q update are recomputed after the pool update, by filtering the episode again
  under the updated pool, so a newly added entry learns from the episode that created it (its
  belief during the episode did not exist).
- A new entry's activities without a valid observation get the prior mean with the prior's
  spread as sd (wide: they barely move the belief until observed).
- With every pool slot in use, an episode declared new updates the closest entry instead.
- Identification: the entry with the highest final belief, unless the rule declares the episode
  new (then −1).
- Each entry also counts what its occupant pressed at each (activity, T, H): the episode's
  presses are added to the entry it was matched to (or created), as its preferences are.
- Acting (``acting = "expected_gain"``, the default): the SHS presses the button a with the
  highest belief-weighted probability that the occupant presses it here,
  p(a) = Σ_i b_t(i) P_i(a | activity, T, H), when p(a) exceeds the point where pressing it for
  them pays (``bayes_home.shs.press_threshold``: 1/2 with the default saving 1 and cost 1);
  else ``none``; ε-greedy in training. In shadow training 1 − P_i(a | o) is entry i's expected
  SHS reward of a at o, so these are the immediate-reward (γ = 0) Q-tables, calibrated and not
  scaled by the belief the entry had when it learned them. That scaling is why the paper's
  Q_net cannot act at an episode's start: the belief is uniform there, so Q_i learned a margin
  of about 1/N of the press probability (measured: gain share 0.10 at N = 2 with Q_net's
  proposal and the gates, 0.69 with Q_net's proposal and this rule, 0.88 with this rule's own
  proposal; README). When every plausible occupant would press a, it acts while the belief is
  still split. ``acting = "gates"`` is the earlier rule: ε-greedy on Q_net, applied when the
  belief in one entry ≥ ``belief_threshold`` and Q_net(a) − Q_net(none) ≥ ``action_margin``.
  Either way the Q-tables learn (Algorithm 3), and the SHS stops for the rest of an episode
  once the occupant undoes one of its moves.

``make_poshs(config, home)`` is the controller on the interface of ``bayes_home.shs``;
``run_poshs(key, ...)`` runs it through the protocol, jit-able, and ``jax.vmap`` runs many seeds.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from bayes_home.config import N_ACTIVITIES, HomeConfig
from bayes_home.home import SHS_ACTIONS, SHS_NONE, HomeParams, Observation
from bayes_home.poshs_config import PoshsConfig
from bayes_home.shs import (
    PlayedEpisode,
    Proposal,
    ProtocolResult,
    Shs,
    Step,
    action_margin_met,
    belief_gate,
    episode_presses,
    episode_totals,
    gain_expected,
    press_probabilities,
    run_protocol,
)
from inference.estimators import moments_to_preferences, moving_average_update
from inference.filter import (
    BeliefState,
    FilterParams,
    belief_probabilities,
    filter_episode,
    filter_params,
    init_belief,
    update_belief,
)
from inference.novelty import bayes_rule, jsd_rule
from models.preferences import Preferences

__all__ = [
    "EpisodeLog",
    "PoolState",
    "PoshsConfig",
    "PoshsEpisode",
    "init_pool",
    "make_poshs",
    "novelty_decisions",
    "parameter_count",
    "q_update",
    "run_poshs",
]

N_SHS_ACTIONS = len(SHS_ACTIONS)


class PoolState(NamedTuple):
    """The POSHS's memory: preferences and Q-tables of every pool slot."""

    mean: jax.Array  # (capacity, n_activities, 2): T °C, H %RH
    std: jax.Array  # (capacity, n_activities, 2)
    active: jax.Array  # (capacity,) bool, slot holds a known occupant
    seen: jax.Array  # (capacity,) int32, episodes matched to the slot (the CRP counts)
    q: jax.Array  # (capacity, 3, nT, nH, 5)
    visits: jax.Array  # (capacity, 3, nT, nH, 5) int32, updates of each Q entry
    presses: jax.Array  # (capacity, 3, nT, nH, 5) what the slot's occupant pressed where


class EpisodeLog(NamedTuple):
    """What happened in each episode (leading axis: episodes, training first, then test)."""

    phase: jax.Array  # int32, 0 = training, 1 = test
    occupant: jax.Array  # int32, true occupant index
    clothing: jax.Array  # int32, the occupant's clothing level (ground truth, for the oracle)
    identified: jax.Array  # int32, entry with the highest final belief; −1 if declared new
    updated_entry: jax.Array  # int32, entry updated or created at the end of the episode
    declared_new: jax.Array  # bool
    novelty_score: jax.Array  # float, score of the rule in use
    jsd_score: jax.Array  # float, smallest divergence to the known entries (JSD rule)
    bayes_score: jax.Array  # float, P(new | episode) (Bayesian rule)
    belief: jax.Array  # (S, capacity) belief after each step
    activity: jax.Array  # (S,) int32
    temperature: jax.Array  # (S,) °C
    humidity: jax.Array  # (S,) %RH
    valid: jax.Array  # (S,) bool, real step with continue/leave
    shs_action: jax.Array  # (S,) int32, index into SHS_ACTIONS
    occupant_action: jax.Array  # (S,) int32, index into OCCUPANT_ACTIONS
    occupant_reward: jax.Array  # episode total
    th_steps: jax.Array  # occupant TH-setting steps
    shs_reward: jax.Array  # episode total of the SHS's reward


def parameter_count(n_occupants: int, home: HomeConfig) -> int:
    """Q-table entries of the POSHS with n known occupants (paper: 10,125 for 5)."""
    grid = home.grid
    return n_occupants * N_ACTIVITIES * grid.n_temperatures * grid.n_humidities * N_SHS_ACTIONS


def init_pool(config: PoshsConfig, home: HomeConfig) -> PoolState:
    """An empty pool: no known occupant, zero Q-tables, nothing tried."""
    shape = (config.capacity, config.n_activities, 2)
    grid = home.grid
    table = (config.capacity, N_ACTIVITIES, grid.n_temperatures, grid.n_humidities, N_SHS_ACTIONS)
    return PoolState(
        mean=jnp.zeros(shape),
        std=jnp.ones(shape),
        active=jnp.zeros(config.capacity, bool),
        seen=jnp.zeros(config.capacity, jnp.int32),
        q=jnp.zeros(table),
        visits=jnp.zeros(table, jnp.int32),
        presses=jnp.zeros(table),
    )


def q_update(q, visits, obs_t, a_t, r_t, b_t, obs_tp1, terminal, alpha, gamma):
    """One belief-weighted Q update of every pool slot (paper's Algorithm 3), for one step.

    ``q`` and ``visits`` (P, 3, nT, nH, A); observations are (activity, T index, H index)
    triples; ``b_t`` (P,); ``alpha`` 0 skips the step.
    Q_i(o_t, a_t) ← (1 − α) Q_i(o_t, a_t) + α [r_t b_t(i) + γ max_a' Q_i(o_{t+1}, a')], with α = 1
    on an entry's first visit [choice], so that a value exists only once it has been learned.
    Returns the new (q, visits).
    """
    slots = jnp.arange(q.shape[0])
    q_tp1 = q[slots, obs_tp1[0], obs_tp1[1], obs_tp1[2]].max(-1)
    target = r_t * b_t + gamma * jnp.where(terminal, 0.0, q_tp1)
    here = (slots, obs_t[0], obs_t[1], obs_t[2], a_t)
    live = alpha > 0
    rate = jnp.where(live & (visits[here] == 0), 1.0, alpha)
    return q.at[here].set((1 - rate) * q[here] + rate * target), visits.at[here].add(live)


def _log_prior(active):
    """Uniform over known entries; uniform over all slots while the pool is empty."""
    return jnp.where(active.any(), jnp.where(active, 0.0, -jnp.inf), 0.0)


def _epsilon_greedy(key, q, known, epsilon):
    """ε-greedy over the SHS actions, greedy only among ``known`` ones (``none`` always is).

    [choice] An action the POSHS has never tried in a state has no value yet (the paper's zero
    would beat every tried action, SHS rewards being ≤ 0). Greedy ties go to ``none``.
    """
    key_explore, key_pick = jax.random.split(key)
    candidates = jnp.where(known.at[SHS_NONE].set(True), q, -jnp.inf)
    none_first = jnp.roll(candidates, -SHS_NONE)  # index 0 is now `none`
    greedy = (jnp.argmax(none_first) + SHS_NONE) % N_SHS_ACTIONS
    random = jax.random.randint(key_pick, (), 0, N_SHS_ACTIONS)
    return jnp.where(jax.random.uniform(key_explore) < epsilon, random, greedy)


class PoshsEpisode(NamedTuple):
    """The POSHS's working memory during an episode."""

    params: FilterParams  # the pool's preferences as the filter sees them
    belief: BeliefState  # belief over the pool entries and the episode's moments


class _Novelty(NamedTuple):
    """The end-of-episode verdict of both new-occupant rules and the episode's preferences."""

    jsd: object  # NoveltyDecision of the JSD rule
    bayes: object  # NoveltyDecision of the Bayesian rule
    decision: object  # the one in use
    declared_new: jax.Array  # bool
    preferences: Preferences  # the episode's (n_activities, 2)
    counts: jax.Array  # (n_activities,) valid readings per activity


def _begin(config: PoshsConfig, pool: PoolState) -> PoshsEpisode:
    params = filter_params(Preferences(pool.mean, pool.std), config.filter)
    return PoshsEpisode(params, init_belief(_log_prior(pool.active), config.n_activities))


def _act(
    config: PoshsConfig, key, pool: PoolState, episode: PoshsEpisode, obs: Observation, epsilon
):
    here = (slice(None), obs.activity, obs.temperature_index, obs.humidity_index)
    belief = belief_probabilities(episode.belief)
    if config.acting == "expected_gain":
        probability = belief @ press_probabilities(pool.presses[here], config.press_prior)
        return episode, _paying_press(key, probability, epsilon, config.press_threshold)
    q_net = belief @ pool.q[here]
    known = belief @ (pool.visits[here] > 0) > 0.5  # tried by the entries the belief trusts
    action = _epsilon_greedy(key, q_net, known, epsilon)
    sure = belief_gate(belief, config.belief_threshold) & action_margin_met(
        q_net, action, config.action_margin
    )
    return episode, Proposal(action, sure)


def _paying_press(key, probability, epsilon, threshold) -> Proposal:
    """ε-greedy on the expected gain: the button the occupant most probably presses if that
    probability (5,) exceeds ``threshold``, else ``none``; with probability ε a random action,
    which is not applied unless it pays too (in shadow training it is only scored)."""
    key_explore, key_pick = jax.random.split(key)
    buttons = probability.at[SHS_NONE].set(-1.0)
    best = jnp.argmax(buttons)
    greedy = jnp.where(buttons[best] > threshold, best, SHS_NONE)
    random = jax.random.randint(key_pick, (), 0, N_SHS_ACTIONS)
    action = jnp.where(jax.random.uniform(key_explore) < epsilon, random, greedy)
    return Proposal(action, gain_expected(probability[action], action, threshold))


def _observe(config: PoshsConfig, pool: PoolState, episode: PoshsEpisode, step: Step):
    record = step.record
    belief = update_belief(
        episode.belief, episode.params, record.activity, record.temperature, record.humidity,
        record.valid & record.active, config.filter,
    )  # fmt: skip
    return episode._replace(belief=belief), belief_probabilities(belief)


def novelty_decisions(
    config: PoshsConfig, pool: PoolState, preferences: Preferences, counts, episode, active
):
    """Both new-occupant rules on one episode against the pool slots in ``active``: its
    ``preferences`` (n_activities, 2) with their valid-reading ``counts`` (JSD rule) and its
    readings ``episode`` = (activity, T, H, valid) (Bayesian rule). (JSD, Bayes) decisions; the
    POSHS's own verdict and the experiments' new-occupant scores both come from here."""
    activity, temperature, humidity, valid = episode
    known = Preferences(pool.mean, pool.std)
    jsd = jsd_rule(
        preferences, counts, known, config.tau, active=active,
        combine=config.combine, amplification=config.amplification, grid=config.filter.grid,
    )  # fmt: skip
    bayes = bayes_rule(
        activity, temperature, humidity, valid, known,
        config=config.filter, concentration=config.concentration,
        counts_per_occupant=pool.seen, threshold=config.bayes_threshold, active=active,
    )  # fmt: skip
    return jsd, bayes


def _novelty(config: PoshsConfig, pool: PoolState, belief: BeliefState, record, valid) -> _Novelty:
    """Both new-occupant rules on the episode against the known entries."""
    preferences = moments_to_preferences(belief.moments, config.filter.floor)
    counts = belief.moments.count
    episode = (record.activity, record.temperature, record.humidity, valid)
    jsd, bayes = novelty_decisions(config, pool, preferences, counts, episode, pool.active)
    decision = jsd if config.rule == "jsd" else bayes
    declared_new = decision.is_new | ~pool.active.any()
    return _Novelty(jsd, bayes, decision, declared_new, preferences, counts)


def _update_pool(config: PoshsConfig, pool: PoolState, verdict: _Novelty):
    """Add the episode as a new entry, or blend it into the closest one: (pool, entry)."""
    free = ~pool.active
    add = verdict.declared_new & free.any()
    entry = jnp.where(add, jnp.argmax(free), verdict.decision.closest).astype(jnp.int32)
    observed = (verdict.counts > 0)[:, None]
    prior = config.filter.prior
    fresh = Preferences(
        mean=jnp.where(
            observed, verdict.preferences.mean, jnp.asarray(prior.mean_loc, jnp.float32)
        ),
        std=jnp.where(
            observed, verdict.preferences.std, jnp.asarray(prior.mean_scale, jnp.float32)
        ),
    )
    blended = moving_average_update(
        Preferences(pool.mean[entry], pool.std[entry]),
        verdict.preferences,
        verdict.counts,
        config.moving_average,
    )
    updated = PoolState(
        mean=pool.mean.at[entry].set(jnp.where(add, fresh.mean, blended.mean)),
        std=pool.std.at[entry].set(jnp.where(add, fresh.std, blended.std)),
        active=pool.active.at[entry].set(True),
        seen=pool.seen.at[entry].add(1),
        q=pool.q.at[entry].set(jnp.where(add, 0.0, pool.q[entry])),
        visits=pool.visits.at[entry].set(jnp.where(add, 0, pool.visits[entry])),
        presses=pool.presses.at[entry].set(jnp.where(add, 0.0, pool.presses[entry])),
    )
    return updated, entry


def _learn(config: PoshsConfig, pool: PoolState, steps: Step, valid) -> PoolState:
    """Q update from the episode memory, beliefs recomputed under the updated pool (a new entry
    learns from the episode that created it; a blended entry's preferences moved)."""
    record = steps.record
    params = filter_params(Preferences(pool.mean, pool.std), config.filter)
    first = init_belief(_log_prior(pool.active), config.n_activities)
    _, refiltered = filter_episode(
        params, record.activity, record.temperature, record.humidity, valid, config.filter,
        state=first,
    )  # fmt: skip
    b_before = jnp.concatenate([belief_probabilities(first)[None], refiltered[:-1]])

    def update(tables, inputs):
        o_t, a, r, o_tp1, terminal, live, b = inputs
        alpha = jnp.where(live, config.learning_rate, 0.0)
        q, visits = tables
        return q_update(q, visits, o_t, a, r, b, o_tp1, terminal, alpha, config.discount), None

    memory = (
        tuple(steps.observation), steps.action, steps.shs_reward,
        tuple(steps.next_observation), steps.done, record.active, b_before,
    )  # fmt: skip
    (q, visits), _ = jax.lax.scan(update, (pool.q, pool.visits), memory)
    return pool._replace(q=q, visits=visits)


def _end_episode(config: PoshsConfig, key, pool: PoolState, episode: PoshsEpisode,
                 played: PlayedEpisode, learning: bool):  # fmt: skip
    """Identify, decide new or known, update the pool and (``learning``) the Q-tables."""
    record = played.steps.record
    valid = record.valid & record.active
    verdict = _novelty(config, pool, episode.belief, record, valid)
    final_belief = jnp.where(pool.active, belief_probabilities(episode.belief), -1.0)
    identified = jnp.where(verdict.declared_new, -1, jnp.argmax(final_belief))
    updated, entry = _update_pool(config, pool, verdict)
    totals = episode_totals(record)
    log = EpisodeLog(
        phase=played.phase,
        occupant=played.occupant,
        clothing=record.clothing[0],
        identified=identified.astype(jnp.int32),
        updated_entry=entry,
        declared_new=verdict.declared_new,
        novelty_score=verdict.decision.score,
        jsd_score=verdict.jsd.score,
        bayes_score=verdict.bayes.score,
        belief=played.traces,
        activity=record.activity,
        temperature=record.temperature,
        humidity=record.humidity,
        valid=valid,
        shs_action=record.shs_action,
        occupant_action=record.occupant_action,
        occupant_reward=totals.occupant_reward,
        th_steps=totals.th_steps,
        shs_reward=totals.shs_reward,
    )
    if not learning:
        return pool, log
    counted = updated.presses.at[entry].add(episode_presses(record, updated.presses.shape[1:]))
    return _learn(config, updated._replace(presses=counted), played.steps, valid), log


def _exploration(config: PoshsConfig, index, train_episodes: int):
    """[choice] ε_x = max(ε_min, exp(−decay · x / training episodes))."""
    return jnp.maximum(config.epsilon_min, jnp.exp(-config.epsilon_decay * index / train_episodes))


def make_poshs(config: PoshsConfig, home: HomeConfig) -> Shs:
    """The POSHS as an SHS (``bayes_home.shs``): its state is the pool (``PoolState``).

    With ``config.readings == "grid"`` its filter reads the home's grid (``PoshsConfig.for_home``).
    """
    config = config.for_home(home)
    bind = functools.partial
    return Shs(
        init=lambda key: init_pool(config, home),
        begin=bind(_begin, config),
        act=bind(_act, config),
        observe=bind(_observe, config),
        end_episode=bind(_end_episode, config),
        exploration=bind(_exploration, config),
        test_epsilon=config.test_epsilon,
        shadow_training=config.shadow_training,
        learns_at_test=config.learn_at_test,
        yield_on_override=config.yield_on_override,
    )


def run_poshs(
    key: jax.Array,
    home_params: HomeParams,
    home: HomeConfig,
    config: PoshsConfig,
    train_episodes: int = 150,
    test_episodes: int = 50,
) -> ProtocolResult:
    """Train the POSHS with frozen occupants, then test it (SPEC §8 A): ``bayes_home.shs``'s
    protocol with ``make_poshs``; the result's ``state`` is the final pool."""
    return run_protocol(
        make_poshs(config, home), key, home_params, home, train_episodes, test_episodes
    )
