"""Are the trained occupants like people? Reward, recovery from any TH, day-to-day spread.

``check_occupants`` measures, per occupant of a trained set, without an SHS:

- the episode reward and TH-setting steps over frozen episodes from the reset point;
- the **recovery rate**: the share of start states (clothing level, activity k, T, H) from which
  the frozen occupant, put into activity k at progress 0 at that TH, makes its first
  ``continue``/``leave`` of k inside its comfort target after at most (grid distance to the
  target + 2) TH presses, and then completes k within the episode. The target is the band
  |PMV| ≤ d, or where no grid point is inside it, the grid points of the least comfort penalty;
- the **settled TH spread**: per activity, the sd across episodes of each episode's mean TH at
  its valid steps (0 for a clock; the day-to-day variability shows here);
- the **settled-comfortable share** per activity: the share of its valid steps (all episodes)
  whose (clothing level, activity, T, H) is in the comfort target;
- the preferred temperature per activity and whether it is **ordered by metabolic rate where
  the comfort band allows it**: for every pair of activities with met_j < met_k, either T_j ≥ T_k,
  or both settle inside their comfort target at ≥ 90 % of their valid steps (a band wide enough
  to hold both lets the occupant settle either one anywhere inside it, so an inversion is no
  fault).

``policy_map`` gives what the frozen occupant does on entering each activity at each T, H.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.config import ACTIVITY_LENGTH, N_ACTIVITIES, HomeConfig
from bayes_home.home import HomeParams, make_home, pressable_buttons
from bayes_home.occupants import (
    TrainedOccupants,
    episode_metrics,
    make_batched_rollout,
    run_frozen,
)
from bayes_home.policy import SET_TH, comfort_distance, comfort_target

__all__ = [
    "COMFORTABLE_SHARE",
    "REWARD_TARGET",
    "SLACK_PRESSES",
    "OccupantCheck",
    "check_occupants",
    "comfort_targets",
    "ordered_by_met",
    "policy_map",
    "recovery",
    "settled_comfortable",
    "settled_spread",
]

REWARD_TARGET = 280.0  # the reliability target: a trained occupant's mean reward without an SHS
SLACK_PRESSES = 2  # presses beyond the grid distance a recovering occupant may spend
# [choice] An activity settled in its comfort target at this share of its valid steps or more
# may be settled cooler than one of lower met (both are where the band lets them be).
COMFORTABLE_SHARE = 0.9


class OccupantCheck(NamedTuple):
    """The measures of one trained occupant (see the module's docstring)."""

    mean_reward: float
    min_reward: float
    mean_th_steps: float
    recovery_rate: float
    preferred_temperature: tuple[float, ...]  # °C per activity, mean over episodes
    temperature_spread: tuple[float, ...]  # °C per activity, sd of episode means
    humidity_spread: tuple[float, ...]  # %RH per activity
    settled_comfortable: tuple[float, ...]  # per activity, share of valid steps in the target
    ordered_by_met: bool  # where the comfort band allows it (see ``ordered_by_met``)


def comfort_targets(params: HomeParams) -> jax.Array:
    """(n, C, 3, nT, nH) bool: the grid points of the least comfort penalty (the band if any)."""
    return comfort_target(params.penalty)


@functools.cache
def _recovery_runner(home: HomeConfig):
    """jit: recovered (n, C, 3, nT, nH) bool of every start state of every occupant."""
    env = make_home(home)

    def from_start(key, params, occupant, clothing, activity, t_index, h_index, targets, distance):
        _, state = env.reset(key, params, occupant, clothing=clothing)
        state = state._replace(activity=activity, temperature_index=t_index, humidity_index=h_index)
        final, records = run_frozen(env, home.max_steps, key, state, params)
        in_activity = records.active & (records.activity == activity)
        settled = in_activity & records.valid
        first = jnp.argmax(settled)
        presses = (records.active & ~records.valid & (jnp.arange(home.max_steps) < first)).sum()
        target = targets[occupant, clothing, activity]
        arrived = target[records.temperature_index[first], records.humidity_index[first]]
        allowed = distance[occupant, clothing, activity, t_index, h_index] + SLACK_PRESSES
        completed = final.progress[activity] >= ACTIVITY_LENGTH
        return settled.any() & arrived & (presses <= allowed) & completed

    def run(key, params, distance):
        n, n_levels, _, n_t, n_h = params.pmv.shape
        targets = comfort_targets(params)
        grids = jnp.meshgrid(
            jnp.arange(n), jnp.arange(n_levels), jnp.arange(N_ACTIVITIES),
            jnp.arange(n_t), jnp.arange(n_h), indexing="ij",
        )  # fmt: skip
        starts = [g.ravel() for g in grids]
        keys = jax.random.split(key, starts[0].size)
        recovered = jax.vmap(from_start, (0, None, 0, 0, 0, 0, 0, None, None))(
            keys, params, *starts, targets, distance
        )
        return recovered.reshape(n, n_levels, N_ACTIVITIES, n_t, n_h)

    return jax.jit(run)


def recovery(trained: TrainedOccupants, seed: int = 0) -> np.ndarray:
    """(n, C, 3, nT, nH) bool: which start states each frozen occupant recovers from."""
    run = _recovery_runner(trained.config.home)
    params = trained.params()
    distance = jnp.asarray(comfort_distance(params.penalty))
    return np.asarray(run(jax.random.key(seed), params, distance))


def settled_spread(records, n_activities: int = N_ACTIVITIES):
    """Per activity (episode axis first, step axis last): the mean over episodes and the sd
    across episodes of each episode's mean temperature and humidity at its valid steps.

    Returns ``(mean_t, sd_t, sd_h)``, each (n_activities,); NaN for an activity never settled.
    """
    valid = np.asarray(records.valid)
    activity = np.asarray(records.activity)
    values = {"t": np.asarray(records.temperature), "h": np.asarray(records.humidity)}
    out = {"mean_t": [], "sd_t": [], "sd_h": []}
    for k in range(n_activities):
        mask = valid & (activity == k)
        seen = mask.any(-1)
        means = {
            name: (np.where(mask, v, 0).sum(-1)[seen] / mask.sum(-1)[seen])
            for name, v in values.items()
        }
        empty = not seen.any()
        out["mean_t"].append(np.nan if empty else float(means["t"].mean()))
        out["sd_t"].append(np.nan if empty else float(means["t"].std()))
        out["sd_h"].append(np.nan if empty else float(means["h"].std()))
    return tuple(tuple(out[name]) for name in ("mean_t", "sd_t", "sd_h"))


def settled_comfortable(records, clothing, targets, n_activities: int = N_ACTIVITIES):
    """Per activity: the share of the valid steps of all episodes whose (clothing level,
    activity, T, H) is in the comfort target; NaN for an activity never settled.

    ``records`` of one occupant (episode axis first, step axis last), ``clothing`` (episodes,)
    each episode's level, ``targets`` (C, 3, nT, nH) bool (``comfort_targets`` of the occupant).
    """
    valid = np.asarray(records.valid)
    activity = np.asarray(records.activity)
    level = np.broadcast_to(np.asarray(clothing)[:, None], activity.shape)
    inside = np.asarray(targets)[
        level, activity, np.asarray(records.temperature_index), np.asarray(records.humidity_index)
    ]
    shares = []
    for k in range(n_activities):
        mask = valid & (activity == k)
        shares.append(float(inside[mask].mean()) if mask.any() else np.nan)
    return tuple(shares)


def ordered_by_met(met, preferred, comfortable, share: float = COMFORTABLE_SHARE) -> bool:
    """Ordered where the comfort band allows it: for every pair of activities with
    met_j < met_k, the preferred temperature T_j ≥ T_k, or both activities settle inside their
    comfort target at ≥ ``share`` of their valid steps (``comfortable``, per activity). Pairs
    with an activity never settled (NaN) are not judged."""
    n = len(met)
    for j in range(n):
        for k in range(n):
            if not met[j] < met[k] or not (np.isfinite(preferred[j]) and np.isfinite(preferred[k])):
                continue
            in_band = comfortable[j] >= share and comfortable[k] >= share
            # The preferred temperatures are means of grid values: 1e-9 °C absorbs their rounding.
            if preferred[j] < preferred[k] - 1e-9 and not in_band:
                return False
    return True


def check_occupants(trained: TrainedOccupants, episodes: int, seed: int) -> list[OccupantCheck]:
    """The measures of every occupant of ``trained`` from ``episodes`` frozen episodes each."""
    if episodes < 1:
        raise ValueError(f"episodes = {episodes} is not allowed: a whole number ≥ 1")
    config, params = trained.config, trained.params()
    n = len(config.occupants)
    rollout = make_batched_rollout(config.home, config.training)
    keys = jax.random.split(jax.random.key(seed), n * episodes)
    occupants = jnp.repeat(jnp.arange(n), episodes)
    records = jax.tree.map(
        lambda a: np.asarray(a).reshape(n, episodes, *a.shape[1:]),
        rollout(keys, params, occupants),
    )
    clothing = records.clothing[..., 0]  # each episode's level (n, episodes)
    metrics = episode_metrics(records)
    recovered = recovery(trained, seed)
    targets = np.asarray(comfort_targets(params))
    checks = []
    for i, spec in enumerate(config.occupants):
        one = jax.tree.map(lambda a, i=i: a[i], records)
        mean_t, sd_t, sd_h = settled_spread(one)
        comfortable = settled_comfortable(one, clothing[i], targets[i])
        reward = np.asarray(metrics.reward[i])
        checks.append(
            OccupantCheck(
                mean_reward=float(reward.mean()),
                min_reward=float(reward.min()),
                mean_th_steps=float(np.asarray(metrics.th_steps[i]).mean()),
                recovery_rate=float(recovered[i].mean()),
                preferred_temperature=mean_t,
                temperature_spread=sd_t,
                humidity_spread=sd_h,
                settled_comfortable=comfortable,
                ordered_by_met=ordered_by_met(spec.met, mean_t, comfortable),
            )
        )
    return checks


def policy_map(trained: TrainedOccupants, clothing: int | None = None) -> np.ndarray:
    """(n, 3, nT, nH) int: the occupant's primitive on entering activity k (progress 0) at each
    T, H: 0 continue, 1 leave, 2–5 incT, decT, incH, decH (``OCCUPANT_ACTIONS``), greedy.
    ``clothing`` is a level index (default: the middle level)."""
    tables = trained.tables
    n_levels = tables.activity.shape[1]
    level = n_levels // 2 if clothing is None else clothing
    if not 0 <= level < n_levels:
        raise ValueError(f"clothing = {clothing} is not allowed: a level 0 … {n_levels - 1}")
    choice = np.asarray(tables.activity[:, level, :, 0]).argmax(-1)  # (n, 3, nT, nH)
    setting = np.asarray(tables.setting[:, level])  # (n, 3, nT, nH, 4)
    n_t, n_h = setting.shape[2:4]
    t_index, h_index = np.meshgrid(np.arange(n_t), np.arange(n_h), indexing="ij")
    pressable = np.asarray(pressable_buttons(trained.config.home, t_index, h_index, False))
    button = np.where(pressable, setting, -np.inf).argmax(-1)
    return np.where(choice == SET_TH, 2 + button, choice)
