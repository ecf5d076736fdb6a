"""The smart home system (SHS) interface: what every controller is, and the protocol that runs it.

A controller (the POSHS, the neural SHSs, one of your own) is a :class:`Shs`: pure functions over
two NamedTuple states, configuration bound when it is built, in the style of blackjax kernels:

- ``init(key) -> state``: what the SHS knows before its first episode (pool, Q-tables, network).
- ``begin(state) -> episode``: its working memory at the start of an episode (e.g. a belief).
- ``act(key, state, episode, observation, epsilon) -> (episode, Proposal)``: the action it would
  take now, and whether its own acting rules are sure enough to apply it ahead of the occupant.
  (Only a yardstick that knows who is home, ``sees_home`` set, gets a :class:`HomeView` instead
  of the observation: ``bayes_home.oracle_shs``.)
- ``observe(state, episode, step) -> (episode, trace)``: what it learns from the step just taken
  (a :class:`Step`); ``trace`` (any pytree, possibly ``()``) is stacked over the episode.
- ``end_episode(key, state, episode, played, learning) -> (state, log)``: at the end of an episode
  (a :class:`PlayedEpisode`): the identification, the new-occupant decision, the pool update and
  learning; ``learning`` (a Python bool) False leaves the state as it was.

:func:`run_protocol` runs any controller through the experiments' protocol (SPEC §8): training
episodes with a random occupant each (the SHS in shadow mode or applied), then test episodes per
occupant, the SHS applied; :func:`plan_protocol` gives its keys and who is home in each episode,
:func:`run_episode` one of its episodes. When applied, a proposal is applied only if it is sure
and the occupant has not undone one of the SHS's moves earlier in the episode (:func:`yields`).

The acting rules every controller shares are written once, here: :func:`press_probabilities`
(and :func:`press_log_evidence`, what trained counts say of its prior) and :func:`gain_expected`
(act when the chance that the occupant would press the button makes pressing it for them pay:
:func:`press_threshold`), the older gates :func:`belief_gate`, :func:`action_margin_met` and
:func:`press_share_met`, and :func:`yields`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from bayes_home.config import HomeConfig, reject
from bayes_home.home import (
    SHS_ACTIONS,
    SHS_NONE,
    HomeParams,
    HomeState,
    Observation,
    StepRecord,
    make_home,
    pressed_button,
    where_flag,
)

__all__ = [
    "ACTING_RULES",
    "PRESS_SAVING",
    "WRONG_MOVE_COST",
    "EpisodeTotals",
    "HomeView",
    "Plan",
    "PlayedEpisode",
    "Proposal",
    "ProtocolResult",
    "Shs",
    "Step",
    "action_margin_met",
    "belief_gate",
    "check_acting",
    "episode_presses",
    "episode_totals",
    "gain_expected",
    "no_exploration",
    "plan_protocol",
    "play_episode",
    "press_log_evidence",
    "press_probabilities",
    "press_share_met",
    "press_threshold",
    "run_episode",
    "run_protocol",
    "undoes_shs_action",
    "who_is_home",
    "yields",
]


N_SHS_ACTIONS = len(SHS_ACTIONS)
# [choice] What pressing a button for the occupant saves them when they would have pressed it
# (their effort, SPEC §3) and what it costs when they would not: their press to undo it or, if
# they keep the TH, the discomfort they chose over that press (so at most a press by their own
# values; the SHS acts first in a step, so the undo comes before any continue off their TH).
# Reward units; :func:`press_threshold` of the two is 1/2.
PRESS_SAVING = 1.0
WRONG_MOVE_COST = 1.0
ACTING_RULES = (
    "expected_gain",
    "gates",
)  # how an applied SHS decides (PoshsConfig, NeuralShsConfig)


class Proposal(NamedTuple):
    """What an SHS would do at a step: ``action`` (index into SHS_ACTIONS) and ``sure`` (bool),
    whether its acting rules allow applying it ahead of the occupant (ignored in shadow mode)."""

    action: jax.Array
    sure: jax.Array


class HomeView(NamedTuple):
    """What an SHS with ``sees_home`` set is shown at a step in place of the observation: the
    home's hidden state (who is home, their clothing and progress) and the frozen occupants."""

    observation: Observation
    home_state: HomeState
    home_params: HomeParams


class Step(NamedTuple):
    """One step as the SHS lived it: what it saw, did, was scored, and what happened."""

    observation: Observation  # before the SHS acted
    action: jax.Array  # int32, the SHS action taken (``none`` when a proposal was held back)
    shs_reward: jax.Array  # float32, 0 if the SHS matched the occupant's TH primitive, else −1
    next_observation: Observation
    done: jax.Array  # bool, the episode ended with this step
    record: StepRecord  # the home's record of the step (with ground truth, for scoring only)


class PlayedEpisode(NamedTuple):
    """A finished episode: its phase, who was home, and its steps and traces stacked (S, ...)."""

    phase: jax.Array  # int32, 0 = training, 1 = test
    occupant: jax.Array  # int32, the true occupant (for logs; an SHS must not learn from it)
    steps: Step
    traces: Any


class EpisodeTotals(NamedTuple):
    """An episode's totals every controller logs."""

    occupant_reward: jax.Array  # the occupant's episode reward
    th_steps: jax.Array  # steps the occupant spent setting TH
    shs_reward: jax.Array  # the SHS's episode reward
    shs_moves: jax.Array  # SHS actions other than ``none`` taken


def no_exploration(index, episodes: int) -> jax.Array:
    """ε = 0 in every training episode (an SHS that learns without exploring)."""
    return jnp.float32(0.0)


class Shs(NamedTuple):
    """A smart home system: its pure functions and the facts the protocol needs about it."""

    init: Callable[..., Any]  # (key or None) -> state
    begin: Callable[..., Any]  # (state) -> episode
    act: Callable[..., tuple[Any, Proposal]]  # (key, state, episode, observation, epsilon)
    observe: Callable[..., tuple[Any, Any]]  # (state, episode, step) -> (episode, trace)
    end_episode: Callable[..., tuple[Any, Any]]  # (key, state, episode, played, learning)
    # (training episode index, training episodes) -> ε of that episode
    exploration: Callable[..., jax.Array] = no_exploration
    test_epsilon: float = 0.0  # ε at test
    shadow_training: bool = True  # SPEC §4: training actions scored, not applied
    learns_at_test: bool = False  # whether test episodes update the state
    yield_on_override: bool = True  # stop acting in an episode once the occupant undid a move
    # Whether ``init`` / ``end_episode`` draw random numbers: a key is split off for them only
    # then, so a controller that needs none sees the same keys as before it had this interface.
    random_init: bool = False
    random_learning: bool = False
    # A yardstick, not a controller: ``act`` sees the home's hidden state (a HomeView).
    sees_home: bool = False


class ProtocolResult(NamedTuple):
    """Every episode's log (leading axis: episodes, training first, then test) and the state."""

    log: Any
    state: Any


# -- acting rules shared by every controller --------------------------------------------------


def press_threshold(saving: float, wrong_move_cost: float) -> float:
    """The press probability above which pressing a button for the occupant pays: pressed when
    the occupant would have (probability p) it saves ``saving`` (their press, reward units);
    pressed when they would not, it costs ``wrong_move_cost`` (their undo press and a step off
    their TH). p · saving − (1 − p) · cost > 0 ⇔ p > cost / (saving + cost)."""
    return wrong_move_cost / (saving + wrong_move_cost)


def check_acting(owner: str, config) -> None:
    """The configs' one error (``bayes_home.config.reject``) unless ``config.acting`` is one of
    ``ACTING_RULES`` and its ``press_saving`` and ``wrong_move_cost`` are positive rewards."""
    if config.acting not in ACTING_RULES:
        reject(owner, "acting", config.acting, f"one of {ACTING_RULES}")
    for name in ("press_saving", "wrong_move_cost"):
        value = getattr(config, name)
        if not (math.isfinite(value) and value > 0):
            reject(owner, name, value, "a positive reward (occupant reward units)")


def press_probabilities(counts, prior: float) -> jax.Array:
    """P(the occupant presses each SHS action's button | this state) from counts (…, 5) of what
    occupants pressed there (``none``: did not set TH), with a symmetric Dirichlet prior of total
    weight ``prior`` (a state never seen gives 1/5 each)."""
    return (counts + prior / N_SHS_ACTIONS) / (counts.sum(-1, keepdims=True) + prior)


def press_log_evidence(counts, prior: float) -> jax.Array:
    """Log probability (nats) of the presses behind ``counts`` (…, 5), in the order they came,
    under :func:`press_probabilities`' model: each state's buttons drawn from its own
    probabilities, those from the symmetric Dirichlet of total weight ``prior`` (the
    Dirichlet-multinomial marginal likelihood without the multinomial coefficient, which does not
    depend on ``prior``). Summed over the states; comparing priors on trained counts is how the
    POSHS's default was chosen (``PoshsConfig.press_prior``)."""
    counts = jnp.asarray(counts, jnp.float32)
    weight = jnp.float32(prior)
    per_state = (
        jax.scipy.special.gammaln(weight)
        - jax.scipy.special.gammaln(counts.sum(-1) + weight)
        + (
            jax.scipy.special.gammaln(counts + weight / N_SHS_ACTIONS)
            - jax.scipy.special.gammaln(weight / N_SHS_ACTIONS)
        ).sum(-1)
    )
    return per_state.sum()


def gain_expected(probability, action, threshold) -> jax.Array:
    """Whether applying ``action`` pays: ``probability``, the chance that the occupant presses its
    button, above ``threshold`` (:func:`press_threshold`). ``none`` always passes."""
    return (action == SHS_NONE) | (probability > threshold)


def belief_gate(belief, threshold) -> jax.Array:
    """Whether the belief (probabilities over pool entries) puts at least ``threshold`` on one
    entry: the POSHS acts ahead of the occupant only when it is that sure who is home."""
    return belief.max() >= threshold


def action_margin_met(q_values, action, margin) -> jax.Array:
    """Whether Q-values (5,) make ``action`` safe to apply ahead of the occupant.

    In shadow training an SHS's reward is 0 when it matches the occupant's primitive and −1
    otherwise, and the next state does not depend on its action, so Q(a) − Q(none) estimates
    P(occupant presses a) − P(occupant leaves TH); ``action`` needs that margin ≥ ``margin``
    (e.g. 0.8 asks the occupant to press a at least 90 % of the time). ``none`` always passes.
    """
    return (action == SHS_NONE) | (q_values[action] - q_values[SHS_NONE] >= margin)


def press_share_met(presses, observation: Observation, action, share) -> jax.Array:
    """Whether the occupants pressed ``action``'s button in at least ``share`` of the training
    steps at this (activity, T, H); ``presses`` (3, nT, nH, 5) counts what they pressed there
    (``none`` when not setting TH). ``share`` 0 always passes."""
    seen = presses[observation.activity, observation.temperature_index, observation.humidity_index]
    return seen[action] / jnp.maximum(seen.sum(), 1.0) >= share


def undoes_shs_action(shs_action, occupant_action) -> jax.Array:
    """Whether the occupant's primitive reverses the SHS's move of the same step (e.g. SHS incT,
    occupant decT). ``none`` is never undone."""
    reverse = (jnp.asarray(shs_action) ^ 1) + 2  # incT <-> decT, incH <-> decH, as occupant codes
    return (shs_action != SHS_NONE) & (occupant_action == reverse)


def yields(overridden, action, occupant_action, yield_on_override: bool) -> jax.Array:
    """Whether the SHS holds back for the rest of the episode: it did already, or the occupant
    just undid its move (e.g. SHS incT, occupant decT) and ``yield_on_override`` is set."""
    return overridden | (undoes_shs_action(action, occupant_action) & yield_on_override)


def episode_presses(record: StepRecord, shape) -> jax.Array:
    """What the occupant pressed (as an SHS action; ``none`` when not setting TH) at each
    (activity, T, H) where it acted, counted over an episode's records (S,) into ``shape``
    (3, nT, nH, 5)."""
    pressed = pressed_button(record.occupant_action)
    here = (record.activity, record.temperature_index, record.humidity_index, pressed)
    return jnp.zeros(shape).at[here].add(record.active)


def episode_totals(record: StepRecord) -> EpisodeTotals:
    """The totals of an episode's records (S,)."""
    return EpisodeTotals(
        occupant_reward=record.reward.sum(),
        th_steps=(record.active & ~record.valid).sum(),
        shs_reward=record.shs_reward.sum(),
        shs_moves=(record.active & (record.shs_action != SHS_NONE)).sum(),
    )


# -- the protocol -----------------------------------------------------------------------------


def who_is_home(key_who, key_order, n_occupants: int, train_episodes: int, test_episodes: int):
    """Who is home in each episode of an SHS's training and test (SPEC §8): a random occupant per
    training episode, then ``test_episodes`` per occupant in a random order.

    Returns (who (train_episodes,), order (n_occupants · test_episodes,)).
    """
    if train_episodes < 1 or test_episodes < 1:
        raise ValueError(
            f"train_episodes = {train_episodes}, test_episodes = {test_episodes}: both must be ≥ 1"
        )
    who = jax.random.randint(key_who, (train_episodes,), 0, n_occupants)
    order = jax.random.permutation(key_order, jnp.repeat(jnp.arange(n_occupants), test_episodes))
    return who, order


class Plan(NamedTuple):
    """The random draws of a protocol run: keys and who is home in each episode."""

    init_key: jax.Array | None  # for ``shs.init`` (None if it draws no random numbers)
    train_keys: jax.Array  # (train_episodes,) one key per training episode
    train_occupants: jax.Array  # (train_episodes,) int32, who is home in each
    test_keys: jax.Array  # (n_occupants · test_episodes,)
    test_occupants: jax.Array  # (n_occupants · test_episodes,) int32


def plan_protocol(
    shs: Shs, key: jax.Array, n_occupants: int, train_episodes: int, test_episodes: int
) -> Plan:
    """The keys and occupants :func:`run_protocol` uses, from its ``key``."""
    if shs.random_init:
        key_init, key_train, key_test, key_who, key_order = jax.random.split(key, 5)
    else:
        key_init = None
        key_train, key_test, key_who, key_order = jax.random.split(key, 4)
    who, order = who_is_home(key_who, key_order, n_occupants, train_episodes, test_episodes)
    return Plan(
        init_key=key_init,
        train_keys=jax.random.split(key_train, train_episodes),
        train_occupants=who,
        test_keys=jax.random.split(key_test, order.shape[0]),
        test_occupants=order,
    )


def play_episode(shs: Shs, home: HomeConfig, applied):
    """``play(key, state, home_params, occupant, epsilon) -> (episode, steps, traces)``: one
    episode with the SHS acting; ``applied`` (a Python bool, or traced: one program for both
    modes) says whether its actions change TH."""
    env = make_home(home)  # ``applied`` goes to each step, overriding home.shs_applied

    def play(key, state, home_params: HomeParams, occupant, epsilon):
        key_reset, key_steps = jax.random.split(key)
        observation, home_state = env.reset(key_reset, home_params, occupant)

        def step(carry, key_step):
            home_state, observation, episode, overridden = carry
            key_act, key_env = jax.random.split(key_step)
            seen = HomeView(observation, home_state, home_params) if shs.sees_home else observation
            episode, proposal = shs.act(key_act, state, episode, seen, epsilon)
            # applied: ahead of the occupant only when sure, and not after being overruled
            gated = jnp.where(proposal.sure & ~overridden, proposal.action, SHS_NONE)
            action = where_flag(applied, gated, proposal.action)
            next_observation, home_state, shs_reward, done, record = env.step(
                key_env, home_state, action, home_params, shs_applied=applied
            )
            overridden = yields(overridden, action, record.occupant_action, shs.yield_on_override)
            lived = Step(observation, action, shs_reward, next_observation, done, record)
            episode, trace = shs.observe(state, episode, lived)
            return (home_state, next_observation, episode, overridden), (lived, trace)

        start = (home_state, observation, shs.begin(state), jnp.bool_(False))
        (_, _, episode, _), (steps, traces) = jax.lax.scan(
            step, start, jax.random.split(key_steps, home.max_steps)
        )
        return episode, steps, traces

    return play


def run_episode(shs: Shs, home: HomeConfig, applied, learning, phase):
    """``run(key, state, home_params, occupant, epsilon) -> (state, log)``: one episode of the
    protocol, played (``applied`` or in shadow mode) and ended (``learning`` or not); ``phase``
    (0 training, 1 test) goes into the log. ``applied``, ``learning`` and ``phase`` are Python
    values, or traced ones (one program then serves both phases: ``learning`` picks, with
    ``lax.cond``, which of ``end_episode``'s two forms runs; the SHS still gets a Python bool)."""
    play = play_episode(shs, home, applied)
    static = isinstance(learning, bool)

    def end(learns: bool, key_learn, state, episode, played):
        return shs.end_episode(key_learn if learns else None, state, episode, played, learns)

    def run(key, state, home_params: HomeParams, occupant, epsilon):
        key_learn = None
        if shs.random_learning and static and learning:
            key, key_learn = jax.random.split(key)
        elif shs.random_learning and not static:  # the play key as the static forms have it
            key, key_learn = jax.lax.cond(
                learning, lambda k: tuple(jax.random.split(k)), lambda k: (k, k), key
            )
        episode, steps, traces = play(key, state, home_params, occupant, epsilon)
        occupant = jnp.asarray(occupant, jnp.int32)
        played = PlayedEpisode(jnp.asarray(phase, jnp.int32), occupant, steps, traces)
        if static:
            return end(learning, key_learn, state, episode, played)
        return jax.lax.cond(
            learning,
            functools.partial(end, True),
            functools.partial(end, False),
            key_learn,
            state,
            episode,
            played,
        )

    return run


def run_protocol(
    shs: Shs,
    key: jax.Array,
    home_params: HomeParams,
    home: HomeConfig,
    train_episodes: int,
    test_episodes: int,
) -> ProtocolResult:
    """Train an SHS with frozen occupants, then test it (SPEC §8).

    Training: ``train_episodes`` episodes, a random occupant each, the SHS in shadow mode unless
    ``shs.shadow_training`` is False, ε = ``shs.exploration(index, train_episodes)``. Test:
    ``test_episodes`` per occupant in a random order, SHS applied, ε = ``shs.test_epsilon``, the
    state updated only if ``shs.learns_at_test``. Keys and occupants: :func:`plan_protocol`.
    ``home_params`` holds the frozen occupants (computed outside any jit). jit with ``shs``,
    ``home`` and the episode counts static; vmap over ``key`` and ``home_params`` for many seeds.
    Training and test episodes are one scan (one episode program to compile): their phase, ε,
    mode (shadow or applied) and learning flag are data of each episode.
    """
    n_occupants = home_params.pmv.shape[0]
    plan = plan_protocol(shs, key, n_occupants, train_episodes, test_episodes)
    keys = jnp.concatenate([plan.train_keys, plan.test_keys])
    occupants = jnp.concatenate([plan.train_occupants, plan.test_occupants])

    def step(state, inputs):
        key, occupant, index = inputs
        test = index >= train_episodes
        # One scan over both phases, so the episode program is compiled once: where the phases
        # differ (shadow training, learning at test) the difference is per-episode data.
        applied = test if shs.shadow_training else True
        learning = True if shs.learns_at_test else ~test
        epsilon = jnp.where(test, shs.test_epsilon, shs.exploration(index, train_episodes))
        run = run_episode(shs, home, applied, learning, test.astype(jnp.int32))
        return run(key, state, home_params, occupant, epsilon)

    state, log = jax.lax.scan(
        step, shs.init(plan.init_key), (keys, occupants, jnp.arange(keys.shape[0]))
    )
    return ProtocolResult(log=log, state=state)
