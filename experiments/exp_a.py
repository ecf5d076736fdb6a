"""Experiment A (paper Section 5, SPEC §8 A): who is home, from the TH the occupant settles on.

For every seed the occupants are trained alone, then the POSHS trains for 150 episodes (a random
occupant each, SHS in shadow mode) and is tested on 50 episodes per occupant (SHS applied). Each
pool entry is mapped to the true occupant whose training episodes it matched most; a test episode
declared new, or identified as an entry of another occupant, is wrong. Scores are accuracy and F1
per occupant and their mean, with the mean and a 95% Student-t interval over seeds, beside the
paper's Table 1 and a Bayes-optimal oracle (``experiments.oracle``).

The work is split into units, one per (variant, N) cell with all its seeds run together (``vmap``
over seeds). Each finished unit's raw results are saved atomically as ``units/<name>.npz``, so an
interrupted run resumes where it stopped; the summary, table and figures are rebuilt from the
units. Occupants are trained once per (comfort band, seed): the N-occupant home uses the first N
of them. Each occupant learns alone from its own key (``jax.random.split`` of the seed's key,
whose first N keys do not depend on how many are split), so the first N of five trained
occupants are exactly the N trained on their own.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.config import (
    HomeConfig,
    OccupantSpec,
    SimulationConfig,
    TrainingConfig,
    config_from_table,
)
from bayes_home.occupants import TrainedOccupants
from bayes_home.poshs import PoshsConfig, parameter_count, run_poshs
from bayes_home.provenance import run_metadata, write_run_metadata
from experiments import figures
from experiments.common import (
    OCCUPANT_CACHE,
    csv_bytes,
    curve_summary,
    first_occupants,
    identification_cell,
    interval_summary,
    load_unit,
    save_unit,
    scores_per_seed,
    trained_occupants,
)
from experiments.metrics import (
    NEW,
    RocCurve,
    map_entries_to_occupants,
    mapped_labels,
    roc_curve,
)
from experiments.oracle import oracle_identify, oracle_preferences
from inference.estimators import moments_from_observations, moments_to_preferences
from inference.files import atomic_write
from inference.filter import FilterConfig
from inference.novelty import TAU_TWO_OCCUPANTS, bayes_rule, jsd_rule
from models import REPRESENTATIONS, EpisodeBatch, PreferencePrior, Preferences

__all__ = [
    "DEFAULT_CONFIG",
    "PAPER_PARAMETERS_5_OCCUPANTS",
    "PAPER_TABLE1_POSHS",
    "ExpAConfig",
    "Unit",
    "UnitResult",
    "Variant",
    "load_exp_a_config",
    "poshs_config_from_table",
    "run_exp_a",
    "format_table",
    "run_unit",
    "summarise",
    "table_rows",
]

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "exp_a.toml"
# Paper, Table 1 (POSHS columns): mean accuracy and mean F1 over occupants, by N.
PAPER_TABLE1_POSHS: dict[int, tuple[float, float]] = {
    2: (0.98, 0.96),
    3: (0.90, 0.90),
    4: (0.76, 0.76),
    5: (0.67, 0.68),
}
PAPER_PARAMETERS_5_OCCUPANTS = 10_125  # paper, Section 5: POSHS parameters with 5 occupants
# [choice] (°C, %RH): half of the 5 %RH grid step for humidity; see configs/exp_a.toml.
EXP_A_STD_FLOOR = (0.5, 2.5)
_POSHS_KEY_SALT = 1  # the POSHS key of a seed: fold_in(key(seed), 1); occupants use key(seed)


def _fail(owner: str, name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"{owner}.{name} = {value!r} is not allowed: {allowed}")


@dataclass(frozen=True)
class Variant:
    """One row family of the experiment: a comfort band, a representation, the N to run.

    ``name`` is the summary key (``"poshs"``, ``"poshs_d050"``, …); the oracle's results go under
    the same name with ``poshs`` replaced by ``oracle``.
    """

    name: str = "poshs"
    band: float = 0.25  # SPEC §2: d_0.25 (default) or d_0.50
    representation: str = "12d"  # SPEC §5: "12d" per activity, "4d" activity ignored
    occupants: tuple[int, ...] = (2, 3, 4, 5)  # SPEC §8 A: N = 2 … 5

    def __post_init__(self) -> None:
        owner = f"variant {self.name!r}"
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            _fail("variant", "name", self.name, "a word of letters, digits and '_'")
        if not (math.isfinite(self.band) and self.band > 0):
            _fail(owner, "band", self.band, "a positive PMV half-width such as 0.25 or 0.5")
        if self.representation not in REPRESENTATIONS:
            _fail(owner, "representation", self.representation, f"one of {list(REPRESENTATIONS)}")
        occupants = tuple(self.occupants)
        object.__setattr__(self, "occupants", occupants)
        if not occupants or len(set(occupants)) != len(occupants):
            _fail(owner, "occupants", occupants, "distinct numbers of occupants, at least one")

    @property
    def oracle_name(self) -> str:
        stem = self.name.removeprefix("poshs")
        return "oracle" + stem if stem != self.name else f"oracle_{self.name}"


@dataclass(frozen=True)
class ExpAConfig:
    """Everything Experiment A needs; the defaults are the paper's protocol (SPEC §8 A)."""

    seeds: int = 10  # SPEC §9: many seeds, 10 by default
    first_seed: int = 0
    train_episodes: int = 150  # SPEC §8 A: the POSHS trains 150 episodes
    test_episodes: int = 50  # SPEC §8 A: then is tested on 50 episodes per occupant
    tau_two_occupants: float = TAU_TWO_OCCUPANTS  # SPEC §5: τ_JSD = 0.13 with 2 occupants
    # SPEC §5 gives τ_JSD = 0.20 with more occupants (TAU_MANY_OCCUPANTS); [choice] 0.13 here:
    # with 0.20 the pool merged occupants whose TH habits are close (configs/exp_a.toml).
    tau_many_occupants: float = TAU_TWO_OCCUPANTS
    letters: tuple[str, ...] = ("a", "b", "c", "d", "e")  # SPEC §3: N occupants = first N rows
    home: HomeConfig = field(default_factory=HomeConfig)
    occupant_training: TrainingConfig = field(default_factory=TrainingConfig)  # 350 episodes
    # tau/representation set per cell; the humidity sd floor is half a grid step (exp_a.toml)
    poshs: PoshsConfig = field(
        default_factory=lambda: PoshsConfig(filter=FilterConfig(std_floor=EXP_A_STD_FLOOR))
    )
    variants: tuple[Variant, ...] = (
        Variant("poshs", 0.25, "12d", (2, 3, 4, 5)),
        Variant("poshs_d050", 0.50, "12d", (2,)),
        Variant("poshs_4d", 0.25, "4d", (2,)),
        Variant("poshs_d050_4d", 0.50, "4d", (2,)),
    )

    def __post_init__(self) -> None:
        for name in ("seeds", "train_episodes", "test_episodes"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                _fail("exp_a", name, value, "a whole number ≥ 1")
        if not isinstance(self.first_seed, int) or self.first_seed < 0:
            _fail("exp_a", "first_seed", self.first_seed, "a whole number ≥ 0")
        for name in ("tau_two_occupants", "tau_many_occupants"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                _fail("exp_a", name, value, "a positive divergence threshold")
        letters = tuple(self.letters)
        object.__setattr__(self, "letters", letters)
        for letter in letters:
            OccupantSpec.paper(letter)  # raises with the known letters
        if not self.variants:
            _fail("exp_a", "variants", self.variants, "at least one variant")
        names = [variant.name for variant in self.variants]
        if len(set(names)) != len(names):
            _fail("exp_a", "variants", names, "distinct variant names")
        for variant in self.variants:
            for n in variant.occupants:
                if not (isinstance(n, int) and 1 <= n <= len(letters)):
                    _fail(
                        f"variant {variant.name!r}",
                        "occupants",
                        variant.occupants,
                        f"numbers of occupants in 1..{len(letters)} (one per letter)",
                    )
                if n > self.poshs.capacity:
                    _fail("poshs", "capacity", self.poshs.capacity, f"at least N = {n}")

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.seeds))

    def tau(self, n_occupants: int) -> float:
        """τ_JSD for N occupants (SPEC §5)."""
        return self.tau_two_occupants if n_occupants <= 2 else self.tau_many_occupants

    def units(self) -> list[Unit]:
        return [Unit(variant, n) for variant in self.variants for n in variant.occupants]

    def restrict(self, occupants: Sequence[int] | None = None, seeds: int | None = None):
        """A copy running only the given N (variants left without any N are dropped)."""
        config = self if seeds is None else dataclasses.replace(self, seeds=seeds)
        if occupants is None:
            return config
        wanted = set(occupants)
        variants = tuple(
            dataclasses.replace(v, occupants=tuple(n for n in v.occupants if n in wanted))
            for v in config.variants
            if wanted & set(v.occupants)
        )
        if not variants:
            available = sorted({n for v in config.variants for n in v.occupants})
            _fail("exp_a", "occupants", sorted(wanted), f"some of {available}")
        return dataclasses.replace(config, variants=variants)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class Unit(NamedTuple):
    """One cell of the experiment: a variant with N occupants, all seeds."""

    variant: Variant
    n_occupants: int

    @property
    def name(self) -> str:
        return f"{self.variant.name}_n{self.n_occupants}"

    def poshs_config(self, config: ExpAConfig) -> PoshsConfig:
        return dataclasses.replace(
            config.poshs,
            representation=self.variant.representation,
            tau=config.tau(self.n_occupants),
        )

    def record(self, config: ExpAConfig) -> dict[str, Any]:
        """Everything the unit's results depend on (compared when resuming)."""
        return {
            "variant": {
                "band": self.variant.band,
                "representation": self.variant.representation,
            },
            "occupants": list(config.letters[: self.n_occupants]),
            "seeds": config.seed_list,
            "train_episodes": config.train_episodes,
            "test_episodes": config.test_episodes,
            "home": dataclasses.asdict(config.home),
            "occupant_training": dataclasses.asdict(config.occupant_training),
            "poshs": dataclasses.asdict(self.poshs_config(config)),
        }


class UnitResult(NamedTuple):
    """Raw results of one unit; leading axis = seed, then episode (training first, then test)."""

    occupant: np.ndarray  # (seeds, E) true occupant
    phase: np.ndarray  # (seeds, E) 0 = training, 1 = test
    identified: np.ndarray  # (seeds, E) pool entry, −1 if declared new
    predicted: np.ndarray  # (seeds, E) occupant through the mapping, −1 = wrong in no class
    entry_to_occupant: np.ndarray  # (seeds, capacity) −1 for an entry no training episode matched
    pool_size: np.ndarray  # (seeds,) entries in the final pool
    belief_true: np.ndarray  # (seeds, S) mean over test episodes of the belief in the true one
    oracle_predicted: np.ndarray  # (seeds, test E)
    oracle_belief_true: np.ndarray  # (seeds, S)
    jsd_known: np.ndarray  # (seeds, test E) smallest JSD, true occupant's entries in the pool
    jsd_new: np.ndarray  # (seeds, test E) … with them removed
    bayes_known: np.ndarray  # (seeds, test E) P(new | episode), true occupant known
    bayes_new: np.ndarray  # (seeds, test E) … with its entries removed
    occupant_reward: np.ndarray  # (seeds, E) occupant's episode reward
    th_steps: np.ndarray  # (seeds, E) occupant's TH-setting steps


# -- configuration files ---------------------------------------------------------------------


def poshs_config_from_table(table: dict[str, Any]) -> PoshsConfig:
    """A ``PoshsConfig`` from a TOML ``[poshs]`` table (with ``[poshs.filter]`` and its prior)."""
    poshs = dict(table)
    filter_table = dict(poshs.pop("filter", {}))
    prior = config_from_table(PreferencePrior, filter_table.pop("prior", {}), "poshs.filter.prior")
    poshs_filter = config_from_table(FilterConfig, {**filter_table, "prior": prior}, "poshs.filter")
    return config_from_table(PoshsConfig, {**poshs, "filter": poshs_filter}, "poshs")


def load_exp_a_config(path: str | Path = DEFAULT_CONFIG) -> ExpAConfig:
    """Read an ``ExpAConfig`` from TOML: top-level settings, ``[home]`` (with ``[home.grid]``),
    ``[occupant_training]``, ``[poshs]`` (with ``[poshs.filter]``) and ``[[variants]]``."""
    with open(path, "rb") as handle:
        table = tomllib.load(handle)
    simulation = SimulationConfig.from_dict(
        {"home": table.pop("home", {}), "training": table.pop("occupant_training", {})}
    )
    poshs = poshs_config_from_table(table.pop("poshs", {}))
    variants = [config_from_table(Variant, v, "variants") for v in table.pop("variants", [])]
    settings = {
        "home": simulation.home,
        "occupant_training": simulation.training,
        "poshs": poshs,
    }
    if variants:
        settings["variants"] = tuple(variants)
    return config_from_table(ExpAConfig, {**table, **settings}, str(path))


# -- running one unit ------------------------------------------------------------------------


@functools.cache
def _poshs_runner(home: HomeConfig, config: PoshsConfig, train_episodes: int, test_episodes: int):
    """``run(keys, home_params)`` of many seeds at once, compiled once per config (and shape)."""

    def run(key, home_params):
        return run_poshs(key, home_params, home, config, train_episodes, test_episodes)

    return jax.jit(jax.vmap(run))


def _novelty_scores(pool, poshs: PoshsConfig, episode, active):
    """(JSD score, Bayes score) of one episode against the pool slots in ``active``."""
    activity, temperature, humidity, valid = episode
    moments = moments_from_observations(activity, temperature, humidity, valid, poshs.n_activities)
    episode_preferences = moments_to_preferences(moments, poshs.filter.std_floor)
    known = Preferences(pool.mean, pool.std)
    jsd = jsd_rule(
        episode_preferences,
        moments.count,
        known,
        poshs.tau,
        active=active,
        combine=poshs.combine,
        amplification=poshs.amplification,
    )
    bayes = bayes_rule(
        activity,
        temperature,
        humidity,
        valid,
        known,
        config=poshs.filter,
        concentration=poshs.concentration,
        counts_per_occupant=pool.seen,
        active=active,
    )
    return jsd.score, bayes.score


@functools.partial(jax.jit, static_argnames="poshs")
def _rocscores_per_seed(pool, poshs: PoshsConfig, episodes, occupant, entry_to_occupant):
    """Scores of test episodes against the final pool, and with the true occupant's entries
    (``entry_to_occupant == occupant``) removed."""

    def one(episode, true):
        known = _novelty_scores(pool, poshs, episode, pool.active)
        new = _novelty_scores(pool, poshs, episode, pool.active & (entry_to_occupant != true))
        return known, new

    return jax.vmap(one)(episodes, occupant)


def _analyse_seed(log, pool, n_occupants: int, poshs: PoshsConfig) -> dict[str, np.ndarray]:
    """Mapping, predictions, belief curves, oracle and ROC scores of one seed's run."""
    log = jax.tree.map(np.asarray, log)
    training, test = log.phase == 0, log.phase == 1
    capacity = pool.active.shape[0]
    mapping = map_entries_to_occupants(
        log.updated_entry[training], log.occupant[training], capacity, n_occupants
    )
    # The ROC removes the true occupant's entries from the final pool, including entries its
    # test episodes created, so there every episode votes (test-created entries map to NEW above).
    owners = map_entries_to_occupants(log.updated_entry, log.occupant, capacity, n_occupants)
    predicted = mapped_labels(log.identified, mapping)
    true_test = log.occupant[test]
    belief_true = (log.belief[test] * (mapping[None, :] == true_test[:, None])[:, None, :]).sum(-1)

    episodes = EpisodeBatch(
        activity=log.activity[test],
        temperature=log.temperature[test],
        humidity=log.humidity[test],
        mask=log.valid[test],
    )
    preferences = oracle_preferences(episodes, true_test, n_occupants, config=poshs.filter)
    oracle_predicted, oracle_beliefs = oracle_identify(preferences, episodes, poshs.filter)
    oracle_belief_true = np.take_along_axis(oracle_beliefs, true_test[:, None, None], axis=-1)[
        ..., 0
    ]
    (jsd_known, bayes_known), (jsd_new, bayes_new) = _rocscores_per_seed(
        pool, poshs, tuple(episodes), jnp.asarray(true_test), jnp.asarray(owners)
    )
    return {
        "occupant": log.occupant,
        "phase": log.phase,
        "identified": log.identified,
        "predicted": predicted,
        "entry_to_occupant": mapping,
        "pool_size": np.asarray(pool.active).sum(),
        "belief_true": belief_true.mean(0),
        "oracle_predicted": oracle_predicted,
        "oracle_belief_true": oracle_belief_true.mean(0),
        "jsd_known": np.asarray(jsd_known),
        "jsd_new": np.asarray(jsd_new),
        "bayes_known": np.asarray(bayes_known),
        "bayes_new": np.asarray(bayes_new),
        "occupant_reward": log.occupant_reward,
        "th_steps": log.th_steps,
    }


def run_unit(unit: Unit, config: ExpAConfig, trained: Sequence[TrainedOccupants]) -> UnitResult:
    """Run one unit: the POSHS on every seed at once (``trained``: one set per seed)."""
    n = unit.n_occupants
    poshs = unit.poshs_config(config)
    homes = [first_occupants(t, n).params() for t in trained]
    home_params = jax.tree.map(lambda *parts: jnp.stack(parts), *homes)
    keys = jnp.stack(
        [jax.random.fold_in(jax.random.key(seed), _POSHS_KEY_SALT) for seed in config.seed_list]
    )
    runner = _poshs_runner(config.home, poshs, config.train_episodes, config.test_episodes)
    result = runner(keys, home_params)
    per_seed = [
        _analyse_seed(
            jax.tree.map(lambda a, s=s: a[s], result.log),
            jax.tree.map(lambda a, s=s: a[s], result.pool),
            n,
            poshs,
        )
        for s in range(len(trained))
    ]
    return UnitResult(
        **{name: np.stack([seed[name] for seed in per_seed]) for name in UnitResult._fields}
    )


# -- summary ---------------------------------------------------------------------------------


def _test_labels(result: UnitResult) -> np.ndarray:
    """True occupants of the test episodes, (seeds, test E)."""
    return result.occupant[result.phase == 1].reshape(result.occupant.shape[0], -1)


def _roc(results: Sequence[UnitResult], rule: str) -> RocCurve:
    negative = np.concatenate([getattr(r, f"{rule}_known").ravel() for r in results])
    positive = np.concatenate([getattr(r, f"{rule}_new").ravel() for r in results])
    return roc_curve(negative, positive)


def summarise(config: ExpAConfig, results: dict[str, UnitResult]) -> dict[str, Any]:
    """The JSON summary of the finished units (missing units are left out)."""
    summary: dict[str, Any] = {
        "interval": "mean over seeds with a 95% Student-t interval, mean ± t(n−1) · s / √n",
        "seeds": config.seed_list,
    }
    for unit in config.units():
        result = results.get(unit.name)
        if result is None:
            continue
        n, key = unit.n_occupants, str(unit.n_occupants)
        letters = config.letters[:n]
        test = result.phase[0] == 1
        poshs_accuracy, poshs_f1 = scores_per_seed(
            _test_labels(result), result.predicted[:, test], n
        )
        oracle_accuracy, oracle_f1 = scores_per_seed(
            _test_labels(result), result.oracle_predicted, n
        )
        declared_new = (result.identified[:, test] == NEW).mean(1)
        cell = identification_cell(poshs_accuracy, poshs_f1, letters) | {
            "declared_new_at_test": interval_summary(declared_new),
            "pool_size": interval_summary(result.pool_size),
            "test_occupant_reward": interval_summary(result.occupant_reward[:, test].mean(1)),
            "test_th_steps": interval_summary(result.th_steps[:, test].mean(1)),
            "belief_in_true_occupant": curve_summary(result.belief_true),
        }
        oracle = identification_cell(oracle_accuracy, oracle_f1, letters) | {
            "belief_in_true_occupant": curve_summary(result.oracle_belief_true)
        }
        summary.setdefault(unit.variant.name, {})[key] = cell
        summary.setdefault(unit.variant.oracle_name, {})[key] = oracle
    summary["paper"] = {
        "table1_poshs": {
            str(n): {"mean_accuracy": accuracy, "mean_f1": f1}
            for n, (accuracy, f1) in PAPER_TABLE1_POSHS.items()
        },
        "parameters": {"poshs_5_occupants": PAPER_PARAMETERS_5_OCCUPANTS},
    }
    summary["parameters"] = {
        f"poshs_{n}_occupants": parameter_count(n, config.home)
        for n in sorted({n for v in config.variants for n in v.occupants} | {5})
    }
    roc_units = _roc_units(config, results)
    if roc_units:
        summary["roc_new_occupant"] = {
            "units": [unit.name for unit in roc_units],
            **{
                rule: {
                    "auc_pooled": _roc([results[u.name] for u in roc_units], rule).auc,
                    "auc_per_unit": {u.name: _roc([results[u.name]], rule).auc for u in roc_units},
                }
                for rule in ("jsd", "bayes")
            },
        }
    return summary


def _roc_units(config: ExpAConfig, results: dict[str, UnitResult]) -> list[Unit]:
    """The finished units of the first variant (the paper's d_0.25, 12d): the ROC pools them."""
    first = config.variants[0]
    return [u for u in config.units() if u.variant == first and u.name in results]


def table_rows(config: ExpAConfig, summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows of ``table1_poshs.csv``: per variant and N, each occupant and their mean."""
    rows = []
    for unit in config.units():
        cell = summary.get(unit.variant.name, {}).get(str(unit.n_occupants))
        if cell is None:
            continue
        oracle = summary[unit.variant.oracle_name][str(unit.n_occupants)]
        paper = (
            PAPER_TABLE1_POSHS.get(unit.n_occupants) if unit.variant == config.variants[0] else None
        )
        entries = [("mean", cell["mean_accuracy"], cell["mean_f1"], oracle["mean_accuracy"],
                    oracle["mean_f1"], paper)]  # fmt: skip
        for letter, scores in cell["per_occupant"].items():
            truth = oracle["per_occupant"][letter]
            entries.append(
                (letter, scores["accuracy"], scores["f1"], truth["accuracy"], truth["f1"], None)
            )
        for occupant, accuracy, f1, oracle_accuracy, oracle_f1, paper_values in entries:
            row = {"variant": unit.variant.name, "occupants": unit.n_occupants}
            row["occupant"] = occupant
            for name, value in (
                ("accuracy", accuracy),
                ("f1", f1),
                ("oracle_accuracy", oracle_accuracy),
                ("oracle_f1", oracle_f1),
            ):
                row[name] = value["mean"]
                row[f"{name}_ci95_low"], row[f"{name}_ci95_high"] = value["ci95"]
            row["paper_accuracy"] = None if paper_values is None else paper_values[0]
            row["paper_f1"] = None if paper_values is None else paper_values[1]
            row["seeds"] = config.seeds
            rows.append(row)
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The mean rows as text: ours with their interval, the oracle's and the paper's."""

    def cell(row, name):
        low, high = row[f"{name}_ci95_low"], row[f"{name}_ci95_high"]
        spread = "" if low is None else f" [{low:.2f}, {high:.2f}]"
        return f"{row[name]:.2f}{spread}"

    lines = [
        f"{'variant':<15}{'N':>2}  {'accuracy (95% CI)':<20}{'F1 (95% CI)':<20}"
        f"{'oracle acc/F1':<15}{'paper acc/F1':<12}"
    ]
    for row in rows:
        if row["occupant"] != "mean":
            continue
        paper = (
            "—"
            if row["paper_accuracy"] is None
            else f"{row['paper_accuracy']:.2f}/{row['paper_f1']:.2f}"
        )
        lines.append(
            f"{row['variant']:<15}{row['occupants']:>2}  {cell(row, 'accuracy'):<20}"
            f"{cell(row, 'f1'):<20}{row['oracle_accuracy']:.2f}/{row['oracle_f1']:.2f}"
            f"{'':<6}{paper:<12}"
        )
    return "\n".join(lines)


# -- figures ---------------------------------------------------------------------------------


def _write_figures(config: ExpAConfig, results: dict[str, UnitResult], folder: Path) -> list[Path]:
    written = []
    first = config.variants[0]
    training_correct = {}
    for unit in config.units():
        result = results.get(unit.name)
        if unit.variant == first and result is not None:
            training = result.phase[0] == 0
            correct = result.predicted[:, training] == result.occupant[:, training]
            training_correct[f"N = {unit.n_occupants}"] = correct
    if training_correct:
        path = folder / "fig2_training_accuracy.png"
        figures.save_figure(figures.training_accuracy_figure(training_correct), path)
        written.append(path)

    panels: dict[str, dict[str, np.ndarray]] = {name: {} for name in REPRESENTATIONS}
    for unit in config.units():
        result = results.get(unit.name)
        if unit.n_occupants == 2 and result is not None:
            band = f"d_{unit.variant.band:.2f}"
            panels[unit.variant.representation][f"POSHS {band}"] = result.belief_true
            panels[unit.variant.representation][f"oracle {band}"] = result.oracle_belief_true
    if any(panels.values()):
        path = folder / "fig3_belief.png"
        figures.save_figure(figures.belief_figure(panels), path)
        written.append(path)

    roc_units = _roc_units(config, results)
    if roc_units:
        chosen = [results[u.name] for u in roc_units]
        curves = {"JSD rule": _roc(chosen, "jsd"), "Bayesian rule": _roc(chosen, "bayes")}
        sizes = ", ".join(str(u.n_occupants) for u in roc_units)
        path = folder / "roc_new_occupant.png"
        figures.save_figure(figures.roc_figure(curves, f"new occupant, N = {sizes}"), path)
        written.append(path)
    return written


# -- the whole experiment --------------------------------------------------------------------


def run_exp_a(
    config: ExpAConfig,
    out: str | Path,
    *,
    resume: bool = False,
    units: Sequence[str] | None = None,
    progress: bool = True,
    command: list[str] | None = None,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run Experiment A into ``out/exp_a/`` and return the summary.

    ``resume`` reuses finished unit files made with the same settings; ``units`` runs only the
    named units (the summary still includes every finished one). Writes ``summary.json``,
    ``table1_poshs.csv``, the figures and ``run.json`` (resolved config, versions, git revision).
    """
    from tqdm import tqdm

    folder = Path(out) / "exp_a"
    unit_folder = folder / "units"
    every_unit = config.units()
    known = {unit.name for unit in every_unit}
    if units is not None and not set(units) <= known:
        raise ValueError(f"units={sorted(set(units) - known)}: allowed {sorted(known)}")
    selected = [u for u in every_unit if units is None or u.name in units]

    results: dict[str, UnitResult] = {}
    for unit in every_unit:
        stored = load_unit(unit_folder / f"{unit.name}.npz", unit.record(config), UnitResult)
        if stored is not None and (resume or unit not in selected):
            results[unit.name] = stored
    pending = [unit for unit in selected if unit.name not in results]
    if resume and len(pending) < len(selected):
        done = ", ".join(u.name for u in selected if u not in pending)
        echo(f"resuming: reusing finished unit(s) {done}")

    # Occupants once per (band, seed), as many as the largest pending N of that band.
    largest: dict[float, int] = {}
    for unit in pending:
        band = unit.variant.band
        largest[band] = max(largest.get(band, 0), unit.n_occupants)
    steps = len(largest) * config.seeds + len(pending)
    trained: dict[float, list[TrainedOccupants]] = {}
    with tqdm(total=steps, desc="exp-a", unit="step", disable=not progress) as bar:
        for band, n in largest.items():
            trained[band] = []
            for seed in config.seed_list:
                bar.set_postfix_str(f"training {n} occupants, d={band}, seed {seed}")
                trained[band].append(
                    trained_occupants(config, band, seed, n, cache=Path(out) / OCCUPANT_CACHE)
                )
                bar.update()
        for unit in pending:
            bar.set_postfix_str(f"POSHS {unit.name}, {config.seeds} seeds")
            result = run_unit(unit, config, trained[unit.variant.band])
            save_unit(unit_folder / f"{unit.name}.npz", unit.record(config), result)
            results[unit.name] = result
            bar.update()

    summary = summarise(config, results)
    atomic_write(folder / "summary.json", json.dumps(summary, indent=2).encode())
    rows = table_rows(config, summary)
    atomic_write(folder / "table1_poshs.csv", csv_bytes(rows))
    figure_paths = _write_figures(config, results, folder)
    record = run_metadata(config.to_dict(), config.seed_list, command or [])
    record["units"] = sorted(results)
    write_run_metadata(folder / "run.json", record)
    echo(format_table(rows))
    names = ["summary.json", "table1_poshs.csv", *(p.name for p in figure_paths), "run.json"]
    echo(f"wrote {folder}: {', '.join(names)}, units/")
    return summary
