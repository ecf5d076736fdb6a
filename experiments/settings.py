"""What the experiments' configs share: the POSHS settings, TOML tables, checks with named errors.

Each experiment's config is a frozen dataclass read from ``experiments/configs/*.toml``; the
settings every experiment has (seeds, episode counts, occupant letters and counts, the home,
the occupants' training, the ``[poshs]`` table) are read and checked here, once.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from bayes_home.config import OccupantSpec, SimulationConfig, config_from_table, reject
from bayes_home.poshs import PoshsConfig
from inference.filter import FilterConfig
from models import PreferencePrior

__all__ = [
    "POSHS_STD_FLOOR",
    "check_counts",
    "check_experiment",
    "check_letters",
    "check_occupant_counts",
    "check_seeds",
    "check_threshold",
    "experiment_poshs_config",
    "poshs_config_from_table",
    "read_experiment_toml",
    "restricted_counts",
]

# [choice] (°C, %RH): half of the 5 %RH grid step for humidity; see configs/exp_a.toml.
POSHS_STD_FLOOR = (0.5, 2.5)


def experiment_poshs_config() -> PoshsConfig:
    """The POSHS of every experiment: the library defaults with the humidity floor above."""
    return PoshsConfig(filter=FilterConfig(std_floor=POSHS_STD_FLOOR))


def poshs_config_from_table(table: dict[str, Any]) -> PoshsConfig:
    """A ``PoshsConfig`` from a TOML ``[poshs]`` table (with ``[poshs.filter]`` and its prior)."""
    poshs = dict(table)
    filter_table = dict(poshs.pop("filter", {}))
    prior = config_from_table(PreferencePrior, filter_table.pop("prior", {}), "poshs.filter.prior")
    poshs_filter = config_from_table(FilterConfig, {**filter_table, "prior": prior}, "poshs.filter")
    return config_from_table(PoshsConfig, {**poshs, "filter": poshs_filter}, "poshs")


def read_experiment_toml(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the experiment's own keys, the shared settings) of a TOML config.

    The shared settings are ``home`` (from ``[home]``, with ``[home.grid]``),
    ``occupant_training`` (``[occupant_training]``) and ``poshs`` (``[poshs]``, with
    ``[poshs.filter]``); every other key or table is the experiment's own, returned untouched.
    """
    with open(path, "rb") as handle:
        table = tomllib.load(handle)
    simulation = SimulationConfig.from_dict(
        {"home": table.pop("home", {}), "training": table.pop("occupant_training", {})}
    )
    shared = {
        "home": simulation.home,
        "occupant_training": simulation.training,
        "poshs": poshs_config_from_table(table.pop("poshs", {})),
    }
    return table, shared


def check_counts(owner: str, config: Any, names: Iterable[str]) -> None:
    """Each of ``config``'s fields ``names`` is a whole number ≥ 1 (episodes, seeds, workers)."""
    for name in names:
        value = getattr(config, name)
        if not (isinstance(value, int) and value >= 1):
            reject(owner, name, value, "a whole number ≥ 1")


def check_seeds(owner: str, config: Any) -> None:
    """``config.seeds`` ≥ 1 and ``config.first_seed`` ≥ 0."""
    check_counts(owner, config, ("seeds",))
    if not isinstance(config.first_seed, int) or config.first_seed < 0:
        reject(owner, "first_seed", config.first_seed, "a whole number ≥ 0")


def check_experiment(owner: str, config: Any, counts: Iterable[str]) -> None:
    """What every experiment config checks: its seeds, the whole numbers ``counts`` (episodes,
    workers) and its occupant letters (made a tuple)."""
    check_seeds(owner, config)
    check_counts(owner, config, counts)
    object.__setattr__(config, "letters", check_letters(config.letters))


def check_threshold(owner: str, name: str, value: float) -> None:
    """A τ_JSD: finite and positive."""
    if not (math.isfinite(value) and value > 0):
        reject(owner, name, value, "a positive divergence threshold")


def check_letters(letters: Sequence[str]) -> tuple[str, ...]:
    """The occupant letters as a tuple, each a row of the paper's Table 3 (else ValueError)."""
    letters = tuple(letters)
    for letter in letters:
        OccupantSpec.paper(letter)  # raises with the known letters
    return letters


def check_occupant_counts(
    owner: str, counts: Sequence[int], largest: int | None = None
) -> tuple[int, ...]:
    """Distinct numbers of occupants, at least one, each in 1..``largest`` when given; as a
    tuple."""
    counts = tuple(counts)
    if not counts or len(set(counts)) != len(counts):
        reject(owner, "occupant_counts", counts, "distinct numbers of occupants, at least one")
    if largest is not None:
        for n in counts:
            if not (isinstance(n, int) and 1 <= n <= largest):
                reject(owner, "occupant_counts", counts, f"numbers of occupants in 1..{largest}")
    return counts


def restricted_counts(
    owner: str, available: Sequence[int], wanted: Sequence[int] | None
) -> tuple[int, ...]:
    """The counts of ``available`` that are ``wanted`` (all when None); every wanted count must
    be available."""
    if wanted is None:
        return tuple(available)
    missing = sorted(set(wanted) - set(available))
    if missing:
        reject(owner, "occupant_counts", sorted(wanted), f"some of {sorted(set(available))}")
    return tuple(n for n in available if n in set(wanted))
