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

import functools
from collections.abc import Callable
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
    clothing_level_count,
)
from bayes_home.policy import (
    ACTIVITY_ACTIONS,
    CONTINUE,
    LEAVE,
    N_TH_ACTIONS,
    SET_TH,
    ChoiceDraws,
    Experience,
    OccupantTables,
    choice_draws,
    drawn_choice,
    frozen,
    initial_tables,
    learn,
)
from bayes_home.schedules import activity_rewards, leave_costs
from bayes_home.threefry import use_unrolled_threefry

__all__ = [
    "OCCUPANT_ACTIONS",
    "SHS_ACTIONS",
    "SHS_NONE",
    "Home",
    "HomeParams",
    "HomeState",
    "Observation",
    "StepDraws",
    "StepRecord",
    "greedy_press",
    "home_params",
    "imitation_reward",
    "make_home",
    "move_th",
    "pressable_buttons",
    "pressed_button",
    "step_draws",
    "where_flag",
]

# Occupant primitives (index = code); TH primitives have the SHS's codes shifted by 2.
OCCUPANT_ACTIONS = ("continue", "leave", "incT", "decT", "incH", "decH")
# SHS actions (SPEC §4); the first four change TH like the occupant's, "none" leaves it.
SHS_ACTIONS = ("incT", "decT", "incH", "decH", "none")
SHS_NONE = 4
# Per TH action code, in grid steps. NumPy at import: creating a JAX array here would start JAX's
# backend, after which its distributed runtime (reproduce --coordinator) can no longer start.
_TEMPERATURE_MOVE = np.array([1, -1, 0, 0, 0], dtype=np.int32)
_HUMIDITY_MOVE = np.array([0, 0, 1, -1, 0], dtype=np.int32)
# The occupants' random numbers, the same bits drawn faster on the CPU (bayes_home.threefry).
UNROLLED_THREEFRY = use_unrolled_threefry()


def pressed_button(occupant_action) -> jax.Array:
    """The occupant's primitive (``OCCUPANT_ACTIONS`` index) as an SHS action: the TH button it
    pressed, ``none`` when it set no TH (continue, leave)."""
    occupant_action = jnp.asarray(occupant_action)
    return jnp.where(occupant_action >= 2, occupant_action - 2, SHS_NONE).astype(jnp.int32)


def imitation_reward(shs_action, pressed) -> jax.Array:
    """The SHS's reward (SPEC §4): 0 where its action is what the occupant pressed (an SHS
    action, ``none`` when it set no TH), else −1."""
    return jnp.where(shs_action == pressed, 0.0, -1.0)


class HomeParams(NamedTuple):
    """What the home needs at run time: schedules, each occupant's comfort tables and Q-tables."""

    activity_reward: jax.Array  # (3, 40), reward of continue
    leave_cost: jax.Array  # (3, 40), cost of leave (subtracted)
    pmv: jax.Array  # (n, C, 3, nT, nH), PMV per occupant, clothing level, activity, grid point
    penalty: jax.Array  # (n, C, 3, nT, nH), comfort penalty of continue (≤ 0)
    tables: OccupantTables


class HomeState(NamedTuple):
    """State of one home during an episode."""

    occupant: jax.Array  # int32, index of the occupant who is home (never observed by an SHS)
    clothing: jax.Array  # int32, the occupant's clothing level today (never observed either)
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


class StepRecord(NamedTuple):
    """One step as logged: all an SHS may observe plus the ground truth for scoring."""

    active: jax.Array  # bool, a real step (False for padding after the episode ended)
    occupant: jax.Array  # int32, true occupant index
    clothing: jax.Array  # int32, the occupant's clothing level this episode (ground truth too)
    activity: jax.Array  # int32
    temperature: jax.Array  # float32 °C at which the occupant acted (after the SHS action)
    humidity: jax.Array  # float32 %RH
    temperature_index: jax.Array  # int32, grid index of that temperature
    humidity_index: jax.Array  # int32, grid index of that humidity
    occupant_action: jax.Array  # int32, index into OCCUPANT_ACTIONS
    shs_action: jax.Array  # int32, index into SHS_ACTIONS
    valid: jax.Array  # bool, continue or leave: the occupant is not changing TH
    reward: jax.Array  # float32, the occupant's reward
    shs_reward: jax.Array  # float32, 0 if the SHS matched the occupant's TH primitive, else −1


class Home(NamedTuple):
    """The environment's pure functions, configuration bound at build time."""

    # (key, params, occupant, epsilon=0.0) -> (Observation, HomeState)
    reset: Callable[..., tuple[Observation, HomeState]]
    # (key, state, shs_action, params, epsilon=0.0, shs_applied=None)
    #   -> (obs, state, shs_reward, done, record)
    step: Callable[..., tuple[Observation, HomeState, jax.Array, jax.Array, StepRecord]]
    # (draws, state, shs_action, params, epsilon, alpha, learning, shs_applied=None)
    #   -> (state, tables, record, experience); draws from ``step_draws``
    transition: Callable[..., tuple[HomeState, OccupantTables, StepRecord, Experience]]
    learn: Callable[..., OccupantTables]  # (tables, experience, pmv, alpha) -> tables


def home_params(
    occupants: tuple[OccupantSpec, ...],
    home: HomeConfig,
    tables: OccupantTables | None = None,
    training: TrainingConfig | None = None,
) -> HomeParams:
    """Tabulate PMV and comfort penalty once per occupant and clothing level (SPEC §2) and
    bundle the schedules. Every occupant gets the same number of levels (the most any has): one
    whose clothing does not vary repeats its one level."""
    grid = home.grid
    n_levels = clothing_level_count(occupants)
    pmv = np.stack(
        [
            [
                np.asarray(
                    pmv_grid(
                        grid.temperatures,
                        grid.humidities,
                        np.asarray(spec.met),
                        clothing,
                        home.mean_radiant_temperature,
                        home.air_speed,
                        home.external_work,
                    )
                )
                for clothing in np.resize(spec.clothing_levels, n_levels)
            ]
            for spec in occupants
        ]
    ).astype(np.float32)
    bands = np.array([spec.band for spec in occupants], dtype=np.float32)[:, None, None, None, None]
    penalty = np.asarray(comfort_penalty(pmv, bands), dtype=np.float32)
    return HomeParams(
        activity_reward=jnp.asarray(activity_rewards()),
        leave_cost=jnp.asarray(leave_costs()),
        pmv=jnp.asarray(pmv),
        penalty=jnp.asarray(penalty),
        tables=(
            initial_tables(
                len(occupants), home, training or TrainingConfig(), n_levels, (pmv, penalty)
            )
            if tables is None
            else tables
        ),
    )


def where_flag(flag, on, off):
    """``on`` where ``flag`` holds, else ``off``. A Python bool picks one of them (nothing goes
    into the program); a traced flag selects between them, so one program serves both values."""
    if isinstance(flag, bool):
        return on if flag else off
    return jnp.where(flag, on, off)


def move_th(temperature_index, humidity_index, th_action, n_temperatures, n_humidities):
    """Grid indices after a TH action code (incT, decT, incH, decH, none), clamped at the ends."""
    temperature_index = jnp.clip(
        temperature_index + jnp.asarray(_TEMPERATURE_MOVE)[th_action], 0, n_temperatures - 1
    )
    humidity_index = jnp.clip(
        humidity_index + jnp.asarray(_HUMIDITY_MOVE)[th_action], 0, n_humidities - 1
    )
    return temperature_index, humidity_index


class StepDraws(NamedTuple):
    """The random numbers of one step's three ε-greedy choices (``step_draws``)."""

    activity: ChoiceDraws  # continue, leave or setTH
    setting: ChoiceDraws  # the TH option's button
    root: ChoiceDraws  # the next activity, after a leave or a completion


def step_draws(key, epsilon) -> StepDraws:
    """What one step draws from its key; nothing for a frozen occupant (``epsilon`` the Python
    number 0). No draw depends on the state, so training makes a whole episode's at once, before
    its steps: one batch of threefry hashes, which XLA vectorises when they are written out
    (``bayes_home.threefry``; inside the step they ran as 14 small calls)."""
    if frozen(epsilon):
        return StepDraws(None, None, None)
    key_activity, key_setting, key_root = jax.random.split(key, 3)
    return StepDraws(
        choice_draws(key_activity, len(ACTIVITY_ACTIONS), epsilon),
        choice_draws(key_setting, N_TH_ACTIONS, epsilon),
        choice_draws(key_root, N_ACTIVITIES, epsilon),
    )


def _choose_activity(draws: ChoiceDraws | None, tables, occupant, clothing, progress, epsilon):
    """The root's ε-greedy choice among the unfinished activities."""
    q = tables.root[occupant, clothing, progress[0], progress[1], progress[2]]
    return drawn_choice(draws, q, epsilon, progress < ACTIVITY_LENGTH)


def _observe(state: HomeState) -> Observation:
    return Observation(state.activity, state.temperature_index, state.humidity_index)


def _reset(home: HomeConfig, key, params: HomeParams, occupant, epsilon=0.0, clothing=None):
    """``(observation, state)`` at the start of an episode with ``occupant`` home, dressed at
    ``clothing`` (a level index), or at a level drawn uniformly when ``clothing`` is None."""
    grid = home.grid
    n_levels = params.pmv.shape[1]
    if clothing is None and n_levels > 1:  # one level draws nothing: the paper's key streams
        key, key_clothing = jax.random.split(key)
        clothing = jax.random.randint(key_clothing, (), 0, n_levels)
    if isinstance(clothing, int) and not 0 <= clothing < n_levels:
        raise ValueError(f"clothing = {clothing} is not allowed: a level 0 … {n_levels - 1}")
    clothing = jnp.asarray(0 if clothing is None else clothing, jnp.int32)
    key_start, key_root = jax.random.split(key)
    if grid.random_reset:
        key_t, key_h = jax.random.split(key_start)
        t_index = jax.random.randint(key_t, (), 0, grid.n_temperatures)
        h_index = jax.random.randint(key_h, (), 0, grid.n_humidities)
    else:
        t_index, h_index = (jnp.int32(index) for index in grid.reset_index)
    progress = jnp.zeros(N_ACTIVITIES, jnp.int32)
    occupant = jnp.asarray(occupant, jnp.int32)
    draws = choice_draws(key_root, N_ACTIVITIES, epsilon)
    activity = _choose_activity(draws, params.tables, occupant, clothing, progress, epsilon)
    state = HomeState(
        occupant=occupant,
        clothing=clothing,
        temperature_index=jnp.asarray(t_index, jnp.int32),
        humidity_index=jnp.asarray(h_index, jnp.int32),
        progress=progress,
        activity=activity.astype(jnp.int32),
        step=jnp.int32(0),
        done=jnp.bool_(False),
        stint_start=progress,
        stint_return=jnp.float32(0.0),
        stint_discount=jnp.float32(1.0),
    )
    return _observe(state), state


def _occupant_choice(home: HomeConfig, draws: StepDraws, q_activity, q_setting, t_index,
                     h_index, epsilon, learning):  # fmt: skip
    """The occupant's activity-level choice and TH option at grid point (t_index, h_index)."""
    choice = drawn_choice(draws.activity, q_activity, epsilon)
    pressable = pressable_buttons(home, t_index, h_index, learning)
    return choice, drawn_choice(draws.setting, q_setting, epsilon, pressable)


def greedy_press(home: HomeConfig, state: HomeState, params: HomeParams) -> jax.Array:
    """The SHS action code of the button the frozen occupant of ``state`` would press next at
    its TH (its greedy activity-level choice, then its TH option's), ``SHS_NONE`` when it would
    ``continue`` or ``leave``: what an SHS that knew the occupant would press for it."""
    tables, i, c, k = params.tables, state.occupant, state.clothing, state.activity
    t_index, h_index = state.temperature_index, state.humidity_index
    choice, th_action = _occupant_choice(
        home, step_draws(None, 0.0), tables.activity[i, c, k, state.progress[k], t_index, h_index],
        tables.setting[i, c, k, t_index, h_index], t_index, h_index, 0.0, False,
    )  # fmt: skip
    return jnp.where(choice == SET_TH, th_action, SHS_NONE).astype(jnp.int32)


def pressable_buttons(home: HomeConfig, t_index, h_index, learning: bool) -> jax.Array:
    """(…, 4) bool: the buttons incT, decT, incH, decH the occupant's TH option may press at grid
    indices ``t_index``, ``h_index`` (broadcast): all of them, or, where
    ``home.skip_clamped_buttons`` applies (``learning`` says whether the occupant is training),
    only those the grid's end does not clamp to no change."""
    n_t, n_h = home.grid.n_temperatures, home.grid.n_humidities
    skip = home.skip_clamped_buttons == "always" or (
        home.skip_clamped_buttons == "frozen" and not learning
    )
    t_index, h_index = jnp.broadcast_arrays(jnp.asarray(t_index), jnp.asarray(h_index))
    movable = jnp.stack([t_index < n_t - 1, t_index > 0, h_index < n_h - 1, h_index > 0], -1)
    return movable | (not skip)


def _transition(home: HomeConfig, training: TrainingConfig, draws: StepDraws,
                state: HomeState, shs_action, params: HomeParams, epsilon, alpha, learning,
                shs_applied=None):  # fmt: skip
    """One primitive step, its random numbers ``draws = step_draws(key, epsilon)``; with
    ``learning`` the occupant's Q-tables are updated. ``shs_applied`` (a Python bool, or traced:
    one program for both modes) overrides ``home.shs_applied``.

    Returns (state, tables, record, experience)."""
    grid = home.grid
    n_t, n_h = grid.n_temperatures, grid.n_humidities
    tables, i, c = params.tables, state.occupant, state.clothing
    shs_action = jnp.asarray(shs_action, jnp.int32)
    # 1. The SHS acts first (unless it is in shadow mode).
    t_index, h_index = state.temperature_index, state.humidity_index
    applied = home.shs_applied if shs_applied is None else shs_applied
    if applied is not False:  # where a traced flag is false, ``none`` moves nothing
        t_index, h_index = move_th(
            t_index, h_index, where_flag(applied, shs_action, SHS_NONE), n_t, n_h
        )
    # 2. The occupant: activity level, then (if it sets TH) the option, one primitive.
    k = state.activity
    t = state.progress[k]
    choice, th_action = _occupant_choice(
        home, draws, tables.activity[i, c, k, t, t_index, h_index],
        tables.setting[i, c, k, t_index, h_index], t_index, h_index, epsilon, learning,
    )  # fmt: skip
    setting = choice == SET_TH
    next_t_index, next_h_index = move_th(
        t_index, h_index, jnp.where(setting, th_action, SHS_NONE), n_t, n_h
    )
    reward = jnp.select(
        [choice == CONTINUE, choice == LEAVE],
        [
            params.activity_reward[k, t] + params.penalty[i, c, k, t_index, h_index],
            -params.leave_cost[k, t],
        ],
        -training.setting_effort,
    )
    next_progress = state.progress.at[k].add(jnp.where(setting, 0, 1))
    completed = next_progress[k] >= ACTIVITY_LENGTH
    stint_over = (choice == LEAVE) | completed
    all_complete = jnp.all(next_progress >= ACTIVITY_LENGTH)
    next_step = state.step + 1
    done = all_complete | (next_step >= home.max_steps)
    stint_return = state.stint_return + state.stint_discount * reward
    stint_discount = state.stint_discount * training.discount_root
    experience = Experience(
        live=~state.done, occupant=i, clothing=c, activity=k, progress=t, temperature_index=t_index,
        humidity_index=h_index, choice=choice, th_action=th_action, reward=reward,
        next_progress=jnp.minimum(next_progress[k], ACTIVITY_LENGTH - 1),
        next_temperature_index=next_t_index, next_humidity_index=next_h_index,
        activity_over=(choice == LEAVE) | completed, stint_start=state.stint_start,
        stint_return=stint_return, stint_discount=stint_discount, root_progress=next_progress,
        root_update=stint_over | done,
    )  # fmt: skip
    if learning:
        tables = learn(training, tables, experience, params.pmv, alpha)
    # 3. After a leave or a completion the root picks the next unfinished activity.
    next_activity = jnp.where(
        stint_over & ~all_complete,
        _choose_activity(draws.root, tables, i, c, next_progress, epsilon),
        k,
    ).astype(jnp.int32)
    record = _record(home, state, experience, shs_action, jnp.where(setting, 2 + th_action, choice))
    new_state = HomeState(
        occupant=i,
        clothing=c,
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


def _record(home: HomeConfig, state: HomeState, e: Experience, shs_action, primitive) -> StepRecord:
    """The step as logged, from the state before it and what the occupant did."""
    setting = e.choice == SET_TH
    return StepRecord(
        active=~state.done,
        occupant=e.occupant,
        clothing=e.clothing,
        activity=e.activity,
        temperature=jnp.asarray(home.grid.temperatures, jnp.float32)[e.temperature_index],
        humidity=jnp.asarray(home.grid.humidities, jnp.float32)[e.humidity_index],
        temperature_index=e.temperature_index,
        humidity_index=e.humidity_index,
        occupant_action=primitive.astype(jnp.int32),
        shs_action=shs_action,
        valid=~setting & ~state.done,
        reward=jnp.where(state.done, 0.0, e.reward),
        shs_reward=jnp.where(
            state.done, 0.0, imitation_reward(shs_action, pressed_button(primitive))
        ),
    )


def make_home(home: HomeConfig, training: TrainingConfig | None = None) -> Home:
    """Build the home's reset/step functions for a configuration (shapes fixed by Python ints)."""
    training = TrainingConfig() if training is None else training
    transition = functools.partial(_transition, home, training)

    def step(key, state, shs_action, params: HomeParams, epsilon=0.0, shs_applied=None):
        """Gymnax-style step with frozen occupants: (obs, state, shs_reward, done, record);
        ``shs_applied`` as in ``_transition``."""
        new_state, _, record, _ = transition(
            step_draws(key, epsilon), state, shs_action, params, epsilon, 0.0, False, shs_applied
        )
        return _observe(new_state), new_state, record.shs_reward, new_state.done, record

    return Home(
        reset=functools.partial(_reset, home),
        step=step,
        transition=transition,
        learn=functools.partial(learn, training),
    )
