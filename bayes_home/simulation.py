"""Frozen occupants alone in the home: many episodes at once, their summary and step log."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.config import N_ACTIVITIES
from bayes_home.home import StepRecord
from bayes_home.occupants import TrainedOccupants, episode_metrics, make_batched_rollout

__all__ = ["log_columns", "rollout_summary", "simulate"]


def simulate(trained: TrainedOccupants, episodes: int, seed: int) -> StepRecord:
    """Run every trained occupant alone for ``episodes`` episodes, all homes vmapped at once.

    Returns records of shape (n_occupants, episodes, max_steps).
    """
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes = {episodes!r} is not allowed: a whole number ≥ 1")
    n = len(trained.names)
    rollout = make_batched_rollout(trained.config.home, trained.config.training)
    keys = jax.random.split(jax.random.key(seed), n * episodes)
    occupants = jnp.repeat(jnp.arange(n), episodes)
    records = rollout(keys, trained.params(), occupants)
    return jax.tree.map(lambda x: np.asarray(x).reshape(n, episodes, -1), records)


def _moments(values: np.ndarray, mask: np.ndarray) -> tuple[float | None, float | None]:
    """Mean and population sd of the masked values (None when nothing was observed)."""
    chosen = values[mask]
    if chosen.size == 0:
        return None, None
    return float(chosen.mean()), float(chosen.std())


def rollout_summary(records: StepRecord, names: tuple[str, ...]) -> dict[str, Any]:
    """Per occupant: mean ± sd episode reward, TH-setting steps, length, preferred T and H.

    Preferred temperature/humidity are the mean and sd of the TH at valid steps (continue or
    leave), per activity, pooled over episodes. The dict has exactly the ``--json`` layout of
    ``bayes-home simulate``.
    """
    metrics = episode_metrics(records)
    summary: dict[str, Any] = {}
    for i, name in enumerate(names):
        reward = np.asarray(metrics.reward[i], dtype=np.float64)
        preferred = {}
        for variable, values in (
            ("temperature", records.temperature),
            ("humidity", records.humidity),
        ):
            stats = [
                _moments(values[i], records.valid[i] & (records.activity[i] == k))
                for k in range(N_ACTIVITIES)
            ]
            preferred[f"preferred_{variable}"] = {
                "mean": [mean for mean, _ in stats],
                "std": [std for _, std in stats],
            }
        summary[name] = {
            "mean_reward": float(reward.mean()),
            "std_reward": float(reward.std()),
            "mean_th_steps": float(np.mean(metrics.th_steps[i])),
            "mean_length": float(np.mean(metrics.length[i])),
            **preferred,
        }
    return {"occupants": summary}


def log_columns(records: StepRecord, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Step-log columns of the real (non-padding) steps; episodes numbered occupant by occupant."""
    n_occupants, n_episodes, n_steps = records.active.shape
    active = records.active.reshape(-1, n_steps)
    episode = np.broadcast_to(np.arange(n_occupants * n_episodes)[:, None], active.shape)
    step = np.broadcast_to(np.arange(n_steps)[None, :], active.shape)

    def flat(values):
        return np.asarray(values).reshape(-1, n_steps)[active]

    return {
        "episode": episode[active],
        "step": step[active],
        "occupant": np.asarray(names)[flat(records.occupant)],
        "activity": flat(records.activity),
        "temperature": flat(records.temperature),
        "humidity": flat(records.humidity),
        "occupant_action": flat(records.occupant_action),
        "shs_action": flat(records.shs_action),
        "valid": flat(records.valid).astype(np.int64),
        "reward": flat(records.reward),
    }
