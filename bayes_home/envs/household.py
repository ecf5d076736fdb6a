"""The household an environment is built for: its occupants, trained once and then frozen.

Training a household takes seconds to tens of seconds, so it is done once per configuration and
seed in a process (every environment of that household shares it), and with ``occupants_file``
once per machine: the file is read when it holds this household, else written after training.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from pathlib import Path

from bayes_home.config import OccupantSpec, SimulationConfig, TrainingConfig
from bayes_home.occupants import TrainedOccupants, load_occupants, save_occupants, train_occupants

__all__ = ["build_household", "household", "household_config"]


def household_config(
    occupants: Sequence[str | OccupantSpec] = ("a", "b"),
    band: float | None = None,
    clothing_spread: float | None = None,
    training_episodes: int = 350,
) -> SimulationConfig:
    """The configuration of a household: the paper's occupants by letter and/or ``OccupantSpec``s,
    each in comfort band ``band`` (PMV half-width; None keeps each occupant's own, 0.25 for the
    paper's) and with day-to-day clothing variability ``clothing_spread`` (clo; None keeps each
    occupant's own, 0.1 for the paper's letters), trained alone for ``training_episodes``."""
    if isinstance(occupants, str) or not isinstance(occupants, Sequence) or not occupants:
        raise ValueError(
            f"occupants = {occupants!r} is not allowed: a non-empty list of paper letters "
            "('a' … 'e') and/or OccupantSpec"
        )
    specs = [OccupantSpec.paper(o) if isinstance(o, str) else o for o in occupants]
    for spec in specs:
        if not isinstance(spec, OccupantSpec):
            raise ValueError(f"occupants: {spec!r} is not allowed: a paper letter or OccupantSpec")
    changes = {"band": band, "clothing_spread": clothing_spread}
    changes = {name: value for name, value in changes.items() if value is not None}
    return SimulationConfig(
        occupants=tuple(dataclasses.replace(spec, **changes) for spec in specs),
        training=TrainingConfig(episodes=training_episodes),
    )


def household(
    config: SimulationConfig, seed: int = 0, occupants_file: str | Path | None = None
) -> TrainedOccupants:
    """The occupants of ``config`` trained alone from ``seed``, frozen: trained once per process
    for each (config, seed); with ``occupants_file``, read from it when it holds exactly these
    (same configuration and seed), else trained and written there."""
    if occupants_file is None:
        return _trained(config, seed)
    path = Path(occupants_file)
    if path.exists():
        stored = load_occupants(path)
        if stored.config == config and stored.seed == seed:
            return stored
    trained = _trained(config, seed)
    save_occupants(path, trained)
    return trained


@functools.cache
def _trained(config: SimulationConfig, seed: int) -> TrainedOccupants:
    return train_occupants(seed, config)


def build_household(
    *,
    occupants: Sequence[str | OccupantSpec] | None = None,
    band: float | None = None,
    clothing_spread: float | None = None,
    training_episodes: int = 350,
    occupant_seed: int = 0,
    occupants_file: str | Path | None = None,
    trained: TrainedOccupants | None = None,
) -> TrainedOccupants:
    """The frozen household of an environment (its keyword arguments): ``trained`` occupants as
    they are, or the household ``household_config(occupants, band, clothing_spread,
    training_episodes)`` describes (occupants a and b by default), trained from ``occupant_seed``
    once (``household``, with ``occupants_file``)."""
    if trained is not None:
        described = {"occupants": occupants, "band": band, "clothing_spread": clothing_spread}
        given = [name for name, value in described.items() if value is not None]
        if given:
            raise ValueError(
                f"{', '.join(given)} given with trained occupants: pass either trained "
                "(the household as trained) or the household to train"
            )
        return trained
    config = household_config(
        ("a", "b") if occupants is None else occupants, band, clothing_spread, training_episodes
    )
    return household(config, occupant_seed, occupants_file)
