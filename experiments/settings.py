"""What the experiments' configs share: the POSHS settings, TOML tables, checks with named errors.

Each experiment's config is a frozen dataclass read from ``experiments/configs/*.toml``; the
settings every experiment has (seeds, episode counts, occupant letters and counts, the home,
the occupants' model and training, the ``[poshs]`` table) are read and checked here, once.

The occupant model is two top-level keys of every config: ``occupant_model`` ("default":
``bayes_home``'s occupants, SPEC §3 [revised]; "paper": the paper's,
``bayes_home.config.paper_occupant_model``) and ``clothing_spread`` (clo; unset = the model's
own: ``CLOTHING_SPREAD`` for the default model, 0 for the paper's; set, it overrides it).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from bayes_home.config import (
    CLOTHING_SPREAD,
    CLOTHING_SPREAD_MAX,
    OccupantSpec,
    SimulationConfig,
    config_from_table,
    paper_occupant_model,
    reject,
)
from bayes_home.poshs import PoshsConfig
from inference.filter import FilterConfig
from models import PreferencePrior

__all__ = [
    "OCCUPANT_MODELS",
    "check_clothing_spread",
    "check_counts",
    "check_experiment",
    "check_letters",
    "check_occupant_counts",
    "check_occupant_model",
    "check_seeds",
    "check_threshold",
    "EXP_A_CAPACITY",
    "EXPERIMENT_SHADOW_TRAINING",
    "experiment_poshs_config",
    "occupant_clothing_spread",
    "occupant_model_record",
    "occupant_model_summary",
    "occupant_simulation",
    "poshs_config_from_table",
    "read_experiment_toml",
    "restricted_counts",
]

# The occupant models of ``occupant_model``: bayes_home's (SPEC §3 [revised]) and the paper's.
OCCUPANT_MODELS = ("default", "paper")
_OCCUPANT_KEYS = ("occupant_model", "clothing_spread")  # the top-level keys every config shares


# [choice] Experiment A's pool slots: an entry per occupant and outfit on the grid (15 at N = 5)
# and per way the SHS's first presses shaped an outfit; measured in configs/exp_a.toml.
EXP_A_CAPACITY = 24
# [choice] The experiments' POSHS trains with its actions applied (SPEC §4 allows either), so it
# learns its occupants' TH as they settle with it acting. Trained in shadow mode, its applied test
# moves (e.g. a press everyone but one outfit makes, which that outfit then keeps) left readings
# its entries had never seen: 14–24 % of Experiment A's N = 2 test episodes declared new (test
# accuracy 0.84, the identification oracle's 1.00); trained applied, 1.00 (README, "Smart homes
# that act").
EXPERIMENT_SHADOW_TRAINING = False


def experiment_poshs_config() -> PoshsConfig:
    """The POSHS of every experiment (Experiment A's table and Table 2's column): readings on
    the home's grid, no floor, ``EXP_A_CAPACITY`` slots, trained with its actions applied
    (``EXPERIMENT_SHADOW_TRAINING``)."""
    return PoshsConfig(capacity=EXP_A_CAPACITY, shadow_training=EXPERIMENT_SHADOW_TRAINING)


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
    ``occupant_training`` (``[occupant_training]``), ``poshs`` (``[poshs]``, with
    ``[poshs.filter]``) and, when given, the keys ``occupant_model`` and ``clothing_spread``;
    every other key or table is the experiment's own, returned untouched.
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
    shared |= {key: table.pop(key) for key in _OCCUPANT_KEYS if key in table}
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
    workers), its occupant letters (made a tuple) and its occupant model."""
    check_seeds(owner, config)
    check_counts(owner, config, counts)
    object.__setattr__(config, "letters", check_letters(config.letters))
    check_occupant_model(owner, config)


def check_clothing_spread(owner: str, name: str, value: Any) -> float:
    """A day-to-day clothing spread in clo, 0 … ``CLOTHING_SPREAD_MAX``, as a float."""
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if not (number and math.isfinite(value) and 0 <= value <= CLOTHING_SPREAD_MAX):
        allowed = f"a spread in clo, 0 … {CLOTHING_SPREAD_MAX:g} (0 = the same clothing every day)"
        reject(owner, name, value, allowed)
    return float(value)


def check_occupant_model(owner: str, config: Any) -> None:
    """``config.occupant_model`` is one of ``OCCUPANT_MODELS`` and ``config.clothing_spread`` is
    None (the model's own) or a spread in clo (made a float)."""
    if config.occupant_model not in OCCUPANT_MODELS:
        reject(owner, "occupant_model", config.occupant_model, f"one of {list(OCCUPANT_MODELS)}")
    if config.clothing_spread is not None:
        spread = check_clothing_spread(owner, "clothing_spread", config.clothing_spread)
        object.__setattr__(config, "clothing_spread", spread)


def occupant_clothing_spread(settings: Any) -> float:
    """The occupants' day-to-day clothing spread (clo): ``settings.clothing_spread``, or when it
    is None the occupant model's own (``CLOTHING_SPREAD``; 0 for the paper's one outfit)."""
    if settings.clothing_spread is not None:
        return settings.clothing_spread
    return 0.0 if settings.occupant_model == "paper" else CLOTHING_SPREAD


def occupant_simulation(settings: Any, band: float, letters: Sequence[str]) -> SimulationConfig:
    """The ``SimulationConfig`` the occupants ``letters`` (comfort band ``band``) are trained
    with: the settings' home and occupant training, the occupant model (the paper's through
    ``paper_occupant_model``) and the clothing spread."""
    specs = tuple(OccupantSpec.paper(letter, band=band) for letter in letters)
    simulation = SimulationConfig(
        home=settings.home, occupants=specs, training=settings.occupant_training
    )
    if settings.occupant_model == "paper":
        simulation = paper_occupant_model(simulation)
    spread = occupant_clothing_spread(settings)
    dressed = tuple(dataclasses.replace(o, clothing_spread=spread) for o in simulation.occupants)
    return dataclasses.replace(simulation, occupants=dressed)


def occupant_model_record(settings: Any) -> dict[str, Any]:
    """What the occupant model adds to a unit's record and to the occupant cache's file names:
    nothing for the default model with its own clothing spread (so the records and file names
    of default runs are those from before the setting existed), else the model and the spread."""
    spread = occupant_clothing_spread(settings)
    if settings.occupant_model == "default" and spread == CLOTHING_SPREAD:
        return {}
    return {"occupant_model": settings.occupant_model, "clothing_spread": spread}


def occupant_model_summary(settings: Any) -> dict[str, Any]:
    """The occupant model as a summary records it (always, defaults included)."""
    return {"model": settings.occupant_model, "clothing_spread": occupant_clothing_spread(settings)}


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
