"""Frozen, validated configurations of the home, its occupants and their training.

Every constant taken from the paper or the authors' code is named here with its source. Configs
are plain frozen dataclasses: build them in Python or load them from TOML with ``load_config``.
Validation happens at construction; messages name the field, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bayes_home.comfort import ISO_7730_LIMITS
from models import ReadingGrid
from models.preferences import N_ACTIVITIES

# SPEC §3: metabolic rate (met) of activities 0, 1, 2 for the paper's occupants (Experiment A).
PAPER_OCCUPANT_MET: dict[str, tuple[float, float, float]] = {
    "a": (1.00, 1.20, 1.40),
    "b": (1.15, 1.25, 1.45),
    "c": (1.15, 1.22, 1.35),
    "d": (1.15, 1.25, 1.40),
    "e": (1.05, 1.30, 1.45),
}
ACTIVITY_LENGTH = 40  # SPEC §3: progress counter t_k = 0 … 39 (authors' code).
BAND_PAPER = (0.25, 0.50)  # SPEC §2: the paper's comfort bands d_0.25 (default) and d_0.50.
# PMV runs over the 7-point scale −3 … +3 (ISO 7730 §4.1): a wider band accepts every TH. Bands
# from users (TOML, --band) are held to it; in code a wider one is the "never uncomfortable" probe.
BAND_MAX = 3.0
# SPEC §3 [revised] [choice]: clo added to or taken from the outfit day to day (see OccupantSpec).
CLOTHING_SPREAD = 0.1
CLOTHING_SPREAD_MAX = 1.0  # half of ISO 7730's 0–2 clo range


def reject(owner: str, name: str, value: Any, allowed: str) -> None:
    """Raise the configs' one error: ``owner.name = value is not allowed: allowed``."""
    raise ValueError(f"{owner}.{name} = {value!r} is not allowed: {allowed}")


# Text fields (a name, a rule) are checked by their own rules, which list what is allowed.
_TYPE_NAMES = {"float": "a number", "int": "a whole number", "bool": "true or false"}


def _has_type(value: Any, annotation: str) -> bool:
    if annotation == "bool":
        return isinstance(value, bool)
    if annotation == "str":
        return isinstance(value, str)
    if isinstance(value, bool):  # a TOML true is not a number
        return False
    if annotation == "int":
        return isinstance(value, int | np.integer)
    return isinstance(value, int | float | np.integer | np.floating) and math.isfinite(value)


def check_types(owner: str, config: Any) -> None:
    """Reject a field whose value is not of its annotated scalar type (a TOML string for a number,
    a number for a flag), before any range check compares it."""
    for item in dataclasses.fields(config):
        expected = _TYPE_NAMES.get(item.type)
        value = getattr(config, item.name)
        if expected is not None and not _has_type(value, item.type):
            if item.type == "float" and isinstance(value, float):
                reject(owner, item.name, value, "a finite number")
            reject(owner, item.name, value, f"{expected}, not {type(value).__name__}")


def check_iso_range(owner: str, name: str, value: float, limit: str) -> None:
    """Refuse a PMV input outside ISO 7730's applicability range (its PMV is not defined there)."""
    low, high, unit, source = ISO_7730_LIMITS[limit]
    if not low <= value <= high:
        reject(owner, name, value, f"{low:g}–{high:g} {unit}, {source} for the PMV model")


@dataclass(frozen=True)
class GridConfig:
    """The temperature (°C) and humidity (%RH) grid of the home and its reset point (SPEC §1)."""

    temperature_min: float = 15.0  # SPEC §1 [choice]: 15 levels make the POSHS count 10,125.
    temperature_max: float = 29.0
    temperature_step: float = 1.0  # SPEC §1: incT / decT change T by 1 °C.
    humidity_min: float = 30.0
    humidity_max: float = 70.0
    humidity_step: float = 5.0  # SPEC §1: incH / decH change H by 5 %RH.
    reset_temperature: float = 18.0  # SPEC §1: the authors' code resets to 18 °C, 50 %RH.
    reset_humidity: float = 50.0
    random_reset: bool = False  # SPEC §1 [choice]: start each episode at a random grid point.

    def __post_init__(self) -> None:
        check_types("grid", self)
        for prefix, unit in (("temperature", "°C"), ("humidity", "%RH")):
            low, high = getattr(self, f"{prefix}_min"), getattr(self, f"{prefix}_max")
            step = getattr(self, f"{prefix}_step")
            if not step > 0:
                reject("grid", f"{prefix}_step", step, f"a positive step in {unit}")
            if not high > low:
                reject("grid", f"{prefix}_max", high, f"greater than {prefix}_min = {low} {unit}")
            levels = (high - low) / step
            if abs(levels - round(levels)) > 1e-9:
                reject("grid", f"{prefix}_max", high, f"{prefix}_min plus a whole number of steps")
            reset = getattr(self, f"reset_{prefix}")
            position = (reset - low) / step
            if not (low <= reset <= high) or abs(position - round(position)) > 1e-9:
                reject(
                    "grid",
                    f"reset_{prefix}",
                    reset,
                    f"a point of the grid {low}, {low + step}, …, {high} {unit}",
                )

    @property
    def n_temperatures(self) -> int:
        return int(round((self.temperature_max - self.temperature_min) / self.temperature_step)) + 1

    @property
    def n_humidities(self) -> int:
        return int(round((self.humidity_max - self.humidity_min) / self.humidity_step)) + 1

    def reading_grid(self) -> ReadingGrid:
        """The grid the home's readings lie on, for the likelihoods of ``models.grid``."""
        return ReadingGrid(
            low=(self.temperature_min, self.humidity_min),
            high=(self.temperature_max, self.humidity_max),
            step=(self.temperature_step, self.humidity_step),
        )

    @property
    def temperatures(self) -> np.ndarray:
        """Grid temperatures in °C, shape (n_temperatures,)."""
        return self.temperature_min + self.temperature_step * np.arange(self.n_temperatures)

    @property
    def humidities(self) -> np.ndarray:
        """Grid humidities in %RH, shape (n_humidities,)."""
        return self.humidity_min + self.humidity_step * np.arange(self.n_humidities)

    @property
    def reset_index(self) -> tuple[int, int]:
        """Grid indices (temperature, humidity) of the reset point."""
        return (
            int(round((self.reset_temperature - self.temperature_min) / self.temperature_step)),
            int(round((self.reset_humidity - self.humidity_min) / self.humidity_step)),
        )


@dataclass(frozen=True)
class OccupantSpec:
    """One occupant: a name, the met of each activity, clothing (clo) and comfort band d (PMV)."""

    name: str
    met: tuple[float, float, float]
    clothing: float = 0.5  # SPEC §2: clo = 0.5 in the authors' code.
    band: float = 0.25  # SPEC §2: d_0.25, the paper's default comfort band.
    # SPEC §3 [revised] [choice]: day-to-day clothing, clo drawn per episode from clothing − s,
    # clothing, clothing + s (ISO 7730 Annex C: adding or shedding a layer such as a sweater or a
    # long-sleeved shirt changes an ensemble by 0.1–0.3 clo). 0 = the paper's one outfit.
    clothing_spread: float = CLOTHING_SPREAD

    @property
    def clothing_levels(self) -> tuple[float, ...]:
        """The clo values drawn per episode (one value when ``clothing_spread`` is 0), kept
        within ISO 7730's 0–2 clo."""
        if self.clothing_spread == 0:
            return (self.clothing,)
        low, high, _, _ = ISO_7730_LIMITS["clo"]
        return tuple(
            min(max(self.clothing + self.clothing_spread * step, low), high) for step in (-1, 0, 1)
        )

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            reject("occupant", "name", self.name, "a non-empty string")
        owner = f"occupant {self.name!r}"
        check_types(owner, self)
        if isinstance(self.met, str | bytes) or not np.iterable(self.met):
            reject(owner, "met", self.met, f"a list of {N_ACTIVITIES} numbers, one per activity")
        if len(self.met) != N_ACTIVITIES:
            reject(owner, "met", self.met, f"exactly {N_ACTIVITIES} values, one per activity")
        if not all(_has_type(value, "float") for value in self.met):
            reject(owner, "met", self.met, "finite numbers in met (e.g. 1.0–1.5)")
        given, met = self.met, tuple(float(m) for m in self.met)
        object.__setattr__(self, "met", met)
        low, high, _, source = ISO_7730_LIMITS["met"]
        for value in met:
            if not low <= value <= high:
                allowed = f"positive metabolic rates within {low:g}–{high:g} met, {source}"
                reject(owner, "met", given, allowed)
        if not self.clothing >= 0:
            reject(owner, "clothing", self.clothing, "a non-negative insulation in clo")
        check_iso_range(owner, "clothing", self.clothing, "clo")
        if not 0 <= self.clothing_spread <= CLOTHING_SPREAD_MAX:
            allowed = f"0 … {CLOTHING_SPREAD_MAX:g} clo (0 = the same clothing every day)"
            reject(owner, "clothing_spread", self.clothing_spread, allowed)
        if not 0 < self.band <= BAND_MAX:
            reject(owner, "band", self.band,
                   f"a positive PMV half-width ≤ {BAND_MAX:g} such as 0.25 or 0.5 "
                   f"(PMV spans ±{BAND_MAX:g}: a wider band accepts every TH)")  # fmt: skip

    @classmethod
    def paper(
        cls, name: str, band: float = 0.25, clothing_spread: float = CLOTHING_SPREAD
    ) -> OccupantSpec:
        """The paper's occupant H_a … H_e by letter (SPEC §3), with day-to-day clothing
        ``clothing_spread`` (0 = the paper's)."""
        if name not in PAPER_OCCUPANT_MET:
            known = ", ".join(PAPER_OCCUPANT_MET)
            raise ValueError(f"unknown occupant {name!r}: the paper's occupants are {known}")
        return cls(
            name=name, met=PAPER_OCCUPANT_MET[name], band=band, clothing_spread=clothing_spread
        )


CLAMPED_BUTTON_RULES = ("never", "frozen", "always")  # HomeConfig.skip_clamped_buttons


@dataclass(frozen=True)
class HomeConfig:
    """The home: grid, thermal environment constants, episode timer and how an SHS acts."""

    grid: GridConfig = field(default_factory=GridConfig)
    mean_radiant_temperature: float = 25.0  # SPEC §2: tr = 25 °C (authors' code).
    air_speed: float = 0.0  # SPEC §2: vr = 0.0 m/s (authors' code).
    external_work: float = 0.0  # SPEC §2: wme = 0 met.
    max_steps: int = 140  # SPEC §1: the episode timer, in occupant primitive actions.
    shs_applied: bool = True  # SPEC §4 [choice]: False = shadow mode (scored, not applied).
    # [choice] When the occupant's TH option skips buttons the grid's end clamps to no change:
    # "never", "frozen" (only a trained, frozen occupant: it never learnt what to do where an SHS
    # may push it, and pressed a clamped button until the timer in 2 of 140 occupant-seed test
    # cells of Experiment A) or "always" (also while learning, which changes the habits it
    # learns: Experiment A N = 2 accuracy 0.90 instead of 1.00). Default "frozen".
    skip_clamped_buttons: str = "frozen"

    def __post_init__(self) -> None:
        check_types("home", self)
        if not isinstance(self.grid, GridConfig):
            reject("home", "grid", self.grid, "a [home.grid] table")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            reject("home", "max_steps", self.max_steps, "a whole number of steps ≥ 1")
        if self.skip_clamped_buttons not in CLAMPED_BUTTON_RULES:
            reject("home", "skip_clamped_buttons", self.skip_clamped_buttons,
                  f"one of {list(CLAMPED_BUTTON_RULES)}")  # fmt: skip
        if not self.air_speed >= 0:
            reject("home", "air_speed", self.air_speed, "a non-negative speed in m/s")
        check_iso_range("home", "air_speed", self.air_speed, "vr")
        check_iso_range("home", "mean_radiant_temperature", self.mean_radiant_temperature, "tr")
        if not self.external_work >= 0:
            reject("home", "external_work", self.external_work, "a non-negative work in met")


@dataclass(frozen=True)
class TrainingConfig:
    """Tabular hierarchical Q-learning of an occupant alone in the home (SPEC §3)."""

    episodes: int = 350  # SPEC §3: occupants train alone for 350 episodes (paper).
    learning_rate: float = 0.3  # SPEC §3: α_0 = 0.3 (authors' code).
    # SPEC §3 gives α_x = α_0·exp(−6x/N); tuned [choice] to exp(−2x/N): with −6 the activity
    # level stops learning before its comfort values settle (README, "Occupant training").
    learning_rate_decay: float = 2.0
    exploration_decay: float = 5.5  # SPEC §3: ε_x = max(ε_min, exp(−5.5x/(N − 30))).
    exploration_offset: int = 30  # SPEC §3: the "N − 30" of the ε schedule.
    exploration_min: float = 0.001  # SPEC §3: ε never below 0.001 while training.
    discount_activity: float = 0.95  # SPEC §3: γ of the activity level.
    # [choice] The activity level discounts progress: a setTH primitive, which makes none, is
    # discounted by this (1.0 = not at all). With γ_activity per primitive the occupant would
    # rather stay uncomfortable than delay its positive rewards (see the README).
    discount_activity_setting: float = 1.0
    discount_root: float = 0.9  # SPEC §3: γ of the root.
    discount_setting: float = 0.9  # SPEC §3: γ of the TH-setting option.
    setting_effort: float = 1.0  # SPEC §3: each TH primitive costs the occupant 1.
    # SPEC §3 [choice]: weight of the authors' PMV-improvement shaping of the TH option; on (1.0)
    # it lets the option learn which way is comfortable in the paper's 350 episodes.
    setting_shaping: float = 1.0
    optimistic_start: bool = True  # [choice] see bayes_home.policy.initial_tables.
    # SPEC §3 [revised] [choice] The occupant starts knowing how comfortable each TH feels
    # (bayes_home.policy.initial_tables). False = the paper's optimistic (or zero) start.
    felt_comfort_start: bool = True
    # SPEC §3 [revised] [choice] Start each training episode at a random TH (exploring starts),
    # so the frozen occupant knows its way to comfort from wherever an SHS may leave it, not only
    # from the reset. False = the paper's reset-only training.
    random_start: bool = True
    # SPEC §3 [revised] [choice] Probability per step of a random TH push (one grid step, as an
    # SHS might make) before the learner acts: it learns to recover mid-activity too. 0 = paper.
    disturbance_rate: float = 0.05
    backward_replay: bool = True  # [choice] replay each episode backwards once it ends.
    chunk_episodes: int = 25  # Episodes per compiled chunk (the progress bar ticks per chunk).

    def __post_init__(self) -> None:
        check_types("training", self)
        if not (isinstance(self.episodes, int) and self.episodes >= 1):
            reject("training", "episodes", self.episodes, "a whole number of episodes ≥ 1")
        if not (isinstance(self.exploration_offset, int) and 0 <= self.exploration_offset):
            reject("training", "exploration_offset", self.exploration_offset, "an integer ≥ 0")
        if not 0 < self.learning_rate <= 1:
            reject("training", "learning_rate", self.learning_rate, "a value in (0, 1]")
        for name in ("discount_activity", "discount_root", "discount_setting"):
            value = getattr(self, name)
            if not 0 <= value < 1:
                reject("training", name, value, "a discount in [0, 1)")
        if not 0 <= self.discount_activity_setting <= 1:
            reject(
                "training", "discount_activity_setting", self.discount_activity_setting, "[0, 1]"
            )
        if not 0 <= self.disturbance_rate <= 1:
            reject("training", "disturbance_rate", self.disturbance_rate, "a probability in [0, 1]")
        if not 0 <= self.exploration_min <= 1:
            reject("training", "exploration_min", self.exploration_min, "a probability in [0, 1]")
        if not (isinstance(self.chunk_episodes, int) and self.chunk_episodes >= 1):
            reject("training", "chunk_episodes", self.chunk_episodes, "a whole number ≥ 1")


def config_from_table(cls: type, values: Any, owner: str) -> Any:
    """A config dataclass from a TOML table, rejecting unknown or missing keys by name."""
    if not isinstance(values, dict):
        raise ValueError(f"{owner} = {values!r} is not allowed: a table of settings")
    fields = dataclasses.fields(cls)
    names = {f.name for f in fields}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"{owner}: unknown key(s) {unknown}; allowed: {sorted(names)}")
    required = [
        f.name
        for f in fields
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    missing = [name for name in required if name not in values]
    if missing:
        raise ValueError(f"{owner}: missing key(s) {missing}; required: {required}")
    return cls(**values)


def _occupants_from(values: Any) -> tuple[OccupantSpec, ...]:
    """``occupants`` of a config file: paper letters and/or [[occupants]] tables."""
    if not isinstance(values, list | tuple):
        raise ValueError(
            f"occupants = {values!r} is not allowed: a list of paper letters "
            "or [[occupants]] tables"
        )
    return tuple(
        OccupantSpec.paper(o)
        if isinstance(o, str)
        else config_from_table(OccupantSpec, o, "occupants")
        for o in values
    )


def clothing_level_count(occupants: tuple[OccupantSpec, ...]) -> int:
    """Clothing levels per occupant, the same for all: the most any occupant has (3 if any
    occupant's clothing varies from day to day, else 1); one with fewer repeats its own."""
    return max(len(spec.clothing_levels) for spec in occupants)


@dataclass(frozen=True)
class SimulationConfig:
    """Everything a simulation run needs: the home, the occupants, their training."""

    home: HomeConfig = field(default_factory=HomeConfig)
    occupants: tuple[OccupantSpec, ...] = (OccupantSpec.paper("a"), OccupantSpec.paper("b"))
    training: TrainingConfig = field(default_factory=TrainingConfig)

    def __post_init__(self) -> None:
        if len(self.occupants) == 0:
            reject("simulation", "occupants", self.occupants, "at least one occupant")
        names = [o.name for o in self.occupants]
        if len(set(names)) != len(names):
            reject("simulation", "occupants", names, "distinct occupant names")

    @property
    def clothing_levels(self) -> int:
        """Clothing levels per occupant: ``clothing_level_count`` of the occupants."""
        return clothing_level_count(self.occupants)

    def to_dict(self) -> dict[str, Any]:
        """A JSON/TOML-ready dictionary of the resolved configuration."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SimulationConfig:
        if not isinstance(values, dict):
            raise ValueError(f"config = {values!r} is not allowed: a table of sections")
        unknown = sorted(set(values) - {"home", "occupants", "training"})
        if unknown:
            raise ValueError(f"config: unknown section(s) {unknown}")
        home = values.get("home", {})
        if not isinstance(home, dict):
            raise ValueError(f"home = {home!r} is not allowed: a [home] table")
        home = dict(home)
        grid = config_from_table(GridConfig, home.pop("grid", {}), "home.grid")
        occupants = _occupants_from(values.get("occupants", ["a", "b"]))
        return cls(
            home=config_from_table(HomeConfig, {**home, "grid": grid}, "home"),
            occupants=occupants,
            training=config_from_table(TrainingConfig, values.get("training", {}), "training"),
        )


def load_config(path: str | Path) -> SimulationConfig:
    """Read a SimulationConfig from a TOML file (sections [home], [home.grid], [training],
    and [[occupants]] tables or a list of paper letters)."""
    try:
        with open(path, "rb") as handle:
            values = tomllib.load(handle)
    except IsADirectoryError:
        raise ValueError(f"{path}: is a folder, not a TOML config file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{path}: not a valid TOML file ({error})") from None
    return SimulationConfig.from_dict(values)


# SPEC §3: the paper's occupant model, kept as an option (reset-only training, one outfit, the
# optimistic start; a frozen occupant is then the same every day and knows only its own path).
PAPER_OCCUPANT_TRAINING = {
    "random_start": False,
    "disturbance_rate": 0.0,
    "felt_comfort_start": False,
}


def paper_occupant_model(config: SimulationConfig) -> SimulationConfig:
    """``config`` with the paper's occupant model: no day-to-day clothing, reset-only training
    from the optimistic start (``PAPER_OCCUPANT_TRAINING``)."""
    return dataclasses.replace(
        config,
        occupants=tuple(dataclasses.replace(o, clothing_spread=0.0) for o in config.occupants),
        training=dataclasses.replace(config.training, **PAPER_OCCUPANT_TRAINING),
    )
