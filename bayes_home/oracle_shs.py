"""The oracle SHS: the ceiling of what a smart home can do for its occupants (Table 2's yardstick).

It knows who is home, how they are dressed today, where they are in their activity and their
frozen policy, and at every step presses the button that occupant would press next (nothing when
the occupant would ``continue`` or ``leave``): ``bayes_home.home.greedy_press``. It learns
nothing and needs no training; it runs through the same protocol as every SHS
(``bayes_home.shs.run_protocol``, applied at test, yielding once overruled), so its test episodes
are scored like theirs.

An SHS's **gain share** is (its reward − reward without SHS) / (oracle's reward − without): the
part of what is possible that it gets (``experiments.exp_bc_outputs``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from bayes_home.config import HomeConfig
from bayes_home.home import HomeParams, greedy_press
from bayes_home.shs import (
    HomeView,
    PlayedEpisode,
    Proposal,
    ProtocolResult,
    Shs,
    episode_totals,
    run_protocol,
)

__all__ = ["OracleEpisodeLog", "make_oracle_shs", "run_oracle_shs"]


class OracleEpisodeLog(NamedTuple):
    """What each episode logs (leading axis: episodes, training first, then test)."""

    phase: jax.Array  # int32, 0 = training, 1 = test
    occupant: jax.Array  # int32, who was home
    occupant_reward: jax.Array  # the occupant's episode reward
    th_steps: jax.Array  # the occupant's TH-setting steps
    shs_moves: jax.Array  # the oracle's presses applied


def make_oracle_shs(home: HomeConfig) -> Shs:
    """The oracle as an SHS (``bayes_home.shs``); its state and episode memory are empty."""

    def act(key, state, episode, view: HomeView, epsilon):
        action = greedy_press(home, view.home_state, view.home_params)
        return episode, Proposal(action, jnp.bool_(True))

    def end_episode(key, state, episode, played: PlayedEpisode, learning: bool):
        totals = episode_totals(played.steps.record)
        log = OracleEpisodeLog(
            phase=played.phase,
            occupant=played.occupant,
            occupant_reward=totals.occupant_reward,
            th_steps=totals.th_steps,
            shs_moves=totals.shs_moves,
        )
        return state, log

    return Shs(
        init=lambda key: (),
        begin=lambda state: (),
        act=act,
        observe=lambda state, episode, step: (episode, ()),
        end_episode=end_episode,
        sees_home=True,
    )


def run_oracle_shs(
    key: jax.Array,
    home_params: HomeParams,
    home: HomeConfig,
    config: None = None,
    train_episodes: int = 1,
    test_episodes: int = 50,
) -> ProtocolResult:
    """The oracle through the protocol (``config`` unused: it has no settings; its one shadow
    training episode changes nothing). Same signature as ``run_poshs`` for the runner."""
    return run_protocol(
        make_oracle_shs(home), key, home_params, home, train_episodes, test_episodes
    )
