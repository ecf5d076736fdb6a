"""Deep Q-learning pieces for the neural baselines (SPEC §7), pure and jit-able.

A batch is one or more whole episodes, each a sequence of S steps (padded to a common S):
the network reads the whole sequence, and the TD target of step t bootstraps from the target
network's Q at step t + 1 of the same sequence, except where step t ends the episode (``done``)
or step t + 1 is padding (``mask`` False) or beyond the sequence. The networks read every step
of the sequence (padding after the end cannot reach earlier steps: both are causal); the mask
only selects the scored steps. The loss is the mean squared
TD error over the unmasked steps. Adam updates the online network; the target network is an exact
copy of it taken every C = 7 updates.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

__all__ = [
    "Batch",
    "QLearningConfig",
    "TrainState",
    "epsilon_greedy",
    "exploration_rate",
    "init_train_state",
    "td_loss",
    "train_step",
]


@dataclass(frozen=True)
class QLearningConfig:
    """Hyper-parameters of the baselines' deep Q-learning."""

    learning_rate: float = 0.0013  # SPEC §7: Adam, lr 0.0013 (paper).
    discount: float = 0.98  # SPEC §7: γ as the POSHS (SPEC §5: 0.98).
    target_sync_period: int = 7  # SPEC §7: target network synced every C = 7 updates.
    epsilon_min: float = 0.005  # SPEC §7: ε decays to 0.005 (paper).
    epsilon_decay: float = 5.0  # [choice] as the POSHS: ε_x = max(ε_min, exp(−5 x / episodes)).

    def __post_init__(self) -> None:
        checks = (
            ("learning_rate", self.learning_rate > 0, "a positive step size"),
            ("discount", 0 <= self.discount <= 1, "a discount in [0, 1]"),
            (
                "target_sync_period",
                isinstance(self.target_sync_period, int) and self.target_sync_period >= 1,
                "a whole number of updates ≥ 1",
            ),
            ("epsilon_min", 0 <= self.epsilon_min <= 1, "a probability in [0, 1]"),
            ("epsilon_decay", self.epsilon_decay >= 0, "a non-negative rate"),
        )
        for name, ok, allowed in checks:
            value = getattr(self, name)
            if not ok or (isinstance(value, float) and not math.isfinite(value)):
                raise ValueError(f"q_learning.{name} = {value!r} is not allowed: {allowed}")


class Batch(NamedTuple):
    """B whole episodes of S steps (padding after an episode's end has mask False)."""

    features: jax.Array  # (B, S, 5) float32, ``encode_step`` of each step
    actions: jax.Array  # (B, S) int32, the SHS action taken at each step
    rewards: jax.Array  # (B, S) float32, the SHS reward of that action
    mask: jax.Array  # (B, S) bool, the step is real and scored
    done: jax.Array  # (B, S) bool, the step ends the episode (no bootstrap)


class TrainState(NamedTuple):
    """The learner: online and target networks, Adam's state and the number of updates so far."""

    online: object  # a Q-network (equinox module, all leaves arrays)
    target: object  # same structure; a copy of ``online`` taken every C updates
    optimizer_state: optax.OptState
    update_count: jax.Array  # int32


def _optimizer(config: QLearningConfig) -> optax.GradientTransformation:
    return optax.adam(config.learning_rate)


def init_train_state(
    key: jax.Array, build_network: Callable[[jax.Array], object], config: QLearningConfig
) -> TrainState:
    """A fresh learner: ``build_network(key)`` (e.g. ``LstmQNetwork``), target = online, count 0.

    Pure in ``key``, so ``jax.vmap`` over keys gives one learner per seed.
    """
    online = build_network(key)
    return TrainState(
        online=online,
        target=online,
        optimizer_state=_optimizer(config).init(online),
        update_count=jnp.zeros((), jnp.int32),
    )


def td_loss(online, target, batch: Batch, discount: float = QLearningConfig.discount) -> jax.Array:
    """Masked mean of (Q(s_t, a_t) − [r_t + γ max_a Q_target(s_{t+1}, a)])² over the batch.

    No bootstrap where ``done`` is True, where step t + 1 is masked, or at the last step; the
    target term carries no gradient.
    """
    q_t = jax.vmap(online)(batch.features).q_values  # (B, S, 5)
    q_target = jax.lax.stop_gradient(jax.vmap(target)(batch.features).q_values)
    assert q_t.shape[:2] == batch.actions.shape, (q_t.shape, batch.actions.shape)
    q_taken = jnp.take_along_axis(q_t, batch.actions[..., None], axis=-1)[..., 0]
    next_value = jnp.pad(q_target.max(axis=-1)[:, 1:], ((0, 0), (0, 1)))
    next_real = jnp.pad(batch.mask[:, 1:], ((0, 0), (0, 1)))
    bootstrap = next_real & ~batch.done
    td_target = batch.rewards + discount * jnp.where(bootstrap, next_value, 0.0)
    squared = jnp.where(batch.mask, (q_taken - td_target) ** 2, 0.0)
    return squared.sum() / jnp.maximum(batch.mask.sum(), 1)


@partial(jax.jit, static_argnames="config")
def train_step(
    state: TrainState, batch: Batch, config: QLearningConfig = QLearningConfig()
) -> tuple[TrainState, jax.Array]:
    """One Adam update of the online network on ``batch``; returns the new state and the loss.

    The loss is the one before the update. When the update count reaches a multiple of
    ``config.target_sync_period`` the target becomes an exact copy of the updated online network.
    """
    loss, grads = jax.value_and_grad(td_loss)(state.online, state.target, batch, config.discount)
    updates, optimizer_state = _optimizer(config).update(grads, state.optimizer_state, state.online)
    online = optax.apply_updates(state.online, updates)
    update_count = state.update_count + 1
    sync = update_count % config.target_sync_period == 0
    target = jax.tree.map(lambda new, old: jnp.where(sync, new, old), online, state.target)
    return TrainState(online, target, optimizer_state, update_count), loss


def epsilon_greedy(key: jax.Array, q_values: jax.Array, epsilon) -> jax.Array:
    """With probability ε a uniformly random action, else the argmax of ``q_values`` (A,)."""
    key_explore, key_action = jax.random.split(key)
    random_action = jax.random.randint(key_action, (), 0, q_values.shape[-1])
    explore = jax.random.uniform(key_explore) < epsilon
    return jnp.where(explore, random_action, jnp.argmax(q_values)).astype(jnp.int32)


def exploration_rate(config: QLearningConfig, episode, episodes: int) -> jax.Array:
    """ε of training episode ``episode`` of ``episodes``: max(ε_min, exp(−decay · x / episodes))."""
    decayed = jnp.exp(-config.epsilon_decay * jnp.asarray(episode, jnp.float32) / episodes)
    return jnp.maximum(config.epsilon_min, decayed)
