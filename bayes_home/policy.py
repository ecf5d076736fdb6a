"""The occupant's hierarchical Q-learning (SPEC §3): its tables, choices and updates.

Three levels, each a tabular Q-learner with a leading occupant axis (``bayes_home.home`` runs
them inside the home): the **root** chooses the next unfinished activity (state: the progress of
all three; an SMDP learner over stints), the **activity level** chooses ``continue``, ``leave``
or ``setTH`` in (k, t_k, T, H), and the **TH-setting option** chooses one of
``incT, decT, incH, decH`` in (k, T, H). ``learn`` applies one step's ``Experience`` to all three.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.config import ACTIVITY_LENGTH, N_ACTIVITIES, HomeConfig, TrainingConfig
from bayes_home.schedules import activity_rewards, leave_costs

__all__ = [
    "ACTIVITY_ACTIONS",
    "CONTINUE",
    "LEAVE",
    "N_TH_ACTIONS",
    "SET_TH",
    "ChoiceDraws",
    "Experience",
    "OccupantTables",
    "choice_draws",
    "comfort_distance",
    "comfort_target",
    "drawn_choice",
    "epsilon_greedy",
    "felt_comfort_tables",
    "first_argmax",
    "frozen",
    "initial_tables",
    "learn",
]

ACTIVITY_ACTIONS = ("continue", "leave", "setTH")  # activity-level actions of the occupant
CONTINUE, LEAVE, SET_TH = 0, 1, 2
N_TH_ACTIONS = 4


class OccupantTables(NamedTuple):
    """Q-tables of the occupants: leading axes occupant (n) and clothing level (C), one policy
    per clothing level (a person dressed differently acts on a different comfort)."""

    root: jax.Array  # (n, C, 41, 41, 41, 3): choose activity k given the progress of all three
    activity: jax.Array  # (n, C, 3, 40, nT, nH, 3): continue, leave, setTH
    setting: jax.Array  # (n, C, 3, nT, nH, 4): incT, decT, incH, decH


class Experience(NamedTuple):
    """What one step teaches the occupant: indices, reward and bootstrap points of each level."""

    live: jax.Array  # bool, a real step (padding teaches nothing)
    occupant: jax.Array
    clothing: jax.Array  # the episode's clothing level (index into the occupant's levels)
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


def comfort_target(penalty):
    """(…, nT, nH) bool: the grid points of the least comfort penalty (the band where the grid
    has points inside it); ``penalty`` (…, nT, nH), NumPy or JAX."""
    return penalty == penalty.max(axis=(-2, -1), keepdims=True)


def comfort_distance(penalty: np.ndarray) -> np.ndarray:
    """(…, nT, nH) grid (L1) distance from each point to the nearest ``comfort_target`` point;
    ``penalty`` (…, nT, nH)."""
    penalty = np.asarray(penalty)
    n_t, n_h = penalty.shape[-2:]
    target = comfort_target(penalty)
    t, h = np.meshgrid(np.arange(n_t), np.arange(n_h), indexing="ij")
    distance = np.abs(t[:, :, None, None] - t) + np.abs(h[:, :, None, None] - h)  # (nT,nH,nT,nH)
    masked = np.where(target[..., None, None, :, :], distance, n_t + n_h)
    return masked.min(axis=(-2, -1))


def _remaining_value(rewards: np.ndarray, discount: float) -> np.ndarray:
    """(…, 40): discounted sum of the rewards from each progress t to the end of the activity."""
    value = np.zeros(rewards.shape[:-1] + (ACTIVITY_LENGTH + 1,), np.float32)
    for t in range(ACTIVITY_LENGTH - 1, -1, -1):
        value[..., t] = rewards[..., t] + discount * value[..., t + 1]
    return value[..., :-1]


def felt_comfort_tables(training: TrainingConfig, pmv: np.ndarray, penalty: np.ndarray):
    """Activity-level and TH-option start values of occupants who feel their own comfort.

    ``pmv``, ``penalty`` (n, C, 3, nT, nH). ``continue`` starts from the value of staying at
    this TH to the end of the activity, ``setTH`` from walking the grid distance d ≥ 1 to the
    most comfortable TH and then doing the activity there, ``leave`` from −c_k(t); the option
    from its own target (effort, PMV shaping, change of the activity value at t = 0) under
    these values. Learning then corrects all of them.
    """
    rewards = activity_rewards()[:, None, None, :]  # (3, 1, 1, 40)
    stay = _remaining_value(rewards + penalty[..., None], training.discount_activity)
    least_penalty = penalty.max(axis=(-2, -1), keepdims=True)[..., None]  # 0 where a band exists
    best = _remaining_value(rewards + least_penalty, training.discount_activity)
    presses = np.maximum(comfort_distance(penalty), 1)[..., None]
    gamma = training.discount_activity_setting
    walk_cost = training.setting_effort * (
        presses if gamma == 1 else (1 - gamma**presses) / (1 - gamma)
    )
    move = gamma**presses * best - walk_cost
    leave = np.broadcast_to(-leave_costs()[:, None, None, :], stay.shape)
    activity = np.stack([stay, leave, move], axis=-1)  # (n, C, 3, nT, nH, 40, 3)
    activity = np.moveaxis(activity, -2, -4)  # (n, C, 3, 40, nT, nH, 3)
    value = activity[:, :, :, 0].max(-1)  # (n, C, 3, nT, nH) at t = 0
    n_t, n_h = value.shape[-2:]
    t, h = np.meshgrid(np.arange(n_t), np.arange(n_h), indexing="ij")
    moves = [(np.minimum(t + 1, n_t - 1), h), (np.maximum(t - 1, 0), h),
             (t, np.minimum(h + 1, n_h - 1)), (t, np.maximum(h - 1, 0))]  # fmt: skip
    setting = np.stack(
        [
            -training.setting_effort
            + training.setting_shaping * (np.abs(pmv) - np.abs(pmv[..., nt, nh]))
            + training.discount_setting * (value[..., nt, nh] - value)
            for nt, nh in moves
        ],
        axis=-1,
    )
    return activity.astype(np.float32), setting.astype(np.float32)


def initial_tables(
    n_occupants: int,
    home: HomeConfig,
    training: TrainingConfig,
    clothing_levels: int = 1,
    comfort: tuple[np.ndarray, np.ndarray] | None = None,
) -> OccupantTables:
    """Q-tables at the start of training, leading axes (n_occupants, clothing_levels).

    [choice] With ``training.optimistic_start`` the activity level starts from an upper bound of
    its value: ``continue`` from the discounted sum of the activity's remaining rewards as if every
    step were comfortable, ``setTH`` from that less one effort, ``leave`` from its exact (terminal)
    value −c_k(t). Unvisited comfortable TH then looks as good as it truly is, so ε-greedy finds it
    within the paper's 350 episodes; from zeros, reaching a TH six steps away by chance is too rare.
    Root and TH-option tables start at zero.

    [choice] With ``training.felt_comfort_start`` (and ``comfort`` = (pmv, penalty), each
    (n, C, 3, nT, nH)) the occupant starts knowing how comfortable each TH feels, as a person
    does: see ``felt_comfort_tables``. It then acts sensibly from TH it never met in training.
    """
    n_t, n_h = home.grid.n_temperatures, home.grid.n_humidities
    lead = (n_occupants, clothing_levels)
    levels = ACTIVITY_LENGTH + 1
    root = jnp.zeros((*lead, levels, levels, levels, N_ACTIVITIES))
    if training.felt_comfort_start:
        if comfort is None:
            raise ValueError("training.felt_comfort_start needs the occupants' comfort tables")
        activity, setting = felt_comfort_tables(training, *comfort)
        return OccupantTables(root, jnp.asarray(activity), jnp.asarray(setting))
    activity = np.zeros((N_ACTIVITIES, ACTIVITY_LENGTH, 3), np.float32)
    if training.optimistic_start:
        bound = _remaining_value(activity_rewards(), training.discount_activity)
        activity[..., CONTINUE] = bound
        activity[..., SET_TH] = training.discount_activity_setting * bound - (
            training.setting_effort
        )
        activity[..., LEAVE] = -leave_costs()
    activity = np.broadcast_to(
        activity[None, None, :, :, None, None, :],
        (*lead, N_ACTIVITIES, ACTIVITY_LENGTH, n_t, n_h, 3),
    )
    return OccupantTables(
        root=root,
        activity=jnp.asarray(activity),
        setting=jnp.zeros((*lead, N_ACTIVITIES, n_t, n_h, N_TH_ACTIONS)),
    )


class ChoiceDraws(NamedTuple):
    """The random numbers of one ε-greedy choice (``choice_draws``), drawn ahead of it."""

    explore: jax.Array  # uniform in [0, 1): the choice explores where this is below ε
    noise: jax.Array  # (…, n_actions) Gumbel noise: a uniform pick among the candidates


def choice_draws(key, n_actions: int, epsilon) -> ChoiceDraws | None:
    """What ``epsilon_greedy(key, …, epsilon)`` draws for ``n_actions`` actions: None for a
    frozen occupant (``frozen(epsilon)``). Nothing in it depends on the Q-values, so a whole
    episode's draws can be made before it, in one batch (``vmap`` over the steps' keys gives the
    same numbers)."""
    if frozen(epsilon):
        return None
    key_explore, key_pick = jax.random.split(key)
    return ChoiceDraws(jax.random.uniform(key_explore), jax.random.gumbel(key_pick, (n_actions,)))


def frozen(epsilon) -> bool:
    """Whether ``epsilon`` is the Python number 0: a frozen occupant, whose choices draw nothing."""
    return isinstance(epsilon, int | float) and epsilon == 0


def epsilon_greedy(key, q, epsilon, allowed=None):
    """ε-greedy over the allowed actions; ties among the best are broken uniformly at random.

    With ``epsilon`` the Python number 0 (a frozen occupant) the choice is the plain argmax, ties
    going to the lowest index: no random numbers are drawn, which keeps frozen rollouts fast.
    """
    return drawn_choice(choice_draws(key, q.shape[-1], epsilon), q, epsilon, allowed)


def drawn_choice(draws: ChoiceDraws | None, q, epsilon, allowed=None):
    """``epsilon_greedy`` with its random numbers drawn ahead (``choice_draws``); ``draws`` is not
    read (and may be None) when ``epsilon`` is the Python number 0."""
    allowed = jnp.ones(q.shape, bool) if allowed is None else allowed
    masked = jnp.where(allowed, q, -jnp.inf)
    if frozen(epsilon):
        return jnp.argmax(masked)  # first_argmax gained nothing here (one home: slower)
    best = allowed & (masked == masked.max())
    candidates = jnp.where(draws.explore < epsilon, allowed, best)
    # jax.random.categorical's Gumbel-max draw over the candidates, its argmax as first_argmax
    return first_argmax(draws.noise + jnp.where(candidates, 0.0, -jnp.inf))


def first_argmax(values) -> jax.Array:
    """``jnp.argmax`` over the last (short) axis, the lowest index among equal largest values,
    as two plain reductions: the largest value, then the lowest index that holds it. XLA's CPU
    backend ran ``jnp.argmax``'s one reduction of (value, index) pairs an element at a time (these
    two cost about a quarter less CPU time per training chunk of 1024 learners, README
    "Benchmarks"). No NaN handling: a choice's values are never NaN."""
    actions = jnp.arange(values.shape[-1], dtype=jnp.int32)
    best = values == values.max(-1, keepdims=True)
    return jnp.where(best, actions, values.shape[-1]).min(-1)


def _q_update(table, index, target, alpha):
    """Tabular Q-learning update of one entry: Q ← Q + α (target − Q).

    Written as one expression set into the table, not a scatter-add of α (target − Q): XLA then
    evaluates it the same way (one fused multiply-add where the CPU has one) for a learner alone
    and for vmapped learners; the scatter-add rounded the product first when vmapped, which
    changed the last bits of 0.3 % of the trained activity and root entries (8 % of the TH
    option's) after 350 episodes.
    """
    q = table[index]
    return table.at[index].set(q + alpha * (target - q))


def learn(training: TrainingConfig, tables: OccupantTables, e: Experience, pmv, alpha):
    """Q-learning updates of all three levels from one step's experience."""
    alpha = jnp.where(e.live, alpha, 0.0)  # padding steps change nothing
    i, k, t = (e.occupant, e.clothing), e.activity, e.progress
    here = (*i, k, t, e.temperature_index, e.humidity_index)
    setting = e.choice == SET_TH
    # Activity level: continue bootstraps from t + 1, setTH from the same t at the new TH. The
    # rows here and there are read by one gather that the update depends on, so that XLA
    # updates the table in place (a second, independent read made it copy the table).
    rows = tables.activity[
        *i,
        k,
        jnp.stack([t, e.next_progress]),
        jnp.stack([e.temperature_index, e.next_temperature_index]),
        jnp.stack([e.humidity_index, e.next_humidity_index]),
    ]
    current_value, next_value = rows.max(-1)
    discount = jnp.where(setting, training.discount_activity_setting, training.discount_activity)
    activity_target = e.reward + discount * jnp.where(e.activity_over, 0.0, next_value)
    activity_table = _q_update(tables.activity, (*here, e.choice), activity_target, alpha)
    # TH option: its cost (optionally shaped by the PMV improvement) plus the change of the
    # activity level's value it brings about (its own state has no t).
    pmv_gain = jnp.abs(pmv[*i, k, e.temperature_index, e.humidity_index]) - jnp.abs(
        pmv[*i, k, e.next_temperature_index, e.next_humidity_index]
    )
    setting_target = (
        -training.setting_effort
        + training.setting_shaping * pmv_gain
        + training.discount_setting * (next_value - current_value)
    )
    setting_table = _q_update(
        tables.setting,
        (*i, k, e.temperature_index, e.humidity_index, e.th_action),
        setting_target,
        jnp.where(setting, alpha, 0.0),
    )
    # Root (SMDP): when the stint ends, or the timer cuts it, the stint's return plus the
    # discounted value of the best unfinished activity from the new progress.
    progress = e.root_progress
    unfinished = progress < ACTIVITY_LENGTH
    root_next = tables.root[*i, progress[0], progress[1], progress[2]]
    root_next_value = jnp.where(
        unfinished.any(), jnp.where(unfinished, root_next, -jnp.inf).max(), 0.0
    )
    start = e.stint_start
    root_table = _q_update(
        tables.root,
        (*i, start[0], start[1], start[2], k),
        e.stint_return + e.stint_discount * root_next_value,
        jnp.where(e.root_update, alpha, 0.0),
    )
    return OccupantTables(root_table, activity_table, setting_table)
