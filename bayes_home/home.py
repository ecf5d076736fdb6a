"""The simulated home as a functional JAX environment, the occupant's hierarchical policy inside.

One environment step is one primitive action of the occupant (SPEC §1). At every step the smart
home system (SHS) acts first, from its observation (activity, T, H); then the occupant acts on the
(possibly changed) TH. The occupant is a hierarchical Q-learner (SPEC §3):

- the **root** chooses the next unfinished activity (state: the progress of all three);
- the **activity level** of activity k chooses ``continue``, ``leave`` or ``setTH`` in (t_k, T, H);
- the **TH-setting option** chooses one of ``incT, decT, incH, decH`` in (k, T, H) and returns.

Design choices, all documented in the README:

- An activity is complete when its progress reaches 40, by ``continue`` (or ``leave``) at t = 39.
- The root is an SMDP learner: a stint (from choosing an activity to leaving or completing it)
  returns the discounted sum of the occupant's rewards, and the next root value is discounted by
  γ_root per primitive step. Root ties are broken at random, so the order in which equally valued
  activities are offered is shuffled per episode.
- ``leave`` ends the activity level's episode (its target is the cost alone); ``continue`` at
  t = 39 is terminal for the activity level.
- ``HomeConfig.skip_clamped_buttons`` says when the TH-setting option never chooses a primitive
  the grid's end would clamp to no change: by default only for frozen occupants (README).
- The TH-setting option lasts one primitive. Its value target is its cost (the occupant's effort,
  optionally shaped by the PMV improvement) plus the discounted change of the activity level's
  value it brings about; its own state has no progress t, so the change, not the value, is shared.

The same transition serves training (``learning=True`` updates the Q-tables) and frozen
simulation. Q-tables carry a leading occupant axis; the state says which occupant is home, so
``jax.vmap`` over states runs many homes sharing the same trained occupants.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.comfort import comfort_penalty, pmv_grid
from bayes_home.config import (
    ACTIVITY_LENGTH,
    N_ACTIVITIES,
    HomeConfig,
    OccupantSpec,
    TrainingConfig,
)
from bayes_home.schedules import activity_rewards, leave_costs

__all__ = [
    "ACTIVITY_ACTIONS",
    "OCCUPANT_ACTIONS",
    "SHS_ACTIONS",
    "SHS_NONE",
    "Experience",
    "Home",
    "HomeParams",
    "HomeState",
    "Observation",
    "OccupantTables",
    "StepRecord",
    "home_params",
    "make_home",
    "initial_tables",
    "shs_protocol",
    "sure_of_action",
    "undoes_shs_action",
]

# Occupant primitives (index = code); TH primitives have the SHS's codes shifted by 2.
OCCUPANT_ACTIONS = ("continue", "leave", "incT", "decT", "incH", "decH")
# SHS actions (SPEC §4); the first four change TH like the occupant's, "none" leaves it.
SHS_ACTIONS = ("incT", "decT", "incH", "decH", "none")
SHS_NONE = 4
ACTIVITY_ACTIONS = ("continue", "leave", "setTH")  # activity-level actions of the occupant
CONTINUE, LEAVE, SET_TH = 0, 1, 2
N_TH_ACTIONS = 4
_TEMPERATURE_MOVE = jnp.array(
    [1, -1, 0, 0, 0], dtype=jnp.int32
)  # per TH action code, in grid steps
_HUMIDITY_MOVE = jnp.array([0, 0, 1, -1, 0], dtype=jnp.int32)


class OccupantTables(NamedTuple):
    """Q-tables of the occupants, each with a leading occupant axis of size n."""

    root: jax.Array  # (n, 41, 41, 41, 3): choose activity k given the progress of all three
    activity: jax.Array  # (n, 3, 40, nT, nH, 3): continue, leave, setTH
    setting: jax.Array  # (n, 3, nT, nH, 4): incT, decT, incH, decH


class HomeParams(NamedTuple):
    """What the home needs at run time: schedules, each occupant's comfort tables and Q-tables."""

    activity_reward: jax.Array  # (3, 40), reward of continue
    leave_cost: jax.Array  # (3, 40), cost of leave (subtracted)
    pmv: jax.Array  # (n, 3, nT, nH), PMV of each occupant at each activity and grid point
    penalty: jax.Array  # (n, 3, nT, nH), comfort penalty of continue (≤ 0)
    tables: OccupantTables


class HomeState(NamedTuple):
    """State of one home during an episode."""

    occupant: jax.Array  # int32, index of the occupant who is home (never observed by an SHS)
    temperature_index: jax.Array  # int32, grid index of T
    humidity_index: jax.Array  # int32, grid index of H
    progress: jax.Array  # int32 (3,), progress t_k of each activity, 40 = complete
    activity: jax.Array  # int32, the activity the occupant is in
    step: jax.Array  # int32, primitive steps taken this episode
    done: jax.Array  # bool, episode over (all complete or timer)
    stint_start: jax.Array  # int32 (3,), progress when the root chose the current activity
    stint_return: jax.Array  # float32, discounted occupant reward since then (root's SMDP reward)
    stint_discount: jax.Array  # float32, γ_root ** (steps since then)


class Observation(NamedTuple):
    """What an SHS observes: the activity and the TH grid indices (never the occupant)."""

    activity: jax.Array
    temperature_index: jax.Array
    humidity_index: jax.Array


class Experience(NamedTuple):
    """What one step teaches the occupant: indices, reward and bootstrap points of each level."""

    live: jax.Array  # bool, a real step (padding teaches nothing)
    occupant: jax.Array
    activity: jax.Array
    progress: jax.Array  # t_k before the step
    temperature_index: jax.Array  # TH at which the occupant acted
    humidity_index: jax.Array
    choice: jax.Array  # activity-level action
    th_action: jax.Array  # option action (used when choice is setTH)
    reward: jax.Array
    next_progress: jax.Array  # t_k to bootstrap from (clamped to 39)
    next_temperature_index: jax.Array
    next_humidity_index: jax.Array
    activity_over: jax.Array  # bool, leave or completion: terminal for the activity level
    stint_start: jax.Array  # root state (progress of all three) when the stint began
    stint_return: jax.Array  # discounted stint reward including this step
    stint_discount: jax.Array  # γ_root ** stint length
    root_progress: jax.Array  # progress of all three after the step
    root_update: jax.Array  # bool, the stint ended (or the episode did): update the root


class StepRecord(NamedTuple):
    """One step as logged: all an SHS may observe plus the ground truth for scoring."""

    active: jax.Array  # bool, a real step (False for padding after the episode ended)
    occupant: jax.Array  # int32, true occupant index
    activity: jax.Array  # int32
    temperature: jax.Array  # float32 °C at which the occupant acted (after the SHS action)
    humidity: jax.Array  # float32 %RH
    occupant_action: jax.Array  # int32, index into OCCUPANT_ACTIONS
    shs_action: jax.Array  # int32, index into SHS_ACTIONS
    valid: jax.Array  # bool, continue or leave: the occupant is not changing TH
    reward: jax.Array  # float32, the occupant's reward
    shs_reward: jax.Array  # float32, 0 if the SHS matched the occupant's TH primitive, else −1


class Home(NamedTuple):
    """The environment's pure functions, configuration bound at build time."""

    reset: object  # (key, params, occupant, epsilon=0.0) -> (Observation, HomeState)
    step: object  # (key, state, shs_action, params, epsilon=0.0)
    #              -> (obs, state, shs_reward, done, record)
    transition: object  # (key, state, shs_action, params, epsilon, alpha, learning)
    #                    -> (state, tables, record, experience)
    learn: object  # (tables, experience, pmv, alpha) -> tables


def initial_tables(n_occupants: int, home: HomeConfig, training: TrainingConfig) -> OccupantTables:
    """Q-tables at the start of training.

    [choice] With ``training.optimistic_start`` the activity level starts from an upper bound of
    its value: ``continue`` from the discounted sum of the activity's remaining rewards as if every
    step were comfortable, ``setTH`` from that less one effort, ``leave`` from its exact (terminal)
    value −c_k(t). Unvisited comfortable TH then looks as good as it truly is, so ε-greedy finds it
    within the paper's 350 episodes; from zeros, reaching a TH six steps away by chance is too rare.
    Root and TH-option tables start at zero.
    """
    n_t, n_h = home.grid.n_temperatures, home.grid.n_humidities
    levels = ACTIVITY_LENGTH + 1
    activity = np.zeros((N_ACTIVITIES, ACTIVITY_LENGTH, 3), np.float32)
    if training.optimistic_start:
        rewards = activity_rewards()
        bound = np.zeros((N_ACTIVITIES, ACTIVITY_LENGTH + 1), np.float32)
        for t in range(ACTIVITY_LENGTH - 1, -1, -1):
            bound[:, t] = rewards[:, t] + training.discount_activity * bound[:, t + 1]
        activity[..., CONTINUE] = bound[:, :-1]
        activity[..., SET_TH] = training.discount_activity_setting * bound[:, :-1] - (
            training.setting_effort
        )
        activity[..., LEAVE] = -leave_costs()
    activity = np.broadcast_to(
        activity[None, :, :, None, None, :],
        (n_occupants, N_ACTIVITIES, ACTIVITY_LENGTH, n_t, n_h, 3),
    )
    return OccupantTables(
        root=jnp.zeros((n_occupants, levels, levels, levels, N_ACTIVITIES)),
        activity=jnp.asarray(activity),
        setting=jnp.zeros((n_occupants, N_ACTIVITIES, n_t, n_h, N_TH_ACTIONS)),
    )


def home_params(
    occupants: tuple[OccupantSpec, ...],
    home: HomeConfig,
    tables: OccupantTables | None = None,
    training: TrainingConfig | None = None,
) -> HomeParams:
    """Tabulate PMV and comfort penalty once per occupant (SPEC §2) and bundle the schedules."""
    grid = home.grid
    pmv = np.stack(
        [
            np.asarray(
                pmv_grid(
                    grid.temperatures,
                    grid.humidities,
                    np.asarray(spec.met),
                    spec.clothing,
                    home.mean_radiant_temperature,
                    home.air_speed,
                    home.external_work,
                )
            )
            for spec in occupants
        ]
    ).astype(np.float32)
    bands = np.array([spec.band for spec in occupants], dtype=np.float32)[:, None, None, None]
    penalty = np.asarray(comfort_penalty(pmv, bands), dtype=np.float32)
    return HomeParams(
        activity_reward=jnp.asarray(activity_rewards()),
        leave_cost=jnp.asarray(leave_costs()),
        pmv=jnp.asarray(pmv),
        penalty=jnp.asarray(penalty),
        tables=(
            initial_tables(len(occupants), home, training or TrainingConfig())
            if tables is None
            else tables
        ),
    )


def _epsilon_greedy(key, q, epsilon, allowed=None):
    """ε-greedy over the allowed actions; ties among the best are broken uniformly at random.

    With ``epsilon`` the Python number 0 (a frozen occupant) the choice is the plain argmax, ties
    going to the lowest index: no random numbers are drawn, which keeps frozen rollouts fast.
    """
    allowed = jnp.ones(q.shape, bool) if allowed is None else allowed
    masked = jnp.where(allowed, q, -jnp.inf)
    if isinstance(epsilon, int | float) and epsilon == 0:
        return jnp.argmax(masked)
    key_explore, key_pick = jax.random.split(key)
    best = allowed & (masked == masked.max())
    explore = jax.random.uniform(key_explore) < epsilon
    candidates = jnp.where(explore, allowed, best)
    return jax.random.categorical(key_pick, jnp.where(candidates, 0.0, -jnp.inf))


def _move(temperature_index, humidity_index, th_action, n_temperatures, n_humidities):
    """Apply a TH action code (incT, decT, incH, decH, none) on the grid, clamped at its ends."""
    temperature_index = jnp.clip(
        temperature_index + _TEMPERATURE_MOVE[th_action], 0, n_temperatures - 1
    )
    humidity_index = jnp.clip(humidity_index + _HUMIDITY_MOVE[th_action], 0, n_humidities - 1)
    return temperature_index, humidity_index


def _q_update(table, index, target, alpha):
    """Tabular Q-learning update of one entry: Q ← Q + α (target − Q)."""
    return table.at[index].add(alpha * (target - table[index]))


def undoes_shs_action(shs_action, occupant_action) -> jax.Array:
    """Whether the occupant's primitive reverses the SHS's move of the same step (e.g. SHS incT,
    occupant decT). ``none`` is never undone."""
    reverse = (jnp.asarray(shs_action) ^ 1) + 2  # incT <-> decT, incH <-> decH, as occupant codes
    return (shs_action != SHS_NONE) & (occupant_action == reverse)


def shs_protocol(key_who, key_order, n_occupants: int, train_episodes: int, test_episodes: int):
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


def sure_of_action(q_values, action, confidence) -> jax.Array:
    """Whether an SHS's Q-values (5,) make ``action`` safe to apply ahead of the occupant.

    In shadow training an SHS's reward is 0 when it matches the occupant's primitive and −1
    otherwise, and the next state does not depend on its action, so Q(a) − Q(none) estimates
    P(occupant presses a) − P(occupant leaves TH). ``action`` is applied only if that margin is at
    least 2·confidence − 1 (``none`` always is): e.g. confidence 0.9 asks for 0.8.
    """
    margin = q_values[action] - q_values[SHS_NONE]
    return (action == SHS_NONE) | (margin >= 2 * confidence - 1)


def make_home(home: HomeConfig, training: TrainingConfig | None = None) -> Home:
    """Build the home's reset/step functions for a configuration (shapes fixed by Python ints)."""
    training = TrainingConfig() if training is None else training
    grid = home.grid
    n_t, n_h = grid.n_temperatures, grid.n_humidities
    reset_t, reset_h = grid.reset_index
    temperatures = jnp.asarray(grid.temperatures, dtype=jnp.float32)
    humidities = jnp.asarray(grid.humidities, dtype=jnp.float32)
    gamma_activity = training.discount_activity
    gamma_activity_setting = training.discount_activity_setting
    gamma_root = training.discount_root
    gamma_setting = training.discount_setting
    effort = training.setting_effort
    shaping = training.setting_shaping

    def choose_activity(key, tables, occupant, progress, epsilon):
        unfinished = progress < ACTIVITY_LENGTH
        q = tables.root[occupant, progress[0], progress[1], progress[2]]
        return _epsilon_greedy(key, q, epsilon, unfinished)

    def observe(state):
        return Observation(state.activity, state.temperature_index, state.humidity_index)

    def reset(key, params: HomeParams, occupant, epsilon=0.0):
        key_start, key_root = jax.random.split(key)
        if grid.random_reset:
            key_t, key_h = jax.random.split(key_start)
            t_index = jax.random.randint(key_t, (), 0, n_t)
            h_index = jax.random.randint(key_h, (), 0, n_h)
        else:
            t_index, h_index = jnp.int32(reset_t), jnp.int32(reset_h)
        progress = jnp.zeros(N_ACTIVITIES, jnp.int32)
        occupant = jnp.asarray(occupant, jnp.int32)
        state = HomeState(
            occupant=occupant,
            temperature_index=jnp.asarray(t_index, jnp.int32),
            humidity_index=jnp.asarray(h_index, jnp.int32),
            progress=progress,
            activity=choose_activity(key_root, params.tables, occupant, progress, epsilon).astype(
                jnp.int32
            ),
            step=jnp.int32(0),
            done=jnp.bool_(False),
            stint_start=progress,
            stint_return=jnp.float32(0.0),
            stint_discount=jnp.float32(1.0),
        )
        return observe(state), state

    def learn(tables: OccupantTables, e: Experience, pmv, alpha) -> OccupantTables:
        """Q-learning updates of all three levels from one step's experience."""
        alpha = jnp.where(e.live, alpha, 0.0)  # padding steps change nothing
        i, k, t = e.occupant, e.activity, e.progress
        here = (i, k, t, e.temperature_index, e.humidity_index)
        setting = e.choice == SET_TH
        # Activity level: continue bootstraps from t + 1, setTH from the same t at the new TH.
        next_value = tables.activity[
            i, k, e.next_progress, e.next_temperature_index, e.next_humidity_index
        ].max()
        discount = jnp.where(setting, gamma_activity_setting, gamma_activity)
        activity_target = e.reward + discount * jnp.where(e.activity_over, 0.0, next_value)
        activity_table = _q_update(tables.activity, (*here, e.choice), activity_target, alpha)
        # TH option: its cost (optionally shaped by the PMV improvement) plus the change of the
        # activity level's value it brings about (its own state has no t).
        pmv_gain = jnp.abs(pmv[i, k, e.temperature_index, e.humidity_index]) - jnp.abs(
            pmv[i, k, e.next_temperature_index, e.next_humidity_index]
        )
        current_value = tables.activity[here].max()
        setting_target = -effort + shaping * pmv_gain + gamma_setting * (next_value - current_value)
        setting_table = _q_update(
            tables.setting,
            (i, k, e.temperature_index, e.humidity_index, e.th_action),
            setting_target,
            jnp.where(setting, alpha, 0.0),
        )
        # Root (SMDP): when the stint ends, or the timer cuts it, the stint's return plus the
        # discounted value of the best unfinished activity from the new progress.
        progress = e.root_progress
        unfinished = progress < ACTIVITY_LENGTH
        root_next = tables.root[i, progress[0], progress[1], progress[2]]
        root_next_value = jnp.where(
            unfinished.any(), jnp.where(unfinished, root_next, -jnp.inf).max(), 0.0
        )
        start = e.stint_start
        root_table = _q_update(
            tables.root,
            (i, start[0], start[1], start[2], k),
            e.stint_return + e.stint_discount * root_next_value,
            jnp.where(e.root_update, alpha, 0.0),
        )
        return OccupantTables(root_table, activity_table, setting_table)

    def transition(key, state: HomeState, shs_action, params: HomeParams, epsilon, alpha, learning):
        """One primitive step; with ``learning`` the occupant's Q-tables are updated."""
        key_activity, key_setting, key_root = jax.random.split(key, 3)
        tables, i = params.tables, state.occupant
        shs_action = jnp.asarray(shs_action, jnp.int32)
        # 1. The SHS acts first (unless it is in shadow mode).
        if home.shs_applied:
            t_index, h_index = _move(
                state.temperature_index, state.humidity_index, shs_action, n_t, n_h
            )
        else:
            t_index, h_index = state.temperature_index, state.humidity_index
        # 2. The occupant: activity level, then (if it sets TH) the option, one primitive.
        k = state.activity
        t = state.progress[k]
        choice = _epsilon_greedy(key_activity, tables.activity[i, k, t, t_index, h_index], epsilon)
        # Skipping clamped buttons, the option only presses buttons that do something.
        skip = home.skip_clamped_buttons == "always" or (
            home.skip_clamped_buttons == "frozen" and not learning
        )
        movable = jnp.array(
            [t_index < n_t - 1, t_index > 0, h_index < n_h - 1, h_index > 0], dtype=bool
        ) | (not skip)
        th_action = _epsilon_greedy(
            key_setting, tables.setting[i, k, t_index, h_index], epsilon, movable
        )
        setting = choice == SET_TH
        primitive = jnp.where(setting, 2 + th_action, choice)
        next_t_index, next_h_index = _move(
            t_index, h_index, jnp.where(setting, th_action, SHS_NONE), n_t, n_h
        )
        reward = jnp.select(
            [choice == CONTINUE, choice == LEAVE],
            [
                params.activity_reward[k, t] + params.penalty[i, k, t_index, h_index],
                -params.leave_cost[k, t],
            ],
            -effort,
        )
        next_progress = state.progress.at[k].add(jnp.where(setting, 0, 1))
        completed = next_progress[k] >= ACTIVITY_LENGTH
        stint_over = (choice == LEAVE) | completed
        all_complete = jnp.all(next_progress >= ACTIVITY_LENGTH)
        next_step = state.step + 1
        done = all_complete | (next_step >= home.max_steps)
        stint_return = state.stint_return + state.stint_discount * reward
        stint_discount = state.stint_discount * gamma_root

        experience = Experience(
            live=~state.done,
            occupant=i,
            activity=k,
            progress=t,
            temperature_index=t_index,
            humidity_index=h_index,
            choice=choice,
            th_action=th_action,
            reward=reward,
            next_progress=jnp.minimum(next_progress[k], ACTIVITY_LENGTH - 1),
            next_temperature_index=next_t_index,
            next_humidity_index=next_h_index,
            activity_over=(choice == LEAVE) | completed,
            stint_start=state.stint_start,
            stint_return=stint_return,
            stint_discount=stint_discount,
            root_progress=next_progress,
            root_update=stint_over | done,
        )
        if learning:
            tables = learn(tables, experience, params.pmv, alpha)

        # 3. After a leave or a completion the root picks the next unfinished activity.
        next_activity = jnp.where(
            stint_over & ~all_complete,
            choose_activity(key_root, tables, i, next_progress, epsilon),
            k,
        ).astype(jnp.int32)
        target_shs = jnp.where(setting, th_action, SHS_NONE)
        record = StepRecord(
            active=~state.done,
            occupant=i,
            activity=k,
            temperature=temperatures[t_index],
            humidity=humidities[h_index],
            occupant_action=primitive.astype(jnp.int32),
            shs_action=shs_action,
            valid=~setting & ~state.done,
            reward=jnp.where(state.done, 0.0, reward),
            shs_reward=jnp.where((shs_action == target_shs) | state.done, 0.0, -1.0),
        )
        new_state = HomeState(
            occupant=i,
            temperature_index=next_t_index.astype(jnp.int32),
            humidity_index=next_h_index.astype(jnp.int32),
            progress=next_progress,
            activity=next_activity,
            step=next_step,
            done=done,
            stint_start=jnp.where(stint_over, next_progress, state.stint_start),
            stint_return=jnp.where(stint_over, 0.0, stint_return),
            stint_discount=jnp.where(stint_over, 1.0, stint_discount),
        )
        # Once the episode is over the state stays put (padding steps of a fixed-length scan).
        new_state = jax.tree.map(lambda old, new: jnp.where(state.done, old, new), state, new_state)
        return new_state, tables, record, experience

    def step(key, state, shs_action, params: HomeParams, epsilon=0.0):
        """Gymnax-style step with frozen occupants: (obs, state, shs_reward, done, record)."""
        new_state, _, record, _ = transition(key, state, shs_action, params, epsilon, 0.0, False)
        return observe(new_state), new_state, record.shs_reward, new_state.done, record

    return Home(reset=reset, step=step, transition=transition, learn=learn)
