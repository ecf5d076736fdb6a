"""Frozen occupants alone in the home: many episodes at once, their summary and step log."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.random import threefry2x32_p

from bayes_home.config import N_ACTIVITIES
from bayes_home.devices import shard_batch
from bayes_home.home import StepRecord
from bayes_home.occupants import TrainedOccupants, episode_metrics, make_batched_rollout

__all__ = [
    "CHUNK_HOMES",
    "SummaryAccumulator",
    "chunk_log_columns",
    "home_keys",
    "log_columns",
    "rollout_summary",
    "simulate",
    "simulate_chunks",
]

# Homes (occupant-episodes) per compiled rollout chunk of ``simulate_chunks``: ~25 MB of step
# records at 140 steps, a fraction of a second on one core, so Ctrl-C is seen within a chunk.
CHUNK_HOMES = 4096


def simulate(trained: TrainedOccupants, episodes: int, seed: int) -> StepRecord:
    """Run every trained occupant alone for ``episodes`` episodes, all homes vmapped at once
    (``simulate_chunks`` in one chunk).

    Returns records of shape (n_occupants, episodes, max_steps).
    """
    n = len(trained.names)
    ((_, records),) = simulate_chunks(trained, episodes, seed, chunk=n * episodes)
    return jax.tree.map(lambda x: x.reshape(n, episodes, -1), records)


def home_keys(seed: int, total: int, start: int, stop: int) -> jax.Array:
    """Keys ``start … stop−1`` of ``jax.random.split(jax.random.key(seed), total)``, computed
    without materialising all ``total`` keys (threefry's partitionable split: key i is the
    block cipher of the index i), so a chunked run draws exactly the keys of a one-shot run."""
    key = jax.random.key(seed)
    if not jax.config.jax_threefry_partitionable:  # keys depend on total: all of them, cut
        keys = jax.random.split(key, total)[start:stop]
        return jnp.concatenate([keys, jnp.repeat(keys[:1], stop - start - len(keys))])
    index = np.arange(start, stop, dtype=np.uint64)
    high = jnp.asarray((index >> np.uint64(32)).astype(np.uint32))
    low = jnp.asarray((index & np.uint64(0xFFFFFFFF)).astype(np.uint32))
    k1, k2 = jax.random.key_data(key)
    bits1, bits2 = threefry2x32_p.bind(k1, k2, high, low)
    return jax.random.wrap_key_data(jnp.stack([bits1, bits2], axis=-1))


def simulate_chunks(
    trained: TrainedOccupants, episodes: int, seed: int, chunk: int | None = None
) -> Iterator[tuple[int, StepRecord]]:
    """``simulate`` in bounded pieces: yields ``(first, records)`` with records of shape
    (homes, max_steps) for homes ``first, first + 1, …`` in the order occupant, then episode
    (home h is episode h mod ``episodes`` of occupant h div ``episodes``).

    Every home gets the key and the result it gets from ``simulate``; a run of at most ``chunk``
    homes is one call of the same shape as ``simulate``'s. Longer runs use chunks of exactly
    ``chunk`` homes (the last padded and cut), so they compile once. Default: ``CHUNK_HOMES``.
    Each chunk's homes are spread over every device (``bayes_home.devices.shard_batch``).
    """
    chunk = CHUNK_HOMES if chunk is None else chunk
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes = {episodes!r} is not allowed: a whole number ≥ 1")
    n = len(trained.names)
    total = n * episodes
    rollout = shard_batch(
        make_batched_rollout(trained.config.home, trained.config.training), (0, None, 0)
    )
    params = trained.params()
    size = total if total <= chunk else chunk
    for first in range(0, total, size):
        homes = np.arange(first, first + size)
        keys = home_keys(seed, total, first, first + size)
        occupants = jnp.asarray(np.minimum(homes // episodes, n - 1), dtype=jnp.int32)
        records = rollout(keys, params, occupants)
        kept = min(size, total - first)
        yield first, jax.tree.map(lambda x, kept=kept: np.asarray(x)[:kept], records)


class SummaryAccumulator:
    """``rollout_summary`` of a run fed chunk by chunk: counts, means and sums of squared
    deviations per occupant, merged with Chan et al.'s pairwise update (float64).

    A run given as a single chunk is summarised by ``rollout_summary`` itself, bit for bit.
    """

    def __init__(self, names: tuple[str, ...], episodes: int):
        self.names, self.episodes = names, episodes
        self.chunks: list[StepRecord] = []
        # per occupant: quantity -> [count, mean, m2]
        self.moments = [dict() for _ in names]

    def _merge(self, occupant: int, quantity: str, values: np.ndarray) -> None:
        if values.size == 0:
            return
        values = values.astype(np.float64)
        count, mean = values.size, float(values.mean())
        m2 = float(((values - mean) ** 2).sum())
        old = self.moments[occupant].get(quantity)
        if old is not None:
            total = old[0] + count
            delta = mean - old[1]
            mean = old[1] + delta * count / total
            m2 = old[2] + m2 + delta * delta * old[0] * count / total
            count = total
        self.moments[occupant][quantity] = [count, mean, m2]

    def add(self, first: int, records: StepRecord) -> None:
        """Take the records of homes ``first … first + len − 1`` (shape (homes, max_steps))."""
        if first == 0 and len(records.active) == len(self.names) * self.episodes:
            self.chunks.append(records)  # the whole run: summarised exactly as before
            return
        metrics = episode_metrics(records)
        occupant = (first + np.arange(len(records.active))) // self.episodes
        for i in np.unique(occupant):
            mine = occupant == i
            for quantity, values in zip(("reward", "th_steps", "length"), metrics, strict=True):
                self._merge(i, quantity, np.asarray(values)[mine])
            for variable in ("temperature", "humidity"):
                values = getattr(records, variable)[mine]
                for k in range(N_ACTIVITIES):
                    chosen = records.valid[mine] & (records.activity[mine] == k)
                    self._merge(i, f"{variable}{k}", values[chosen])

    def _stat(self, occupant: int, quantity: str) -> tuple[float | None, float | None]:
        count, mean, m2 = self.moments[occupant].get(quantity, (0, None, None))
        return (None, None) if count == 0 else (mean, float(np.sqrt(m2 / count)))

    def summary(self) -> dict[str, Any]:
        """The ``--json`` summary of everything added."""
        if self.chunks:
            shape = (len(self.names), self.episodes, -1)
            records = jax.tree.map(lambda x: x.reshape(shape), self.chunks[0])
            return rollout_summary(records, self.names)
        summary = {}
        for i, name in enumerate(self.names):
            reward_mean, reward_std = self._stat(i, "reward")
            row = {
                "mean_reward": reward_mean,
                "std_reward": reward_std,
                "mean_th_steps": self._stat(i, "th_steps")[0],
                "mean_length": self._stat(i, "length")[0],
            }
            for variable in ("temperature", "humidity"):
                stats = [self._stat(i, f"{variable}{k}") for k in range(N_ACTIVITIES)]
                row[f"preferred_{variable}"] = {
                    "mean": [mean for mean, _ in stats],
                    "std": [std for _, std in stats],
                }
            summary[name] = row
        return {"occupants": summary}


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
    n_steps = records.active.shape[-1]
    homes = jax.tree.map(lambda values: np.asarray(values).reshape(-1, n_steps), records)
    return chunk_log_columns(0, homes, names)


def chunk_log_columns(first: int, records: StepRecord, names: tuple[str, ...]) -> dict:
    """``log_columns`` of the homes ``first, first + 1, …`` of ``simulate_chunks``: episode ids
    are home indices, so the concatenated chunks are the log of the whole run, row for row."""
    n_homes, n_steps = records.active.shape
    active = records.active
    episode = np.broadcast_to((first + np.arange(n_homes))[:, None], active.shape)
    step = np.broadcast_to(np.arange(n_steps)[None, :], active.shape)

    def flat(values):
        return np.asarray(values)[active]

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
